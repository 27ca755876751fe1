"""One SaGA tier resolver: ``import saga`` and ``generate --labels file.eaf`` read a file alike."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import soundfile as sf

from gesturegen.cli import main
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
    imported = rasterise(clip.labels, clip.words, n, FPS, schema)

    with caplog.at_level(logging.WARNING, logger="gesturegen.io.timeline"):
        timeline = load_timeline(src / "V1K1.eaf", schema)
    assert "unclear-thing" in caplog.text  # dropped, as import saga drops it, and said so
    assert list(timeline.groups) == [g for g in schema.names if g in HAND_GROUPS]
    steered = rasterise(timeline, clip.words, n, FPS, schema)

    rows = [schema.group(g).index for g in timeline.groups]
    np.testing.assert_array_equal(steered[rows], imported[rows])
    # every group the file has no tier for: the timeline leaves it free (-1); an imported clip
    # is annotated as a whole (0 = nothing; no semantic tiers, so no entity or occurrence)
    others = [g.index for g in schema.groups if g.name not in HAND_GROUPS]
    assert (steered[others] == -1).all() and (imported[others] == 0).all()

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
