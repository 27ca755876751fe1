"""The ``analyze-features`` job: the paper's variance analysis of single label groups (§5.1).

Procedure (all seeds fixed: every generation uses the same ``seed``, the generator runs in eval
mode, so the baseline is reproducible):

1. Every clip of the split's **annotated** corpora (optionally the first ``max_clips``) is cut
   into consecutive intervals of ``interval_s`` seconds (default 20 s); a last piece shorter than
   one window (``M + N`` frames) is dropped, a clip shorter than ``interval_s`` is one interval.
   Each interval is generated on its own (its audio, its words shifted to start at 0, its slice
   of the clip's label table) with the original labels: the **baseline**.
2. For every categorical group and every value ``v`` in ``0..C_g`` (0 = "none"), the group's row
   is set to ``v`` on **every frame of the interval** and the interval is generated again; all
   other rows, including the derived ``entity_occurrence``, keep their original values, so only
   that one group changes. A value whose constant row equals the original row is skipped (it is
   the baseline). ``max_values=K`` keeps ``K`` values per group, evenly spaced over the
   candidates in id order (the first is always 0 = "none").
3. The distance of a variant is the L1 distance to the baseline: the mean absolute difference
   of joint positions over the interval's frames, joints and coordinates.
4. Per group: mean, std and 95% t-interval of its distances, and the GEE test of
   :mod:`gesturegen.evaluation.variance_stats` with intervals as clusters.

Outputs in ``out_dir``: ``distances.csv`` (every variant of every interval), ``stats.csv`` and
``stats.md`` (per group: n, mean, CI, ratio, z, p, stars), ``feature_variance.png`` and
``.svg`` (mean with 95% CI per group, stars), ``feature_analysis.json`` (config card, stats,
model description). Everything is written atomically.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

import gesturegen
from gesturegen.checkpoint import RunDir
from gesturegen.data import dataset as ds
from gesturegen.errors import UserError
from gesturegen.evaluation.clips import EvalClip, load_eval_clip
from gesturegen.evaluation.evaluate import check_compatible, select_clips
from gesturegen.evaluation.report import fmt, markdown_table, to_csv
from gesturegen.evaluation.variance_stats import TEST_DESCRIPTION, fit_group_effects, mean_ci
from gesturegen.io.prepared import read_manifest
from gesturegen.labels import LabelGroup
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.records import WordTiming
from gesturegen.runtime import atomic_write_json, atomic_write_text, file_sha1, portable_path

log = logging.getLogger(__name__)

DISTANCE_FIELDS = (
    "clip_id",
    "interval",
    "interval_id",
    "start_s",
    "end_s",
    "group",
    "value_id",
    "value",
    "distance",
)
STATS_FIELDS = (
    "group",
    "title",
    "n",
    "mean",
    "std",
    "ci_low",
    "ci_high",
    "ratio",
    "z",
    "p_value",
    "stars",
)


@dataclass
class Segment:
    """One interval of a clip, ready to generate.

    Attributes:
        clip_id: source clip.
        index: interval number within the clip.
        start_frame: first frame in the clip (at ``fps``).
        audio: ``(S,)`` audio of the interval.
        words: words overlapping the interval, times relative to its start.
        labels: ``(G, T)`` original label table of the interval.
    """

    clip_id: str
    index: int
    start_frame: int
    audio: np.ndarray
    words: list[WordTiming]
    labels: np.ndarray

    @property
    def interval_id(self) -> str:
        return f"{self.clip_id}#{self.index}"


def interval_bounds(n_frames: int, interval_frames: int, min_frames: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` frame ranges of consecutive intervals of ``interval_frames``;
    a last piece shorter than ``min_frames`` is dropped."""
    if interval_frames < 1:
        raise ValueError("interval_frames must be >= 1")
    out = []
    for a in range(0, n_frames, interval_frames):
        b = min(n_frames, a + interval_frames)
        if b - a >= min_frames:
            out.append((a, b))
    return out


def cut_segments(pipe: GesturePipeline, clip: EvalClip, interval_s: float) -> list[Segment]:
    """The intervals of one annotated clip (see the module docstring, step 1)."""
    fps, sr = pipe.fps, clip.sample_rate
    window = pipe.layout.window_frames
    bounds = interval_bounds(clip.n_frames, max(1, int(round(interval_s * fps))), window)
    out = []
    for k, (a, b) in enumerate(bounds):
        t0, t1 = a / fps, b / fps
        audio = clip.audio[int(round(t0 * sr)) : int(round(t1 * sr))]
        n = pipe.frames_for_samples(len(audio), sr)
        table = clip.labels[:, a : a + n]
        if table.shape[1] < n:
            table = np.concatenate([table, np.repeat(table[:, -1:], n - table.shape[1], 1)], 1)
        words = [
            WordTiming(max(0.0, w.start - t0), min(t1, w.end) - t0, w.word)
            for w in clip.words
            if w.end > t0 and w.start < t1
        ]
        out.append(Segment(clip.clip_id, k, a, audio, words, table.astype(np.float32)))
    return out


def variant_values(group: LabelGroup, row: np.ndarray, max_values: int | None) -> list[int]:
    """Values ``0..C_g`` to try for ``group`` given its original ``row (T,)`` (step 2)."""
    values = [v for v in range(group.n_classes + 1) if not np.all(row == v)]
    if max_values is not None and len(values) > max_values:
        pick = np.unique(np.round(np.linspace(0, len(values) - 1, max_values)).astype(int))
        values = [values[i] for i in pick]
    return values


def l1_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute difference of two position arrays of the same shape."""
    return float(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).mean())


def analyze_features(
    run_dir: str | Path,
    data_dir: str | Path,
    out_dir: str | Path,
    split: str = "test",
    max_clips: int | None = None,
    interval_s: float = 20.0,
    max_values: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    batch_size: int = 32,
    progress: bool = True,
) -> dict:
    """Run the variance analysis (see the module docstring) and write its outputs.

    Args:
        run_dir: trained run (generator weights).
        data_dir: prepared dataset (``clips.json``, manifest).
        out_dir: output folder (created).
        split: split whose annotated clips are analysed.
        max_clips: at most this many clips per annotated corpus.
        interval_s: interval length in seconds.
        max_values: at most this many altered values per group (all when ``None``).
        seed: generation seed of every interval and variant.
        device: torch device.
        batch_size: label variants generated at once.
        progress: show a tqdm bar.

    Returns:
        The ``feature_analysis.json`` content plus ``"files"`` (written paths).

    Raises:
        UserError: no annotated clip in the split, bad arguments, missing checkpoint files.
    """
    if interval_s <= 0:
        raise UserError(f"--interval-s must be > 0, got {interval_s}")
    if max_values is not None and max_values < 1:
        raise UserError(f"--max-values must be >= 1, got {max_values}")
    if batch_size < 1:
        raise UserError(f"batch size must be >= 1, got {batch_size}")
    out = Path(out_dir)
    if out.is_file():
        raise UserError(f"{out}: exists and is not a directory")
    data_dir = Path(data_dir)
    manifest = read_manifest(data_dir)
    annotated = {c.name for c in manifest.corpora if c.annotated}
    entries = [e for e in ds.load_clips(data_dir).get(split, []) if e["corpus"] in annotated]
    entries = select_clips(entries, max_clips) if entries else []
    if not entries:
        raise UserError(
            f"{data_dir / 'clips.json'}: no clip of an annotated corpus in split {split!r}"
        )
    pipe = GesturePipeline.from_checkpoint(run_dir, device=device)
    check_compatible(pipe.cfg, manifest, data_dir)
    schema = pipe.schema
    groups = schema.categorical_groups

    # cut all clips first so the bar knows the total
    segments: list[Segment] = []
    speakers: dict[str, str | None] = {}
    for e in entries:
        clip = load_eval_clip(e, pipe.cfg, pipe.motion_space, schema)
        if clip.labels is None:
            continue
        speakers[clip.clip_id] = clip.speaker if pipe.knows_speaker(clip.speaker) else None
        segments += cut_segments(pipe, clip, interval_s)
    if not segments:
        raise UserError(
            f"{data_dir}: the annotated clips of split {split!r} are all shorter "
            f"than one window ({pipe.layout.window_frames} frames)"
        )
    plans = [
        [(g, v) for g in groups for v in variant_values(g, s.labels[g.index], max_values)]
        for s in segments
    ]
    total = sum(len(p) + 1 for p in plans)
    fps = pipe.fps
    rows: list[dict] = []
    with tqdm(
        total=total, desc="analyze-features", unit="gen", disable=None if progress else True
    ) as bar:
        for seg, plan in zip(segments, plans):
            request = GenerationRequest(
                audio=seg.audio,
                sample_rate=pipe.sample_rate,
                words=seg.words,
                speaker=speakers.get(seg.clip_id),
                seed=seed,
            )
            prepared = pipe.prepare(request)  # audio, words, pretrained features: once
            base = pipe.generate_variants(prepared, seg.labels[None])[0]
            bar.update(1)
            for lo in range(0, len(plan), batch_size):
                chunk = plan[lo : lo + batch_size]
                tables = np.repeat(seg.labels[None], len(chunk), axis=0)
                for i, (g, v) in enumerate(chunk):
                    tables[i, g.index, :] = v
                pos = pipe.generate_variants(prepared, tables)
                for (g, v), p in zip(chunk, pos):
                    rows.append(
                        {
                            "clip_id": seg.clip_id,
                            "interval": seg.index,
                            "interval_id": seg.interval_id,
                            "start_s": round(seg.start_frame / fps, 4),
                            "end_s": round((seg.start_frame + seg.labels.shape[1]) / fps, 4),
                            "group": g.name,
                            "value_id": v,
                            "value": schema.decode(g.name, v) or "none",
                            "distance": l1_distance(p, base),
                        }
                    )
                bar.update(len(chunk))
    result = summarise(rows, groups)
    run = RunDir(run_dir)
    card = {
        "checkpoint": portable_path(run.root, out_dir),
        "checkpoint_sha1": file_sha1(run.weights_path("generator")),
        "data": portable_path(data_dir, out_dir),
        "data_manifest_sha1": file_sha1(data_dir / "manifest.json"),
        "split": split,
        "seed": seed,
        "interval_s": interval_s,
        "max_values": max_values,
        "max_clips_per_corpus": max_clips,
        "n_clips": len({s.clip_id for s in segments}),
        "n_intervals": len(segments),
        "n_variants": len(rows),
        "distance": "mean absolute difference of joint positions to the baseline",
        "variant_rule": "group row set to the value on every frame of the interval; other "
        "rows unchanged",
        "package_version": gesturegen.__version__,
        "device": device,
    }
    report = {"config_card": card, **result}
    files = write_outputs(out, rows, report, groups)
    return {**report, "files": files}


def summarise(rows: list[dict], groups) -> dict:
    """Per-group descriptive statistics and the GEE test of ``rows`` (distance records)."""
    order = [g.name for g in groups]
    dist = np.array([r["distance"] for r in rows], np.float64)
    names = [r["group"] for r in rows]
    clusters = [r["interval_id"] for r in rows]
    fit = fit_group_effects(dist, names, clusters, order)
    per = []
    for g in groups:
        sel = dist[[n == g.name for n in names]] if rows else np.zeros(0)
        if sel.size == 0:
            continue
        desc = mean_ci(sel)
        per.append(
            {
                "group": g.name,
                "title": g.title,
                **desc,
                **{k: fit["groups"][g.name][k] for k in ("ratio", "z", "p_value", "stars")},
            }
        )
    return {"groups": per, "model": fit["model"], "notes": fit["notes"]}


def stats_markdown(report: dict) -> str:
    """The per-group table with the test description."""
    header = ["Group", "n", "mean L1", "95% CI", "ratio", "p", ""]
    body = [
        [
            r["title"],
            r["n"],
            fmt(r["mean"], 4),
            f"[{fmt(r['ci_low'], 4)}, {fmt(r['ci_high'], 4)}]",
            fmt(r["ratio"], 3),
            fmt(r["p_value"], 4),
            r["stars"],
        ]
        for r in report["groups"]
    ]
    m = report["model"]
    notes = "".join(f"\n- {n}" for n in report.get("notes", []))
    return (
        f"# Feature variance analysis\n\n{markdown_table(header, body)}\n\n"
        f"Test: {m['test']} Covariance: {m['cov_type']} ({m['n_clusters']} intervals, "
        f"{m['n_obs']} variants). Stars: * p < 0.05, ** p < 0.005.{notes}\n"
    )


def plot(report: dict, png: Path, svg: Path) -> None:
    """Mean L1 distance with 95% CI per group and stars, as PNG and SVG (atomic writes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = report["groups"]
    titles = [r["title"] for r in per]
    means = np.array([r["mean"] for r in per])
    lo = means - np.array([r["ci_low"] for r in per])
    hi = np.array([r["ci_high"] for r in per]) - means
    fig, ax = plt.subplots(figsize=(7.5, 0.38 * max(len(per), 4) + 1.2))
    y = np.arange(len(per))[::-1]
    ax.barh(y, means, color="#7aa6c2", edgecolor="#2f5d7c")
    ax.errorbar(
        means,
        y,
        xerr=[np.maximum(lo, 0), np.maximum(hi, 0)],
        fmt="none",
        ecolor="black",
        capsize=3,
        linewidth=1,
    )
    span = float(np.nanmax(means + hi)) if len(per) else 1.0
    for yi, r, top in zip(y, per, means + hi):
        if r["stars"]:
            ax.text(top + 0.02 * span, yi, r["stars"], va="center", fontsize=11)
    ax.set_yticks(y)
    ax.set_yticklabels(titles, fontsize=8)
    ax.set_xlabel("mean L1 distance to the baseline (95% CI)")
    ax.set_xlim(0, span * 1.12 if span > 0 else 1)
    ax.set_title("Altered form and meaning features  (* p < 0.05, ** p < 0.005)", fontsize=9)
    fig.tight_layout()
    for path, kind in ((png, "png"), (svg, "svg")):
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        fig.savefig(tmp, format=kind, dpi=150)
        os.replace(tmp, path)
    plt.close(fig)


def write_outputs(out: Path, rows: list[dict], report: dict, groups) -> dict[str, str]:
    """Write the CSVs, Markdown, figure and JSON into ``out``; returns ``{kind: path}``."""
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "distances": out / "distances.csv",
        "stats_csv": out / "stats.csv",
        "stats_md": out / "stats.md",
        "png": out / "feature_variance.png",
        "svg": out / "feature_variance.svg",
        "json": out / "feature_analysis.json",
    }
    atomic_write_text(files["distances"], to_csv(rows, DISTANCE_FIELDS))
    atomic_write_text(files["stats_csv"], to_csv(report["groups"], STATS_FIELDS))
    atomic_write_text(files["stats_md"], stats_markdown(report))
    plot(report, files["png"], files["svg"])
    atomic_write_json(files["json"], {**report, "test": TEST_DESCRIPTION})
    return {k: str(v) for k, v in files.items()}
