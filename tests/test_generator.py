"""GestureGenerator with the real (tiny) MotionCodec, LabelPredictor and AudioCodec injected."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from gesturegen.config import (
    APNConfig,
    AudioCodecConfig,
    CodecConfig,
    CriticConfig,
    ExperimentConfig,
    GeneratorConfig,
)
from gesturegen.data.batch import GestureBatch
from gesturegen.labels import load_schema
from gesturegen.losses.contrastive import supervised_contrastive_loss
from gesturegen.models.aligner import TemporalAligner, overlap_average, window_offset
from gesturegen.models.apn import LabelPredictor
from gesturegen.models.audio_codec import AudioCodec
from gesturegen.models.builders import (
    ModelDims,
    build_apn,
    build_audio_codec,
    build_codec,
    build_critic,
    build_generator,
    count_parameters,
)
from gesturegen.models.conditioning import APN, AUDIO_CODEC, LABELS
from gesturegen.models.generator import GeneratorInputs, GestureGenerator

SCHEMA = load_schema()
F_AUDIO = 6
TINY = ExperimentConfig(
    codec=CodecConfig(
        channels=16,
        res_channels=8,
        n_res_blocks=1,
        codebook_size=16,
        code_dim=2,
        top_tokens=2,
        bottom_tokens=4,
    ),
    audio_codec=AudioCodecConfig(channels=8, res_channels=4, codebook_size=16, code_dim=2),
    apn=APNConfig(embed_dim=8, hidden=8, head_hidden=16),
    critic=CriticConfig(channels=16, res_channels=8, n_blocks=2, label_hidden=8, head_hidden=16),
    generator=GeneratorConfig(
        hidden=16,
        heads=2,
        first_transformer_layers=1,
        transformer_layers=1,
        first_gru_layers=1,
        gru_layers=2,
        seed_dim=8,
        onset_dim=8,
        onset_channels=8,
        audio_codec_dim=8,
        text_dim=8,
        speaker_dim=4,
        label_group_dim=4,
        label_dim=8,
        apn_dim=8,
        speaker_proj_dim=8,
        speaker_channels=8,
    ),
)
DIMS = ModelDims.from_config(TINY, audio_feature_dim=F_AUDIO, vocab_size=20, n_speakers=5)


def _model_cfg(**changes) -> ExperimentConfig:
    return dataclasses.replace(TINY, generator=dataclasses.replace(TINY.generator, **changes))


def _build(cfg: ExperimentConfig = TINY, seed: int = 0) -> GestureGenerator:
    torch.manual_seed(seed)
    codec = build_codec(cfg, DIMS)
    predictor = build_apn(cfg, DIMS, codec)
    audio_codec = build_audio_codec(cfg, DIMS)
    return build_generator(cfg, DIMS, codec, predictor, audio_codec)


def _inputs(b: int = 2, t: int = DIMS.window_frames, seed: int = 1) -> GeneratorInputs:
    gen = torch.Generator().manual_seed(seed)
    m, r = DIMS.seed_frames, DIMS.audio_frames_per_frame
    labels = torch.zeros(b, SCHEMA.n_groups, t)  # annotated, "none" everywhere
    return GeneratorInputs(
        seed=torch.randn(b, m, DIMS.n_joints, 3, generator=gen),
        audio_features=torch.randn(b, t * r, F_AUDIO, generator=gen),
        words=torch.randint(0, DIMS.vocab_size, (b, t), generator=gen),
        labels=labels,
        speaker=torch.randint(0, DIMS.n_speakers, (b,), generator=gen),
        audio=0.1 * torch.randn(b, round(t / DIMS.fps * DIMS.sample_rate), generator=gen),
    )


def _frozen_state(g: GestureGenerator) -> dict[str, torch.Tensor]:
    return {
        f"{name}.{k}": v.detach().clone()
        for name, module in g.frozen_modules().items()
        for k, v in module.state_dict().items()
    }


def _inside_frozen(g: GestureGenerator, name: str) -> bool:
    return any(name.startswith(f"{f}.") for f in g.frozen_modules())


@pytest.fixture(scope="module")
def generator() -> GestureGenerator:
    return _build().eval()


@pytest.mark.parametrize("t", [DIMS.window_frames, 62])
def test_output_shapes(generator: GestureGenerator, t: int) -> None:
    out = generator(_inputs(b=2, t=t))
    j, w = DIMS.n_joints, generator.codec.window
    assert out.motion.shape == (2, t, j, 3)
    assert out.onset_logits.shape == (2, t * DIMS.audio_frames_per_frame)
    assert out.speaker_embedding.shape == (2, TINY.generator.speaker_proj_dim)
    assert out.latents.shape == (2, t, generator.codec.latent_dim)
    assert out.windows.shape == (2, t, w, j, 3)
    assert out.features.shape == (2, t, TINY.generator.hidden)
    assert out.label_kl.shape == () and out.speaker_kl.shape == ()
    assert torch.isfinite(out.motion).all()


def test_eval_is_deterministic(generator: GestureGenerator) -> None:
    inputs = _inputs()
    a, b = generator(inputs), generator(inputs)
    assert torch.equal(a.motion, b.motion)
    assert torch.equal(a.speaker_embedding, b.speaker_embedding)
    assert torch.equal(_build().eval()(inputs).motion, a.motion)  # same seed, same weights


def test_label_path_matters_when_on(generator: GestureGenerator) -> None:
    inputs = _inputs()
    base = generator(inputs).motion
    labels = inputs.labels.clone()
    labels[:, SCHEMA.group("phase_right").index, 10:30] = SCHEMA.encode("phase_right", "stroke")
    labels[:, SCHEMA.group("practice_right").index, 10:30] = 3.0
    changed = generator(dataclasses.replace(inputs, labels=labels)).motion
    assert (changed - base).abs().max().item() > 1e-6


def test_label_skip_feeds_the_label_embedding_to_the_aligner() -> None:
    """``generator.label_skip``: the aligner reads the label embedding beside the backbone's
    features (a wider first layer), so the same weights elsewhere give another motion; the
    eval fast path agrees with ``forward``; without label input there is nothing to skip."""
    skip = _build(_model_cfg(label_skip=True)).eval()
    plain = _build().eval()
    width = TINY.generator.hidden + TINY.generator.label_dim
    assert skip.label_skip and not plain.label_skip and skip.aligner.in_dim == width
    inputs = _inputs()
    out = skip(inputs).motion
    assert out.shape == plain(inputs).motion.shape
    assert (skip.infer(inputs) - out).abs().max().item() <= 1e-4
    labels = inputs.labels.clone()
    labels[:, SCHEMA.group("extent_right").index, 10:30] = SCHEMA.encode("extent_right", "LARGE")
    moved = skip(dataclasses.replace(inputs, labels=labels)).motion
    assert (moved - out).abs().max().item() > 1e-6
    off = _build(_model_cfg(label_skip=True, use_labels=False)).eval()
    assert not off.label_skip and off.aligner.in_dim == TINY.generator.hidden


def test_label_path_absent_when_off() -> None:
    g = _build(_model_cfg(use_labels=False)).eval()
    assert LABELS not in g.conditions
    inputs = _inputs()
    base = g(inputs)
    gen = torch.Generator().manual_seed(9)
    for labels in (
        torch.full_like(inputs.labels, -1.0),
        torch.randint(0, 4, inputs.labels.shape, generator=gen).float(),
    ):
        out = g(dataclasses.replace(inputs, labels=labels))
        assert torch.equal(out.motion, base.motion)
    assert base.label_kl.item() == 0.0 and base.labels is None
    assert build_critic(_model_cfg(use_labels=False), DIMS).label_in is None
    assert g.critic_conditions(inputs).labels is None


def test_unannotated_input_gives_zero_label_embedding(generator: GestureGenerator) -> None:
    inputs = _inputs()
    out = generator.conditions[LABELS].encoder(torch.full_like(inputs.labels, -1.0))
    assert torch.count_nonzero(out.group_vectors) == 0
    assert torch.count_nonzero(out.embedding) == 0


def test_frozen_modules_unchanged_and_gradients_flow_through_decoder() -> None:
    g = _build()
    g.conditions[LABELS].encoder.drop_prob = 0.0  # every label branch gets a gradient here
    before = _frozen_state(g)
    assert before, "no frozen state found"
    assert set(g.frozen_modules()) == {
        "codec",
        "conditions.audio_codec.codec",
        "conditions.apn.predictor",
    }
    assert g.conditions[APN].codec is g.codec  # the aPN path encodes with the same codec
    optimiser = torch.optim.AdamW(g.parameters(), lr=1e-2, weight_decay=0.1)
    g.train()
    for module in g.frozen_modules().values():
        assert not module.training and not any(p.requires_grad for p in module.parameters())
    inputs = _inputs(b=4)
    target = torch.randn(4, DIMS.window_frames, DIMS.n_joints, 3)
    onsets = (torch.rand(4, DIMS.window_frames * DIMS.audio_frames_per_frame) > 0.8).float()
    speakers = torch.tensor([0, 0, 1, 1])
    inputs = dataclasses.replace(inputs, speaker=speakers)
    for step in range(3):
        out = g(inputs)
        loss = (
            F.mse_loss(out.motion, target)
            + out.label_kl
            + out.speaker_kl
            + F.binary_cross_entropy_with_logits(out.onset_logits, onsets)
            + supervised_contrastive_loss(out.speaker_embedding, speakers)
        )
        optimiser.zero_grad()
        loss.backward()
        if step == 0:
            for name, p in g.named_parameters():
                if _inside_frozen(g, name):
                    assert p.grad is None, name
                else:
                    assert p.grad is not None, f"{name} got no gradient"
            latent_grad = g.aligner.latent_net[-1].weight.grad
            assert latent_grad.abs().sum() > 0, "no gradient through the frozen decoder"
        optimiser.step()
    after = _frozen_state(g)
    assert before.keys() == after.keys()
    for k in before:
        assert torch.equal(before[k], after[k]), f"frozen tensor {k} changed"
    assert not g.codec.training and not g.conditions[APN].predictor.training


def _naive_overlap_average(windows: torch.Tensor) -> torch.Tensor:
    """Per-frame Python loop: frame k of the window at s lands on s + k - c."""
    b, t, w = windows.shape[:3]
    c = window_offset(w)
    out = torch.zeros(b, t, *windows.shape[3:], dtype=windows.dtype)
    for frame in range(t):
        acc, n = torch.zeros_like(out[:, 0]), 0
        for s in range(t):
            k = frame - s + c
            if 0 <= k < w:
                acc = acc + windows[:, s, k]
                n += 1
        out[:, frame] = acc / n
    return out


@pytest.mark.parametrize("w", [1, 3, 4, 5])
def test_vectorised_overlap_average_matches_naive_loop(w: int) -> None:
    windows = torch.randn(2, 11, w, 5, 3, dtype=torch.float64)
    assert torch.allclose(overlap_average(windows), _naive_overlap_average(windows), atol=1e-12)


def test_reference_offsets_for_window_four() -> None:
    """w = 4: frame t averages W_{t+1}[0], W_t[1], W_{t-1}[2], W_{t-2}[3] (fewer at the ends)."""
    windows = torch.randn(1, 6, 4, 2, dtype=torch.float64)
    out = overlap_average(windows)
    w = windows[0]
    assert torch.allclose(out[0, 3], (w[4, 0] + w[3, 1] + w[2, 2] + w[1, 3]) / 4)
    assert torch.allclose(out[0, 0], (w[1, 0] + w[0, 1]) / 2)
    assert torch.allclose(out[0, 5], (w[5, 1] + w[4, 2] + w[3, 3]) / 3)


def test_aligner_decodes_all_frames_in_one_call(generator: GestureGenerator) -> None:
    codec = generator.codec
    aligner: TemporalAligner = generator.aligner
    calls: list[int] = []

    def decode(top: torch.Tensor, bottom: torch.Tensor) -> torch.Tensor:
        calls.append(top.shape[0])
        return codec.decode_latents(top, bottom)

    features = torch.randn(3, 13, TINY.generator.hidden)
    speaker = torch.randn(3, TINY.generator.speaker_dim)
    out = aligner(features, decode, speaker)
    assert calls == [3 * 13]
    assert torch.allclose(out.motion, _naive_overlap_average(out.windows) + out.residual, atol=1e-6)
    assert out.residual.abs().max() <= 1.0


def test_direct_residual_reads_the_features_beside_the_latents() -> None:
    """``generator.direct_residual``: the residual head reads the backbone features beside the
    latents (a wider head); with its feature columns zeroed it is the latents-only head of the
    same weights, with them it moves the motion; the eval fast path agrees with ``forward``."""
    direct = _build(_model_cfg(direct_residual=True)).eval()
    plain = _build().eval()
    aligner, codec = direct.aligner, direct.codec
    latent, width = aligner.latent_dim, TINY.generator.hidden
    assert aligner.residual.in_features == latent + width
    assert plain.aligner.residual.in_features == latent
    features = torch.randn(2, 13, width)
    speaker = torch.randn(2, TINY.generator.speaker_dim)
    with torch.no_grad():
        out = aligner(features, codec.decode_latents, speaker)
        expected = torch.tanh(aligner.residual(torch.cat([out.latents, features], -1)))
        assert torch.allclose(out.residual, expected.reshape(out.residual.shape), atol=1e-6)
        fast = aligner.infer(features, codec.decode_latents, speaker)
        assert (fast - out.motion).abs().max().item() <= 1e-4
        aligner.residual.weight[:, latent:] = 0.0
        blind = aligner(features, codec.decode_latents, speaker)
        head = torch.tanh(
            F.linear(blind.latents, aligner.residual.weight[:, :latent], aligner.residual.bias)
        )
    assert torch.allclose(blind.residual, head.reshape(blind.residual.shape), atol=1e-6)
    assert (blind.motion - out.motion).abs().max().item() > 1e-4
    inputs = _inputs()
    assert (direct.infer(inputs) - direct(inputs).motion).abs().max().item() <= 1e-4


def test_set_dropout_updates_every_dropout() -> None:
    g = _build()
    predictor = g.conditions[APN].predictor
    frozen_p = [m.p for m in predictor.modules() if isinstance(m, nn.Dropout)]
    g.set_dropout(0.3)
    own = [m for name, m in g.named_modules() if name and not _inside_frozen(g, name)]
    dropouts = [m for m in own if isinstance(m, nn.Dropout)]
    assert len(dropouts) > 10
    assert all(m.p == 0.3 for m in dropouts)
    assert all(m.dropout == 0.3 for m in own if isinstance(m, nn.GRU) and m.num_layers > 1)
    assert all(m.dropout == 0.3 for m in own if isinstance(m, nn.MultiheadAttention))
    assert [m.p for m in predictor.modules() if isinstance(m, nn.Dropout)] == frozen_p
    with pytest.raises(ValueError):
        g.set_dropout(1.0)


def test_ablation_without_label_predictor_removes_the_path() -> None:
    g = _build(_model_cfg(use_apn=False)).eval()
    assert APN not in g.conditions
    assert not any(isinstance(m, LabelPredictor) for m in g.modules())
    assert not any(k.startswith(f"conditions.{APN}.") for k in g.state_dict())
    seed_changed = _inputs()
    out = g(seed_changed)
    assert out.motion.shape == (2, DIMS.window_frames, DIMS.n_joints, 3)
    both_off = _build(_model_cfg(use_apn=False, use_labels=False)).eval()
    assert LABELS not in both_off.conditions and APN not in both_off.conditions
    assert both_off(_inputs()).motion.shape == out.motion.shape


def test_ablation_without_audio_codec_needs_no_audio() -> None:
    g = _build(_model_cfg(use_audio_codec=False)).eval()
    assert AUDIO_CODEC not in g.conditions
    assert not any(isinstance(m, AudioCodec) for m in g.modules())
    out = g(dataclasses.replace(_inputs(), audio=None))
    assert out.motion.shape == (2, DIMS.window_frames, DIMS.n_joints, 3)


def test_bad_inputs_raise(generator: GestureGenerator) -> None:
    inputs = _inputs()
    with pytest.raises(ValueError, match="audio_features"):
        generator(dataclasses.replace(inputs, audio_features=inputs.audio_features[:, :-1]))
    with pytest.raises(ValueError, match="audio"):
        generator(dataclasses.replace(inputs, audio=None))
    with pytest.raises(ValueError, match="seed"):
        generator(dataclasses.replace(inputs, seed=inputs.seed[:, :3]))
    with pytest.raises(ValueError, match="label predictor"):
        codec = build_codec(TINY, DIMS)
        build_generator(TINY, DIMS, codec, None, build_audio_codec(TINY, DIMS))


def test_critic_takes_the_generator_conditions(generator: GestureGenerator) -> None:
    critic = build_critic(TINY, DIMS)
    inputs = _inputs()
    out = generator(inputs)
    cond = generator.critic_conditions(inputs, out)
    assert cond.audio.shape == (2, DIMS.window_frames, F_AUDIO * DIMS.audio_frames_per_frame)
    assert not cond.text.requires_grad
    assert torch.equal(cond.labels, out.labels)
    plain = generator.critic_conditions(inputs)  # eval mode: same text encoding
    assert torch.equal(plain.text, cond.text) and torch.equal(plain.labels, inputs.labels)
    score = critic(out.motion, cond.audio, cond.text, cond.labels)
    assert score.shape == (2,)


def test_inputs_from_training_batch(generator: GestureGenerator) -> None:
    ref = _inputs()
    b, t = ref.words.shape
    motion = torch.randn(b, t, DIMS.n_joints, 3)
    batch = GestureBatch(
        motion=motion,
        audio=ref.audio,
        audio_features=ref.audio_features,
        onsets=torch.zeros(b, t * DIMS.audio_frames_per_frame),
        words=ref.words,
        labels=ref.labels,
        speaker=ref.speaker,
        corpus=torch.zeros(b, dtype=torch.long),
        annotated=torch.ones(b, dtype=torch.bool),
    )
    inputs = GeneratorInputs.from_batch(batch, DIMS.seed_frames)
    assert torch.equal(inputs.seed, motion[:, : DIMS.seed_frames])
    assert generator(inputs).motion.shape == motion.shape


def test_count_parameters_per_subnetwork(generator: GestureGenerator) -> None:
    counts = count_parameters(generator)
    for name in ("backbone", "aligner", f"conditions.{LABELS}", "codec", "speaker_decision"):
        assert counts[name] > 0
    children = sum(v for k, v in counts.items() if k not in ("total", "trainable"))
    assert children == counts["total"]
    frozen = sum(p.numel() for m in generator.frozen_modules().values() for p in m.parameters())
    assert counts["trainable"] == counts["total"] - frozen


def test_paper_size_forward_backward() -> None:
    """The default (paper-size) generator builds and runs one training step on CPU."""
    cfg = ExperimentConfig()
    dims = ModelDims.from_config(cfg, audio_feature_dim=44, vocab_size=4000, n_speakers=600)
    torch.manual_seed(0)
    codec = build_codec(cfg, dims)
    g = build_generator(
        cfg, dims, codec, build_apn(cfg, dims, codec), build_audio_codec(cfg, dims)
    ).train()
    b, t, r = 2, dims.window_frames, dims.audio_frames_per_frame
    inputs = GeneratorInputs(
        seed=torch.randn(b, dims.seed_frames, dims.n_joints, 3),
        audio_features=torch.randn(b, t * r, 44),
        words=torch.randint(0, 4000, (b, t)),
        labels=torch.zeros(b, SCHEMA.n_groups, t),
        speaker=torch.tensor([1, 2]),
        audio=0.1 * torch.randn(b, round(t / dims.fps * dims.sample_rate)),
    )
    out = g(inputs)
    out.motion.square().mean().backward()
    assert out.motion.shape == (b, t, dims.n_joints, 3)
    assert g.backbone.input[1].weight.grad is not None
    assert 20e6 < count_parameters(g)["trainable"] < 80e6


def test_condition_fuser_sizes_the_backbone_and_an_ablation_drops_a_key(
    generator: GestureGenerator,
) -> None:
    c = generator.conditions
    assert list(c) == ["seed", "onsets", "audio_codec", "text", "speaker", "labels", "apn"]
    assert c.fused_dim == sum(cond.out_dim for cond in c.values())
    assert c.fused_dim == generator.backbone.in_dim == generator.fusion_norm.normalized_shape[0]
    skip = [k for k, cond in c.items() if cond.skip]
    assert skip == ["onsets", "audio_codec", "text"]
    assert c.skip_dim == generator.backbone.skip_dim == sum(c[k].out_dim for k in skip)
    fused = c(_inputs())
    t = DIMS.window_frames
    assert fused.fused.shape == (2, t, c.fused_dim) and fused.skip.shape == (2, t, c.skip_dim)
    assert set(fused.kl) == {"speaker", "labels"}

    no_labels = _build(_model_cfg(use_labels=False))
    assert list(no_labels.conditions) == [k for k in c if k != LABELS]
    assert no_labels.conditions.fused_dim == c.fused_dim - TINY.generator.label_dim
    assert no_labels.backbone.in_dim == no_labels.conditions.fused_dim
    assert no_labels.conditions.skip_dim == c.skip_dim
    no_audio = _build(_model_cfg(use_audio_codec=False))
    assert no_audio.conditions.skip_dim == c.skip_dim - TINY.generator.audio_codec_dim
    assert no_audio.backbone.skip_dim == no_audio.conditions.skip_dim
    with pytest.raises(ValueError, match="backbone expects"):
        GestureGenerator(
            no_labels.conditions,
            generator.backbone,
            generator.aligner,
            generator.codec,
            generator.speaker_decision,
        )


def test_pretrained_feature_dims_name_the_inputs_read(generator: GestureGenerator) -> None:
    assert generator.pretrained_feature_dims() == {}
    dims = dataclasses.replace(DIMS, text_feature_dim=5, speech_feature_dim=7)
    torch.manual_seed(0)
    codec = build_codec(TINY, dims)
    g = build_generator(
        TINY, dims, codec, build_apn(TINY, dims, codec), build_audio_codec(TINY, dims)
    ).eval()
    assert g.pretrained_feature_dims() == {"text_features": 5, "speech_features": 7}
    assert list(g.conditions)[2:5] == ["audio_codec", "speech", "text"]
    t = DIMS.window_frames
    inputs = dataclasses.replace(
        _inputs(), text_features=torch.randn(2, t, 5), speech_features=torch.randn(2, t, 7)
    )
    assert g(inputs).motion.shape == (2, t, DIMS.n_joints, 3)
    with pytest.raises(ValueError, match="speech features"):
        g(dataclasses.replace(inputs, speech_features=None))


@pytest.mark.parametrize("seed_fingers", [False, True])
def test_seed_fingers_switch_decides_whether_seed_fingers_matter(seed_fingers: bool) -> None:
    from gesturegen.models.builders import finger_joints

    # without the aPN: the aPN reads the seed through the codec and keeps seeing the fingers
    g = _build(_model_cfg(seed_fingers=seed_fingers, use_apn=False)).eval()
    x = _inputs(b=1)
    fingers = list(finger_joints(DIMS.n_joints))
    assert len(fingers) == 42 and fingers[0] == 11 and fingers[-1] == 52
    y = dataclasses.replace(x, seed=x.seed.clone())
    y.seed[:, :, fingers] += 1.0  # other finger shapes in the seed only
    z = dataclasses.replace(x, seed=x.seed.clone())
    z.seed[:, :, 7] += 1.0  # another left wrist in the seed
    with torch.no_grad():
        base, fing, wrist = g(x).motion, g(y).motion, g(z).motion
    assert not torch.allclose(base, wrist)  # the body of the seed always counts
    assert torch.allclose(base, fing) != seed_fingers


def test_audio_codec_latents_are_computed_once_per_waveform(monkeypatch) -> None:
    """Outside inference mode the frozen audio codec's latents of a waveform are computed once
    and then read from the condition's cache (the same values, row by row, whatever the batch
    they come in); a codec weight change drops the cache; inference mode never caches."""
    gen = _build()
    cond = gen.conditions["audio_codec"]
    codec = cond.codec
    calls: list[int] = []
    real = codec.frame_latents

    def counted(audio: torch.Tensor, n_frames: int) -> torch.Tensor:
        calls.append(audio.shape[0])
        return real(audio, n_frames)

    monkeypatch.setattr(codec, "frame_latents", counted)
    inputs = _inputs(b=3)
    with torch.no_grad():
        direct = real(inputs.audio, inputs.n_frames)
        first = cond.frame_latents(inputs.audio, inputs.n_frames)
        again = cond.frame_latents(inputs.audio[[2, 0]], inputs.n_frames)  # a subset, reordered
    assert calls == [3]
    assert torch.equal(first, direct) and torch.equal(again, direct[[2, 0]])
    other = dataclasses.replace(inputs, audio=inputs.audio.flip(-1))
    with torch.no_grad():
        mixed = torch.cat([inputs.audio[:1], other.audio[:1]])
        cond.frame_latents(mixed, inputs.n_frames)  # one row known, one new
    assert calls == [3, 1]
    with torch.no_grad():
        codec.quantizer.codebook.mul_(1.0)  # an in-place write: the weights changed
    cond.frame_latents(inputs.audio, inputs.n_frames)
    assert calls == [3, 1, 3]
    with torch.inference_mode():
        cond(inputs)
        cond(inputs)
    assert calls == [3, 1, 3, 3, 3]
