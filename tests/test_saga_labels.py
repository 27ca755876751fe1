"""One SaGA tier resolver: ``import saga`` and ``generate --labels file.eaf`` read a file alike."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import soundfile as sf

from gesturegen.cli import main
from gesturegen.corpora.readers.lexicons import semantic_kinds
from gesturegen.corpora.readers.saga import import_saga
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import read_clip
from gesturegen.io.saga_tiers import resolve_tiers, tier_key
from gesturegen.io.timeline import load_timeline
from gesturegen.labels import load_schema, rasterise
from gesturegen.skeleton import UPPER_BODY, template_pose

FPS = 15.0
SECONDS = 8.0
HAND_GROUPS = [
    f"{stem}_{hand}"
    for hand in ("left", "right")
    for stem in ("phase", "phrase", "hand_shape", "wrist_distance", "extent", "practice")
]
# SaGA tier names in the spaced spelling (and one typo variant); values with the whitespace
# and spelling variants real files have, an unknown value, a hold shorter than a frame, and
# annotations added out of time order
TIERS = {
    "R.S.Form": [(500, 900, "Die"), (900, 1400, "Kirche"), (1400, 1800, "steht")],
    "R.G.Left Phase": [(4000, 4800, "stroke"), (1000, 1400, "prep")],
    "R.G.Right Phase": [
        (1000, 1402, "stroke "),
        (1402, 1422, "post.hold"),  # 20 ms between two frames of the stroke and the retraction
        (1422, 2000, "retr"),
        (2010, 2030, "post.hold"),  # 20 ms: holds no frame time, labels the free frame 30
        (5000, 5500, "unclear-thing"),  # not in the schema: dropped
    ],
    "R.G.Left Phrase": [(4000, 5000, "deictic-beat")],
    "R.G.Right Phrase": [(1000, 2000, "iconic\n")],
    "R.G.Left HandShapeShape": [(4000, 4800, "B_spread_loose")],
    "R.G.Right HandShape": [(1400, 2000, "C")],  # the short spelling of HandShapeShape
    "R.G.Left WristDistance": [(4000, 4800, "D-EK")],
    "R.G.Right WristDistance": [(1400, 2000, "d-ce")],
    "R.G.Left Extent": [(4000, 4800, "LARGE")],
    "R.G.Right Extent": [(1400, 2000, "MEDIUM")],
    "R.G.Left Practice": [(4000, 4800, "modelling-drawing")],
    "R.G.Right Practice": [(1400, 2000, "indexing"), (6000, 6500, "")],
}


def _write_recording(folder, stem: str) -> None:
    pympi = pytest.importorskip("pympi")
    eaf = pympi.Elan.Eaf()
    for tier, items in TIERS.items():
        eaf.add_tier(tier)
        for a, b, v in items:
            eaf.add_annotation(tier, a, b, v)
    eaf.to_file(str(folder / f"{stem}.eaf"))
    n = int(SECONDS * 25) + 1
    rng = np.random.default_rng(0)
    positions = template_pose()[None] + 0.01 * rng.standard_normal((n, UPPER_BODY.n_joints, 3))
    np.savez(
        folder / f"{stem}.motion.npz",
        positions=positions.astype(np.float32),
        fps=np.float32(25.0),
        joint_names=np.asarray(UPPER_BODY.names),
    )
    sf.write(folder / f"{stem}.wav", 0.05 * rng.standard_normal(int(SECONDS * 16000)), 16000)


def test_spaced_saga_tiers_resolve_in_both_readers():
    tiers = resolve_tiers(list(TIERS))
    assert set(tiers.labels) == set(HAND_GROUPS)
    assert tiers.labels["phase_left"] == "R.G.Left Phase"
    assert tiers.labels["hand_shape_right"] == "R.G.Right HandShape"
    assert tiers.words == "R.S.Form" and not tiers.semantic
    assert tier_key("R.G.Left Phase") == tier_key("R.G.Left.Phase") == "rgleftphase"
    typos = resolve_tiers(["R.S.Sematic Feature", "R.G.Left Sematic", "R.G.Right.Semantic"])
    assert typos.spoken_semantic == ("R.S.Sematic Feature",)
    assert typos.semantic == ("R.S.Sematic Feature", "R.G.Left Sematic", "R.G.Right.Semantic")


def test_labels_eaf_gives_the_import_saga_label_table(tmp_path, caplog):
    src = tmp_path / "saga"
    src.mkdir()
    _write_recording(src, "V1K1")
    out = tmp_path / "corpus"
    assert main(["import", "saga", str(src), str(out), "--no-progress"]) == 0
    clip = read_clip(out / "V1K1")
    schema = load_schema()
    n = len(clip.positions)
    assert clip.fps == FPS and n == int(SECONDS * FPS) + 1
    imported = rasterise(clip.labels, clip.words, n, FPS, schema, clip.annotated_groups)

    with caplog.at_level(logging.WARNING, logger="gesturegen.io.timeline"):
        timeline = load_timeline(src / "V1K1.eaf", schema)
    assert "unclear-thing" in caplog.text  # dropped, as import saga drops it, and said so
    assert list(timeline.groups) == [g for g in schema.names if g in HAND_GROUPS]
    steered = rasterise(timeline, clip.words, n, FPS, schema)

    rows = [schema.group(g).index for g in timeline.groups]
    np.testing.assert_array_equal(steered[rows], imported[rows])
    # every group the file has no tier for is not given (-1) in both: the timeline leaves it
    # free, and the imported clip records the groups it has tiers for (review L4; no semantic
    # tiers, so no entity, position or occurrence), so the two tables are the same
    assert clip.annotated_groups == timeline.groups
    others = [g.index for g in schema.groups if g.name not in HAND_GROUPS]
    assert (steered[others] == -1).all() and (imported[others] == -1).all()
    np.testing.assert_array_equal(steered, imported)

    # hand-computed rows (frame k at k / 15 s; [a, b) covers frames ceil(15 a) .. ceil(15 b) - 1)
    phase = steered[schema.group("phase_right").index]
    code = {v: schema.encode("phase_right", v) for v in ("stroke", "post.hold", "retr")}
    assert (phase[15:22] == code["stroke"]).all() and (phase[22:30] == code["retr"]).all()
    assert phase[30] == code["post.hold"] and (phase[31:] == 0).all()
    left = steered[schema.group("phase_left").index]
    assert (left[15:21] == schema.encode("phase_left", "prep")).all()
    assert (left[60:72] == code["stroke"]).all()
    shape = steered[schema.group("hand_shape_right").index]
    assert np.flatnonzero(shape).tolist() == list(range(21, 30))


def test_semantic_tiers_are_reported_not_read_as_labels(tmp_path, caplog):
    pympi = pytest.importorskip("pympi")
    eaf = pympi.Elan.Eaf()
    for tier in ("R.S.Semantic Feature", "R.G.Left Sematic", "R.G.Left Phase"):
        eaf.add_tier(tier)
    eaf.add_annotation("R.S.Semantic Feature", 0, 1000, "Kirche")  # a feature slot, not a label
    eaf.add_annotation("R.G.Left Sematic", 0, 1000, "RelPos")
    eaf.add_annotation("R.G.Left Phase", 0, 1000, "stroke")
    path = tmp_path / "rec.eaf"
    eaf.to_file(str(path))
    with caplog.at_level(logging.WARNING, logger="gesturegen.io.timeline"):
        timeline = load_timeline(path)
    assert timeline.groups == ("phase_left",)
    assert "R.S.Semantic Feature" in caplog.text and "R.G.Left Sematic" in caplog.text
    assert "gesturegen import saga" in caplog.text


def test_group_tiers_resolve_alike_in_both_readers(tmp_path):
    """A tier named after a group is a label tier for ``import saga`` and ``--labels`` alike
    (one resolver, review L3); an unknown value there is an error in both."""
    src = tmp_path / "saga"
    src.mkdir()
    _write_recording(src, "V2K2")
    pympi = pytest.importorskip("pympi")
    eaf = pympi.Elan.Eaf(str(src / "V2K2.eaf"))
    eaf.add_tier("spoken_entity")
    eaf.add_annotation("spoken_entity", 900, 1400, "church")  # an English gloss
    eaf.add_tier("Extent Left")  # a group title, beside the SaGA tier of the same group
    eaf.add_annotation("Extent Left", 6000, 6600, "SMALL")
    eaf.to_file(str(src / "V2K2.eaf"))
    schema = load_schema()
    tiers = resolve_tiers(eaf.get_tier_names(), schema)
    assert tiers.groups == {"spoken_entity": "spoken_entity", "Extent Left": "extent_left"}
    assert tiers.labels["extent_left"] == "R.G.Left Extent"
    out = tmp_path / "corpus"
    assert main(["import", "saga", str(src), str(out), "--no-progress"]) == 0
    clip = read_clip(out / "V2K2")
    n = len(clip.positions)
    imported = rasterise(clip.labels, clip.words, n, FPS, schema, clip.annotated_groups)
    timeline = load_timeline(src / "V2K2.eaf", schema)
    assert "spoken_entity" in timeline.groups and clip.annotated_groups == timeline.groups
    np.testing.assert_array_equal(rasterise(timeline, clip.words, n, FPS, schema), imported)
    entity = imported[schema.group("spoken_entity").index]
    assert (entity[14:21] == schema.encode("spoken_entity", "Kirche")).all()
    occurrence = imported[schema.group("entity_occurrence").index]
    assert (occurrence[14:21] == 1).all()  # derived from the group tier's entity
    extent = imported[schema.group("extent_left").index]
    assert (extent[60:72] == schema.encode("extent_left", "LARGE")).all()  # the SaGA tier
    assert (extent[90:99] == schema.encode("extent_left", "SMALL")).all()  # the group tier

    eaf.add_annotation("spoken_entity", 3000, 3500, "cathedral-ish")
    eaf.to_file(str(src / "V2K2.eaf"))
    with pytest.raises(UserError, match=r"V2K2.eaf: tier 'spoken_entity' interval 2: unknown"):
        load_timeline(src / "V2K2.eaf", schema)
    bad = tmp_path / "bad"
    assert main(["import", "saga", str(src), str(bad), "--no-progress"]) == 2
    assert not bad.exists()


def _semantic_recording(src, stem: str, semantic: dict[str, list[tuple[int, int, str]]]) -> None:
    _write_recording(src, stem)
    pympi = pytest.importorskip("pympi")
    eaf = pympi.Elan.Eaf(str(src / f"{stem}.eaf"))
    eaf.remove_tier("R.S.Form")
    words = [(500, 900, "Die"), (900, 1400, "Kirche"), (1400, 1800, "steht"), (1800, 2200, "links")]
    words += [(5000, 5400, "der"), (5400, 5900, "Turm"), (5900, 6400, "rechts")]
    eaf.add_tier("R.S.Form")
    for a, b, v in words:
        eaf.add_annotation("R.S.Form", a, b, v)
    for tier, items in semantic.items():
        eaf.add_tier(tier)
        for a, b, v in items:
            eaf.add_annotation(tier, a, b, v)
    eaf.to_file(str(src / f"{stem}.eaf"))


def test_semantic_feature_kinds_pick_the_lexicon(tmp_path):
    """H3: Entity -> entity lexicon only, RelPos -> position lexicon only, others neither."""
    assert semantic_kinds("Entity") == {"entities"} and semantic_kinds("Rel. Pos") == {"positions"}
    assert semantic_kinds("Relative Position") == {"positions"}
    assert semantic_kinds("Entity/RelPos") == {"entities", "positions"}
    assert semantic_kinds("Shape") == semantic_kinds("Size") == semantic_kinds("") == frozenset()
    src = tmp_path / "saga"
    src.mkdir()
    semantic = {
        "R.S.Semantic Feature": [(900, 1400, "Entity"), (5400, 5900, "RelPos")],
        "R.G.Right Semantic": [(1800, 2200, "Shape"), (5900, 6400, "Rel Pos")],
        "R.G.Left Semantic": [(900, 1400, "Entity")],  # no gesture entity group: no label
    }
    _semantic_recording(src, "V3K3", semantic)
    report = import_saga(src, tmp_path / "out", progress=False, window_s=0.3)
    clip = read_clip(tmp_path / "out" / "V3K3")
    schema = load_schema()
    n = len(clip.positions)
    frames = rasterise(clip.labels, clip.words, n, FPS, schema, clip.annotated_groups)
    row = {g.name: frames[g.index] for g in schema.groups}
    # the Entity interval finds Kirche and no position ("links" is in its window); the RelPos
    # interval finds rechts and no entity ("Turm" is in its window)
    assert set(np.unique(row["spoken_entity"])) == {0, schema.encode("spoken_entity", "Kirche")}
    assert set(np.unique(row["spoken_position"])) == {0, schema.encode("spoken_position", "rechts")}
    assert (row["spoken_entity"][81:89] == 0).all() and (row["spoken_position"][14:21] == 0).all()
    right = row["gesture_position_right"]  # Shape near "links": nothing; Rel Pos: rechts
    assert set(np.flatnonzero(right)) == set(range(89, 96))
    assert (row["gesture_position_left"] == 0).all()  # annotated (a tier), nothing derived
    kinds = clip.extra_meta["semantic_kinds"]
    assert {k: v["intervals"] for k, v in kinds.items()} == {
        "spoken_entity": 1,
        "spoken_position": 1,
        "gesture_position": 1,
    }
    assert all(v["classified"] == 1 for v in kinds.values())
    assert clip.extra_meta["semantic_other"] == {"Shape": 1, "Entity": 1}
    assert report.stats["semantic_other"] == 2 and report.stats["semantic_classified"] == 3
    summary = next(n for n in report.notes if "semantic features" in n)
    assert "spoken relative position 1 of 1 (100.0%)" in summary


def test_groups_without_a_tier_are_not_given_in_training(tmp_path):
    """L4: a recording without semantic tiers leaves the entity/position groups at -1."""
    src = tmp_path / "saga"
    src.mkdir()
    _semantic_recording(src, "V4K4", {"R.G.Right Semantic": [(5900, 6400, "RelPos")]})
    import_saga(src, tmp_path / "out", progress=False)
    clip = read_clip(tmp_path / "out" / "V4K4")
    schema = load_schema()
    frames = rasterise(
        clip.labels, clip.words, len(clip.positions), FPS, schema, clip.annotated_groups
    )
    for name in ("spoken_entity", "spoken_position", "gesture_position_left"):
        assert (frames[schema.group(name).index] == -1).all(), name
    assert (frames[schema.group("gesture_position_right").index] >= 0).all()
    assert (frames[schema.group("entity_occurrence").index] >= 0).all()  # from the right hand
    meta = json.loads((tmp_path / "out" / "V4K4" / "meta.json").read_text())
    assert "spoken_entity" not in meta["annotated_groups"]
    assert "gesture_position_right" in meta["annotated_groups"]


def test_prepare_stores_groups_without_a_tier_as_not_given(tmp_path):
    """L4 through training data: the prepared label windows hold -1 for those groups."""
    from gesturegen.config import load_config, packaged_config_path
    from gesturegen.data.prepare import prepare_dataset

    src = tmp_path / "saga"
    src.mkdir()
    _semantic_recording(src, "V5K5", {"R.G.Right Semantic": [(5900, 6400, "RelPos")]})
    import_saga(src, tmp_path / "corpus", progress=False)
    cfg = load_config(packaged_config_path("tiny"))
    prepare_dataset(tmp_path / "data", [("saga", tmp_path / "corpus")], cfg, progress=False)
    labels = np.load(tmp_path / "data" / "train" / "labels.npy")  # (N, G, T)
    schema = load_schema()
    assert len(labels) > 0
    row = {g.name: labels[:, g.index] for g in schema.groups}
    for name in ("spoken_entity", "spoken_position", "gesture_position_left"):
        assert (row[name] == -1).all(), name
    for name in (*HAND_GROUPS, "gesture_position_right", "entity_occurrence"):
        assert (row[name] >= 0).all(), name
