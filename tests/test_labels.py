import json
import subprocess
import sys

import numpy as np
import pytest

from gesturegen.labels import LabelError, load_schema, occurrence_ramp
from gesturegen.records import LabelInterval

GROUPS = [
    "spoken_entity",
    "entity_occurrence",
    "phase_left",
    "phase_right",
    "phrase_left",
    "phrase_right",
    "gesture_position_left",
    "gesture_position_right",
    "spoken_position",
    "hand_shape_left",
    "hand_shape_right",
    "wrist_distance_left",
    "wrist_distance_right",
    "extent_left",
    "extent_right",
    "practice_left",
    "practice_right",
]


def test_group_order_and_sizes():
    s = load_schema()
    assert list(s.names) == GROUPS
    assert s.group("spoken_entity").n_classes == 18
    for g in ("spoken_position", "gesture_position_left", "gesture_position_right"):
        assert s.group(g).n_classes == 13
    assert s.group("entity_occurrence").kind == "continuous"


@pytest.mark.parametrize(
    "group,value,expected",
    [
        ("phase_right", "stroke", 2),
        ("phase_right", "stroke ", 2),
        ("phase_right", "Stroke\n", 2),
        ("phrase_left", "deictic-beat", 3),
        ("phrase_left", "discourse/beat", 5),
        ("phrase_left", "iconic ", 2),
        ("hand_shape_right", "B_spread_loose", 2),
        ("hand_shape_right", "c", 5),
        ("spoken_entity", "church", 5),
        ("spoken_entity", "Kirche", 5),
        ("spoken_entity", "Tuer", 6),
        ("spoken_position", "left", 1),
        ("spoken_position", "links", 1),
        ("practice_right", "modelling-drawing", 4),
        ("extent_left", "large", 4),
        ("extent_left", "0", 1),
        ("phase_left", "", 0),
        ("wrist_distance_left", "d-ce", 1),
    ],
)
def test_variants_normalise_once(group, value, expected):
    assert load_schema().encode(group, value) == expected


def test_unknown_value_and_group_raise():
    s = load_schema()
    with pytest.raises(LabelError, match="phase_right"):
        s.encode("phase_right", "wiggle")
    with pytest.raises(LabelError, match="unknown label group"):
        s.encode("no_such_group", "x")


def test_occurrence_ramp_hand_computed():
    fps = 10
    r = occurrence_ramp([(3.0, 4.0)], 80, fps)  # rise 1..3 s, 1 on [3,4), fall 4..6 s
    assert r[0] == 0 and r[10] == 0
    np.testing.assert_allclose(r[20], 0.5, atol=1e-6)  # t = 2 s: halfway up
    np.testing.assert_allclose(r[30:40], 1.0)
    np.testing.assert_allclose(r[50], 0.5, atol=1e-6)  # t = 5 s: halfway down
    assert r[60] == 0 and r[79] == 0


def test_occurrence_ramp_overlap_takes_max():
    fps = 10
    a = occurrence_ramp([(3.0, 4.0)], 100, fps)
    b = occurrence_ramp([(6.0, 7.0)], 100, fps)
    both = occurrence_ramp([(3.0, 4.0), (6.0, 7.0)], 100, fps)
    np.testing.assert_allclose(both, np.maximum(a, b))
    np.testing.assert_allclose(both[50], 0.5, atol=1e-6)  # fall of first = rise of second = 0.5


def test_intervals_to_frames_encoding():
    s = load_schema()
    ivs = [
        LabelInterval("phase_right", 1.0, 2.0, "stroke"),
        LabelInterval("spoken_entity", 3.0, 3.5, "church"),
    ]
    f = s.intervals_to_frames(ivs, n_frames=75, fps=15)
    assert f.shape == (17, 75) and f.dtype == np.float32
    pr = s.group("phase_right").index
    assert (f[pr, 15:30] == 2).all() and f[pr, 14] == 0 and f[pr, 30] == 0
    occ = f[s.group("entity_occurrence").index]
    assert occ[45] == 1.0 and 0 < occ[30] < 1
    un = s.intervals_to_frames([], 10, 15, annotated=False)
    assert (un == -1).all()


def test_cli_labels_json():
    out = subprocess.run(
        [sys.executable, "-m", "gesturegen", "labels", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    assert [g["name"] for g in data["groups"]] == GROUPS
    ent = data["groups"][0]
    assert ent["kind"] == "categorical" and len(ent["classes"]) == 18
    assert ent["classes"][4] == {"id": 5, "name": "Kirche", "gloss": "church"}
