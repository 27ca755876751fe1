"""The corpus-side benchmarks: a corpus's own motion figures and the recogniser-ceiling breakdown."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from gesturegen.corpora.synthetic import synthesize_corpora
from gesturegen.io.corpus_folder import list_clips, read_clip
from gesturegen.metrics.speech_following import REAL_WRIST_SPEED, speech_following

ROOT = Path(__file__).resolve().parents[1]


def _benchmark(name: str):
    """A benchmark script as a module (it lives outside the package)."""
    spec = importlib.util.spec_from_file_location(f"{name}_benchmark", ROOT / "benchmarks" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("corpus_motion")
    synthesize_corpora(out, annotated_clips=3, unannotated_clips=2, seconds=8.0, progress=False)
    return out


def test_corpus_motion_prints_the_clips_own_figures(corpus, capsys):
    bench = _benchmark("corpus_motion.py")
    assert bench.main([str(corpus / "saga"), str(corpus / "bige")]) == 0
    out = capsys.readouterr().out
    clips = [
        read_clip(corpus / c / cid) for c in ("saga", "bige") for cid in list_clips(corpus / c)
    ]
    speed = np.median(
        [speech_following(c.positions, c.words, c.fps)["mean_wrist_speed"] for c in clips]
    )
    line = next(x for x in out.splitlines() if "speed_over_real" in x)
    assert float(line.split("median")[1].split()[0]) == pytest.approx(
        speed / REAL_WRIST_SPEED, abs=1e-3
    )
    assert f"{len(clips)} clips" in out
    # the phase split covers every hand-frame of the annotated clips and the path shares add up
    rows = [x.split() for x in out.splitlines() if x.startswith("    ")]
    assert {r[0] for r in rows} >= {"none", "stroke", "prep"}
    assert sum(float(r[1]) for r in rows) == pytest.approx(1.0, abs=0.01)
    assert sum(float(r[3]) for r in rows) == pytest.approx(1.0, abs=0.01)
    # the strokes and preparations move the wrists, the rest does not
    by = {r[0]: float(r[5]) for r in rows}
    assert by["stroke"] > 10 * by["none"] and by["prep"] > 10 * by["none"]


def test_corpus_motion_refuses_a_missing_folder(tmp_path, capsys):
    bench = _benchmark("corpus_motion.py")
    assert bench.main([str(tmp_path / "nothing")]) == 2
    assert "no such corpus folder" in capsys.readouterr().out


def test_error_split_counts_each_kind_of_error_once():
    bench = _benchmark("recognizer_ceiling.py")
    requested = np.array([0, 0, 1, 1, 1, 2, 2, 0, -1, -1], np.float32)
    recognised = np.array([0, 1, 1, 2, 0, 2, 2, 0, 3, 0], np.float32)
    split = bench.error_split(requested, recognised)
    assert split["frames"] == 8  # the unannotated frames are left out
    assert split["errors"] == 3
    assert split["none_called_gesture"] == 1  # frame 1
    assert split["class_called_class"] == 1  # frame 3
    assert split["gesture_called_none"] == 1  # frame 4
    assert split["near_a_change"] == 3  # every error sits within two frames of a change


def test_recognizer_ceiling_refuses_a_run_without_one(tmp_path, capsys):
    bench = _benchmark("recognizer_ceiling.py")
    assert bench.main([str(tmp_path / "run"), str(tmp_path / "data")]) == 2
    assert capsys.readouterr().out.strip()


@pytest.mark.xdist_group("tiny_run")
def test_recognizer_ceiling_scores_the_codec_reconstruction(tiny_run, capsys):
    """``--codec``: the same ground truth through the run's codec, one more column; a perfect
    codec (the identity) would score exactly the ground-truth ceiling."""
    import torch

    from gesturegen.checkpoint import RunDir
    from gesturegen.models.loaders import load_codec

    bench = _benchmark("recognizer_ceiling.py")
    _, data, run = tiny_run
    assert bench.main([str(run), str(data), "--codec"]) == 0
    rows = [x.split() for x in capsys.readouterr().out.splitlines() if x.startswith("  ")]
    assert rows[0][-1] == "codec"
    table = {r[0]: [float(v) for v in r[1:]] for r in rows[1:]}
    assert {"phase_right", "hand_shape_left", "extent_right"} <= set(table)
    assert all(len(v) == 3 and 0.0 <= v[2] <= 1.0 for v in table.values())
    # the reconstruction is whole windows of the codec, close to but not the ground truth
    codec = load_codec(RunDir(run), RunDir(run).config(), RunDir(run).dims()).eval()
    n = codec.window * 3
    x = np.random.default_rng(0).normal(size=(n + codec.window - 1, 53, 3)).astype(np.float32)
    y = bench.codec_reconstruction(codec, x)
    assert y.shape == (n, 53, 3) and np.isfinite(y).all()
    with torch.no_grad():
        top, bottom = codec.encode(torch.from_numpy(x[None, :n]))
    np.testing.assert_allclose(y, codec.decode_ids(top, bottom)[0].numpy(), atol=1e-6)


def test_codec_resolution_refuses_a_missing_run(tmp_path, capsys):
    bench = _benchmark("codec_resolution.py")
    assert bench.main([str(tmp_path / "run"), str(tmp_path / "data")]) == 2
    assert capsys.readouterr().out.strip()


@pytest.mark.xdist_group("tiny_run")
def test_codec_resolution_oracle_aligner(tiny_run, capsys):
    """The oracle aligner: the ground truth's own sliding windows averaged give it back
    exactly (speed ratio 1, error 0); every frame's window is the one the aligner predicts
    there; the back-to-back variant is the codec's ordinary reconstruction."""
    import torch

    from gesturegen.checkpoint import RunDir
    from gesturegen.models.aligner import window_offset
    from gesturegen.models.loaders import load_codec

    bench = _benchmark("codec_resolution.py")
    _, data, run = tiny_run
    assert bench.main([str(run), str(data), "--split", "train"]) == 0
    rows = {r.split()[0]: r.split()[1:] for r in capsys.readouterr().out.splitlines()[2:]}
    assert set(rows) == {"continuous", "quantised", "identity", "back_to_back"}
    assert [float(v) for v in rows["identity"]] == [1.0, 0.0]
    assert all(float(v[0]) >= 0.0 and float(v[1]) > 0.0 for k, v in rows.items() if k != "identity")
    codec = load_codec(RunDir(run), RunDir(run).config(), RunDir(run).dims())
    w, c = codec.window, window_offset(codec.window)
    x = torch.from_numpy(
        np.random.default_rng(0).normal(size=(3 * w + 1, 53, 3)).astype(np.float32)
    )
    windows = bench.sliding_windows(x, w)
    assert windows.shape == (len(x), w, 53, 3)
    assert torch.equal(windows[5, c], x[5]) and torch.equal(windows[5, 0], x[5 - c])
    out = bench.oracle_variants(codec, x)
    assert all(v.shape == x.shape for v in out.values())
    torch.testing.assert_close(out["identity"], x)
    with torch.no_grad():
        recon = codec(x[None, : 3 * w]).recon[0]
    torch.testing.assert_close(out["back_to_back"][: 3 * w], recon)


def test_stroke_path_figures_and_the_class_centroids():
    bench = _benchmark("stroke_paths.py")
    # a straight 0.3 m push forward, and a tap that goes 0.1 m up and comes back
    push = np.stack([np.zeros(4), np.zeros(4), np.linspace(0, 0.3, 4)], 1)
    tap = np.array([[0, 0, 0], [0, 0.1, 0], [0, 0, 0.001]], dtype=float)
    f = bench.path_figures(push)
    assert f[:3] == pytest.approx([0.3, 1.0, 0.3]) and f[3:] == pytest.approx([0, 0, 1])
    assert bench.path_figures(tap)[1] < 0.01
    up, fwd, out = np.eye(3)[1], np.eye(3)[2], np.eye(3)[0]
    row = lambda c, t, g: (c, np.r_[0, 1, 0, t], np.r_[0, 1, 0, g])  # noqa: E731
    # generated directions: class a right, class b drawn as class a's
    rows = [row("a", fwd, fwd), row("a", fwd, fwd), row("b", up, fwd), row("b", out, fwd)]
    assert bench.nearest_centroid(rows) == pytest.approx(0.5)
    assert bench.nearest_centroid(rows, truth=True) == pytest.approx(1.0)
    b = (up + out) / np.linalg.norm(up + out)
    assert bench.centroid_cosine(rows, truth=True) == pytest.approx((2 + 2 * float(b @ up)) / 4)
    assert bench.centroid_cosine(rows) == pytest.approx((2 + 2 * float(b @ fwd)) / 4)
    assert bench.stroke_runs(np.array([1, 1, 1, 1, 0, 1, 1, 0, 1, 1, 1, 1, 1], bool)) == [
        (0, 4),
        (8, 13),
    ]


def test_cross_judge_refuses_one_run_or_a_run_without_a_judge(tmp_path, capsys):
    bench = _benchmark("cross_judge.py")
    assert bench.main([str(tmp_path / "data"), str(tmp_path / "a")]) == 2
    (tmp_path / "a").mkdir()
    assert bench.main([str(tmp_path / "data"), str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "no generator.safetensors" in capsys.readouterr().err


@pytest.mark.xdist_group("tiny_run")
def test_cross_judge_scores_each_generator_under_each_judge(tiny_run, tmp_path, capsys):
    """Two runs with the same generator and different judges: each column (one judge) is
    constant down the rows, and the two columns differ."""
    import shutil

    import torch
    from safetensors.torch import load_file, save_file

    from gesturegen.models.builders import RECOGNIZER

    _, data, run = tiny_run
    other = tmp_path / "other"
    shutil.copytree(run, other, ignore=shutil.ignore_patterns("state", "tb", "logs"))
    judge = other / f"{RECOGNIZER}.safetensors"
    torch.manual_seed(0)
    save_file(
        {
            k: v + 0.5 * torch.randn_like(v) if v.is_floating_point() else v
            for k, v in load_file(judge).items()
        },
        judge,
    )
    bench = _benchmark("cross_judge.py")
    assert bench.main([str(data), str(run), str(other)]) == 0
    rows = [line.split(" | ")[1:] for line in capsys.readouterr().out.splitlines()[2:]]
    assert len(rows) == 2 and all(len(r) == 2 for r in rows)
    assert rows[0][0] == rows[1][0] and rows[0][1] == rows[1][1]  # the same generator
    assert rows[0][0] != rows[0][1]  # another judge reads the same generations otherwise
