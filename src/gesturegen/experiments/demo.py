"""The end-to-end demo: synth -> prepare -> train -> generate (original + edited labels) -> render.

Everything runs on the embedded synthetic corpora with the packaged tiny config, so it needs
no data and no network. ``DIR/README.md`` lists what was made and the numbers measured.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gesturegen import __version__
from gesturegen.config import ExperimentConfig, load_config, packaged_config_path
from gesturegen.evaluation.steering import handedness, shape_contrast, wrist_speed
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.labels import rasterise
from gesturegen.runtime import atomic_write_text
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, resample

log = logging.getLogger(__name__)

# The demo's corpora: 32 annotated clips (the synth default is 16) so that the recogniser sees
# enough annotated motion for a ceiling near 0.9 and the generator enough label combinations;
# the unannotated corpus keeps the synth default of 48 clips of 20 s.
# The demo corpus keeps the words' forms: half the annotated gestures with independent forms
# (`synth --independent-forms 0.5`) gave no better counterfactual control and a model that
# moved far less on real speech (docs/decisions.md, "Independent forms").
DEMO_SIZES = {"annotated_clips": 32}
QUICK_SIZES = {"annotated_clips": 6, "unannotated_clips": 12, "seconds": 12.0}
# The judge's own corpus (`synth --judge-clips`, OUT/corpus/judge): more annotated clips of the
# same speakers, motion and labels only, for the evaluation recogniser (recognizer.corpus).
# Trained on the 27 annotated training clips alone, the judge reached 0.78-0.97 on the test
# clips and passed motion a better judge rejects. The guide keeps the training clips: a guide
# with a corpus of its own taught the generator cues that only it reads (docs/decisions.md,
# "A judge with its own corpus").
JUDGE_CLIPS = {"demo": 192, "quick": 6}
FEATURE_INTERVAL_S = 2.5  # feature-variance intervals: 8 per 20 s clip, >= 12 on the test split


@dataclass
class DemoReport:
    out: Path
    timings: dict[str, float] = field(default_factory=dict)
    numbers: dict[str, object] = field(default_factory=dict)
    files: list[tuple[str, str]] = field(default_factory=list)  # (path, description)


def _pick_clip(corpus: Path, want_words: tuple[str, ...]) -> tuple[Path, dict]:
    """A held-out (test split) annotated clip, preferring one whose transcript has the words."""
    splits = read_splits(corpus)
    test = sorted(c for c, s in splits.items() if s == "test") or sorted(splits)
    best = None
    for cid in test:
        clip = read_clip(corpus / cid)
        words = [w.word.lower() for w in clip.words]
        score = sum(w in words for w in want_words)
        if best is None or score > best[0]:
            best = (score, corpus / cid, clip)
    return best[1], {"clip": best[2]}


def _first_word(words, candidates: tuple[str, ...]):
    for w in words:
        if w.word.lower() in candidates:
            return w
    return None


# The demo's schedule for tiny_pretrained, to keep `make demo` near 15 minutes on 2 cores:
# its generator steps cost twice the tiny config's (384-d Whisper and MiniLM features), so
# the demo shortens the generator schedule (10 epochs, the GAN term after 7; the regression
# loss of the full 24-epoch schedule is near its plateau by epoch 7) and the codec (5
# epochs). Measured in docs/decisions.md ("Demo budget"). The recognisers keep the config's
# 40 epochs: at 20 the judge's ceiling stayed under 0.9 for two hand groups (decisions: "The
# palm carries the hand shape").
PRETRAINED_DEMO_SCHEDULE = (
    "train.codec.epochs=5",
    "train.generator.epochs=10",
    "train.gan_warmup_epochs=7",
    "train.dropout_every=4",
    # the judge reads 8 times the windows with its own corpus: 24 of its 116 steps per epoch,
    # 960 in all (decisions: "A judge with its own corpus"); the guide's 14 steps per epoch
    # are under the cap
    "train.recognizer.steps_per_epoch=24",
)


def demo_config() -> tuple[Path, str, tuple[str, ...]]:
    """The packaged config the demo trains when none is given, one line saying which, and
    the overrides the demo applies to it (before the user's ``--set``).

    ``tiny_pretrained`` (the bundled Whisper tiny.en encoder and MiniLM as speech and text
    features) with :data:`PRETRAINED_DEMO_SCHEDULE` when both are installed (extras ``asr``
    and ``text``): on real speech it is the one that moves (``benchmarks/real_speech.py``,
    docs/decisions.md); otherwise ``tiny``.
    """
    import importlib.util

    from gesturegen.data.features.pretrained import default_text_model_dir
    from gesturegen.data.features.whisper_encoder import bundled_whisper_dir

    have_ct2 = importlib.util.find_spec("ctranslate2") is not None
    if have_ct2 and bundled_whisper_dir() is not None and default_text_model_dir() is not None:
        return (
            packaged_config_path("tiny_pretrained"),
            "config: tiny_pretrained (Whisper tiny.en encoder + MiniLM features, installed; "
            "demo schedule: " + ", ".join(PRETRAINED_DEMO_SCHEDULE) + ")",
            PRETRAINED_DEMO_SCHEDULE,
        )
    return (
        packaged_config_path("tiny"),
        "config: tiny (no pretrained encoders; pip install gesturegen[asr,text] for "
        "tiny_pretrained, which follows real speech better)",
        (),
    )


def run_demo(
    out_dir: str | Path,
    cfg_path: str | Path | None = None,
    overrides: tuple[str, ...] = (),
    quick: bool = False,
) -> DemoReport:
    """Run the whole demo into ``out_dir`` and return what was measured."""
    from gesturegen.corpora.speech_plan import plan_timeline, plan_timeline_json
    from gesturegen.corpora.synthetic import synthesize_corpora
    from gesturegen.data.prepare import prepare_dataset
    from gesturegen.io.motion_file import save_motion_npz
    from gesturegen.io.timeline import load_timeline
    from gesturegen.pipeline import GenerationRequest, GesturePipeline
    from gesturegen.render import render_motion_file
    from gesturegen.training.run import train

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rep = DemoReport(out)
    if cfg_path is None:
        cfg_path, line, schedule = demo_config()
        log.info("%s", line)
        overrides = (*schedule, *overrides)  # the user's --set wins
    overrides = (f"recognizer.corpus={(out / 'corpus' / 'judge').resolve()}", *overrides)
    cfg: ExperimentConfig = load_config(cfg_path, list(overrides))
    sizes = {
        **(QUICK_SIZES if quick else DEMO_SIZES),
        "judge_clips": JUDGE_CLIPS["quick" if quick else "demo"],
    }

    t = time.perf_counter()
    # the neural voice of the tts extra speaks the transcripts when it is installed
    from gesturegen.corpora.synthetic.tts import resolve_voice, speech_line

    log.info("%s", speech_line(resolve_voice("auto")))
    summary = synthesize_corpora(out / "corpus", seed=cfg.train.seed, voice="auto", **sizes)
    rep.timings["synth"] = time.perf_counter() - t
    summary["out_dir"] = Path(summary["out_dir"]).relative_to(out).as_posix()  # as in README
    for c in summary["corpora"].values():
        c["path"] = Path(c["path"]).relative_to(out).as_posix()
    rep.numbers["corpus"] = summary
    log.info("[1/6] synthetic corpora in %s (%.1f s)", out / "corpus", rep.timings["synth"])

    t = time.perf_counter()
    corpora = [("saga", out / "corpus" / "saga"), ("bige", out / "corpus" / "bige")]
    prepare_dataset(out / "data", corpora, cfg)
    rep.timings["prepare"] = time.perf_counter() - t
    log.info("[2/6] prepared dataset in %s (%.1f s)", out / "data", rep.timings["prepare"])

    t = time.perf_counter()
    results = train(out / "run", out / "data", cfg, "all", resume=False)
    rep.timings["train"] = time.perf_counter() - t
    rep.numbers["training"] = {
        k: {
            "steps": v["step"],
            "best_epoch": v["best_epoch"],
            "first_val_loss": v["history"][0]["val_loss"] if v["history"] else None,
            "best_val_loss": v["best_val_loss"],
        }
        for k, v in results.items()
    }
    log.info("[3/6] trained all stages into %s (%.1f s)", out / "run", rep.timings["train"])

    t = time.perf_counter()
    pipe = GesturePipeline.from_checkpoint(out / "run")
    clip_dir, info = _pick_clip(out / "corpus" / "saga", ("left", "right", "church", "roof"))
    clip = info["clip"]
    audio, sr = clip.audio, clip.sample_rate
    gen_dir = out / "generated"
    gen_dir.mkdir(exist_ok=True)
    n_frames = pipe.frames_for_samples(len(audio), sr)
    original = rasterise(
        clip.labels or [], clip.words, n_frames, pipe.fps, pipe.schema, clip.annotated_groups
    )

    gt = resample(clip.positions, clip.fps, pipe.fps)[:n_frames]
    save_motion_npz(
        gen_dir / "ground_truth.npz", gt, pipe.fps, original, clip.words, {"clip": clip_dir.name}
    )
    rep.files.append(
        (str(gen_dir / "ground_truth.npz"), f"ground truth of test clip {clip_dir.name}")
    )

    timelines = _edited_timelines(clip, gen_dir)
    runs = {"original": original, **{k: load_timeline(p) for k, p in timelines.items()}}
    # what `generate` does without --labels: gestures planned from the words
    plan = plan_timeline(clip.words, len(audio) / sr, audio, sr)
    planned = gen_dir / "timeline_planned.json"
    atomic_write_text(planned, json.dumps(plan_timeline_json(plan, pipe.schema), indent=1))
    rep.files.append((str(planned), "the timeline `generate` plans from the words (no --labels)"))
    runs["planned"] = load_timeline(planned)
    results_motion = {}
    for name, labels in runs.items():
        t0 = time.perf_counter()
        request = GenerationRequest(audio, sr, clip.words, labels, clip.speaker, seed=0)
        res = pipe.generate(request)
        dt = time.perf_counter() - t0
        path = gen_dir / f"{name}.npz"
        save_motion_npz(
            path,
            res.positions,
            res.fps,
            res.labels,
            res.words,
            {"clip": clip_dir.name, "labels": name},
        )
        results_motion[name] = res
        rep.files.append((str(path), f"generated with {name} labels"))
        rep.numbers.setdefault("generation_rtf", {})[name] = round(len(audio) / sr / dt, 1)
    rep.timings["generate"] = time.perf_counter() - t
    log.info(
        "[4/6] generated %d variants of %s (%.1f s)",
        len(runs),
        clip_dir.name,
        rep.timings["generate"],
    )

    rep.numbers["steering"] = _steering_numbers(results_motion, timelines, clip, pipe.fps)
    rep.numbers["handedness"] = _handedness_numbers(pipe, out / "corpus" / "saga")

    t = time.perf_counter()
    videos = [
        ("original", "ground_truth", "generated (original labels) vs ground truth"),
        *[(k, "original", f"generated ({k}) vs original labels") for k in timelines],
        ("planned", "original", "generated (gestures planned from the words) vs original labels"),
    ]
    for name, other, desc in videos:
        mp4 = out / "videos" / f"{name}.mp4"
        mp4.parent.mkdir(exist_ok=True)
        video = render_motion_file(
            gen_dir / f"{name}.npz",
            mp4,
            audio=clip_dir / "audio.wav",
            compare=gen_dir / f"{other}.npz",
            title=name,
            compare_title=other,
        )
        log.info("  %s: %d frames at %g fps", video.path, video.n_frames, video.fps)
        rep.files.append((str(mp4), desc))
    rep.timings["render"] = time.perf_counter() - t
    log.info("[5/6] rendered %d videos (%.1f s)", len(videos), rep.timings["render"])

    t = time.perf_counter()
    _evaluate(rep, out)
    rep.timings["evaluate"] = time.perf_counter() - t
    log.info("[6/6] evaluated the model and its label guidance (%.1f s)", rep.timings["evaluate"])
    _write_readme(rep, clip_dir.name, timelines)
    return rep


def _evaluate(rep: DemoReport, out: Path) -> None:
    """Test-split metrics (FGD, Diversity, MAJE, beat consistency, control accuracy) and the
    paper's feature-variance analysis, written into the demo folder."""
    from gesturegen.evaluation.evaluate import evaluate, write_report
    from gesturegen.evaluation.feature_analysis import analyze_features, stats_markdown
    from gesturegen.evaluation.report import counterfactual_table, evaluation_table

    report = evaluate(
        out / "run", out / "data", split="test", seed=0, diversity_repeats=20, progress=False
    )
    write_report(out / "evaluation" / "report.json", report)
    rep.numbers["evaluation_table"] = evaluation_table(report, "tiny demo model")
    rep.numbers["counterfactual_table"] = counterfactual_table(report)
    rep.numbers["evaluation"] = {
        name: {k: sec["rows"]["model"].get(k) for k in ("counterfactual_control", "control")}
        for name, sec in report["corpora"].items()
        if sec["annotated"]
    }
    rep.files.append((str(out / "evaluation" / "report.json"), "test-split metrics per corpus"))
    analysis = analyze_features(
        out / "run",
        out / "data",
        out / "feature_analysis",
        split="test",
        interval_s=FEATURE_INTERVAL_S,
        max_values=3,
    )
    rep.numbers["feature_table"] = stats_markdown(analysis)
    for name, path in analysis.get("files", {}).items():
        rep.files.append((str(path), f"feature-variance analysis: {name}"))


def _edited_timelines(clip, out: Path) -> dict[str, Path]:
    """Two edited timelines: a right-hand deictic point on a position word, and a two-handed
    shaping gesture on an entity word."""
    position = (
        _first_word(clip.words, ("left", "right", "behind", "front", "here")) or clip.words[0]
    )
    entity = (
        _first_word(
            clip.words,
            (
                "church",
                "roof",
                "tower",
                "fountain",
                "building",
                "hall",
                "door",
                "window",
                "square",
                "street",
            ),
        )
        or clip.words[-1]
    )
    occ_p = sum(1 for w in clip.words[: clip.words.index(position) + 1] if w.word == position.word)
    occ_e = sum(1 for w in clip.words[: clip.words.index(entity) + 1] if w.word == entity.word)
    point = {
        "words": [
            {
                "word": position.word,
                "occurrence": occ_p,
                "pad_before": 0.3,
                "pad_after": 0.4,
                "labels": {
                    "phase_right": "stroke",
                    "phrase_right": "deictic",
                    "practice_right": "indexing",
                    "hand_shape_right": "G",
                    "gesture_position_right": "links"
                    if position.word == "left"
                    else "rechts"
                    if position.word == "right"
                    else "hier",
                    "extent_right": "LARGE",
                },
            }
        ],
        "defaults": {"phase_left": "", "phase_right": ""},
    }
    shape = {
        "words": [
            {
                "word": entity.word,
                "occurrence": occ_e,
                "pad_before": 0.3,
                "pad_after": 0.5,
                "labels": {
                    "phase_left": "stroke",
                    "phase_right": "stroke",
                    "phrase_left": "iconic",
                    "phrase_right": "iconic",
                    "practice_left": "shaping",
                    "practice_right": "shaping",
                    "hand_shape_left": "C",
                    "hand_shape_right": "C",
                    "extent_left": "LARGE",
                    "extent_right": "LARGE",
                },
            }
        ],
        "defaults": {"phase_left": "", "phase_right": ""},
    }
    paths = {}
    for name, tl in (("right_point", point), ("both_shaping", shape)):
        p = out / f"timeline_{name}.json"
        atomic_write_text(p, json.dumps(tl, indent=1))
        paths[name] = p
    return paths


def _steering_numbers(results, timelines, clip, fps) -> dict:
    """Wrist speeds inside the edited word spans, edited vs original labels."""
    out = {}
    for name, path in timelines.items():
        spec = json.loads(path.read_text())["words"][0]
        matches = [w for w in clip.words if w.word == spec["word"]]
        w = matches[spec["occurrence"] - 1]
        span = slice(
            int((w.start - spec["pad_before"]) * fps), int((w.end + spec["pad_after"]) * fps) + 1
        )
        e, o = results[name].positions, results["original"].positions
        row = {"word": w.word, "start_s": round(w.start, 2)}
        for side, j in (("right", RIGHT_WRIST), ("left", LEFT_WRIST)):
            row[f"{side}_wrist_speed_edited"] = round(wrist_speed(e, j, span), 5)
            row[f"{side}_wrist_speed_original"] = round(wrist_speed(o, j, span), 5)
        row["right_over_left_edited"] = round(
            row["right_wrist_speed_edited"] / max(row["left_wrist_speed_edited"], 1e-9), 2
        )
        out[name] = row
    return out


def _handedness_numbers(pipe, corpus: Path) -> dict:
    """One-hand stroke ratios on every annotated test clip, and their medians."""
    splits = read_splits(corpus)
    clips = {}
    for cid in sorted(c for c, s in splits.items() if s == "test"):
        clip = read_clip(corpus / cid)
        if not clip.annotated:
            continue
        try:
            result = handedness(pipe, clip)
        except ValueError:  # shorter than the first stroke interval
            continue
        clips[cid] = {h: round(result.ratio(h), 2) for h in ("right", "left")}
        for h in ("right", "left"):
            for shape, ratio in shape_contrast(pipe, clip, h).items():
                clips[cid][f"{h}_{shape}"] = round(ratio, 2)
    keys = next(iter(clips.values())).keys() if clips else ()
    medians = {k: round(float(np.median([c[k] for c in clips.values()])), 2) for k in keys}
    return {"clips": clips, "median": medians}


def _write_readme(rep: DemoReport, clip_id: str, timelines: dict[str, Path]) -> None:
    lines = [
        f"# gesturegen demo ({__version__})",
        "",
        "Everything here was made by `gesturegen demo` from the embedded synthetic corpora "
        "with the packaged tiny config, on this machine.",
        "",
        f"{rep.numbers['corpus']['speech']}.",
        "",
        "## Files",
        "",
    ]
    for path, desc in rep.files:
        lines.append(f"- `{Path(path).relative_to(rep.out)}`: {desc}")
    for name, p in timelines.items():
        lines.append(f"- `{p.relative_to(rep.out)}`: the edited label timeline `{name}`")
    lines += ["", "## Timings (seconds, wall clock)", "", "| step | seconds |", "| --- | --- |"]
    lines += [f"| {k} | {v:.1f} |" for k, v in rep.timings.items()]
    lines += [
        f"| total | {sum(rep.timings.values()):.1f} |",
        "",
        "## Training",
        "",
        "| stage | steps | best epoch | val loss after epoch 1 | best val loss |",
        "| --- | --- | --- | --- | --- |",
    ]
    for k, v in rep.numbers["training"].items():
        first = v["first_val_loss"]
        lines.append(
            f"| {k} | {v['steps']} | {v['best_epoch']} | {first:.4f} | {v['best_val_loss']:.4f} |"
        )
    lines += [
        "",
        f"## Steering on held-out clip `{clip_id}`",
        "",
        "Mean wrist speed (units per frame) inside the edited word span, with the edited "
        "timeline and with the clip's original labels:",
        "",
        "| timeline | word | right edited | right original | left edited | left original "
        "| right/left edited |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in rep.numbers["steering"].items():
        lines.append(
            f"| {name} | {r['word']} | {r['right_wrist_speed_edited']} | "
            f"{r['right_wrist_speed_original']} | {r['left_wrist_speed_edited']} | "
            f"{r['left_wrist_speed_original']} | {r['right_over_left_edited']} |"
        )
    hand = rep.numbers.get("handedness", {})
    if hand.get("clips"):
        lines += [
            "",
            "## Handedness on every annotated test clip",
            "",
            "A deictic indexing stroke asked of one hand (the other asked for nothing) in each "
            "of the 2 s intervals at 2, 6 and 10 s: the asked wrist's mean speed over the "
            "other wrist's (`gesturegen.evaluation.steering`; the steering test uses the same "
            "protocol):",
            "",
            "| clip | right asked: right/left | left asked: left/right |",
            "| --- | --- | --- |",
        ]
        for cid, r in hand["clips"].items():
            lines.append(f"| {cid} | {r['right']} | {r['left']} |")
        m = hand["median"]
        lines.append(f"| median | {m['right']} | {m['left']} |")
        lines += [
            "",
            "Hand shape: a one-hand stroke with only the phase and hand-shape rows annotated "
            "(`steering.shape_contrast`), shape `G` (index extended) or `B` (flat hand); the "
            "index/middle fingertip-to-wrist distance ratio (synthetic ground truth: about 2 "
            "for `G`, 1 for `B`):",
            "",
            "| clip | right G | right B | left G | left B |",
            "| --- | --- | --- | --- | --- |",
        ]
        for cid, r in [*hand["clips"].items(), ("median", m)]:
            lines.append(
                f"| {cid} | {r['right_G']} | {r['right_B']} | {r['left_G']} | {r['left_B']} |"
            )
    lines += [
        "",
        "Generation speed (seconds of motion per second of wall time): "
        + ", ".join(f"{k} {v}x" for k, v in rep.numbers["generation_rtf"].items()),
        "",
    ]
    if "evaluation_table" in rep.numbers:
        lines += [
            "## Evaluation (test split)",
            "",
            rep.numbers["evaluation_table"],
            "",
            rep.numbers["counterfactual_table"],
            "",
            f"## Guidance by target features (test split, {FEATURE_INTERVAL_S:g} s intervals)",
            "",
            rep.numbers["feature_table"],
            "",
        ]
    atomic_write_text(rep.out / "README.md", "\n".join(lines) + "\n")
    atomic_write_text(
        rep.out / "demo_numbers.json",
        json.dumps({"timings": rep.timings, **rep.numbers}, indent=1, default=str),
    )
