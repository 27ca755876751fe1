"""LabelPredictor (aPN): shapes, loss masking, learning a separable mapping, freezing."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from gesturegen.config import APNConfig
from gesturegen.labels import OCCURRENCE, load_schema
from gesturegen.losses import label_prediction_loss
from gesturegen.models.apn import LabelPredictor, categorical_class_counts

SCHEMA = load_schema()
COUNTS = categorical_class_counts(SCHEMA)
CAT_INDEX = [g.index for g in SCHEMA.categorical_groups]
OCC_INDEX = SCHEMA.group(OCCURRENCE).index
G = SCHEMA.n_groups
VOCAB, TOP, BOTTOM, M = 64, 4, 8, 4
TINY = APNConfig(embed_dim=8, hidden=16, head_hidden=32, dropout=0.1)


def make(seed: int = 0) -> LabelPredictor:
    torch.manual_seed(seed)
    return LabelPredictor(TINY, VOCAB, TOP + BOTTOM, 1, M, COUNTS)


def ids(batch: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randint(VOCAB, (batch, 1, TOP), generator=g),
        torch.randint(VOCAB, (batch, 1, BOTTOM), generator=g),
    )


def test_class_counts_follow_schema():
    assert len(COUNTS) == len(SCHEMA.categorical_groups) == G - 1
    assert COUNTS == tuple(g.n_classes + 1 for g in SCHEMA.categorical_groups)


def test_shapes_and_probabilities():
    model = make().eval()
    top, bottom = ids(3)
    out = model(top, bottom)
    assert [lg.shape for lg in out.logits] == [(3, M, c) for c in COUNTS]
    assert out.occurrence.shape == (3, M)
    assert ((out.occurrence >= 0) & (out.occurrence <= 1)).all()
    probs = model.probabilities(top, bottom)
    assert probs.shape == (3, M, model.prob_dim) and model.prob_dim == sum(COUNTS)
    torch.testing.assert_close(probs.sum(-1), torch.full((3, M), float(len(COUNTS))))
    with pytest.raises(ValueError, match="seed windows"):
        model(top.repeat(1, 2, 1), bottom.repeat(1, 2, 1))


def test_top_and_bottom_embeddings_are_separate():
    model = make().eval()
    assert model.top_embed is not model.bottom_embed
    assert model.top_embed.weight.data_ptr() != model.bottom_embed.weight.data_ptr()
    top, bottom = ids(1)
    a = model.probabilities(top, bottom)
    with torch.no_grad():
        model.bottom_embed.weight.add_(1.0)  # only the bottom table changes
    b = model.probabilities(top, bottom)
    assert not torch.allclose(a, b)
    with torch.no_grad():
        model.bottom_embed.weight.sub_(1.0)
        model.top_embed.weight.zero_()
    torch.testing.assert_close(model.top_embed.weight.abs().sum(), torch.tensor(0.0))
    assert model.bottom_embed.weight.abs().sum() > 0


def test_loss_ignores_unannotated_frames():
    model = make().eval()
    top, bottom = ids(5)
    out = model(top, bottom)
    labels = torch.full((5, G, M), -1.0)
    loss = label_prediction_loss(out, labels, CAT_INDEX, OCC_INDEX)
    assert loss.item() == 0.0 and torch.isfinite(loss)
    loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)

    # one annotated frame in one group: the loss is the cross-entropy of exactly that frame
    out = model(top, bottom)
    labels[:, CAT_INDEX[2], 1] = 2.0
    loss = label_prediction_loss(out, labels, CAT_INDEX, OCC_INDEX)
    expect = F.cross_entropy(out.logits[2][:, 1], torch.full((5,), 2))
    torch.testing.assert_close(loss, expect)
    # occurrence joins as a second group present: mean of the two
    labels[:, OCC_INDEX, 0] = 0.5
    loss = label_prediction_loss(out, labels, CAT_INDEX, OCC_INDEX)
    occ = F.smooth_l1_loss(out.occurrence[:, 0], torch.full((5,), 0.5))
    torch.testing.assert_close(loss, (expect + occ) / 2)


def test_learns_a_separable_mapping():
    model = make()
    protos_top, protos_bottom = ids(6, seed=1)
    g = torch.Generator().manual_seed(2)
    targets = torch.stack(
        [torch.randint(c, (6, M), generator=g).float() for c in COUNTS], dim=1
    )  # (6, n_cat, M)
    labels = torch.full((6, G, M), -1.0)
    labels[:, CAT_INDEX] = targets
    labels[:, OCC_INDEX] = torch.rand(6, M, generator=g)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    first = None
    for _ in range(80):
        loss = label_prediction_loss(model(protos_top, protos_bottom), labels, CAT_INDEX, OCC_INDEX)
        first = loss.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    out = model(protos_top, protos_bottom)
    acc = torch.stack(
        [(lg.argmax(-1) == targets[:, i].long()).float().mean() for i, lg in enumerate(out.logits)]
    ).mean()
    assert loss.item() < 0.1 * first
    assert acc > 0.95


def test_frozen_predictor_stays_frozen():
    model = make()
    model.freeze()
    parent = nn.ModuleDict({"apn": model, "head": nn.Linear(model.prob_dim, 1)})
    before = {k: v.clone() for k, v in model.state_dict().items()}
    opt = torch.optim.AdamW(parent.parameters(), lr=1e-2, weight_decay=0.1)
    top, bottom = ids(4)
    parent.train()
    assert not model.training
    outs = []
    for _ in range(2):
        p = model.probabilities(top, bottom)
        outs.append(p.detach())
        loss = parent["head"](p).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert torch.equal(outs[0], outs[1])  # dropout is off
    assert all(not p.requires_grad for p in model.parameters())
    for k, v in model.state_dict().items():
        assert torch.equal(v, before[k]), k
