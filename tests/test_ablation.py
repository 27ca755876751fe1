"""``gesturegen ablate`` with a tiny budget: four variants, shared stages, CSV + Markdown."""

from __future__ import annotations

import contextlib
import csv
import io
import math

import pytest

from gesturegen.checkpoint import RunDir
from gesturegen.cli import main
from gesturegen.config import packaged_config_path
from gesturegen.errors import UserError
from gesturegen.experiments.ablation import SHARED_DIR, VARIANTS, run_ablation
from gesturegen.runtime import file_sha1

STAGES = ("codec", "apn", "embedder", "generator")
TINY = packaged_config_path("tiny")


def _budget() -> list[str]:
    out = []
    for st in STAGES:
        out += [
            "--set",
            f"train.{st}.epochs=1",
            "--set",
            f"train.{st}.steps_per_epoch=1",
            "--set",
            f"train.{st}.batch_size=8",
        ]
    return out


@pytest.fixture(scope="module")
def corpus_and_data(tmp_path_factory):
    from gesturegen.config import load_config
    from gesturegen.corpora.synthetic import synthesize_corpora
    from gesturegen.data.prepare import prepare_dataset

    root = tmp_path_factory.mktemp("ablation")
    synthesize_corpora(
        root / "corpus",
        annotated_clips=4,
        unannotated_clips=4,
        speakers=2,
        seconds=8.0,
        seed=0,
        progress=False,
    )
    cfg = load_config(TINY)
    prepare_dataset(
        root / "data",
        [("saga", root / "corpus" / "saga"), ("bige", root / "corpus" / "bige")],
        cfg,
        progress=False,
    )
    return root / "corpus", root / "data"


@pytest.fixture(scope="module")
def ablated(corpus_and_data, tmp_path_factory):
    _, data = corpus_and_data
    out = tmp_path_factory.mktemp("ablate") / "abl"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            [
                "ablate",
                "--data",
                str(data),
                "--out",
                str(out),
                "--config",
                str(TINY),
                "--max-clips",
                "1",
                *_budget(),
            ]
        )
    assert rc == 0
    return out, buf.getvalue()


def test_csv_has_four_rows_per_corpus(ablated):
    out, _ = ablated
    with open(out / "ablation.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for corpus in ("saga", "bige"):
        mine = [r for r in rows if r["corpus"] == corpus]
        assert [r["variant"] for r in mine] == list(VARIANTS)
        for r in mine:
            for key in ("fgd", "fgd_ci_lo", "diversity_mean", "maje", "bc_emage", "join_velocity"):
                assert math.isfinite(float(r[key]))
            if corpus == "saga":
                assert 0.0 <= float(r["control_accuracy"]) <= 1.0
                assert 0.0 <= float(r["counterfactual_accuracy"]) <= 1.0
                assert 0.0 <= float(r["control_ceiling_accuracy"]) <= 1.0
            else:
                assert r["control_accuracy"] == ""


def test_markdown_table_rows(ablated):
    out, printed = ablated
    md = (out / "ablation.md").read_text()
    head, _, counterfactual = md.partition("## Counterfactual control, saga")
    lines = [ln for ln in head.splitlines() if ln.startswith("|")]
    assert [ln.split("|")[1].strip() for ln in lines[2:]] == [
        "GT",
        "full",
        "w/o features",
        "w/o aPN",
        "w/o both",
    ]
    assert "saga FGD" in lines[0] and "bige Control acc." in lines[0]
    assert "w/o aPN" in md and "saga Rest rev." in lines[0] and "rest rev." in md
    assert "| GT |" in printed
    assert "saga Counterf. acc." in lines[0]
    cf = [ln for ln in counterfactual.splitlines() if ln.startswith("|")]
    assert "full acc. / moved" in cf[0] and "w/o both acc. / moved" in cf[0]
    assert any(ln.startswith("| hand_shape_right |") for ln in cf)


def test_variants_share_stages_and_differ_in_flags(ablated):
    out, _ = ablated
    shared = RunDir(out / SHARED_DIR)
    assert set(shared.meta()["stages"]) == {"codec", "apn", "embedder"}
    flags = {
        "full": (True, True),
        "without_features": (False, True),
        "without_apn": (True, False),
        "without_both": (False, False),
    }
    generators = set()
    for name, (labels, apn) in flags.items():
        run = RunDir(out / name)
        cfg = run.config()
        assert (cfg.generator.use_labels, cfg.generator.use_apn) == (labels, apn)
        assert cfg.train.seed == shared.config().train.seed  # same seed and budget
        assert cfg.train.generator == shared.config().train.generator
        for w in ("codec", "embedder", "recognizer"):  # one FGD space for every variant
            assert file_sha1(run.weights_path(w)) == file_sha1(shared.weights_path(w))
        assert (run.root / "report.json").is_file()
        assert {"codec", "apn", "embedder", "generator"} <= set(run.meta()["stages"])
        generators.add(file_sha1(run.weights_path("generator")))
    assert len(generators) == 4


def test_bad_input(corpus_and_data, tmp_path):
    from gesturegen.config import load_config
    from gesturegen.data.prepare import prepare_dataset

    corpus, data = corpus_and_data
    with pytest.raises(UserError, match="unknown ablation variant"):
        run_ablation(data, tmp_path / "a", TINY, variants=["full", "nope"])
    prepare_dataset(
        tmp_path / "bige_only", [("bige", corpus / "bige")], load_config(TINY), progress=False
    )
    with pytest.raises(UserError, match="annotated corpus"):
        run_ablation(tmp_path / "bige_only", tmp_path / "b", TINY)
    assert not (tmp_path / "b").exists()


def test_variants_get_the_guide_of_the_shared_stages(tmp_path):
    """With ``loss.control`` the shared embedder stage holds a guide recogniser; every variant
    gets a copy, so that its generator stage finds it."""
    from gesturegen.checkpoint import RunDir
    from gesturegen.experiments.ablation import _seed_variant

    shared, run = RunDir(tmp_path / "shared"), RunDir(tmp_path / "full")
    shared.root.mkdir()
    shared.weights_path("guide").write_bytes(b"weights")
    _seed_variant(shared, run)
    assert run.weights_path("guide").read_bytes() == b"weights"
