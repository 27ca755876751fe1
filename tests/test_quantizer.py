"""VectorQuantizer: straight-through gradients, EMA updates, freezing, restarts, perplexity."""

from __future__ import annotations

import torch

from gesturegen.modules.quantizer import VectorQuantizer


def _state(q: VectorQuantizer) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in q.state_dict().items()}


def test_shapes_ids_and_lookup():
    torch.manual_seed(0)
    q = VectorQuantizer(16, 3).eval()
    x = torch.randn(2, 5, 7, 3)
    quant, ids, commit = q(x)
    assert quant.shape == x.shape and ids.shape == (2, 5, 7) and ids.dtype == torch.int64
    assert commit.ndim == 0 and commit >= 0
    torch.testing.assert_close(q.lookup(ids), quant, atol=1e-6, rtol=0)
    assert torch.equal(q.encode(x), ids)
    # nearest code really is nearest
    d = torch.cdist(x.reshape(-1, 3), q.codebook)
    assert torch.equal(d.argmin(1), ids.reshape(-1))


def test_straight_through_gradient_reaches_encoder():
    torch.manual_seed(0)
    enc = torch.nn.Linear(4, 3)
    q = VectorQuantizer(8, 3)
    quant, _, commit = q(enc(torch.randn(10, 4)))
    quant.sum().backward()
    g_st = enc.weight.grad.clone()
    assert g_st.abs().sum() > 0
    enc.zero_grad()
    _, _, commit = q(enc(torch.randn(10, 4)))
    commit.backward()
    assert enc.weight.grad.abs().sum() > 0  # commitment pulls the encoder to the codes


def test_ema_moves_codes_towards_data_only_in_training():
    torch.manual_seed(0)
    q = VectorQuantizer(4, 2, decay=0.9, dead_threshold=0.0)
    centre = torch.tensor([5.0, -3.0])
    data = centre + 0.01 * torch.randn(256, 2)
    q.train()
    q(data)  # first batch initialises the codebook from data
    q.codebook.copy_(torch.zeros(4, 2))
    q.ema_sum.copy_(torch.zeros(4, 2))
    before = (q.codebook - centre).norm(dim=1).min()
    for _ in range(20):
        q(data)
    after = (q.codebook - centre).norm(dim=1).min()
    assert after < 0.2 * before

    for mode in ("eval", "frozen"):
        snap = _state(q)
        if mode == "eval":
            q.eval()
        else:
            q.train()
            q.freeze()
        for _ in range(5):
            q(data + 3.0)
        for k, v in q.state_dict().items():
            assert torch.equal(v, snap[k]), (mode, k)


def test_dead_codes_are_restarted_from_batch_vectors():
    torch.manual_seed(0)
    q = VectorQuantizer(8, 2, decay=0.5, dead_threshold=0.05).train()
    data = torch.randn(64, 2) * 0.1
    q(data)
    far = torch.full((2,), 100.0)
    q.codebook[0] = far  # a code nothing is assigned to
    q.ema_sum[0] = far
    for _ in range(10):
        q(data)
    # the stranded code was replaced by a vector near the data
    assert (q.codebook - far).norm(dim=1).min() > 50
    assert q.codebook.abs().max() < 1.0


def test_perplexity_reflects_spread():
    torch.manual_seed(0)
    q = VectorQuantizer(32, 2).train()
    spread = torch.randn(512, 2) * 3
    q(spread)
    q.eval()
    q(spread)
    assert q.perplexity > 4.0
    q(torch.zeros(64, 2) + q.codebook[3])
    assert abs(float(q.perplexity) - 1.0) < 1e-5
