"""The synthetic corpora: speakers, recordings, clips, splits, and streaming them to disk.

Two corpora come from one generator: an annotated SaGA-like one (``synth-saga``, every clip
with ``labels.tsv``) and a larger unannotated BiGe-like one (``synth-bige``, labels hidden).
Speaker ``k`` has the same style in both; the BiGe-like corpus has up to two more speakers
than the SaGA-like one (one per four speakers asked for). Each speaker has recordings (one
monologue with its own landmarks and a slightly different tempo); a recording is cut into
clips with ids ``sSS_rRR_cCCC``. ``splits.json`` puts whole recordings into train/val/test
(about 80/10/10, held-out recordings taken from speakers that keep train recordings).

Speech: the built-in speech-like audio (``voice="synthetic"``, the default), or the
transcript spoken by a neural voice (``voice="tts"``, extra ``tts``; ``"auto"`` takes it when
installed): then the voice decides when every word is, and the gestures are planned on those
times (:mod:`gesturegen.corpora.synthetic.spoken`).

Randomness: every clip draws from its own ``numpy`` generator seeded by
``(seed, corpus, speaker, recording, clip)``, split into independent streams for words,
gestures, motion, audio and label noise. Nothing depends on time, hashing or set order, so a
seed gives byte-identical files on any machine, and clips can be made one at a time (with the
neural voice: on one machine; see :mod:`gesturegen.corpora.synthetic.tts`).
"""

from __future__ import annotations

import logging
import math
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from gesturegen.corpora.synthetic.grammar import generate_utterance, lexicon
from gesturegen.corpora.synthetic.motion import motion_from_labels
from gesturegen.corpora.synthetic.planner import add_label_noise, plan_labels
from gesturegen.corpora.synthetic.speech import SAMPLE_RATE, synthesize_speech
from gesturegen.corpora.synthetic.style import SpeakerStyle, speaker_style
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import validate_clip, write_clip, write_splits
from gesturegen.records import Clip, LabelInterval, WordTiming

if TYPE_CHECKING:
    from gesturegen.corpora.synthetic.tts import NeuralVoice

logger = logging.getLogger(__name__)

ANNOTATED_CORPUS = "synth-saga"
UNANNOTATED_CORPUS = "synth-bige"
# the judge corpus: more annotated clips of the annotated corpus's speakers, from their own
# random streams, for the evaluation recogniser alone (recognizer.corpus)
# and the guide corpus the same for the guide recogniser (recognizer.guide_corpus)
JUDGE_CORPUS, GUIDE_CORPUS = "synth-judge", "synth-guide"
ANNOTATED_DIR, UNANNOTATED_DIR, JUDGE_DIR, GUIDE_DIR = "saga", "bige", "judge", "guide"
SOURCE_FPS = 30.0  # motion is stored at 30 fps so that prepare exercises resampling to 15
_CORPUS_CODE = {ANNOTATED_CORPUS: 1, UNANNOTATED_CORPUS: 2, JUDGE_CORPUS: 3, GUIDE_CORPUS: 4}
_TOPIC_SIZE = 8  # landmarks a recording talks about most
MIN_SECONDS, MAX_SECONDS = 4.0, 600.0


@dataclass(frozen=True)
class ClipSpec:
    """Where one clip sits in a corpus: speaker, recording and clip number (1-based)."""

    corpus: str
    speaker: int
    recording: int
    clip: int
    annotated: bool
    seconds: float

    @property
    def recording_id(self) -> str:
        """``"sSS_rRR"``: speaker and recording (the unit of the train/val/test split)."""
        return f"s{self.speaker:02d}_r{self.recording:02d}"

    @property
    def clip_id(self) -> str:
        """``"sSS_rRR_cCCC"``: the clip folder name."""
        return f"{self.recording_id}_c{self.clip:03d}"


def corpus_speakers(n_speakers: int) -> tuple[list[int], list[int]]:
    """Speaker indices of the annotated and of the unannotated corpus.

    The unannotated corpus has all ``n_speakers``; the annotated one leaves out the last
    ``min(n_speakers // 4, 2)`` (BiGe-like data has more speakers than SaGA-like data).
    """
    extra = min(n_speakers // 4, 2)
    return list(range(1, n_speakers - extra + 1)), list(range(1, n_speakers + 1))


def plan_corpus(
    corpus: str, n_clips: int, speakers: Sequence[int], seconds: float, annotated: bool
) -> list[ClipSpec]:
    """Lay ``n_clips`` out over recordings of the given speakers (round robin).

    A recording holds ``clamp(n_clips // 10, 2, 8)`` clips (the last ones one fewer), with at
    least 3 recordings when there are 3 clips or more, so every split can get one.
    """
    if n_clips <= 0:
        return []
    per = min(max(n_clips // 10, 2), 8)
    n_rec = min(n_clips, max(3, math.ceil(n_clips / per)))
    sizes = [n_clips // n_rec + (1 if r < n_clips % n_rec else 0) for r in range(n_rec)]
    specs = []
    for r, size in enumerate(sizes):
        speaker = speakers[r % len(speakers)]
        rec = r // len(speakers) + 1
        specs += [ClipSpec(corpus, speaker, rec, c + 1, annotated, seconds) for c in range(size)]
    return specs


def assign_splits(specs: Sequence[ClipSpec]) -> dict[str, str]:
    """``{clip_id: split}`` by whole recordings, about 80/10/10.

    Test and val take the latest recordings of speakers that keep a train recording, test
    first, until it holds at least 2 clips (when the corpus has 6 or more). Three or more
    recordings give three non-empty splits.
    """
    recs: dict[str, list[ClipSpec]] = {}
    for s in specs:
        recs.setdefault(s.recording_id, []).append(s)
    order = list(recs)
    n = len(order)
    n_test = max(1, round(0.1 * n)) if n >= 2 else 0
    n_val = max(1, round(0.1 * n)) if n >= 3 else 0
    left = {}
    for r in order:
        left[recs[r][0].speaker] = left.get(recs[r][0].speaker, 0) + 1
    split = dict.fromkeys(order, "train")

    def take(name: str, count: int, min_clips: int) -> None:
        taken, clips = 0, 0
        for strict in (True, False):
            for r in reversed(order):
                if taken >= count and clips >= min_clips:
                    return
                if split[r] != "train" or sum(v == "train" for v in split.values()) <= 1:
                    continue
                spk = recs[r][0].speaker
                if strict and left[spk] <= 1:
                    continue
                split[r] = name
                left[spk] -= 1
                taken += 1
                clips += len(recs[r])

    take("test", n_test, 2 if len(specs) >= 6 else 0)
    take("val", n_val, 0)
    return {s.clip_id: split[s.recording_id] for s in specs}


def _streams(seed: int, spec: ClipSpec, n: int) -> list[np.random.Generator]:
    root = np.random.SeedSequence(
        [seed, _CORPUS_CODE.get(spec.corpus, 0), spec.speaker, spec.recording, spec.clip]
    )
    return [np.random.default_rng(s) for s in root.spawn(n)]


def _recording_setup(seed: int, spec: ClipSpec) -> tuple[tuple[str, ...], float]:
    """Landmarks (topic) and tempo factor of the recording a clip belongs to."""
    code = _CORPUS_CODE.get(spec.corpus, 0)
    rng = np.random.default_rng(np.random.SeedSequence([seed, code, spec.speaker, spec.recording]))
    entities = lexicon()["entity"]
    topic = tuple(entities[i] for i in sorted(rng.choice(len(entities), _TOPIC_SIZE, False)))
    return topic, float(rng.uniform(0.95, 1.05))


def _rounded(intervals: list[LabelInterval]) -> list[LabelInterval]:
    """Times on the millisecond grid of ``labels.tsv`` (what is written is what drove the
    motion); intervals that vanish are dropped."""
    out = []
    for iv in intervals:
        s, e = round(iv.start, 3), round(iv.end, 3)
        if e > s:
            out.append(LabelInterval(iv.group, s, e, iv.value))
    return out


def synthesize_clip(
    spec: ClipSpec,
    style: SpeakerStyle,
    seed: int = 0,
    label_noise: float = 0.0,
    voice: NeuralVoice | None = None,
    independent_forms: float = 0.0,
) -> Clip:
    """Generate one clip: words, labels, motion at 30 fps and 16 kHz audio.

    Labels are computed for unannotated clips too (they drive the motion) but not attached.
    ``label_noise`` only changes the attached labels, never the motion. ``independent_forms``:
    the share of gestures whose form groups are drawn independently of the words and of each
    other (:func:`~gesturegen.corpora.synthetic.planner.independent_form`). With a ``voice``
    (:func:`gesturegen.corpora.synthetic.tts.load_voice`) the transcript is spoken by it and
    the words, labels and motion follow its timing; without, the built-in speech-like audio.
    """
    words_rng, plan_rng, motion_rng, audio_rng, noise_rng = _streams(seed, spec, 5)
    topic, tempo = _recording_setup(seed, spec)
    if voice is None:
        utterance = generate_utterance(spec.seconds, style.speaking_rate * tempo, words_rng, topic)
        audio = synthesize_speech(utterance, style, audio_rng, SAMPLE_RATE)
    else:
        from gesturegen.corpora.synthetic.spoken import speak_utterance

        utterance, audio = speak_utterance(
            spec.seconds, style, tempo, words_rng, audio_rng, voice, topic, SAMPLE_RATE
        )
    words = [
        WordTiming(round(w.start, 3), round(w.end, 3), w.word) for w in utterance.word_timings()
    ]
    labels = _rounded(plan_labels(utterance, style, plan_rng, independent_forms))
    positions = motion_from_labels(labels, words, spec.seconds, SOURCE_FPS, style, motion_rng)
    written = None
    if spec.annotated:
        written = _rounded(add_label_noise(labels, label_noise, spec.seconds, noise_rng))
    meta = {"recording": spec.recording_id, "generator": "gesturegen synth", "seed": seed}
    if spec.annotated:
        meta["label_noise"] = label_noise
    if independent_forms > 0.0:
        meta["independent_forms"] = independent_forms
    if voice is not None:
        from gesturegen.corpora.synthetic.tts import ENGINE, VOICE

        meta["speech"] = f"{ENGINE}:{VOICE}"
    return Clip(
        clip_id=spec.clip_id,
        positions=positions,
        fps=SOURCE_FPS,
        audio=audio,
        sample_rate=SAMPLE_RATE,
        words=words,
        labels=written,
        speaker=style.speaker,
        corpus=spec.corpus,
        language="en",
        extra_meta=meta,
    )


def synthesize_corpus(
    corpus_dir: str | Path,
    specs: Sequence[ClipSpec],
    styles: dict[int, SpeakerStyle],
    seed: int = 0,
    label_noise: float = 0.0,
    progress: tqdm | None = None,
    voice: NeuralVoice | None = None,
    independent_forms: float = 0.0,
    all_train: bool = False,
) -> dict:
    """Write the clips of ``specs`` and ``splits.json`` into ``corpus_dir``, one clip at a time.

    ``voice``: the neural voice that speaks the clips (``None``: built-in speech-like audio).
    ``independent_forms``: see :func:`synthesize_clip`. ``all_train``: every clip in the
    train split (the judge corpus) instead of :func:`assign_splits`.

    The corpus is built in a hidden temporary folder next to ``corpus_dir`` and renamed when
    complete, so an interrupted run never leaves a corpus that looks whole.

    Returns:
        ``{"path", "corpus", "clips", "seconds", "speakers", "splits": {split: clips}}``.
    """
    final = Path(corpus_dir)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.tmp{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        seconds = 0.0
        for spec in specs:
            clip = synthesize_clip(
                spec, styles[spec.speaker], seed, label_noise, voice, independent_forms
            )
            validate_clip(clip, tmp / clip.clip_id)
            write_clip(tmp, clip)
            seconds += clip.duration
            if progress is not None:
                progress.update(1)
        splits = (
            dict.fromkeys((s.clip_id for s in specs), "train")
            if all_train
            else assign_splits(specs)
        )
        write_splits(tmp, splits)
        if final.exists():
            old = final.parent / f".{final.name}.old{os.getpid()}"
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old)
        else:
            os.replace(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    counts = {name: sum(v == name for v in splits.values()) for name in ("train", "val", "test")}
    return {
        "path": str(final),
        "corpus": specs[0].corpus if specs else "",
        "clips": len(specs),
        "seconds": round(seconds, 3),
        "speakers": sorted({styles[s.speaker].speaker for s in specs}),
        "splits": counts,
    }


def synthesize_corpora(
    out_dir: str | Path,
    annotated_clips: int = 16,
    unannotated_clips: int = 48,
    speakers: int = 4,
    seconds: float = 20.0,
    seed: int = 0,
    label_noise: float = 0.0,
    progress: bool = True,
    voice: str = "synthetic",
    independent_forms: float = 0.0,
    judge_clips: int = 0,
    guide_clips: int = 0,
) -> dict:
    """Write the annotated corpus to ``OUT/saga`` and the unannotated one to ``OUT/bige``
    (and with ``judge_clips`` a judge corpus to ``OUT/judge``).

    Args:
        out_dir: output folder (created).
        annotated_clips: clips of the SaGA-like corpus (``labels.tsv``, all 17 groups but
            the derived ``entity_occurrence``); 0 skips it.
        unannotated_clips: clips of the BiGe-like corpus (no labels); 0 skips it.
        speakers: number of speaker styles (see :func:`corpus_speakers`).
        seconds: length of every clip.
        seed: run seed; the same seed gives byte-identical files.
        label_noise: probability per label interval of a wrong value or shifted times.
        progress: show a tqdm progress bar on stderr.
        voice: ``"synthetic"`` (built-in speech-like audio), ``"tts"`` (the transcript spoken
            by the neural voice of the ``tts`` extra) or ``"auto"`` (``tts`` when installed).
        independent_forms: in the annotated corpus, the share of gestures whose form groups
            (practice, position, hand shape, wrist distance, extent) are drawn independently
            of the words and of each other, so every group must be read from its own label;
            the unannotated corpus keeps the words' forms. 0 (the default) draws none.
        judge_clips: clips of a third, annotated corpus ``OUT/judge`` (``synth-judge``) for
            the evaluation recogniser alone (``recognizer.corpus``): the annotated corpus's
            speakers and forms, its own random streams (no clip repeats one of ``OUT/saga``),
            every clip in the train split, always the built-in speech-like audio (the
            recogniser reads motion and labels only; the words' timing differs from a
            neural voice's, the gestures' kinds and forms do not). 0 (the default) skips it.
        guide_clips: the same for ``OUT/guide`` (``synth-guide``, ``recognizer.guide_corpus``),
            from streams of its own again: no clip repeats one of the judge corpus.

    Returns:
        ``{"out_dir", "clips", "seconds", "voice", "speech", "corpora": {"saga": {...},
        "bige": {...}}}`` with the per-corpus summaries of :func:`synthesize_corpus`
        (and ``"judge"``, ``"guide"``; skipped corpora absent); ``voice`` is ``"tts"`` or ``"synthetic"`` (what was used),
        ``speech`` the line of :func:`~gesturegen.corpora.synthetic.tts.speech_line`.

    Raises:
        UserError: a count, length, seed or noise level out of range, ``out_dir`` is a file,
            an unknown voice, or ``voice="tts"`` without the extra.
    """
    from gesturegen.corpora.synthetic.tts import load_voice, resolve_voice, speech_line

    _check(
        (annotated_clips, unannotated_clips, judge_clips, guide_clips),
        speakers,
        seconds,
        seed,
        label_noise,
        independent_forms,
    )
    use_tts = resolve_voice(voice)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    neural = load_voice() if use_tts else None
    styles = {i: speaker_style(i, seed) for i in range(1, speakers + 1)}
    annotated_spk, all_spk = corpus_speakers(speakers)
    jobs = [
        (
            ANNOTATED_DIR,
            plan_corpus(ANNOTATED_CORPUS, annotated_clips, annotated_spk, seconds, True),
        ),
        (
            UNANNOTATED_DIR,
            plan_corpus(UNANNOTATED_CORPUS, unannotated_clips, all_spk, seconds, False),
        ),
    ]
    extra = [
        (JUDGE_DIR, plan_corpus(JUDGE_CORPUS, judge_clips, annotated_spk, seconds, True)),
        (GUIDE_DIR, plan_corpus(GUIDE_CORPUS, guide_clips, annotated_spk, seconds, True)),
    ]
    corpora = {}
    with tqdm(
        total=annotated_clips + unannotated_clips + judge_clips + guide_clips,
        disable=not progress,
        unit="clip",
        desc="synth",
        dynamic_ncols=True,
    ) as bar:
        for folder, specs in jobs:
            if specs:
                share = independent_forms if folder == ANNOTATED_DIR else 0.0
                corpora[folder] = synthesize_corpus(
                    out / folder, specs, styles, seed, label_noise, bar, neural, share
                )
                logger.debug("synth: wrote %s", corpora[folder])
        for folder, specs in extra:  # the recognisers' own corpora
            if specs:
                corpora[folder] = synthesize_corpus(
                    out / folder, specs, styles, seed, label_noise, bar, None, 0.0, all_train=True
                )
    return {
        "out_dir": str(out),
        "clips": sum(c["clips"] for c in corpora.values()),
        "seconds": round(sum(c["seconds"] for c in corpora.values()), 3),
        "voice": "tts" if use_tts else "synthetic",
        "speech": speech_line(use_tts),
        "corpora": corpora,
    }


def _check(counts, speakers, seconds, seed, label_noise, independent_forms) -> None:
    if min(counts) < 0:
        raise UserError("clip counts must be >= 0")
    if sum(counts) == 0:
        raise UserError(
            "nothing to write: --annotated-clips, --unannotated-clips, --judge-clips and "
            "--guide-clips are all 0"
        )
    if speakers < 1:
        raise UserError(f"--speakers must be >= 1, got {speakers}")
    if not (MIN_SECONDS <= seconds <= MAX_SECONDS):
        raise UserError(f"--seconds must be in [{MIN_SECONDS:g}, {MAX_SECONDS:g}], got {seconds}")
    if seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")
    if not (0.0 <= label_noise <= 1.0):
        raise UserError(f"--label-noise must be in [0, 1], got {label_noise}")
    if not (0.0 <= independent_forms <= 1.0):
        raise UserError(f"--independent-forms must be in [0, 1], got {independent_forms}")
