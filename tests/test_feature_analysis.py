"""``gesturegen analyze-features``: batched generation, intervals, variants, statistics, outputs."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from gesturegen.cli import main
from gesturegen.data import dataset as ds
from gesturegen.evaluation.feature_analysis import interval_bounds, l1_distance, variant_values
from gesturegen.evaluation.variance_stats import fit_group_effects, mean_ci, stars
from gesturegen.io.corpus_folder import read_clip
from gesturegen.labels import load_schema

pytestmark = pytest.mark.xdist_group("tiny_run")


@pytest.fixture(scope="module")
def analysis(tiny_run, tmp_path_factory):
    """The CLI run on the tiny model: 5 s intervals, 2 values per group."""
    _, data, run = tiny_run
    out = tmp_path_factory.mktemp("features") / "fa"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            [
                "analyze-features",
                "--checkpoint",
                str(run),
                "--data",
                str(data),
                "--out",
                str(out),
                "--interval-s",
                "5",
                "--max-values",
                "2",
            ]
        )
    assert rc == 0
    return out, buf.getvalue()


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_batched_generation_equals_separate_generate_calls(tiny_run):
    from gesturegen.pipeline import GenerationRequest, GesturePipeline

    _, data, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    entry = next(e for e in ds.load_clips(data)["test"] if e["corpus"] == "saga")
    clip = read_clip(entry["dir"])
    audio = clip.audio[: int(4.5 * clip.sample_rate)]
    t = pipe.frames_for_samples(len(audio), clip.sample_rate)
    schema = load_schema()
    base = schema.intervals_to_frames(clip.labels, t, pipe.fps)
    other = base.copy()
    other[schema.group("phase_right").index] = 2
    tables = np.stack([base, other])
    request = GenerationRequest(audio, clip.sample_rate, clip.words, None, None, 0)
    got = pipe.generate_variants(request, tables)
    assert got.shape == (2, t, 53, 3)
    for row, table in zip(got, tables):
        ref = pipe.generate(replace(request, timeline=table)).positions
        np.testing.assert_allclose(row, ref, atol=1e-5)


def test_outputs_are_written(analysis):
    out, text = analysis
    for name in ("distances.csv", "stats.csv", "stats.md", "feature_analysis.json"):
        assert (out / name).stat().st_size > 0
    assert (out / "feature_variance.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in (out / "feature_variance.svg").read_text()
    assert "| Group | n | mean L1 |" in text and "GEE" in text
    assert not list(out.glob(".*tmp*"))  # atomic writes leave no temporary file


def test_distances_cover_every_group_and_interval(analysis, tiny_run):
    out, _ = analysis
    _, data, _ = tiny_run
    rows = _read_csv(out / "distances.csv")
    schema = load_schema()
    info = json.loads((out / "feature_analysis.json").read_text())
    card = info["config_card"]
    assert card["n_variants"] == len(rows) and card["max_values"] == 2
    intervals = {r["interval_id"] for r in rows}
    assert len(intervals) == card["n_intervals"] >= 2
    per = Counter((r["interval_id"], r["group"]) for r in rows)
    names = {g.name for g in schema.categorical_groups}
    assert {g for _, g in per} == names  # every categorical group, never entity_occurrence
    assert max(per.values()) <= 2
    assert all(float(r["distance"]) >= 0 for r in rows)
    for r in rows:  # values decode to the schema's names
        assert r["value"] == (schema.decode(r["group"], int(r["value_id"])) or "none")
    saga_test = [e for e in ds.load_clips(data)["test"] if e["corpus"] == "saga"]
    assert {r["clip_id"] for r in rows} == {e["clip_id"] for e in saga_test}
    for r in rows:
        assert float(r["end_s"]) - float(r["start_s"]) <= 5.0 + 1e-6


def test_stats_table_has_valid_p_values(analysis):
    out, _ = analysis
    rows = _read_csv(out / "stats.csv")
    assert len(rows) == len(load_schema().categorical_groups)
    tested = [r for r in rows if r["p_value"] != ""]
    assert tested
    for r in tested:
        p = float(r["p_value"])
        assert 0.0 <= p <= 1.0
        assert r["stars"] == stars(p)
        assert float(r["ci_low"]) <= float(r["mean"]) <= float(r["ci_high"])
    model = json.loads((out / "feature_analysis.json").read_text())["model"]
    assert model["family"] == "Gaussian" and model["link"] == "log"
    assert model["n_clusters"] >= 2


def test_interval_bounds_and_variant_values():
    assert interval_bounds(180, 75, 34) == [(0, 75), (75, 150)]  # 30-frame tail dropped
    assert interval_bounds(40, 75, 34) == [(0, 40)]
    assert interval_bounds(20, 75, 34) == []
    g = load_schema().group("phase_right")
    row = np.zeros(10)
    vals = variant_values(g, row, None)
    assert vals == list(range(1, g.n_classes + 1))  # constant 0 is the baseline itself
    mixed = np.r_[np.zeros(5), np.ones(5)]
    assert variant_values(g, mixed, None)[0] == 0
    capped = variant_values(g, mixed, 3)
    assert len(capped) == 3 and capped[0] == 0 and capped[-1] == g.n_classes
    a = np.zeros((4, 2, 3))
    assert l1_distance(a, a + 0.5) == pytest.approx(0.5)


def test_gee_finds_the_group_with_the_larger_effect():
    rng = np.random.default_rng(1)
    dist, groups, clusters = [], [], []
    for c in range(24):
        scale = rng.lognormal(0, 0.3)  # interval effect shared by its variants
        for g, mu in (("a", 1.0), ("b", 1.0), ("c", 2.5), ("d", 1.0)):
            for _ in range(3):
                dist.append(scale * mu * rng.lognormal(0, 0.2))
                groups.append(g)
                clusters.append(f"i{c}")
    fit = fit_group_effects(np.array(dist), groups, clusters, ["a", "b", "c", "d", "z"])
    c = fit["groups"]["c"]
    assert c["ratio"] > 1.5 and c["stars"] == "**" and c["p_value"] < 0.005
    for name in "abd":
        assert fit["groups"][name]["ratio"] < 1
    assert fit["groups"]["z"]["p_value"] is None  # no observations
    assert fit["model"]["cov_type"] == "robust" and fit["model"]["n_clusters"] == 24


def test_gee_without_effect_and_with_an_ignored_group():
    rng = np.random.default_rng(2)
    n = 200
    groups = list(rng.choice(["a", "b"], size=n))
    clusters = [f"i{k // 10}" for k in range(n)]
    dist = rng.lognormal(0, 0.3, size=n)
    groups += ["zero"] * 6
    clusters += [f"i{k}" for k in range(6)]
    fit = fit_group_effects(np.r_[dist, np.zeros(6)], groups, clusters, ["a", "b", "zero"])
    for name in "ab":
        assert 0.0 <= fit["groups"][name]["p_value"] <= 1.0
        assert abs(np.log(fit["groups"][name]["ratio"])) < 0.1
    assert fit["groups"]["zero"]["p_value"] is None
    assert any("zero" in note for note in fit["notes"])


def test_mean_ci_and_stars():
    x = np.array([1.0, 2.0, 4.0, 7.0])
    ci = mean_ci(x)
    half = stats.t.ppf(0.975, 3) * x.std(ddof=1) / 2
    assert ci["mean"] == pytest.approx(3.5)
    assert ci["ci_low"] == pytest.approx(3.5 - half) and ci["ci_high"] == pytest.approx(3.5 + half)
    assert mean_ci([2.0])["ci_low"] == 2.0
    assert stars(0.001) == "**" and stars(0.01) == "*" and stars(0.2) == "" and stars(None) == ""


def test_bad_arguments_exit_2(tiny_run, tmp_path, capsys):
    _, data, run = tiny_run
    rc = main(
        [
            "analyze-features",
            "--checkpoint",
            str(run),
            "--data",
            str(data),
            "--out",
            str(tmp_path / "fa"),
            "--interval-s",
            "0",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--interval-s" in err[0]
    rc = main(
        [
            "analyze-features",
            "--checkpoint",
            str(tmp_path / "nope"),
            "--data",
            str(data),
            "--out",
            str(tmp_path / "fa"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "nope" in err[0]
    assert not (tmp_path / "fa").exists()
