"""The training stages end to end on a small synthetic corpus (tiny config, few steps).

One session-scoped prepared dataset and one ``--stage all`` run are shared by most tests; the
resume and ablation tests train their own short generator runs next to it.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from gesturegen.checkpoint import copy_without_generator
from gesturegen.cli import main
from gesturegen.config import load_config
from gesturegen.data.dataset import collate
from gesturegen.labels import load_schema
from gesturegen.models.conditioning import LABELS
from gesturegen.models.generator import GeneratorInputs
from gesturegen.pipeline import GesturePipeline
from gesturegen.training.generator_stage import dropout_at

ROOT = Path(__file__).resolve().parents[1]
TINY = "tiny"

# short stages: batch 16, a few steps per epoch; the GAN term starts in generator epoch 2
FAST = [
    "train.codec.epochs=2",
    "train.codec.batch_size=16",
    "train.codec.steps_per_epoch=3",
    "train.apn.epochs=1",
    "train.apn.batch_size=16",
    "train.apn.steps_per_epoch=2",
    "train.embedder.epochs=1",
    "train.embedder.batch_size=16",
    "train.embedder.steps_per_epoch=2",
    "train.generator.batch_size=16",
    "train.generator.checkpoint_every=2",
    "train.gan_warmup_epochs=1",
    "train.dropout_every=1",
]
# the learning run: a better codec, 6 x 12 generator steps of pure regression (no GAN term)
LEARN = [
    "train.codec.epochs=4",
    "train.codec.steps_per_epoch=10",
    "train.generator.epochs=6",
    "train.generator.steps_per_epoch=12",
    "train.gan_warmup_epochs=6",
    "train.dropout_every=4",
]
STAGE_FILES = ("codec", "audio_codec", "apn", "generator", "critic")


def _train(run: Path, data: Path, stage: str, *sets: str, resume: bool = False) -> int:
    argv = [
        "train",
        str(run),
        "--data",
        str(data),
        "--config",
        TINY,
        "--stage",
        stage,
        "--set",
        "train.accelerator=cpu",
    ]
    for s in (*FAST, *sets):
        argv += ["--set", s]
    if resume:
        argv.append("--resume")
    return main(argv)


def _meta(run: Path) -> dict:
    return json.loads((run / "meta.json").read_text())


def _tensors(run: Path, name: str) -> dict[str, torch.Tensor]:
    return load_file(str(run / f"{name}.safetensors"))


def _copy_pretrained(src: Path, dst: Path) -> Path:
    """A run folder with only the codec/apn outputs of ``src`` (no generator state)."""
    return copy_without_generator(src, dst)


@pytest.fixture(scope="session")
def dataset(tmp_path_factory) -> Path:
    """A prepared dataset: 12 annotated + 12 unannotated synthetic clips of 10 s, 2 speakers."""
    from gesturegen.corpora.synthetic import synthesize_corpora

    root = tmp_path_factory.mktemp("training_data")
    synthesize_corpora(
        root / "raw",
        annotated_clips=12,
        unannotated_clips=12,
        speakers=2,
        seconds=10.0,
        seed=0,
        progress=False,
    )
    out = root / "prepared"
    rc = main(
        [
            "prepare",
            str(out),
            "--corpus",
            f"saga={root / 'raw' / 'saga'}",
            "--corpus",
            f"bige={root / 'raw' / 'bige'}",
            "--config",
            TINY,
        ]
    )
    assert rc == 0
    return out


@pytest.fixture(scope="session")
def full_run(dataset, tmp_path_factory) -> Path:
    """``--stage all`` with labels and the aPN on."""
    run = tmp_path_factory.mktemp("runs") / "full"
    assert _train(run, dataset, "all", *LEARN) == 0
    return run


def test_stage_all_writes_every_stage_output(full_run):
    for name in STAGE_FILES:
        assert (full_run / f"{name}.safetensors").is_file(), name
    stages = _meta(full_run)["stages"]
    assert {"codec", "apn", "generator"} <= set(stages)
    assert stages["generator"]["step"] == 6 * 12 and stages["generator"]["epochs"] == 6
    for name in ("codec", "apn", "generator"):
        csv = (full_run / "logs" / f"{name}.csv").read_text()
        assert csv.startswith("step,epoch,metric,value") and "val/val_loss" in csv
        assert list((full_run / "tb" / name).glob("events.out.tfevents.*")), name
        assert (full_run / "state" / f"{name}.pt").is_file()


def test_generator_validation_loss_drops(full_run):
    history = _meta(full_run)["stages"]["generator"]["history"]
    losses = [h["val_loss"] for h in history]
    assert len(losses) == 6 and all(math.isfinite(v) for v in losses)
    assert losses[-1] < 0.95 * losses[0], losses  # a clear drop, not noise


def _places(module_keys: dict, inside: dict) -> list[str]:
    """Every prefix under which all of ``module_keys`` appear in the ``inside`` state dict."""
    first = next(iter(module_keys))
    prefixes = {k[: -len(first)] for k in inside if k.endswith(f".{first}")}
    return sorted(p for p in prefixes if all(f"{p}{k}" in inside for k in module_keys))


def test_frozen_modules_bitwise_unchanged_by_generator_steps(full_run):
    gen = _tensors(full_run, "generator")
    for name in ("codec", "apn", "audio_codec"):
        saved = _tensors(full_run, name)
        assert saved, name
        assert any("codebook" in k for k in saved) or name == "apn"
        places = _places(saved, gen)  # wherever the generator holds the module (codec: twice)
        assert places, name
        for prefix in places:
            for key, value in saved.items():  # parameters and buffers (EMA codebooks, usage, ...)
                inside = gen[f"{prefix}{key}"]
                assert inside.dtype == value.dtype and torch.equal(inside, value), prefix + key


def _val_inputs(data: Path, cfg, n: int = 4) -> GeneratorInputs:
    from gesturegen.data.dataset import PreparedDataset

    ds = PreparedDataset(data, "val", corpus="saga")
    batch = collate([ds[i] for i in range(n)])
    return GeneratorInputs.from_batch(batch, cfg.data.seed_frames)


def _with_right_hand_labels(inputs: GeneratorInputs, phase: int, practice: int):
    schema = load_schema()
    labels = inputs.labels.clone()
    labels[:, schema.group("phase_right").index] = float(phase)
    labels[:, schema.group("practice_right").index] = float(practice)
    return GeneratorInputs(**{**inputs.__dict__, "labels": labels})


def _outputs_for_labels(run: Path, data: Path) -> tuple[torch.Tensor, torch.Tensor]:
    pipe = GesturePipeline.from_checkpoint(run)
    gen = pipe.generator.eval()
    base = _val_inputs(data, pipe.cfg)
    with torch.no_grad():
        a = gen(_with_right_hand_labels(base, phase=0, practice=0)).motion
        b = gen(_with_right_hand_labels(base, phase=2, practice=3)).motion  # stroke, indexing
    return a, b


def test_label_path_changes_the_output(full_run, dataset):
    assert load_config(full_run / "config.yaml").generator.use_labels
    a, b = _outputs_for_labels(full_run, dataset)
    m = load_config(full_run / "config.yaml").data.seed_frames
    diff = (a - b).abs()[:, m:]  # generated frames
    assert torch.isfinite(a).all() and torch.isfinite(b).all()
    # a visible change (trained: max ~1, mean ~0.02 in normalised units), not rounding noise
    assert diff.max() > 0.05 and diff.mean() > 1e-3, (float(diff.max()), float(diff.mean()))


@pytest.fixture(scope="session")
def ablation_run(dataset, tmp_path_factory) -> Path:
    """``--stage all`` with use_labels=false and use_apn=false."""
    run = tmp_path_factory.mktemp("runs") / "ablation"
    rc = _train(
        run,
        dataset,
        "all",
        "train.generator.epochs=2",
        "train.generator.steps_per_epoch=3",
        "generator.use_labels=false",
        "generator.use_apn=false",
    )
    assert rc == 0
    return run


def test_without_labels_the_label_input_is_ignored(ablation_run, dataset):
    a, b = _outputs_for_labels(ablation_run, dataset)
    generator = GesturePipeline.from_checkpoint(ablation_run).generator
    assert LABELS not in generator.conditions  # no label condition at all
    assert torch.equal(a, b)


def test_ablation_without_label_predictor_skips_apn(ablation_run):
    stages = _meta(ablation_run)["stages"]
    assert "apn" not in stages and not (ablation_run / "apn.safetensors").exists()
    assert stages["generator"]["step"] == 6
    assert all(math.isfinite(h["val_loss"]) for h in stages["generator"]["history"])
    gen = _tensors(ablation_run, "generator")
    dropped = {"apn", "label_encoder", "label_summary", "labels"}  # old and new module names
    assert not any(dropped & set(k.split(".")) for k in gen)
    assert any(k.startswith("codec.") for k in gen)


def test_resume_after_kill_gives_identical_weights(full_run, dataset, tmp_path):
    """Uninterrupted vs. stopped at step 4 (mid epoch 2, GAN on) then ``--resume``."""
    sets = ("train.generator.epochs=3", "train.generator.steps_per_epoch=3")
    straight = _copy_pretrained(full_run, tmp_path / "straight")
    killed = _copy_pretrained(full_run, tmp_path / "killed")
    assert _train(straight, dataset, "generator", *sets) == 0
    assert _train(killed, dataset, "generator", *sets, "train.generator.max_steps=4") == 0
    assert _meta(killed)["stages"]["generator"]["step"] == 4
    assert _train(killed, dataset, "generator", *sets, resume=True) == 0
    assert _meta(killed)["stages"]["generator"]["step"] == 9
    for name in ("generator", "critic"):
        a, b = _tensors(straight, name), _tensors(killed, name)
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]), f"{name}.{key}"
    ha = _meta(straight)["stages"]["generator"]["history"]
    hb = _meta(killed)["stages"]["generator"]["history"]
    assert [h["val_loss"] for h in ha] == [h["val_loss"] for h in hb]
    # resuming a finished stage does nothing
    before = (killed / "generator.safetensors").stat().st_mtime_ns
    assert _train(killed, dataset, "generator", *sets, resume=True) == 0
    assert (killed / "generator.safetensors").stat().st_mtime_ns == before
    # the interrupted span ran the critic (GAN term on from generator epoch 2)
    assert "train/critic" in (killed / "logs" / "generator.csv").read_text()


def test_stage_with_missing_inputs_is_refused(dataset, tmp_path, capsys):
    run = tmp_path / "fresh"
    assert _train(run, dataset, "generator") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("gesturegen train: error: ")
    assert str(run / "codec.safetensors") in err[0] and "codec stage" in err[0]
    assert not (run / "generator.safetensors").exists()


def test_dropout_schedule_closed_form():
    cfg = load_config("paper")
    t = cfg.train
    assert (cfg.generator.dropout, t.dropout_step, t.dropout_every, t.dropout_max) == (
        0.1,
        0.05,
        25,
        0.3,
    )
    for epoch in range(0, 400, 7):
        expected = min(0.3, 0.1 + 0.05 * (epoch // 25))
        assert dropout_at(cfg, epoch) == pytest.approx(expected, abs=1e-12)
    assert dropout_at(cfg, 24) == pytest.approx(0.1) and dropout_at(cfg, 25) == pytest.approx(0.15)
    assert dropout_at(cfg, 10_000) == pytest.approx(0.3)
    steady = load_config(None, ["train.dropout_every=0"])
    assert dropout_at(steady, 500) == pytest.approx(steady.generator.dropout)


@pytest.mark.slow
def test_paper_config_builds_full_size_and_trains_one_step_on_cpu():
    """The paper-size generator and critic run a full generator-stage step (batch 2)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "train_step", ROOT / "benchmarks" / "train_step.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    cfg = load_config("paper")
    assert cfg.generator.hidden == 500 and cfg.train.generator.batch_size == 190
    torch.manual_seed(0)
    dims = bench.bench_dims(cfg)
    modules = bench.build_all(cfg, dims)
    gen, critic = modules["generator"], modules["critic"]
    assert sum(p.numel() for p in gen.trainable_parameters()) > 30_000_000
    before = {n: p.detach().clone() for n, p in gen.named_parameters() if p.requires_grad}
    critic_before = [p.detach().clone() for p in critic.parameters()]
    rate = bench.time_steps(
        "paper", cfg, dims, modules, batch_size=2, warmup=1, steps=1, device="cpu"
    )
    assert rate > 0  # two full steps ran (the warm-up one checks that every loss is finite)
    changed = [
        n for n, p in gen.named_parameters() if p.requires_grad and not torch.equal(p, before[n])
    ]
    assert len(changed) > 0.9 * len(before)
    assert all(torch.isfinite(p).all() for p in gen.parameters())
    assert any(not torch.equal(p, q) for p, q in zip(critic.parameters(), critic_before))


def test_critic_mish_has_finite_second_derivatives():
    """The generator stage's critic survives the WGAN-div double backward at large inputs."""
    from lightning.fabric import Fabric

    from gesturegen.dims import ModelDims
    from gesturegen.models import builders
    from gesturegen.modules.activations import StableMish
    from gesturegen.training.common import clip_and_step

    x = torch.tensor([-300.0, -5.0, 0.0, 1.0, 90.0, 300.0], requires_grad=True)
    cfg = load_config(TINY)
    dims = ModelDims.from_config(cfg, audio_feature_dim=8, vocab_size=12, n_speakers=3)
    critic = builders.build_critic(cfg, dims)  # as GeneratorStage.from_run builds it
    activations = [m for m in critic.modules() if isinstance(m, StableMish)]
    assert activations
    assert not any(isinstance(m, torch.nn.Mish) for m in critic.modules())
    safe = activations[0]
    assert torch.allclose(safe(x), torch.nn.functional.mish(x), atol=1e-6)
    (g,) = torch.autograd.grad(safe(x).sum(), x, create_graph=True)
    (g2,) = torch.autograd.grad(g.sum(), x)
    assert torch.isfinite(g2).all()
    # a non-finite gradient skips the update and leaves the weights as they were
    fabric = Fabric(accelerator="cpu", devices=1)
    lin = torch.nn.Linear(2, 1)
    opt = torch.optim.AdamW(lin.parameters(), lr=0.1)
    before = [p.detach().clone() for p in lin.parameters()]
    (lin(torch.tensor([[float("inf"), 1.0]])) * 0.0).sum().backward()
    assert not clip_and_step(fabric, opt, [lin], 0.5)
    assert all(torch.equal(p, q) for p, q in zip(lin.parameters(), before))
    assert all(p.grad is None for p in lin.parameters())


def _codec_gradients(dataset: Path, codec_gan: float) -> tuple[dict, dict]:
    """Codec gradients of one codec-stage step at ``loss.codec_gan``, from the same weights."""
    from lightning import Fabric

    from gesturegen.data.dataset import PreparedDataset
    from gesturegen.training.codec_stage import CRITIC, CodecStage
    from gesturegen.training.data import TrainingData
    from gesturegen.training.loop import setup_stage
    from gesturegen.training.state import LoopState

    cfg = load_config(TINY, [f"loss.codec_gan={codec_gan}"])
    fabric = Fabric(accelerator="cpu", devices=1)
    torch.manual_seed(0)  # the same codec and critic weights whatever the weight
    stage = CodecStage(fabric, TrainingData.open(dataset, cfg), cfg)
    assert (CRITIC in stage.modules()) == (codec_gan > 0)
    assert CRITIC not in stage.outputs()
    setup_stage(fabric, stage, LoopState())
    ds = PreparedDataset(dataset, "train")
    batch = collate([ds[i] for i in range(8)])
    torch.manual_seed(1)
    terms = stage.losses(batch, adversarial=True)
    assert ("motion_adversarial" in terms) == (codec_gan > 0)
    stage.codec.zero_grad(set_to_none=True)
    terms["loss"].backward()
    grads = {k: p.grad.clone() for k, p in stage.codec.named_parameters() if p.grad is not None}
    return grads, terms


def test_codec_gan_changes_the_codec_gradients_linearly(dataset):
    """``loss.codec_gan`` adds ``w * d(adversarial)/d(codec)`` to the codec's gradient."""
    g0, t0 = _codec_gradients(dataset, 0.0)
    g1, t1 = _codec_gradients(dataset, 1.0)
    g2, t2 = _codec_gradients(dataset, 2.0)
    torch.testing.assert_close(t1["motion_recon"], t0["motion_recon"])
    torch.testing.assert_close(t1["motion_adversarial"], t2["motion_adversarial"])
    changed = [k for k in g0 if not torch.allclose(g1[k], g0[k])]
    assert changed, "codec_gan > 0 left every codec gradient unchanged"
    for k in g0:  # the adversarial part of the gradient scales with the weight
        torch.testing.assert_close(g2[k] - g0[k], 2 * (g1[k] - g0[k]), rtol=1e-4, atol=1e-7)


def test_codec_position_term_is_the_rebuilt_joint_huber_and_moves_the_gradients(dataset):
    """``loss.codec_position``: the codec's loss gains ``w * motion_position`` (the Huber on
    joint positions rebuilt from reconstruction and target), so the gradient changes by
    exactly ``w`` times that term's gradient."""
    from lightning import Fabric

    from gesturegen.data.dataset import PreparedDataset
    from gesturegen.training.codec_stage import CodecStage
    from gesturegen.training.data import TrainingData
    from gesturegen.training.loop import setup_stage
    from gesturegen.training.state import LoopState

    ds = PreparedDataset(dataset, "train")
    batch = collate([ds[i] for i in range(8)])
    out = {}
    for w in (0.0, 50.0, 100.0):
        cfg = load_config(TINY, [f"loss.codec_position={w}"])
        torch.manual_seed(0)
        stage = CodecStage(
            Fabric(accelerator="cpu", devices=1), TrainingData.open(dataset, cfg), cfg
        )
        setup_stage(stage.fabric, stage, LoopState())
        terms = stage.losses(batch)
        stage.codec.zero_grad(set_to_none=True)
        terms["loss"].backward()
        grads = {k: p.grad.clone() for k, p in stage.codec.named_parameters() if p.grad is not None}
        out[w] = terms, grads, stage
    assert "motion_position" not in out[0.0][0]
    pos = out[100.0][0]["motion_position"]
    torch.testing.assert_close(out[50.0][0]["motion_position"], pos)
    assert float(pos.detach()) > 0
    g0, g1, g2 = (out[w][1] for w in (0.0, 50.0, 100.0))
    assert any(not torch.allclose(g1[k], g0[k]) for k in g0)
    for k in g0:
        torch.testing.assert_close(g2[k] - g0[k], 2 * (g1[k] - g0[k]), rtol=1e-3, atol=1e-6)


def test_codec_stage_trains_with_the_gan_term(dataset, tmp_path):
    run = tmp_path / "run"
    assert _train(run, dataset, "codec", "loss.codec_gan=0.5") == 0
    assert (run / "codec.safetensors").is_file()
    assert not (run / "codec_critic.safetensors").exists()
    log = (run / "logs" / "codec.csv").read_text()
    assert "motion_adversarial" in log and "codec_critic" in log


def test_resume_under_another_config_is_refused(full_run, dataset, tmp_path, capsys):
    """``--resume`` with another model or loss setting: exit 2 naming the key, nothing written."""
    run = _copy_pretrained(full_run, tmp_path / "run")
    config_before = (run / "config.yaml").read_text()
    rc = _train(run, dataset, "generator", "generator.hidden=48", resume=True)
    assert rc == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "--resume with another config" in err[0]
    assert "generator.hidden: 64 -> 48" in err[0] and "config.yaml" in err[0]
    assert (run / "config.yaml").read_text() == config_before


def test_stages_of_another_dataset_are_not_built_on(full_run, dataset, tmp_path, capsys):
    """Training a stage into a run whose stages saw another prepared dataset: exit 2."""
    other = tmp_path / "other_data"
    shutil.copytree(dataset, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["corpus_seconds"] += 1.0  # stands for a re-prepared, different dataset
    (other / "manifest.json").write_text(json.dumps(manifest))
    run = _copy_pretrained(full_run, tmp_path / "run")
    assert _train(run, other, "generator") == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "another prepared dataset" in err[0] and "corpus_seconds" in err[0]
    assert not (run / "generator.safetensors").exists()
    assert json.loads((run / "manifest.json").read_text()) != manifest  # the run's copy kept


def test_gan_generator_is_selected_after_the_warm_up(full_run, dataset, tmp_path, caplog):
    """H2: with ``loss.gan > 0`` the restored epoch had adversarial steps; ``gan = 0`` and a run
    that ends inside the warm-up keep the best epoch overall (the latter with a warning)."""
    sets = ("train.generator.epochs=3", "train.generator.steps_per_epoch=3")
    best = {}
    for name, extra in {
        "gan": ("train.gan_warmup_epochs=2",),
        "no_gan": ("train.gan_warmup_epochs=2", "loss.gan=0"),
        "warmup_only": ("train.gan_warmup_epochs=5",),
    }.items():
        run = _copy_pretrained(full_run, tmp_path / name)
        assert _train(run, dataset, "generator", *sets, *extra) == 0
        best[name] = _meta(run)["stages"]["generator"]
    gan = best["gan"]
    # the restored generator's lead over the truth on the validation windows is recorded
    assert set(gan["speed_lag_profile"]) == {str(lag) for lag in range(-3, 4)}
    assert gan["lead_frames"] in (0, 1, 2, 3)
    assert gan["best_epoch"] == 3  # 1-based: the only epoch after the 2 warm-up epochs
    assert gan["adversarial_steps_at_best"] == gan["adversarial_steps"] == 3
    for name in ("no_gan", "warmup_only"):
        record = best[name]
        losses = [h["val_loss"] for h in record["history"]]
        assert record["best_epoch"] == 1 + losses.index(min(losses))
        assert record["adversarial_steps"] == record["adversarial_steps_at_best"] == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert sum("training ended before any epoch" in w for w in warnings) == 1


def test_label_group_drop_changes_the_training(full_run, dataset, tmp_path):
    """M4: ``generator.label_group_drop_prob`` reaches the training (other weights with 0)."""
    sets = ("train.generator.epochs=1", "train.generator.steps_per_epoch=3")
    weights = {}
    for p in ("0.0", "0.5"):
        run = _copy_pretrained(full_run, tmp_path / p)
        assert _train(run, dataset, "generator", *sets, f"generator.label_group_drop_prob={p}") == 0
        weights[p] = _tensors(run, "generator")
    label_keys = [k for k in weights["0.0"] if "label" in k]
    assert label_keys
    assert any(not torch.equal(weights["0.0"][k], weights["0.5"][k]) for k in label_keys)


@pytest.mark.parametrize(
    "key, values, part",
    [
        ("loss.hand_shape", ("0.0", "50.0"), "finger_head"),  # with the head on (below)
        ("generator.label_few_groups_prob", ("0.0", "1.0"), "label"),
    ],
)
def test_finger_and_timeline_keys_change_the_training(
    full_run, dataset, tmp_path, key, values, part
):
    """``loss.hand_shape`` reaches the finger head's weights; ``generator.label_few_groups_prob``
    the label encoder's (the same seed and steps otherwise)."""
    sets = ("train.generator.epochs=1", "train.generator.steps_per_epoch=3")
    if part == "finger_head":
        sets = (*sets, "generator.finger_head=true")
    weights = {}
    for v in values:
        run = _copy_pretrained(full_run, tmp_path / v)
        assert _train(run, dataset, "generator", *sets, f"{key}={v}") == 0
        weights[v] = _tensors(run, "generator")
    keys = [k for k in weights[values[0]] if part in k]
    assert keys
    assert any(not torch.equal(weights[values[0]][k], weights[values[1]][k]) for k in keys)


def test_control_term_trains_a_guide_and_reaches_the_generator(full_run, dataset, tmp_path):
    """``loss.control``: the embedder stage's second recogniser (the guide) differs from the
    judge; the generator's weights depend on ``loss.control`` and on
    ``train.control_edit_prob``, ``train.control_scope``, ``train.control_noise`` and
    ``loss.form``, ``loss.form_velocity``, ``loss.form_place``, ``recognizer.guides`` and ``train.control_rotate_guides`` (same
    seed and steps otherwise), and the log has
    the terms; the guide depends on ``train.control_noise`` and
    ``train.control_adversarial``."""
    from gesturegen.training.run import train_guide

    base = [*FAST, "train.accelerator=cpu", "train.recognizer.epochs=1"]
    cfg = load_config(TINY, [*base, "loss.control=2.0"])
    source = _copy_pretrained(full_run, tmp_path / "guided")
    train_guide(source, dataset, cfg)
    guide, judge = _tensors(source, "guide"), _tensors(source, "recognizer")
    assert guide.keys() == judge.keys()
    assert any(not torch.equal(guide[k], judge[k]) for k in guide)
    assert "guide" in _meta(source)["stages"]["embedder"]
    # recognizer.guides=2: only the missing second guide is trained, from another draw, for
    # recognizer.guide_epochs (the judge and the first guide: train.recognizer.epochs=1)
    before = _tensors(source, "guide")
    two = load_config(
        TINY, [*base, "loss.control=2.0", "recognizer.guides=2", "recognizer.guide_epochs=2"]
    )
    assert list(train_guide(source, dataset, two, only_missing=True)) == ["guide_2"]
    second = _tensors(source, "guide_2")
    assert all(torch.equal(before[k], _tensors(source, "guide")[k]) for k in before)
    assert any(not torch.equal(second[k], before[k]) for k in second)
    embedder = _meta(source)["stages"]["embedder"]
    assert len(embedder["guide_2"]["history"]) == 2 and len(embedder["guide"]["history"]) == 1
    sets = ("train.generator.epochs=1", "train.generator.steps_per_epoch=3")
    weights = {}
    for name, extra in {
        "off": ("loss.control=0.0",),
        "on": ("loss.control=2.0",),
        "no_edits": ("loss.control=2.0", "train.control_edit_prob=0.0"),
        "changed": ("loss.control=2.0", "train.control_scope=changed"),
        "noisy": ("loss.control=2.0", "train.control_noise=0.3"),
        "form": ("loss.control=2.0", "loss.form=5.0"),
        "velocity": ("loss.control=2.0", "loss.form_velocity=2.0"),
        "place": ("loss.control=2.0", "loss.form_place=2.0"),
        "no_labels": ("loss.control=2.0", "generator.use_labels=false"),  # nothing to obey
        "two_guides": ("loss.control=2.0", "recognizer.guides=2"),
        "rotated": ("loss.control=2.0", "recognizer.guides=2", "train.control_rotate_guides=true"),
    }.items():
        run = tmp_path / name
        shutil.copytree(source, run)
        assert _train(run, dataset, "generator", *sets, *extra) == 0
        weights[name] = _tensors(run, "generator")
        logged = (run / "logs" / "generator.csv").read_text()
        assert ("train/control" in logged) == (name not in ("off", "no_labels"))
        assert ("train/form," in logged) == (name == "form")
        assert ("train/form_velocity" in logged) == (name == "velocity")
        assert ("train/form_place" in logged) == (name == "place")
    keys = [k for k in weights["off"] if not k.startswith("codec.")]
    for a, b in (
        ("off", "on"),
        ("on", "no_edits"),
        ("on", "changed"),
        ("on", "noisy"),
        ("on", "form"),
        ("on", "velocity"),
        ("on", "place"),
        ("on", "two_guides"),
        ("two_guides", "rotated"),
    ):
        assert any(not torch.equal(weights[a][k], weights[b][k]) for k in keys), (a, b)
    # train.control_noise also trains the guide on noisy motion (same seed otherwise)
    noisy = _copy_pretrained(full_run, tmp_path / "noisy_guide")
    train_guide(noisy, dataset, load_config(TINY, [*base, "loss.control=2.0"]))
    clean = _tensors(noisy, "guide")
    train_guide(
        noisy, dataset, load_config(TINY, [*base, "loss.control=2.0", "train.control_noise=0.3"])
    )
    assert any(not torch.equal(clean[k], _tensors(noisy, "guide")[k]) for k in clean)
    # train.control_adversarial trains the guide on attacked copies too
    train_guide(
        noisy,
        dataset,
        load_config(TINY, [*base, "loss.control=2.0", "train.control_adversarial=0.1"]),
    )
    assert any(not torch.equal(clean[k], _tensors(noisy, "guide")[k]) for k in clean)


def test_control_term_without_a_guide_is_refused(full_run, dataset, tmp_path, capsys):
    run = _copy_pretrained(full_run, tmp_path / "no_guide")
    assert _train(run, dataset, "generator", "loss.control=1.0") == 2
    err = capsys.readouterr().err
    assert "guide.safetensors: missing" in err and "--stage embedder" in err
