"""The generator's eval-mode fast path (``GestureGenerator.infer``) against ``forward``.

Equality within 1e-4 on random inputs (tiny and paper-size generators, untrained, batch 1 and
3, with and without labels, words and pretrained features, at temperature 0 and with sampled
latents), tables that follow weight changes, training untouched, and the trained tiny run.
No timing here: ``benchmarks/generator_speed.py`` prints the speed.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from gesturegen.config import ExperimentConfig, load_config
from gesturegen.data.features.audio import feature_dim
from gesturegen.data.windows import WindowLayout
from gesturegen.dims import ModelDims
from gesturegen.models import builders
from gesturegen.models.conditioning import LABELS
from gesturegen.models.generator import GeneratorInputs, GestureGenerator

TOL = 1e-4
TEXT_DIM, SPEECH_DIM = 12, 10  # pretrained feature widths of the "pretrained" variants


def _build(
    name: str = "tiny", overrides: tuple[str, ...] = (), pretrained: bool = False, seed: int = 0
) -> tuple[GestureGenerator, ExperimentConfig, ModelDims]:
    cfg = load_config(name, overrides)
    dims = ModelDims.from_config(
        cfg,
        audio_feature_dim=feature_dim(cfg.data),
        vocab_size=30,
        n_speakers=4,
        text_feature_dim=TEXT_DIM if pretrained else 0,
        speech_feature_dim=SPEECH_DIM if pretrained else 0,
    )
    torch.manual_seed(seed)
    gen = builders.build_fresh_generator(cfg, dims)
    # trained-looking label and speaker variances (the init is nearly deterministic)
    with torch.no_grad():
        for p in gen.parameters():
            p.add_(0.02 * torch.randn_like(p))
    return gen.eval(), cfg, dims


def _inputs(
    cfg: ExperimentConfig,
    dims: ModelDims,
    b: int,
    seed: int = 1,
    labels: str = "mixed",
    words: bool = True,
) -> GeneratorInputs:
    """Random chunk inputs; ``labels``: ``mixed`` (-1, 0 and classes), ``none`` (all -1)."""
    g = torch.Generator().manual_seed(seed)
    lay = WindowLayout.from_config(cfg.data)
    t, r = lay.window_frames, lay.audio_frames_per_motion_frame
    table = torch.full((b, len(dims.label_groups), t), -1.0)
    if labels == "mixed":
        for row, group in enumerate(dims.label_groups):
            if group.categorical:
                table[:, row] = torch.randint(-1, group.n_classes + 1, (b, t), generator=g)
            else:
                table[:, row] = torch.where(torch.rand(b, t, generator=g) < 0.3, -1.0, 0.5)
    return GeneratorInputs(
        seed=torch.randn(b, lay.seed_frames, dims.n_joints, 3, generator=g),
        audio_features=torch.randn(b, t * r, dims.audio_feature_dim, generator=g),
        words=(
            torch.randint(0, dims.vocab_size, (b, t), generator=g)
            if words
            else torch.zeros(b, t, dtype=torch.long)
        ),
        labels=table,
        speaker=torch.arange(b) % dims.n_speakers,
        audio=0.1 * torch.randn(b, lay.audio_samples, generator=g),
        text_features=(
            torch.randn(b, t, dims.text_feature_dim, generator=g) if dims.text_feature_dim else None
        ),
        speech_features=(
            torch.randn(b, t, dims.speech_feature_dim, generator=g)
            if dims.speech_feature_dim
            else None
        ),
    )


def _plain(gen: GestureGenerator, inputs: GeneratorInputs) -> torch.Tensor:
    with torch.no_grad():
        return gen(inputs).motion


def _max_diff(gen: GestureGenerator, inputs: GeneratorInputs) -> float:
    fast = gen.infer(inputs)
    plain = _plain(gen, inputs)
    assert fast.shape == plain.shape and torch.isfinite(fast).all()
    return (fast - plain).abs().max().item()


VARIANTS = {
    "full": dict(pretrained=True),
    "plain_features": dict(),
    "no_labels_condition": dict(overrides=("generator.use_labels=false",)),
    "no_apn_no_audio_codec": dict(
        overrides=("generator.use_apn=false", "generator.use_audio_codec=false")
    ),
    "finger_head": dict(overrides=("generator.finger_head=true",)),
    "finger_head_no_labels": dict(
        overrides=("generator.finger_head=true", "generator.use_labels=false")
    ),
    "finger_head_palm_turn_ramp": dict(
        overrides=(
            "generator.finger_head=true",
            "generator.finger_head_palm=true",
            "generator.hand_turn=true",
            "generator.finger_ramp=true",
        )
    ),
    "arm_head_hold": dict(
        overrides=(
            "generator.arm_head=true",
            "generator.hold_still=0.8",
            "generator.finger_head=true",
        )
    ),
}


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def tiny(request):
    return _build("tiny", **VARIANTS[request.param])


@pytest.mark.parametrize("b", [1, 3])
@pytest.mark.parametrize(("labels", "words"), [("mixed", True), ("none", True), ("mixed", False)])
def test_tiny_fast_path_equals_forward(tiny, b: int, labels: str, words: bool) -> None:
    gen, cfg, dims = tiny
    inputs = _inputs(cfg, dims, b, labels=labels, words=words)
    assert _max_diff(gen, inputs) <= TOL
    assert gen.infer(inputs).shape == (b, cfg.data.window_frames, dims.n_joints, 3)


@pytest.fixture(scope="module")
def paper():
    return _build("paper", pretrained=True)


@pytest.mark.parametrize("b", [1, 3])
def test_paper_fast_path_equals_forward(paper, b: int) -> None:
    gen, cfg, dims = paper
    for labels in ("mixed", "none"):
        assert _max_diff(gen, _inputs(cfg, dims, b, seed=b, labels=labels)) <= TOL


def test_sampled_latents_match_forward(paper) -> None:
    """At temperature > 0 both paths draw the same noise from the same seeded RNG."""
    gen, cfg, dims = paper
    inputs = _inputs(cfg, dims, 2)
    base = gen.infer(inputs)
    runs = []
    for path in (gen.infer, lambda x: _plain(gen, x)):
        noisy = dataclasses.replace(inputs, temperature=0.8, noise=torch.Generator().manual_seed(5))
        runs.append(path(noisy))
    assert (runs[0] - runs[1]).abs().max().item() <= TOL
    assert (runs[0] - base).abs().max().item() > 1e-3  # the noise did change the motion


def test_tables_follow_weight_changes() -> None:
    """Cached eval tables are rebuilt after an optimiser step and after load_state_dict."""
    gen, cfg, dims = _build("tiny")
    other, _, _ = _build("tiny", seed=7)
    inputs = _inputs(cfg, dims, 2)
    before = gen.infer(inputs)
    gen.train()
    opt = torch.optim.SGD(gen.trainable_parameters(), lr=0.5)
    gen(inputs).motion.square().mean().backward()
    opt.step()
    gen.eval()
    after = gen.infer(inputs)
    assert (after - before).abs().max().item() > 1e-4
    assert _max_diff(gen, inputs) <= TOL
    gen.load_state_dict(other.state_dict())
    assert _max_diff(gen, inputs) <= TOL
    assert (gen.infer(inputs) - other.infer(inputs)).abs().max().item() <= TOL


def test_training_is_unaffected() -> None:
    """Same state_dict keys, infer refuses training mode, and training still gets gradients."""
    gen, cfg, dims = _build("tiny")
    fresh, _, _ = _build("tiny")
    inputs = _inputs(cfg, dims, 3)
    gen.infer(inputs)  # builds the eval tables
    assert list(gen.state_dict()) == list(fresh.state_dict())
    gen.train()
    with pytest.raises(RuntimeError, match="eval"):
        gen.infer(inputs)
    gen.conditions[LABELS].encoder.drop_prob = 0.0
    gen.conditions[LABELS].encoder.group_drop_prob = 0.0
    out = gen(inputs)
    loss = out.motion.square().mean() + out.label_kl + out.speaker_kl
    (loss + out.onset_logits.mean() + out.speaker_embedding.square().mean()).backward()
    grads = {n: p.grad for n, p in gen.named_parameters() if p.requires_grad}
    missing = [n for n, g in grads.items() if g is None or not torch.isfinite(g).all()]
    assert grads and not missing, missing
    label_grads = [g for n, g in grads.items() if n.startswith("conditions.labels.")]
    assert label_grads and all(g.abs().sum() > 0 for g in label_grads if g.dim() > 1)
    assert not torch.is_inference(out.motion) and out.motion.requires_grad


def test_bad_class_id_is_rejected_by_both_paths() -> None:
    gen, cfg, dims = _build("tiny")
    inputs = _inputs(cfg, dims, 1)
    group = next(g for g in dims.label_groups if g.categorical)
    inputs.labels[0, group.index, 3] = group.n_classes + 1
    for path in (gen.infer, lambda x: _plain(gen, x)):
        with pytest.raises(ValueError, match=group.name):
            path(inputs)


@pytest.mark.xdist_group("tiny_run")
def test_trained_tiny_run_fast_path_equals_forward(tiny_run) -> None:
    from gesturegen.pipeline import GesturePipeline

    pipe = GesturePipeline.from_checkpoint(tiny_run[2])
    gen = pipe.generator
    widths = gen.pretrained_feature_dims()
    dims = ModelDims.from_config(
        pipe.cfg,
        audio_feature_dim=gen.conditions["onsets"].encoder.feature_dim,
        vocab_size=gen.conditions["text"].encoder.vocab_size,
        n_speakers=gen.conditions["speaker"].encoder.n_speakers,
        text_feature_dim=widths.get("text_features", 0),
        speech_feature_dim=widths.get("speech_features", 0),
    )
    for b in (1, 3):
        assert _max_diff(gen, _inputs(pipe.cfg, dims, b, seed=b)) <= TOL


@pytest.mark.parametrize("bidirectional", [True, False])
@pytest.mark.parametrize(("layers", "bias"), [(1, True), (2, True), (2, False)])
@pytest.mark.parametrize("b", [1, 3])
def test_fast_gru_equals_nn_gru(bidirectional: bool, layers: int, bias: bool, b: int) -> None:
    from gesturegen.modules.recurrent import FastGRU

    torch.manual_seed(layers)
    gru = torch.nn.GRU(6, 5, layers, bias=bias, batch_first=True, bidirectional=bidirectional)
    x = torch.randn(b, 9, 6)
    with torch.inference_mode():
        out, h_n = gru.eval()(x)
        fast_out, fast_h = FastGRU(gru)(x)
    assert fast_out.shape == out.shape and fast_h.shape == h_n.shape
    assert (fast_out - out).abs().max() <= 1e-5 and (fast_h - h_n).abs().max() <= 1e-5
