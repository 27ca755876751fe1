import json
import subprocess
import sys

import numpy as np
import pytest

from gesturegen.labels import LabelError, load_schema, occurrence_ramp, rasterise
from gesturegen.records import LabelInterval, Timeline, TimelineSpan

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


# -- the one rasteriser ------------------------------------------------------------------------
def _clip_and_timeline(schema, spans, words=()):
    """The same labelled spans as a clip's intervals and as a timeline mentioning every group."""
    intervals = [LabelInterval(g, s, e, v) for g, s, e, v in spans]
    timeline = Timeline(
        source="t.json",
        intervals=tuple(
            TimelineSpan(g, schema.encode(g, v), s, e, f"intervals[{i}]")
            for i, (g, s, e, v) in enumerate(spans)
        ),
        groups=tuple(n for n in schema.names if n != "entity_occurrence"),
    )
    return intervals, timeline


def test_rasterise_prepare_and_inference_rules_agree():
    s = load_schema()
    spans = [
        ("phase_right", 1.0, 1.402, "stroke"),
        ("phase_right", 1.402, 1.422, "post.hold"),  # between frames 21 and 22, both taken
        ("phase_right", 1.422, 2.0, "retr"),
        ("phase_right", 2.01, 2.03, "post.hold"),  # nearest frame 30 (t = 2.0) is free
        ("spoken_entity", 3.01, 3.04, "church"),  # shorter than a frame, covers none
        ("spoken_position", 2.0, 2.5, "links"),
    ]
    intervals, timeline = _clip_and_timeline(s, spans)
    clip = rasterise(intervals, [], 75, 15.0, s)
    np.testing.assert_array_equal(clip, rasterise(timeline, [], 75, 15.0, s))
    np.testing.assert_array_equal(clip, s.intervals_to_frames(intervals, 75, 15.0))
    pr = clip[s.group("phase_right").index]
    hold, stroke = s.encode("phase_right", "post.hold"), s.encode("phase_right", "stroke")
    assert (pr[15:22] == stroke).all()  # t = 1.4 lies in the stroke: the hold does not take it
    assert (pr[22:30] == s.encode("phase_right", "retr")).all()
    assert pr[30] == hold and (pr[31:] == 0).all()
    ent = clip[s.group("spoken_entity").index]
    assert np.flatnonzero(ent).tolist() == [45] and ent[45] == s.encode("spoken_entity", "church")
    # occurrence: one ramp per source span at its exact times (the training rule)
    occ = clip[s.group("entity_occurrence").index]
    expected = occurrence_ramp([(3.01, 3.04), (2.0, 2.5)], 75, 15.0, s.rise_s, s.fall_s)
    np.testing.assert_allclose(occ, expected)


def test_rasterise_sources_none_and_tables():
    s = load_schema()
    assert (rasterise(None, [], 12, 15.0, s) == -1).all()
    empty = rasterise([], [], 12, 15.0, s)  # an annotated clip without labels
    assert (empty == 0).all() and empty.dtype == np.float32
    table = np.zeros((s.n_groups, 12), np.float64)
    out = rasterise(table, [], 12, 15.0, s)
    assert out.dtype == np.float32 and out.shape == (s.n_groups, 12)
    with pytest.raises(LabelError, match=r"label table must be \(17, 12\)"):
        rasterise(table[:, :5], [], 12, 15.0, s)
    with pytest.raises(LabelError, match="phase_right"):
        rasterise([LabelInterval("phase_right", 0, 1, "wiggle")], [], 12, 15.0, s)
    explicit = [LabelInterval("entity_occurrence", 0.0, 0.4, "0.5")]
    occ = rasterise(explicit, [], 12, 15.0, s)[s.group("entity_occurrence").index]
    assert (occ[:6] == 0.5).all() and (occ[6:] == 0).all()  # explicit values, no ramp
