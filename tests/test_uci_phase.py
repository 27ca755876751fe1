"""UCI Gesture Phase Segmentation reader and benchmark on the real fixture (skip when absent)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from conftest import fixture_path
from gesturegen.config import load_config
from gesturegen.corpora.readers.uci_phase import (
    COORDINATES,
    N_VA3_FEATURES,
    PHASES,
    VA3_OFFSET,
    list_recordings,
    read_raw,
    read_recording,
    read_va3,
)
from gesturegen.errors import UserError
from gesturegen.labels import load_schema
from gesturegen.skeleton import UPPER_BODY

ROOT = Path(__file__).resolve().parents[1]

# raw rows, va3 rows per recording (data rows, header excluded)
COUNTS = {"a1": (1747, 1743), "a2": (1264, 1260), "b1": (1073, 1069), "c1": (1111, 1107)}


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_counts_labels_and_alignment(name):
    folder = fixture_path("gesture_phase")
    n_raw, n_va3 = COUNTS[name]
    raw = read_raw(folder / f"{name}_raw.csv")
    feats, phases = read_va3(folder / f"{name}_va3.csv")
    assert raw.positions.shape == (n_raw, len(COORDINATES))
    assert feats.shape == (n_va3, N_VA3_FEATURES) and phases.shape == (n_va3,)
    assert set(np.unique(phases)) == set(range(len(PHASES)))  # all five phases occur
    rec = read_recording(folder, name)
    assert rec.num_frames == n_va3 == n_raw - VA3_OFFSET
    codes = np.asarray(PHASES)[rec.phases]
    gesture = rec.raw_labels == "G"
    assert np.all(codes[gesture] != "D")
    assert np.array_equal(codes[~gesture], rec.raw_labels[~gesture])
    # the va3 right-hand x velocity follows the raw displacement over frames i+1..i+4
    x = raw.positions[:, COORDINATES.index("rhx")]
    disp = x[VA3_OFFSET:] - x[1 : 1 + n_va3]
    assert abs(np.corrcoef(disp, rec.va3[:, 3])[0, 1]) > 0.9
    assert 25.0 < rec.fps < 35.0
    if rec.timestamps_ms is not None:
        assert np.all(np.diff(rec.timestamps_ms) > 0)


def test_list_recordings_and_label_vocabularies():
    folder = fixture_path("gesture_phase")
    assert list_recordings(folder) == sorted(COUNTS)
    assert set(read_raw(folder / "a1_raw.csv").labels) == {"D", "G"}
    assert set(read_raw(folder / "b1_raw.csv").labels) == set(PHASES)  # incl. "Preparação"


def test_misaligned_pair_is_a_user_error(tmp_path):
    folder = fixture_path("gesture_phase")
    lines = (folder / "c1_va3.csv").read_text().splitlines()
    (tmp_path / "c1_raw.csv").write_text((folder / "c1_raw.csv").read_text())
    (tmp_path / "c1_va3.csv").write_text("\n".join(lines[:-1]))
    with pytest.raises(UserError, match="rows, expected"):
        read_recording(tmp_path, "c1")
    (tmp_path / "c1_va3.csv").write_text("\n".join([lines[0], *lines[2:]]) + "\nx")
    with pytest.raises(UserError):
        read_recording(tmp_path, "c1")


def _benchmark():
    """The benchmark script as a module (it lives outside the package)."""
    spec = importlib.util.spec_from_file_location(
        "uci_phase_benchmark", ROOT / "benchmarks" / "uci_phase.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_benchmark_maps_kinect_wrists_onto_skeleton_wrists():
    bench = _benchmark()
    rec = read_recording(fixture_path("gesture_phase"), "b1")
    points = bench.body_frame(rec)
    pos = bench.skeleton_positions(points)
    assert pos.shape == (rec.num_frames, UPPER_BODY.n_joints, 3)
    for point, joint in bench.POINT_TO_JOINT.items():
        k = bench.KINECT_POINTS.index(point)
        np.testing.assert_allclose(pos[:, UPPER_BODY.index(joint)], points[:, k], atol=1e-5)
    assert (
        bench.POINT_TO_JOINT["lw"] == "left_wrist" and bench.POINT_TO_JOINT["rw"] == "right_wrist"
    )
    neck = pos[:, UPPER_BODY.index("neck")]
    # left side positive x, head above the spine (y up)
    assert np.median(pos[:, UPPER_BODY.index("left_wrist"), 0] - neck[:, 0]) > 0
    assert np.median(pos[:, UPPER_BODY.index("right_wrist"), 0] - neck[:, 0]) < 0
    assert np.all(pos[:, UPPER_BODY.index("nose"), 1] > pos[:, UPPER_BODY.index("spine"), 1])


def test_benchmark_masked_joints_are_zero_in_model_space():
    bench = _benchmark()
    rec = read_recording(fixture_path("gesture_phase"), "c1")
    dirs = bench.recording_directions(rec)
    observed = bench.observed_mask()
    assert observed.sum() == len(bench.OBSERVED_JOINTS)
    assert not observed[UPPER_BODY.index("left_elbow")]
    assert not observed[UPPER_BODY.index("right_index_2")]
    norm = bench.fit_normalizer([dirs], observed)
    x = bench.model_input(dirs, norm, observed)
    assert x.shape == dirs.shape
    assert np.all(x[:, ~observed] == 0.0)
    assert np.all(x[:, observed].std(axis=0) > 0.0)  # observed joints do move


def test_benchmark_training_runs_a_few_steps():
    bench = _benchmark()
    folder = fixture_path("gesture_phase")
    recs = [read_recording(folder, n) for n in ("a2", "c1")]
    dirs = [bench.recording_directions(r) for r in recs]
    cfg, schema = load_config("tiny"), load_schema()
    targets = bench.schema_targets(recs[0].phases, schema)
    hold = schema.encode("phase_right", "post.hold")
    assert np.all(targets[schema.group("phase_left").index][recs[0].phases == 3] == hold)
    assert np.all(targets[schema.group("phrase_right").index] == -1)
    pred = bench.recognizer_fold(recs, dirs, 1, cfg, schema, steps=2, seed=0)
    assert pred.shape == (recs[1].num_frames,)
    assert set(np.unique(pred)) <= set(range(len(PHASES)))
