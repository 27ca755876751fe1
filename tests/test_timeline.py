"""Label timelines: semantics of intervals / words / defaults, errors, ELAN, explain table."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from conftest import fixture_path
from gesturegen.errors import UserError
from gesturegen.io.timeline import explain_table, load_timeline
from gesturegen.labels import load_schema, occurrence_ramp, rasterise
from gesturegen.records import WordTiming

FPS = 15.0
T = 60  # 4 s
WORDS = [
    WordTiming(0.5, 0.9, "the"),
    WordTiming(1.0, 1.4, "Church,"),
    WordTiming(1.4, 1.8, "and"),
    WordTiming(2.0, 2.3, "town"),
    WordTiming(2.3, 2.7, "hall"),
    WordTiming(3.0, 3.4, "church"),
]


@pytest.fixture
def schema():
    return load_schema()


def _write(tmp_path, data, name="timeline.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data) if name.endswith(".json") else yaml.safe_dump(data), "utf-8")
    return p


def _frames(k0, k1):
    return slice(k0, k1)


def test_intervals_words_defaults(tmp_path, schema):
    data = {
        "defaults": {"phrase_right": "iconic"},
        "intervals": [
            {"start": 1.0, "end": 2.0, "labels": {"phase_right": "stroke"}},
            {"start": 1.6, "end": 2.0, "labels": {"phase_right": "retr"}},  # later wins
        ],
        "words": [{"word": "church", "occurrence": 2, "labels": {"hand_shape_right": "C"}}],
    }
    tl = load_timeline(_write(tmp_path, data), schema)
    assert set(tl.groups) == {"phrase_right", "phase_right", "hand_shape_right"}
    f = rasterise(tl, WORDS, T, FPS, schema)
    assert f.shape == (schema.n_groups, T) and f.dtype == np.float32
    row = lambda g: f[schema.group(g).index]  # noqa: E731
    assert (row("phrase_right") == schema.encode("phrase_right", "iconic")).all()
    phase = row("phase_right")
    assert (phase[:15] == 0).all() and (phase[30:] == 0).all()  # annotated: 0 outside
    assert (phase[15:24] == schema.encode("phase_right", "stroke")).all()  # 1.0 <= t < 1.6
    assert (phase[24:30] == schema.encode("phase_right", "retr")).all()
    shape = row("hand_shape_right")
    c = schema.encode("hand_shape_right", "C")
    assert (shape[45:51] == c).all() and (np.delete(shape, range(45, 51)) == 0).all()
    for g in ("phase_left", "practice_right", "spoken_entity", "entity_occurrence"):
        assert (row(g) == -1).all(), g  # never mentioned -> unannotated


def test_word_entries_phrase_pads_and_short_words(tmp_path, schema):
    data = {
        "words": [
            {"word": "town hall", "labels": {"extent_right": "LARGE"}},
            {"word": "the", "pad_before": 0.2, "pad_after": 0.1, "labels": {"phase_left": "prep"}},
            {"word": "blip", "labels": {"phase_right": "stroke"}},
        ]
    }
    words = [*WORDS, WordTiming(3.51, 3.53, "blip")]  # shorter than a frame
    f = rasterise(load_timeline(_write(tmp_path, data), schema), words, T, FPS, schema)
    ext = f[schema.group("extent_right").index]
    assert np.flatnonzero(ext > 0).tolist() == list(range(30, 41))  # [2.0, 2.7)
    prep = f[schema.group("phase_left").index]
    assert np.flatnonzero(prep > 0).tolist() == list(range(5, 15))  # [0.3, 1.0)
    assert np.flatnonzero(f[schema.group("phase_right").index] > 0).tolist() == [53]


def test_occurrence_ramp_derived_explicit_and_unannotated(tmp_path, schema):
    occ = schema.group("entity_occurrence").index
    data = {"words": [{"word": "church", "labels": {"spoken_entity": "church"}}]}
    f = rasterise(load_timeline(_write(tmp_path, data), schema), WORDS, T, FPS, schema)
    expected = occurrence_ramp([(15 / FPS, 21 / FPS)], T, FPS, schema.rise_s, schema.fall_s)
    np.testing.assert_allclose(f[occ], expected)
    assert f[occ].max() == 1.0 and f[occ, 0] > 0  # rises before the word
    assert (
        f[schema.group("spoken_entity").index, 15:21] == schema.encode("spoken_entity", "Kirche")
    ).all()
    explicit = {
        "intervals": [
            {"start": 0, "end": 1, "labels": {"spoken_entity": "church", "entity_occurrence": 0.3}}
        ]
    }
    f = rasterise(
        load_timeline(_write(tmp_path, explicit, "e.json"), schema), WORDS, T, FPS, schema
    )
    assert np.allclose(f[occ, :15], 0.3) and (f[occ, 15:] == 0).all()
    empty_source = {"defaults": {"spoken_position": "none"}}
    f = rasterise(
        load_timeline(_write(tmp_path, empty_source, "s.json"), schema), WORDS, T, FPS, schema
    )
    assert (f[occ] == 0).all()  # sources annotated but empty -> 0
    none = {"defaults": {"phase_right": "stroke"}}
    f = rasterise(load_timeline(_write(tmp_path, none, "n.json"), schema), WORDS, T, FPS, schema)
    assert (f[occ] == -1).all()  # no source group annotated -> unannotated


def test_yaml_with_glosses_and_titles(tmp_path, schema):
    data = {
        "intervals": [
            {
                "start": 0.0,
                "end": 1.0,
                "labels": {
                    "Gesture Phase (right)": "preparation",
                    "practice_right": "pointing",
                    "hand_shape_left": "index finger extended",
                },
            }
        ]
    }
    f = rasterise(load_timeline(_write(tmp_path, data, "t.yaml"), schema), [], T, FPS, schema)
    assert f[schema.group("phase_right").index, 0] == schema.encode("phase_right", "prep")
    assert f[schema.group("practice_right").index, 0] == schema.encode("practice_right", "indexing")
    assert f[schema.group("hand_shape_left").index, 0] == schema.encode("hand_shape_left", "G")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"intervals": [{}, {}, {"start": 0, "end": 1, "labels": {"phase_right": "strok"}}]},
            "timeline.json: intervals[2].labels.phase_right: unknown value 'strok' "
            "(known: prep, stroke, retr, post.hold, pre.hold)",
        ),
        (
            {"defaults": {"phase_middle": "stroke"}},
            "timeline.json: defaults.phase_middle: unknown label group 'phase_middle'",
        ),
        (
            {"intervals": [{"start": 2, "end": 1, "labels": {}}]},
            "timeline.json: intervals[0]: needs 0 <= start < end",
        ),
        (
            {"intervals": [{"start": "a", "end": 1, "labels": {}}]},
            "timeline.json: intervals[0].start: must be a number",
        ),
        (
            {"words": [{"word": "x", "occurrence": 0, "labels": {}}]},
            "timeline.json: words[0].occurrence: must be an integer >= 1",
        ),
        ({"word": []}, "timeline.json: unknown key 'word'"),
        (
            {"intervals": [{"start": 0, "end": 1, "labels": {"extent_left": "HUGE"}}]},
            "intervals[0].labels.extent_left: unknown value 'HUGE'",
        ),
        ([1, 2], "timeline.json: a timeline must be a mapping"),
    ],
)
def test_validation_errors_name_the_entry(tmp_path, monkeypatch, data, message):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, data)
    if isinstance(data, dict) and "intervals" in data and not data["intervals"][0]:
        data["intervals"][0] = data["intervals"][1] = {"start": 0, "end": 1, "labels": {}}
        _write(tmp_path, data)
    with pytest.raises(UserError) as exc:
        load_timeline("timeline.json")
    assert message in str(exc.value)


def test_malformed_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "timeline.json").write_text('{"intervals": [\n  {"start": 1,}\n]}')
    with pytest.raises(UserError, match=r"^timeline.json: not valid JSON \(line 2"):
        load_timeline("timeline.json")
    (tmp_path / "t.yaml").write_text("intervals: [\n  - a: : b\n")
    with pytest.raises(UserError, match=r"^t.yaml: not valid YAML"):
        load_timeline("t.yaml")
    with pytest.raises(UserError, match="missing.json: file not found"):
        load_timeline("missing.json")


def test_word_not_in_transcript(tmp_path, monkeypatch, schema):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, {"words": [{"word": "tower", "labels": {"phase_right": "stroke"}}]})
    tl = load_timeline("timeline.json")
    with pytest.raises(UserError, match=r"timeline.json: words\[0\]: word 'tower' .*not found"):
        rasterise(tl, WORDS, T, FPS, schema)
    _write(tmp_path, {"words": [{"word": "church", "occurrence": 3, "labels": {}}]})
    with pytest.raises(UserError, match="occurs 2 time"):
        rasterise(load_timeline("timeline.json"), WORDS, T, FPS, schema)


def test_elan_fixture_without_saga_tiers(schema):
    tl = load_timeline(fixture_path("elan", "test_male.mp4.eaf"), schema)
    assert tl.groups == ()
    assert (rasterise(tl, [], 30, FPS, schema) == -1).all()


def test_elan_with_saga_tiers(tmp_path, schema):
    pympi = pytest.importorskip("pympi")
    eaf = pympi.Elan.Eaf()
    for tier in ("R.G.Right.Phase", "R.G.Left.Practice", "R.S.Sematic Feature", "Notes"):
        eaf.add_tier(tier)
    eaf.add_annotation("R.G.Right.Phase", 1000, 2000, "stroke ")
    eaf.add_annotation("R.G.Right.Phase", 2000, 2400, "unclear")  # unknown -> none
    eaf.add_annotation("R.G.Left.Practice", 0, 500, "indexing")
    eaf.add_annotation("R.S.Sematic Feature", 0, 3000, "Shape")  # no entity name: ignored
    eaf.add_annotation("Notes", 0, 3000, "anything")
    path = tmp_path / "saga.eaf"
    pympi.Elan.to_eaf(str(path), eaf)
    tl = load_timeline(path, schema)
    assert set(tl.groups) == {"phase_right", "practice_left"}
    f = rasterise(tl, [], T, FPS, schema)
    phase = f[schema.group("phase_right").index]
    assert np.flatnonzero(phase == schema.encode("phase_right", "stroke")).tolist() == list(
        range(15, 30)
    )
    assert (phase[30:] == 0).all()
    practice = f[schema.group("practice_left").index]
    assert (practice[:8] == schema.encode("practice_left", "indexing")).all()
    assert (f[schema.group("spoken_entity").index] == -1).all()


def test_explain_table(tmp_path, schema):
    data = {
        "intervals": [{"start": 1.0, "end": 2.0, "labels": {"phase_right": "stroke"}}],
        "words": [{"word": "church", "labels": {"spoken_entity": "church"}}],
    }
    f = rasterise(load_timeline(_write(tmp_path, data), schema), WORDS, T, FPS, schema)
    table = explain_table(f, FPS, schema, WORDS)
    lines = table.splitlines()
    assert lines[0].startswith("annotated groups: spoken_entity, entity_occurrence, phase_right")
    stroke_rows = [ln for ln in lines if "phase_right=stroke" in ln]
    assert stroke_rows and stroke_rows[0].split()[0] == "15"
    assert any("Church," in ln and "spoken_entity=Kirche" in ln for ln in lines)
    assert len(lines) < T + 2  # rows only on change
    full = explain_table(f, FPS, schema, WORDS, every_frame=True).splitlines()
    assert len(full) == T + 2
