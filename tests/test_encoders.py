"""Per-frame encoders, label encoder, speaker modules and transformer blocks (tiny sizes)."""

from __future__ import annotations

import math

import pytest
import torch

from gesturegen.labels import load_schema
from gesturegen.models.backbone import GRUTransformer
from gesturegen.models.label_encoder import (
    LabelEncoder,
    drop_all_labels,
    drop_label_groups,
    keep_few_groups,
)
from gesturegen.models.onset_encoder import OnsetEncoder, fold_audio_features
from gesturegen.models.speaker import SpeakerDecision, SpeakerEncoder
from gesturegen.models.speech_encoder import SpeechEncoder
from gesturegen.models.text_encoder import TextEncoder
from gesturegen.modules.gaussian import gaussian_kl, reparameterise
from gesturegen.modules.transformer import TransformerStack, sinusoidal_positions
from gesturegen.skeleton import UPPER_BODY

SCHEMA = load_schema()
G = SCHEMA.n_groups
J = UPPER_BODY.n_joints
OCC = SCHEMA.group("entity_occurrence").index


def _random_labels(b: int, t: int, gen: torch.Generator) -> torch.Tensor:
    """Annotated labels ``(B, G, T)``: class ids 0..C per group, occurrence in [0, 1]."""
    rows = []
    for g in SCHEMA.groups:
        if g.categorical:
            rows.append(torch.randint(0, g.n_classes + 1, (b, t), generator=gen).float())
        else:
            rows.append(torch.rand(b, t, generator=gen))
    return torch.stack(rows, dim=1)


@pytest.mark.parametrize("t", [34, 62])
def test_onset_encoder_shapes_and_fold(t: int) -> None:
    torch.manual_seed(0)
    r, f = 4, 7
    enc = OnsetEncoder(f, r, out_dim=12, channels=8, kernel=5, dropout=0.1).eval()
    feats = torch.randn(2, t * r, f)
    out = enc(feats)
    assert out.embedding.shape == (2, t, 12)
    assert out.logits.shape == (2, t * r)
    folded = fold_audio_features(feats, r)
    assert folded.shape == (2, t, r * f)
    assert torch.equal(folded[1, 3, f : 2 * f], feats[1, 3 * r + 1])
    with pytest.raises(ValueError):
        enc(torch.randn(2, t * r + 1, f))


def test_onset_logits_respond_to_local_audio() -> None:
    """Perturbing audio at one frame changes the onset logits near it, not far away."""
    torch.manual_seed(0)
    r, f, t = 4, 5, 40
    enc = OnsetEncoder(f, r, out_dim=8, channels=8, kernel=3, dropout=0.0).eval()
    feats = torch.randn(1, t * r, f)
    base = enc(feats).logits
    bumped = feats.clone()
    bumped[0, 20 * r : 21 * r] += 3.0
    diff = (enc(bumped).logits - base).abs().reshape(t, r).sum(-1)
    assert diff[20] > 0
    assert torch.all(diff[:15] == 0) and torch.all(diff[26:] == 0), diff


def test_text_encoder_with_and_without_features() -> None:
    torch.manual_seed(0)
    words = torch.randint(0, 30, (2, 34))
    enc = TextEncoder(30, 16, 0.1).eval()
    assert enc(words).shape == (2, 34, 16)
    assert torch.count_nonzero(enc.embedding.weight[0]) == 0  # padding id 0
    with pytest.raises(ValueError):
        enc(words, torch.randn(2, 34, 5))
    enc_f = TextEncoder(30, 16, 0.1, feature_dim=5).eval()
    feats = torch.randn(2, 34, 5)
    out = enc_f(words, feats)
    assert out.shape == (2, 34, 16)
    assert not torch.equal(out, enc_f(words, feats + 1.0))
    with pytest.raises(ValueError):
        enc_f(words)


def test_speech_encoder_projection() -> None:
    enc = SpeechEncoder(24, 8, 0.0)
    assert enc(torch.randn(3, 62, 24)).shape == (3, 62, 8)
    with pytest.raises(ValueError):
        enc(torch.randn(3, 62, 23))


def test_gaussian_helpers_closed_form() -> None:
    mu, logvar = torch.zeros(5, 4), torch.zeros(5, 4)
    assert gaussian_kl(mu, logvar).item() == 0.0
    # KL(N(1, 1) || N(0, 1)) = 0.5 per dimension.
    assert gaussian_kl(mu + 1.0, logvar).item() == pytest.approx(0.5)
    # KL(N(0, e) || N(0, 1)) = 0.5 * (e - 1 - 1) per dimension.
    assert gaussian_kl(mu, logvar + 1.0).item() == pytest.approx(0.5 * (math.e - 2.0))
    mask = torch.tensor([True, False, False, False, False])
    assert gaussian_kl(torch.cat([mu[:1] + 1.0, mu[1:]]), logvar, mask).item() == pytest.approx(0.5)
    assert gaussian_kl(mu + 1.0, logvar, torch.zeros(5, dtype=torch.bool)).item() == 0.0
    assert torch.equal(reparameterise(mu + 2.0, logvar, sample=False), mu + 2.0)
    torch.manual_seed(0)
    draws = reparameterise(torch.zeros(20000, 1), torch.full((20000, 1), math.log(4.0)), True)
    assert draws.std().item() == pytest.approx(2.0, rel=0.05)


def test_reparameterise_clamps_only_the_sample_spread() -> None:
    mu, logvar = torch.zeros(20000, 1), torch.full((20000, 1), 100.0)
    assert torch.equal(reparameterise(mu, logvar, sample=False, logvar_clamp=10.0), mu)
    torch.manual_seed(0)
    draws = reparameterise(mu, logvar, sample=True, logvar_clamp=10.0)
    assert torch.isfinite(draws).all()
    assert draws.std().item() == pytest.approx(math.exp(5.0), rel=0.05)


def test_unannotated_labels_give_exact_zero_vectors() -> None:
    torch.manual_seed(0)
    enc = LabelEncoder(SCHEMA.groups, group_dim=6, out_dim=8, dropout=0.1, drop_prob=0.25)
    gen = torch.Generator().manual_seed(1)
    labels = _random_labels(3, 10, gen)
    labels[0] = -1.0  # sample 0 fully unannotated
    labels[1, :, 5:] = -1.0  # sample 1: frames 5.. unannotated in every group
    labels[2, OCC] = -1.0  # sample 2: occurrence unannotated only
    for mode in ("eval", "train"):
        enc.train(mode == "train")
        enc.drop_prob = 0.0
        out = enc(labels)
        assert out.group_vectors.shape == (3, 10, G, 6)
        assert out.embedding.shape == (3, 10, 8)
        vec = out.group_vectors
        assert torch.count_nonzero(vec[0]) == 0
        assert torch.count_nonzero(out.embedding[0]) == 0  # no annotation -> exactly zero
        assert torch.count_nonzero(vec[1, 5:]) == 0
        assert torch.count_nonzero(out.embedding[1, 5:]) == 0
        assert torch.count_nonzero(vec[2, :, OCC]) == 0
        # every annotated group/frame gives a non-zero vector (including class 0 "none")
        assert bool((vec[1, :5].abs().sum(-1) > 0).all())
        assert bool((vec[2, :, :OCC].abs().sum(-1) > 0).all())
        assert torch.equal(out.annotated, labels.transpose(1, 2) >= 0)


def test_label_kl_uses_annotated_entries_only() -> None:
    torch.manual_seed(0)
    enc = LabelEncoder(SCHEMA.groups, group_dim=4, out_dim=8, dropout=0.0, drop_prob=0.0).eval()
    gen = torch.Generator().manual_seed(2)
    annotated = _random_labels(2, 8, gen)
    padded = torch.cat([annotated, torch.full_like(annotated, -1.0)], dim=0)
    kl_a, kl_p = enc(annotated).kl, enc(padded).kl
    assert kl_a.item() > 0
    assert kl_p.item() == pytest.approx(kl_a.item(), rel=1e-6)
    assert enc(torch.full_like(annotated, -1.0)).kl.item() == 0.0


def test_label_encoder_eval_is_deterministic_and_train_samples() -> None:
    torch.manual_seed(0)
    enc = LabelEncoder(SCHEMA.groups, group_dim=4, out_dim=8, dropout=0.0, drop_prob=0.0)
    labels = _random_labels(2, 6, torch.Generator().manual_seed(3))
    enc.eval()
    assert torch.equal(enc(labels).embedding, enc(labels).embedding)
    enc.train()
    assert not torch.equal(enc(labels).embedding, enc(labels).embedding)


def test_label_encoder_rejects_unknown_class_ids() -> None:
    enc = LabelEncoder(SCHEMA.groups, group_dim=4, out_dim=8, dropout=0.0, drop_prob=0.0)
    labels = torch.zeros(1, G, 4)
    labels[0, SCHEMA.group("phase_right").index, 0] = SCHEMA.group("phase_right").n_classes + 1
    with pytest.raises(ValueError, match="phase_right"):
        enc(labels)


def test_label_drop_is_per_sample_with_the_configured_share() -> None:
    n = 4000
    labels = _random_labels(n, 3, torch.Generator().manual_seed(4))
    dropped = drop_all_labels(labels, 0.25, torch.Generator().manual_seed(5))
    all_gone = (dropped == -1).flatten(1).all(1)
    unchanged = (dropped == labels).flatten(1).all(1)
    assert bool((all_gone | unchanged).all()), "a sample lost only some of its labels"
    share = all_gone.float().mean().item()
    assert abs(share - 0.25) < 0.03, share
    assert torch.equal(drop_all_labels(labels, 0.0), labels)
    # the encoder applies it in training mode only
    enc = LabelEncoder(SCHEMA.groups, group_dim=4, out_dim=8, dropout=0.0, drop_prob=1.0)
    assert torch.count_nonzero(enc.train()(labels[:8]).embedding) == 0
    assert torch.count_nonzero(enc.eval()(labels[:8]).embedding) > 0


def test_label_group_drop_is_per_sample_and_group_with_the_configured_share() -> None:
    """Each (sample, group) row is -1 over all frames with probability p, else untouched."""
    n, p = 3000, 0.15
    labels = _random_labels(n, 5, torch.Generator().manual_seed(6))
    before = labels.clone()
    dropped = drop_label_groups(labels, p, torch.Generator().manual_seed(7))
    assert torch.equal(labels, before)  # the input is not modified
    gone = (dropped == -1).all(2)  # (B, G)
    unchanged = (dropped == labels).all(2)
    assert bool((gone | unchanged).all()), "a group lost only some of its frames"
    assert not bool((labels == -1).any())  # so every -1 row above was dropped
    share = gone.float().mean().item()  # n * G = 51000 draws: sd 0.0016
    assert abs(share - p) < 0.01, share
    per_group = gone.float().mean(0)  # n draws each: sd 0.0065
    assert bool(((per_group - p).abs() < 0.035).all()), per_group
    # independent across groups: P(two given groups both dropped) = p^2
    both = (gone[:, 0] & gone[:, 1]).float().mean().item()
    assert abs(both - p * p) < 0.015, both
    # the same seed gives the same drop; key 0 drops nothing
    again = drop_label_groups(labels, p, torch.Generator().manual_seed(7))
    assert torch.equal(again, dropped)
    assert torch.equal(drop_label_groups(labels, 0.0, torch.Generator().manual_seed(7)), labels)
    # the encoder applies it in training mode only, after (and independently of) the full drop
    enc = LabelEncoder(SCHEMA.groups, 4, 8, 0.0, drop_prob=0.0, group_drop_prob=p)
    seen = enc.train()(labels[:400], torch.Generator().manual_seed(8)).labels
    share = (seen == -1).all(2).float().mean().item()
    assert 0.1 < share < 0.2 and not bool((seen == -1).flatten(1).all(1).all())
    assert torch.equal(enc.eval()(labels[:400]).labels, labels[:400])
    enc.group_drop_prob = 0.0
    assert torch.equal(enc.train()(labels[:400]).labels, labels[:400])


def test_few_groups_thins_a_share_of_samples_to_k_uniform_groups() -> None:
    """A ``prob`` share of samples keeps k of G whole groups, k uniform in 1..G; the rest
    keep everything; the same seed thins alike; the encoder applies it in training only."""
    n, p = 4000, 0.5
    labels = _random_labels(n, 3, torch.Generator().manual_seed(1))
    out = keep_few_groups(labels, p, torch.Generator().manual_seed(2))
    gone = (out == -1).all(2)  # (B, G)
    assert bool((gone | (out == labels).all(2)).all()), "a group lost only some frames"
    kept = G - gone.sum(1)  # (B,)
    thinned = kept < G
    # a picked sample keeps all G with chance 1/G, so the thinned share is p (1 - 1/G)
    assert abs(thinned.float().mean().item() - p * (1 - 1 / G)) < 0.03
    assert int(kept.min()) >= 1
    counts = torch.bincount(kept[thinned], minlength=G + 1)[1:G]  # k = 1..G-1
    expected = n * p / G  # each k about equally often (sd ~ 10)
    assert bool(((counts.float() - expected).abs() < 5 * expected**0.5).all()), counts
    # every group is kept about equally often among thinned samples (a uniform subset)
    per_group = (~gone[thinned]).float().mean(0)
    assert float(per_group.max() - per_group.min()) < 0.08, per_group
    assert torch.equal(out, keep_few_groups(labels, p, torch.Generator().manual_seed(2)))
    assert keep_few_groups(labels, 0.0) is labels
    enc = LabelEncoder(SCHEMA.groups, 4, 8, 0.0, drop_prob=0.0, few_groups_prob=1.0)
    seen = enc.train()(labels[:300], torch.Generator().manual_seed(3)).labels
    assert float((seen == -1).all(2).float().mean()) > 0.3
    assert torch.equal(enc.eval()(labels[:300]).labels, labels[:300])


def test_speaker_drop_trains_the_unknown_speaker_row() -> None:
    """With drop p a share p of the ids becomes 0 in training; row 0 then gets gradient."""
    torch.manual_seed(0)
    ids = torch.randint(1, 7, (4000,))
    grads = {}
    for p in (0.0, 0.1):
        enc = SpeakerEncoder(n_speakers=7, dim=5, dropout=0.0, drop_prob=p).train()
        code = enc(ids, generator=torch.Generator().manual_seed(9))
        code.mu.sum().backward()
        grads[p] = enc.embedding.weight.grad[0].abs().sum().item()
    assert grads[0.0] == 0.0 and grads[0.1] > 0.0
    # the share of dropped ids: which rows' embeddings reached the MLP
    enc = SpeakerEncoder(n_speakers=7, dim=5, dropout=0.0, drop_prob=0.1).train()
    seen = []
    enc.embedding.register_forward_hook(lambda m, args, out: seen.append(args[0]))
    enc(ids, generator=torch.Generator().manual_seed(9))
    share = (seen[0] == 0).float().mean().item()
    assert abs(share - 0.1) < 0.015, share
    assert torch.equal(seen[0][seen[0] != 0], ids[seen[0] != 0])
    enc.eval()(ids)
    assert torch.equal(seen[1], ids)  # no drop at inference


def test_speaker_encoder_and_decision() -> None:
    torch.manual_seed(0)
    enc = SpeakerEncoder(n_speakers=7, dim=5, dropout=0.1)
    ids = torch.tensor([0, 3, 6])
    code = enc.eval()(ids)
    assert code.z.shape == (3, 5) and torch.equal(code.z, code.mu)
    assert code.kl.item() >= 0
    enc.train()
    assert not torch.equal(enc(ids).z, enc(ids).z)
    dec = SpeakerDecision(J, channels=8, out_dim=6, dropout=0.1).eval()
    for t in (34, 62):
        assert dec(torch.randn(3, t, J, 3)).shape == (3, 6)
    with pytest.raises(ValueError):
        dec(torch.randn(3, 34, J - 1, 3))


def test_sinusoidal_positions_standard_formula() -> None:
    pe = sinusoidal_positions(10, 6)
    assert pe.shape == (10, 6)
    assert torch.allclose(pe[0], torch.tensor([0.0, 1.0, 0.0, 1.0, 0.0, 1.0]))
    t, i = 7, 1  # columns 2i, 2i + 1
    angle = t / 10000 ** (2 * i / 6)
    assert pe[t, 2 * i].item() == pytest.approx(math.sin(angle), abs=1e-6)
    assert pe[t, 2 * i + 1].item() == pytest.approx(math.cos(angle), abs=1e-6)
    assert sinusoidal_positions(4, 5).shape == (4, 5)


def test_transformer_stack_and_backbone_shapes() -> None:
    torch.manual_seed(0)
    stack = TransformerStack(8, n_layers=2, n_heads=2, ff_dim=16, dropout=0.1).eval()
    x = torch.randn(2, 34, 8)
    assert stack(x).shape == (2, 34, 8)
    # order matters through the positions even for a permutation-equivariant core
    assert not torch.allclose(stack(x.flip(1)).flip(1), stack(x))
    bb = GRUTransformer(
        in_dim=11,
        hidden=8,
        n_heads=2,
        first_transformer_layers=1,
        transformer_layers=1,
        first_gru_layers=1,
        gru_layers=2,
        ff_dim=16,
        dropout=0.1,
        skip_dim=3,
    ).eval()
    for t in (34, 62):
        assert bb(torch.randn(2, t, 11), torch.randn(2, t, 3)).shape == (2, t, 8)
    with pytest.raises(ValueError):
        bb(torch.randn(2, 34, 11))
