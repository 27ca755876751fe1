"""UCI Gesture Phase Segmentation reader on the real fixture (skips when it is absent)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import fixture_path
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
