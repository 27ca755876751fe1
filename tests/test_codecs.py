"""MotionCodec and AudioCodec: shapes, round trips, differentiability, training, freezing."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from gesturegen.config import AudioCodecConfig, CodecConfig
from gesturegen.losses import codec_loss, huber, spectral_loss
from gesturegen.models.audio_codec import AudioCodec
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.modules.activations import Mish, StableMish
from gesturegen.modules.conv import ResBlock1d
from gesturegen.skeleton import UPPER_BODY

J = UPPER_BODY.n_joints
TINY = CodecConfig(
    channels=32, res_channels=16, n_res_blocks=1, codebook_size=64, top_tokens=4, bottom_tokens=8
)
TINY_AUDIO = AudioCodecConfig(channels=16, res_channels=8, codebook_size=32, code_dim=4)


def smooth_motion(batch: int, frames: int, seed: int = 0) -> torch.Tensor:
    """Random smooth low-rank motion ``(B, T, J, 3)``, like real gesture data.

    A fixed rest pose plus four fixed joint-space modes driven by per-sample sinusoids.
    """
    fixed = torch.Generator().manual_seed(1234)
    rest = 0.5 * torch.randn(J * 3, generator=fixed)
    modes = 0.3 * torch.randn(4, J * 3, generator=fixed)
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(frames, dtype=torch.float32).view(1, -1, 1)
    amp = torch.randn(batch, 1, 4, generator=g)
    freq = 0.03 + 0.12 * torch.rand(batch, 1, 4, generator=g)
    phase = 2 * math.pi * torch.rand(batch, 1, 4, generator=g)
    z = amp * torch.sin(2 * math.pi * freq * t + phase)  # (B, T, 4)
    return (rest + z @ modes).reshape(batch, frames, J, 3)


def snapshot(m: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in m.state_dict().items()}


def test_codecs_keep_the_fused_mish():
    """The conv blocks are shared with the critic; only the critic swaps their activation.
    The codecs' Mish is the fused op while autograd records (the closed form only under
    inference mode, ``tests/test_lanes.py``)."""
    for codec in (MotionCodec(TINY, J), AudioCodec(TINY_AUDIO, 16000, 15)):
        blocks = [m for m in codec.modules() if isinstance(m, ResBlock1d)]
        assert blocks and all(isinstance(b.net[0], Mish) for b in blocks)
        x = torch.randn(20, requires_grad=True)
        assert torch.equal(blocks[0].net[0](x), nn.functional.mish(x))
        assert not any(isinstance(m, StableMish) for m in codec.modules())
    block = ResBlock1d(4, 8, activation=StableMish)
    assert isinstance(block.net[0], StableMish) and isinstance(block.net[2], StableMish)


# --------------------------------------------------------------------------- motion codec
def test_motion_codec_shapes_and_round_trip():
    torch.manual_seed(0)
    codec = MotionCodec(TINY, J)
    x = smooth_motion(3, 12)
    out = codec(x)
    n = 12 // codec.window
    assert out.recon.shape == x.shape
    assert out.top_ids.shape == (3, n, codec.top_tokens)
    assert out.bottom_ids.shape == (3, n, codec.bottom_tokens)
    assert out.commit_loss.ndim == 0 and set(out.perplexity) == {"top", "bottom"}
    assert codec.latent_dim == (TINY.top_tokens + TINY.bottom_tokens) * TINY.code_dim

    codec.eval()
    out = codec(x)
    top, bottom = codec.encode(x)
    assert torch.equal(top, out.top_ids) and torch.equal(bottom, out.bottom_ids)
    torch.testing.assert_close(codec.decode_ids(top, bottom), out.recon, atol=1e-5, rtol=1e-5)


def test_motion_codec_rejects_partial_windows():
    codec = MotionCodec(TINY, J)
    with pytest.raises(AssertionError, match="multiple of the codec window"):
        codec(torch.zeros(1, 10, J, 3))


def test_windows_are_encoded_independently():
    torch.manual_seed(0)
    codec = MotionCodec(TINY, J).eval()
    x = smooth_motion(1, 8)
    y = x.clone()
    y[:, 4:] = smooth_motion(1, 4, seed=5)  # change only the second window
    a, b = codec(x).recon, codec(y).recon
    torch.testing.assert_close(a[:, :4], b[:, :4])
    assert not torch.allclose(a[:, 4:], b[:, 4:])


def test_decode_latents_is_differentiable_through_a_frozen_codec():
    torch.manual_seed(0)
    codec = MotionCodec(TINY, J).freeze()
    top = torch.randn(5, codec.top_tokens, codec.code_dim, requires_grad=True)
    bottom = torch.randn(5, codec.bottom_tokens, codec.code_dim, requires_grad=True)
    out = codec.decode_latents(top, bottom)
    assert out.shape == (5, codec.window, J, 3)
    out.square().sum().backward()
    assert top.grad.abs().sum() > 0 and bottom.grad.abs().sum() > 0
    assert all(p.grad is None for p in codec.parameters())


def test_motion_codec_training_reduces_reconstruction_loss():
    torch.manual_seed(0)
    codec = MotionCodec(TINY, J)
    opt = torch.optim.Adam(codec.parameters(), lr=2e-3)
    val = smooth_motion(16, 16, seed=99)

    def val_loss() -> float:
        codec.eval()
        with torch.no_grad():
            loss = huber(codec(val).recon, val).item()
        codec.train()
        return loss

    start = val_loss()
    for step in range(150):
        x = smooth_motion(16, 16, seed=step)
        out = codec(x)
        loss = codec_loss(out.recon, x, out.commit_loss, 0.25, UPPER_BODY.parts, 4.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    end = val_loss()
    assert end < 0.3 * start, (start, end)
    codec.eval()
    codec(val)
    assert codec.bottom_quantizer.perplexity > 2.0


class _Parent(nn.Module):
    def __init__(self, frozen: nn.Module) -> None:
        super().__init__()
        self.frozen = frozen
        self.head = nn.Linear(J * 3, J * 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.frozen(x).recon.flatten(2))


def test_frozen_motion_codec_stays_bitwise_unchanged():
    torch.manual_seed(0)
    codec = MotionCodec(TINY, J)
    codec(smooth_motion(4, 8))  # initialise the codebooks in training mode
    codec.freeze()
    parent = _Parent(codec)
    before = snapshot(codec)
    opt = torch.optim.AdamW(parent.parameters(), lr=1e-2, weight_decay=0.1)
    for step in range(3):
        parent.train()
        assert not codec.training and not codec.top_quantizer.training
        loss = parent(smooth_motion(4, 8, seed=step)).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert all(not p.requires_grad for p in codec.parameters())
    for k, v in codec.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert codec.encode(smooth_motion(1, 4))[0].shape == (1, 1, codec.top_tokens)


# ---------------------------------------------------------------------------- audio codec
def test_audio_codec_shapes_and_frame_alignment():
    torch.manual_seed(0)
    sr, fps = 16000, 15
    codec = AudioCodec(TINY_AUDIO, sr, fps)
    assert codec.chunk == sr // TINY_AUDIO.chunks_per_second
    frames = 34
    s = round(frames / fps * sr)
    audio = 0.3 * torch.randn(2, s)
    out = codec(audio)
    n_chunks = math.ceil(s / codec.chunk)
    assert out.recon.shape == out.target.shape == (2, n_chunks * codec.chunk)
    assert out.frame_latents.shape == (2, frames, codec.out_dim)
    assert out.ids.shape == (2, n_chunks, codec.tokens)
    for n in (1, 7, 50):  # any frame count; frames past the end take the last chunk
        assert codec.frame_latents(audio, n).shape == (2, n, codec.out_dim)

    # alignment: a frame at a chunk centre equals that chunk's latent; a frame between two
    # centres is their linear blend
    codec.eval()
    feats = codec.frame_latents(audio, frames)
    chunks, scale = codec._chunks(audio)
    per_chunk = codec._chunk_features(
        codec.quantizer.lookup(codec.quantizer.encode(codec._encode(chunks))), scale
    )
    secs = codec.chunk / sr
    for k in range(frames):
        u = min(max(k / fps / secs - 0.5, 0.0), n_chunks - 1)
        i0 = int(math.floor(u))
        i1 = min(i0 + 1, n_chunks - 1)
        w = u - i0
        expect = (1 - w) * per_chunk[:, i0] + w * per_chunk[:, i1]
        torch.testing.assert_close(feats[:, k], expect, atol=1e-5, rtol=1e-5)


def test_audio_loudness_channel_and_normalisation():
    codec = AudioCodec(TINY_AUDIO, 16000, 15).eval()
    t = torch.arange(16000) / 16000
    tone = torch.sin(2 * math.pi * 220 * t)
    audio = torch.stack([tone, 0.01 * tone, torch.zeros_like(tone)])
    out = codec(audio)
    assert out.target.abs().amax(dim=1)[0] == pytest.approx(1.0, abs=1e-4)
    assert out.target.abs().amax(dim=1)[1] == pytest.approx(1.0, abs=1e-4)
    loud = out.frame_latents[..., -1].mean(dim=1)
    assert loud[0] > loud[1] > loud[2] and loud[2].abs() < 1e-6


def test_audio_codec_trains_and_freezes():
    torch.manual_seed(0)
    codec = AudioCodec(TINY_AUDIO, 16000, 15)
    opt = torch.optim.Adam(codec.parameters(), lr=3e-3)
    t = torch.arange(8000) / 16000
    audio = torch.stack([torch.sin(2 * math.pi * f * t) for f in (110.0, 180.0, 260.0, 330.0)])
    losses = []
    for _ in range(30):
        out = codec(audio)
        recon = huber(out.recon, out.target) + spectral_loss(out.recon, out.target)
        loss = recon + 0.25 * out.commit_loss
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert min(losses[-5:]) < 0.8 * losses[0]

    codec.freeze()
    before = snapshot(codec)
    parent = nn.ModuleDict({"codec": codec, "head": nn.Linear(codec.out_dim, 1)})
    parent.train()
    assert not codec.training
    y = parent["head"](codec.frame_latents(audio, 10)).sum() + codec(audio).recon.sum()
    y.backward()
    for k, v in codec.state_dict().items():
        assert torch.equal(v, before[k]), k


# --------------------------------------------------------------------------- near ties
def test_margin_is_the_relative_gap_to_the_second_code():
    from gesturegen.modules.quantizer import VectorQuantizer

    vq = VectorQuantizer(3, 2).eval()
    with torch.no_grad():
        vq.codebook.copy_(torch.tensor([[0.0, 0.0], [2.0, 0.0], [0.0, 3.0]]))
    ids, margin = vq.encode_with_margin(torch.tensor([[0.9, 0.0], [1.0, 0.0]]))
    # distances 0.81 / 1.21 / 9.81 -> code 0, gap 0.40 over |x|^2 + |c_0|^2 = 0.81
    assert ids.tolist() == [0, 0] and torch.equal(ids, vq.encode(torch.tensor([[0.9, 0], [1, 0]])))
    assert margin[0].item() == pytest.approx(0.40 / 0.81, rel=1e-5)
    assert abs(margin[1].item()) < 1e-6  # equidistant from codes 0 and 1


def test_audio_codec_fast_latents_match_training_and_ties_run_exact(monkeypatch):
    """Under inference mode the encoder runs the closed-form Mish; a near tie (here: every
    choice, by a margin threshold of inf) makes it encode again as training does."""
    import gesturegen.models.audio_codec as audio_codec_module

    torch.manual_seed(3)
    codec = AudioCodec(TINY_AUDIO, 16000, 15).freeze()
    audio = 0.3 * torch.randn(2, 16000)
    with torch.no_grad():
        trained = codec.frame_latents(audio, 15)
    calls = []
    encode = codec._encode
    monkeypatch.setattr(
        codec, "_encode", lambda c, exact=True: calls.append(exact) or encode(c, exact)
    )
    with torch.inference_mode():
        fast = codec.frame_latents(audio, 15)
    assert calls == [False] and (fast - trained).abs().max() <= 1e-5
    monkeypatch.setattr(audio_codec_module, "TIE_MARGIN", float("inf"))
    with torch.inference_mode():
        checked = codec.frame_latents(audio, 15)
    assert calls == [False, False, True] and torch.equal(checked, trained)
