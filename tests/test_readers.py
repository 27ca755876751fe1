"""Corpus readers: SaGA ELAN, BVH, BEAT2/SMPL-X, corpus/generic folders, joint maps, lexicons."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from conftest import fixture_path
from gesturegen.cli import main
from gesturegen.corpora.readers import READERS, get_reader
from gesturegen.corpora.readers.beat2 import beat_speaker, load_smplx_motion
from gesturegen.corpora.readers.bvh_mocap import load_bvh_motion
from gesturegen.corpora.readers.common import draw_splits
from gesturegen.corpora.readers.folder import import_folder
from gesturegen.corpora.readers.joint_maps import (
    JointMap,
    choose_map,
    map_to_upper_body,
    shortest_arc,
)
from gesturegen.corpora.readers.lexicons import load_lexicon, vote
from gesturegen.corpora.readers.saga import import_saga, read_sentence_file, resolve_tiers
from gesturegen.corpora.readers.smplx_template import load_smplx_template, smplx_forward_kinematics
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import iter_corpus, read_clip, read_splits, read_words
from gesturegen.labels import load_schema, rasterise
from gesturegen.skeleton import UPPER_BODY, bone_lengths, template_pose

S = UPPER_BODY
FINGER_JOINTS = [
    j
    for j, n in enumerate(S.names)
    if any(f in n for f in ("thumb", "index", "middle", "ring", "pinky"))
]


# ----------------------------------------------------------------------------- lexicons


def test_lexicons_cover_all_classes_and_vote():
    schema = load_schema()
    for kind, vocab_group in (("entities", "spoken_entity"), ("positions", "spoken_position")):
        names = {c.name for c in schema.group(vocab_group).classes}
        for lang in ("de", "en"):
            assert load_lexicon(kind, lang).classes() == names  # 18 entity / 13 position groups
    de = load_lexicon("entities", "de")
    assert de.match("Die Dorfkirche , zwei Kirchtürme und die Wendeltreppe".split()) == [
        "Kirche",
        "Turm",
        "Treppe",
    ]
    assert load_lexicon("entities", "en").match("the town hall".split()) == ["Rathaus"]
    pos = load_lexicon("positions", "de")
    assert pos.match(["weg"]) == ["_none"]
    assert vote(["Kirche", "Turm", "Kirche"]) == "Kirche"
    assert vote(["Kirche", "Turm"]) is None  # tie
    assert vote(pos.match(["weg"])) is None  # "weg" maps to no class
    assert vote([]) is None


# ----------------------------------------------------------------------------- joint maps


def test_shortest_arc_closed_form():
    a = np.array([1.0, 0, 0])
    b = np.array([[0, 1.0, 0], [-1.0, 0, 0], [1.0, 0, 0]])
    r = shortest_arc(a, b)
    assert np.allclose(np.einsum("tij,j->ti", r, a), b, atol=1e-9)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r[2], np.eye(3))


def _identity_map() -> JointMap:
    return JointMap(name="self", joints={n: (n,) for n in S.names}, head="head_top")


def test_map_to_upper_body_undoes_rotation_scale_translation_and_z_up():
    tmpl = template_pose().astype(np.float64)
    t = np.linspace(0, 1, 5)
    # source: z up (x, y, z) -> (x, -z, y) is a proper rotation; then turned 90 deg about up
    zup = np.stack([tmpl[:, 0], -tmpl[:, 2], tmpl[:, 1]], axis=-1)
    turned = np.stack([-zup[:, 1], zup[:, 0], zup[:, 2]], axis=-1)  # 90 deg about +z (up)
    src = np.stack([100 * turned + [5.0, -3.0, 170.0 + 10 * k] for k in t])
    out, conf = map_to_upper_body(src, list(S.names), _identity_map())
    assert out.shape == (5, S.n_joints, 3) and conf.shape == (5, S.n_joints)
    assert np.allclose(out, tmpl[None], atol=1e-5)
    assert (conf == 1).all()


def test_map_fills_missing_joints_from_template_with_confidence_zero():
    tmpl = template_pose().astype(np.float64)
    keep = [n for n in S.names if "thumb" not in n and "index" not in n]
    jmap = JointMap(name="partial", joints={n: (n,) for n in keep}, head="head_top")
    src = np.repeat(tmpl[None, [S.index(n) for n in keep]], 3, axis=0)
    out, conf = map_to_upper_body(src, keep, jmap)
    missing = [S.index(n) for n in S.names if n not in keep]
    assert (conf[:, missing] == 0).all() and (np.delete(conf, missing, axis=1) == 1).all()
    assert np.allclose(out, tmpl[None], atol=1e-5)  # filled from the template hand


def test_choose_map_reports_missing_joints():
    with pytest.raises(UserError, match="no joint map fits"):
        choose_map(["Hips", "Spine", "Head"])


# ----------------------------------------------------------------------------- BVH


@pytest.mark.parametrize("name", ["cmu_01_01", "bandai_bye_normal_001"])
def test_bvh_fixtures_map_to_53_joints(name):
    path = fixture_path("bvh", f"{name}.bvh")
    from gesturegen.io.bvh import read_bvh

    src, src_fps, _, _ = read_bvh(path)
    pos, conf, fps, jmap = load_bvh_motion(path)
    assert jmap.name == name.split("_")[0]
    assert pos.shape == (int(np.floor((len(src) - 1) * 15 / src_fps + 1e-6)) + 1, 53, 3)
    assert fps == 15.0 and np.isfinite(pos).all()
    assert np.allclose(bone_lengths(pos)[:, 1:], S.bone_lengths[1:], atol=1e-5)
    assert np.abs(pos[:, S.index("neck")]).max() < 1e-6
    body = [S.index(n) for n in ("pelvis", "neck", "left_shoulder", "right_wrist")]
    assert (conf[:, body] == 1).all()
    if name.startswith("bandai"):
        assert (conf[:, FINGER_JOINTS] == 0).all()  # Bandai has no fingers
    else:
        assert conf[0, S.index("left_middle_1")] == 1  # CMU's finger segment
    # upright and facing +z: head above the pelvis, left shoulder at +x on average
    assert np.median(pos[:, S.index("head_top"), 1]) > np.median(pos[:, S.index("pelvis"), 1])
    assert np.median(pos[:, S.index("left_shoulder"), 0]) > 0


def test_bvh_import_roundtrip_through_our_bvh_export(tmp_path):
    from gesturegen.io.bvh import read_bvh, write_bvh

    pos, _, fps, _ = load_bvh_motion(fixture_path("bvh", "bandai_guide_normal_001.bvh"))
    out = write_bvh(tmp_path / "rt.bvh", pos, fps)
    back, back_fps, names, _ = read_bvh(out)
    back = back[:, [names.index(n) for n in S.names]]
    arm = S.bone_lengths[S.index("left_elbow")] + S.bone_lengths[S.index("left_wrist")]
    assert back_fps == pytest.approx(fps)
    assert np.abs(back - pos).max() < 0.01 * arm


def test_import_bvh_folder_with_side_files(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(fixture_path("bvh", "bandai_bye_normal_001.bvh"), src / "bye.bvh")
    shutil.copy(fixture_path("bvh", "bandai_respond_normal_001.bvh"), src / "respond.bvh")
    (src / "broken.bvh").write_text("HIERARCHY\nROOT x\n", "ascii")
    sf.write(src / "bye.wav", 0.1 * np.sin(np.arange(22050 * 3) / 20.0), 22050)
    (src / "bye.tsv").write_text("0.2\t0.6\tBye!\n0.7\t1.0\tthere\n", "utf-8")
    report = get_reader("bvh")(src, tmp_path / "out", progress=False)
    assert sorted(report.written) == ["bye", "respond"]
    assert [s[0] for s in report.skipped] == ["broken.bvh"]
    bye = read_clip(tmp_path / "out" / "bye")
    assert bye.sample_rate == 16000 and [w.word for w in bye.words] == ["bye", "there"]
    assert bye.extra_meta["audio"] == "bye.wav"
    respond = read_clip(tmp_path / "out" / "respond")
    assert not respond.audio.any()  # silence of the motion's duration
    assert len(respond.audio) == pytest.approx(len(respond.positions) / 15 * 16000, abs=1)
    assert respond.words == [] and respond.speaker == "src"
    assert set(read_splits(tmp_path / "out")) == {"bye", "respond"}


# ----------------------------------------------------------------------------- BEAT2 / SMPL-X


def test_smplx_fk_closed_forms():
    tpl = load_smplx_template()
    assert len(tpl.names) == 55
    zero = smplx_forward_kinematics(np.zeros((2, 165)))
    assert np.allclose(zero, tpl.rest[None])
    poses = np.zeros((1, 165))
    poses[0, 1] = np.pi / 2  # root: 90 deg about +y
    turned = smplx_forward_kinematics(poses, np.array([[0.0, 1.0, 0.0]]))
    rel = tpl.rest - tpl.rest[0]
    expect = np.stack([rel[:, 2], rel[:, 1], -rel[:, 0]], -1) + tpl.rest[0] + [0, 1.0, 0]
    assert np.allclose(turned[0], expect, atol=1e-9)


def _textgrid(words: list[tuple[float, float, str]], xmax: float) -> str:
    items = "".join(
        f"        intervals [{k + 1}]:\n            xmin = {s}\n            xmax = {e}\n"
        f'            text = "{w}"\n'
        for k, (s, e, w) in enumerate(words)
    )
    return (
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\nxmin = 0\n'
        f"xmax = {xmax}\ntiers? <exists>\nsize = 1\nitem []:\n    item [1]:\n"
        '        class = "IntervalTier"\n        name = "words"\n        xmin = 0\n'
        f"        xmax = {xmax}\n        intervals: size = {len(words)}\n{items}"
    )


def test_import_beat2_synthetic(tmp_path):
    rng = np.random.default_rng(0)
    n = 61  # 2 s at 30 fps
    poses = rng.normal(0, 0.15, (n, 165))
    poses[:, 16 * 3 + 2], poses[:, 17 * 3 + 2] = -1.2, 1.2  # arms down
    root = tmp_path / "beat2"
    for d in ("smplxflame_30", "wave16k", "textgrid"):
        (root / d).mkdir(parents=True)
    stem = "2_scott_0_1_1"
    np.savez(
        root / "smplxflame_30" / f"{stem}.npz",
        poses=poses,
        trans=np.zeros((n, 3)),
        betas=np.zeros(300),
        mocap_frame_rate=np.array(30.0),
    )
    sf.write(root / "wave16k" / f"{stem}.wav", 0.05 * rng.standard_normal(32000), 16000)
    (root / "textgrid" / f"{stem}.TextGrid").write_text(
        _textgrid([(0.0, 0.3, ""), (0.3, 0.8, "hello"), (0.8, 1.4, "world")], 2.0), "utf-8"
    )
    report = get_reader("beat")(root / "smplxflame_30", tmp_path / "out", progress=False)
    assert report.written == [stem]
    clip = read_clip(tmp_path / "out" / stem)
    assert clip.positions.shape == (31, 53, 3) and clip.fps == 15.0
    assert clip.speaker == "scott" == beat_speaker(stem)
    assert [w.word for w in clip.words] == ["hello", "world"]
    tips = [
        S.index(f"{s}_{f}_4")
        for s in ("left", "right")
        for f in ("thumb", "index", "middle", "ring", "pinky")
    ]
    assert (clip.confidence[:, tips] == 0).all()
    assert (
        np.delete(
            clip.confidence,
            tips + [S.index("head_top"), S.index("left_hand_wrist"), S.index("right_hand_wrist")],
            axis=1,
        )
        == 1
    ).all()
    # arms hang below the shoulders
    assert (
        clip.positions[:, S.index("left_wrist"), 1] < clip.positions[:, S.index("left_shoulder"), 1]
    ).all()


def test_smplx_bad_file(tmp_path):
    np.savez(tmp_path / "x.npz", trans=np.zeros((3, 3)))
    with pytest.raises(UserError, match="no 'poses'"):
        load_smplx_motion(tmp_path / "x.npz")


# ----------------------------------------------------------------------------- SaGA

FPS_TRACK = 25.0
DURATION = 10.0
WORDS_DE = [
    (500, 900, "Die"),
    (900, 1400, "Kirche"),
    (1400, 1800, "steht"),
    (1800, 2200, "links"),
    (3200, 3600, "Kirche"),
    (3600, 3900, "und"),
    (4100, 4400, "Turm"),
    (4600, 5000, "daneben"),
    (6200, 6600, "Treppe"),
    (7100, 7500, "Fenster"),
    (7600, 7900, "weg"),
    (8600, 8900, "Fenster"),
]
TIERS = {
    "R.S.Form": WORDS_DE,
    "R.S.Form.en": [
        (500, 2200, "The church is on the left"),
        (3200, 5000, "church and tower next to it"),
    ],
    "R.S.Sematic Feature": [
        (1000, 1500, "Entity"),
        (4000, 4500, "Entity"),
        (7000, 7500, "Entity"),
    ],  # typo variant, as in SaGA
    "R.G.Right Semantic": [(1900, 2400, "Shape")],
    "R.G.Left Sematic": [(4600, 5000, "RelPos")],
    "R.G.Right.Phase": [
        (1000, 1400, "prep"),
        (1400, 2000, "stroke "),
        (2000, 2600, "retr"),
        (5000, 5500, "unclear-thing"),
    ],
    "R.G.Left Phase": [(4000, 4800, "stroke")],
    "R.G.Left.Phrase": [(4000, 5000, "deictic-beat")],
    "R.G.Right.HandShapeShape": [(1400, 2000, "B_spread_loose")],
    "R.G.Right.WristDistance": [(1400, 2000, "D-EK")],
    "R.G.Right.Extent": [(1400, 2000, "MEDIUM")],
    "R.G.Right.Practice": [(1400, 2000, "modelling-drawing")],
}


def _write_saga(src: Path, stem: str, rng: np.random.Generator) -> None:
    import pympi

    eaf = pympi.Elan.Eaf()
    for tier, items in TIERS.items():
        eaf.add_tier(tier)
        for a, b, v in items:
            eaf.add_annotation(tier, a, b, v)
    eaf.to_file(str(src / f"{stem}.eaf"))
    n = int(DURATION * FPS_TRACK) + 1
    pos = template_pose()[None] + 0.01 * rng.standard_normal((n, 53, 3)).astype(np.float32)
    np.savez(
        src / f"{stem}.motion.npz",
        positions=pos,
        fps=np.float32(FPS_TRACK),
        joint_names=np.asarray(S.names),
        confidence=np.ones((n, 53), np.float32),
    )
    sf.write(src / f"{stem}.wav", 0.05 * rng.standard_normal(int(DURATION * 44100)), 44100)


def _frames(a: int, b: int, value: float, n: int = 151) -> np.ndarray:
    row = np.zeros(n, np.float32)
    row[a:b] = value
    return row


def test_saga_tier_resolution_accepts_variants():
    tiers = resolve_tiers(list(TIERS))
    assert tiers.labels["phase_left"] == "R.G.Left Phase"
    assert tiers.labels["hand_shape_right"] == "R.G.Right.HandShapeShape"
    assert tiers.words == "R.S.Form" and tiers.english == "R.S.Form.en"
    assert tiers.spoken_semantic == ("R.S.Sematic Feature",)
    assert tiers.gesture_semantic == {
        "left": ("R.G.Left Sematic",),
        "right": ("R.G.Right Semantic",),
    }


def test_saga_import_gives_hand_computed_frame_labels(tmp_path):
    src = tmp_path / "saga"
    src.mkdir()
    rng = np.random.default_rng(1)
    for stem in ("V1K1", "V2K2", "V3K3"):
        _write_saga(src, stem, rng)
    out = tmp_path / "out"
    report = import_saga(src, out, progress=False, split_seed=3)
    assert sorted(report.written) == ["V1K1", "V2K2", "V3K3"]
    # per recording: 3 spoken Entity intervals, looked up in the entity lexicon only (Kirche;
    # Kirche/Turm and Treppe/Fenster are ties), 1 gesture RelPos (daneben) and 1 gesture Shape,
    # which gives no label (review H3) -> 2 of 4 classified, 1 other feature
    assert report.stats["semantic_intervals"] == 12 and report.stats["semantic_classified"] == 6
    assert report.stats["semantic_ties"] == 6 and report.stats["semantic_other"] == 3
    assert report.stats["spoken_entity_intervals"] == 9
    assert report.stats["spoken_entity_classified"] == 3
    assert report.stats["spoken_position_intervals"] == 0
    assert report.stats["gesture_position_intervals"] == 3
    assert report.stats["gesture_position_classified"] == 3
    assert report.stats["unknown_values"] == 3
    summary = next(n for n in report.notes if "semantic features" in n)
    assert "6 of 12 (50.0%" in summary and "spoken entity 3 of 9 (33.3%)" in summary
    assert "gesture relative position 3 of 3 (100.0%)" in summary and "'Shape' x3" in summary
    assert any("unclear-thing" in n for n in report.notes)
    assert sorted(read_splits(out).values()) == ["test", "train", "val"]

    clip = read_clip(out / "V1K1")  # validates
    assert clip.positions.shape == (151, 53, 3) and clip.fps == 15.0
    kinds = clip.extra_meta["semantic_kinds"]
    assert kinds["spoken_entity"] == {"intervals": 3, "classified": 1, "ties": 2}
    assert kinds["gesture_position"] == {"intervals": 1, "classified": 1, "ties": 0}
    assert clip.extra_meta["semantic_other"] == {"Shape": 1}
    assert clip.language == "en" and clip.extra_meta["transcripts"] == ["de", "en"]
    assert [w.word for w in clip.words][:3] == ["the", "church", "is"]
    german = read_words(out / "V1K1" / "words.de.tsv")
    assert [w.word for w in german][:4] == ["die", "kirche", "steht", "links"]
    assert german[1].start == pytest.approx(0.9) and german[1].end == pytest.approx(1.4)

    schema = load_schema()
    frames = rasterise(clip.labels, clip.words, 151, 15.0, schema, clip.annotated_groups)
    g = {name: frames[schema.group(name).index] for name in schema.names}
    # frame k sits at k/15 s; an interval [a, b) covers frames ceil(15 a) .. ceil(15 b) - 1
    expect_phase_r = _frames(15, 21, 1) + _frames(21, 30, 2) + _frames(30, 39, 3)
    np.testing.assert_array_equal(g["phase_right"], expect_phase_r)
    np.testing.assert_array_equal(g["phase_left"], _frames(60, 72, 2))
    np.testing.assert_array_equal(g["phrase_left"], _frames(60, 75, 3))  # deictic-beat
    np.testing.assert_array_equal(g["hand_shape_right"], _frames(21, 30, 2))  # B_loose_spread
    np.testing.assert_array_equal(g["wrist_distance_right"], _frames(21, 30, 2))  # D-EK
    np.testing.assert_array_equal(g["extent_right"], _frames(21, 30, 3))  # MEDIUM
    np.testing.assert_array_equal(g["practice_right"], _frames(21, 30, 4))  # shaping-modelling
    np.testing.assert_array_equal(g["spoken_entity"], _frames(15, 23, 5))  # Kirche; 2nd: tie
    # Entity intervals never go to the position lexicon, and the right hand's Shape interval
    # gives no position ("links" is near it): both groups are annotated and hold nothing
    np.testing.assert_array_equal(g["spoken_position"], _frames(0, 0, 0))
    np.testing.assert_array_equal(g["gesture_position_right"], _frames(0, 0, 0))
    np.testing.assert_array_equal(g["gesture_position_left"], _frames(69, 75, 7))  # daneben
    # groups the recording has no tier for are not given (-1), not "nothing" (review L4)
    missing = ("phrase_right", "hand_shape_left", "wrist_distance_left", "extent_left")
    not_listed = set(schema.names) - set(clip.annotated_groups)
    assert not_listed == set(missing) | {"practice_left", "entity_occurrence"}  # ramp: derived
    for name in (*missing, "practice_left"):
        assert (g[name] == -1).all()
    occ = g["entity_occurrence"]
    assert (occ[15:23] == 1).all() and occ[0] == pytest.approx(0.5)  # 2 s rise before 1.0 s
    assert occ[90] == pytest.approx(0.5) and occ[120] == 0  # 2 s fall after 5.0 s

    # re-import with another seed: the existing splits.json is kept
    before = read_splits(out)
    import_saga(src, out, progress=False, split_seed=99)
    assert read_splits(out) == before


def test_saga_sentence_file_and_german_transcript(tmp_path):
    src = tmp_path / "saga"
    src.mkdir()
    _write_saga(src, "V5K1", np.random.default_rng(2))
    import pympi

    eaf = pympi.Elan.Eaf(str(src / "V5K1.eaf"))
    eaf.remove_tier("R.S.Form.en")
    eaf.to_file(str(src / "V5K1.eaf"))
    (src / "english").mkdir()
    (src / "english" / "V5K1.eaf.txt_converted.txt").write_text(
        "RS;500;2200;The church stands left\nRS;3200;5000;church and tower\n", "utf-8"
    )
    report = import_saga(src, tmp_path / "out", progress=False)
    clip = read_clip(tmp_path / "out" / "V5K1")
    assert report.written == ["V5K1"] and clip.language == "en"
    assert [w.word for w in clip.words] == [
        "the",
        "church",
        "stands",
        "left",
        "church",
        "and",
        "tower",
    ]
    assert clip.words[0].start == pytest.approx(0.5) and clip.words[3].end == pytest.approx(2.2)
    widths = [w.end - w.start for w in clip.words[:4]]
    assert widths[1] / widths[0] == pytest.approx(2.0, rel=0.01)  # letter count 6:3
    rows = read_sentence_file(src / "english" / "V5K1.eaf.txt_converted.txt", 10.0, "auto")
    assert rows[0] == (0.5, 2.2, "The church stands left")
    # German only
    report = import_saga(src, tmp_path / "de", progress=False, transcript="de")
    de = read_clip(tmp_path / "de" / "V5K1")
    assert de.language == "de" and de.words[1].word == "kirche"


def test_saga_translator_hook(tmp_path):
    src = tmp_path / "saga"
    src.mkdir()
    _write_saga(src, "V6K1", np.random.default_rng(3))
    import pympi

    eaf = pympi.Elan.Eaf(str(src / "V6K1.eaf"))
    eaf.remove_tier("R.S.Form.en")
    eaf.to_file(str(src / "V6K1.eaf"))
    seen = []

    def translate(sentence: str) -> str:
        seen.append(sentence)
        return "word " * len(sentence.split())

    import_saga(src, tmp_path / "out", progress=False, translator=translate)
    clip = read_clip(tmp_path / "out" / "V6K1")
    assert seen[0] == "Die Kirche steht links"  # split at the 1 s pause after "links"
    assert clip.language == "en" and {w.word for w in clip.words} == {"word"}
    assert len(clip.words) == len(WORDS_DE)


def test_saga_missing_keypoints_is_reported(tmp_path):
    src = tmp_path / "saga"
    src.mkdir()
    _write_saga(src, "V7K1", np.random.default_rng(4))
    (src / "V7K1.motion.npz").unlink()
    with pytest.raises(UserError, match="no clip imported .*V7K1.motion.npz"):
        from types import SimpleNamespace

        from gesturegen.commands.import_data import run

        run(
            SimpleNamespace(
                source="saga",
                src=str(src),
                out=str(tmp_path / "o"),
                fps_out=15.0,
                speaker=None,
                split_seed=0,
                no_progress=True,
                corpus_name=None,
                tracking_fps=None,
                transcript="auto",
                window_s=1.0,
                sentence_units="auto",
            )
        )


# ----------------------------------------------------------------------------- folders + CLI


def test_folder_revalidates_corpus_and_keeps_splits(tmp_path):
    src = tmp_path / "saga"
    src.mkdir()
    rng = np.random.default_rng(5)
    for stem in ("A1", "A2", "A3"):
        _write_saga(src, stem, rng)
    import_saga(src, tmp_path / "c1", progress=False)
    bad = tmp_path / "c1" / "A2" / "motion.npz"
    bad.write_bytes(b"not a zip")
    report = import_folder(tmp_path / "c1", tmp_path / "c2", progress=False)
    assert sorted(report.written) == ["A1", "A3"] and report.skipped[0][0] == "A2"
    s1, s2 = read_splits(tmp_path / "c1"), read_splits(tmp_path / "c2")
    assert s2 == {k: s1[k] for k in ("A1", "A3")}
    a, b = read_clip(tmp_path / "c1" / "A1"), read_clip(tmp_path / "c2" / "A1")
    assert np.allclose(a.positions, b.positions) and a.labels == b.labels
    assert (tmp_path / "c2" / "A1" / "words.de.tsv").is_file()


def test_folder_generic_flat_layout(tmp_path):
    src = tmp_path / "raw"
    src.mkdir()
    n = 46  # 3 s at 15 fps
    np.savez(src / "talk.npz", positions=np.repeat(template_pose()[None], n, 0), fps=np.float32(15))
    sf.write(src / "talk.wav", np.zeros(48000, np.float32), 16000)
    (src / "talk.vtt").write_text("WEBVTT\n\n00:00:00.500 --> 00:00:01.500\nhello world\n", "utf-8")
    (src / "talk.labels.tsv").write_text("phase_right\t0.5\t1.0\tstroke\n", "utf-8")
    shutil.copy(fixture_path("bvh", "bandai_bye_normal_001.bvh"), src / "wave.bvh")
    report = import_folder(src, tmp_path / "out", progress=False)
    assert sorted(report.written) == ["talk", "wave"]
    talk = read_clip(tmp_path / "out" / "talk")
    assert [w.word for w in talk.words] == ["hello", "world"] and talk.annotated
    assert talk.labels[0].value == "stroke"
    assert not read_clip(tmp_path / "out" / "wave").annotated


def test_import_cli(tmp_path, capsys):
    out = tmp_path / "corpus"
    rc = main(
        [
            "import",
            "bvh",
            str(fixture_path("bvh", "cmu_01_01.bvh")),
            str(out),
            "--no-progress",
            "--speaker",
            "cmu01",
            "--fps-out",
            "30",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0 and "written 1 clip(s)" in text and "1 valid clip(s)" in text
    errors: list[str] = []
    clips = list(iter_corpus(out, errors))
    assert not errors and clips[0][1].speaker == "cmu01" and clips[0][1].fps == 30.0
    meta = json.loads((out / "cmu_01_01" / "meta.json").read_text())
    assert meta["joint_map"] == "cmu" and meta["audio"] == "silence"
    rc = main(["import", "saga", str(tmp_path / "missing"), str(out)])
    assert rc == 2 and "missing: not found" in capsys.readouterr().err
    assert set(READERS) == {"saga", "bvh", "beat", "folder"}


def test_draw_splits_ratio_and_determinism():
    recs = [f"V{k}" for k in range(25)]
    s = draw_splits(recs, seed=7)
    counts = {v: list(s.values()).count(v) for v in ("train", "val", "test")}
    assert counts == {"train": 21, "val": 2, "test": 2}  # the paper's 21/2/2
    assert draw_splits(list(reversed(recs)), seed=7) == s
    assert set(draw_splits(["a", "b"]).values()) == {"train"}


def test_saga_audio_from_video(tmp_path):
    import subprocess

    import imageio_ffmpeg

    src = tmp_path / "saga"
    src.mkdir()
    _write_saga(src, "V8K1", np.random.default_rng(6))
    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-nostdin",
        "-v",
        "error",
        "-i",
        str(src / "V8K1.wav"),
        "-c:a",
        "aac",
        str(src / "V8K1.mov.mp4"),
    ]
    subprocess.run(cmd, check=True)
    (src / "V8K1.wav").unlink()
    report = import_saga(src, tmp_path / "out", progress=False)
    clip = read_clip(tmp_path / "out" / "V8K1")
    assert report.written == ["V8K1"] and clip.extra_meta["audio"] == "V8K1.mov.mp4"
    assert clip.duration == pytest.approx(DURATION, abs=0.1) and np.abs(clip.audio).max() > 0.01
