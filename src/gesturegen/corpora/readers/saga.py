"""SaGA-style ELAN corpora -> annotated corpus clips (``gesturegen import saga SRC OUT``).

Raw layout (one recording = one clip; the clip id is the recording name)::

    SRC/
      <rec>.eaf              ELAN annotation with the SaGA tiers (below)
      <rec>.wav              audio; or a video <rec>.mp4 / <rec>.mov.mp4 / <rec>.mov whose
                             sound track is extracted with imageio_ffmpeg's ffmpeg
      <rec>.motion.npz       keypoints in our layout: positions (T, 53, 3), fps,
                             [confidence (T, 53)], [joint_names] (e.g. from `gesturegen track`)
        or <rec>.npy         tracking array (T, 53, 3); its frame rate must be given
                             (``tracking_fps`` / ``--tracking-fps``)
      <rec>.en.txt           optional English translation, lines ``start;end;sentence``
        or english/<rec>.eaf.txt_converted.txt   (the reference layout, ``RS;start;end;sentence``)

Times in the sentence file are seconds or milliseconds (``sentence_units``; ``auto`` takes
milliseconds when the largest end time cannot be seconds of this recording, i.e. exceeds
1.2 x its duration + 5). Each sentence's time is spread over its words by letter count.

Tiers (resolved by :func:`gesturegen.io.saga_tiers.resolve_tiers`, the one resolver
``generate --labels file.eaf`` uses too: names compared case-insensitively without
spaces/dots, so ``R.G.Right.Phase`` and ``R.G.Right Phase`` are the same; known typos
accepted):

* ``R.G.{Left,Right}.Phase``, ``.Phrase``, ``.HandShapeShape``, ``.WristDistance``,
  ``.Extent``, ``.Practice`` -> phase, phrase, hand shape, wrist distance, extent, practice;
* ``R.S.Form``: the German words (one interval per word; several words in one interval are
  spread over it by letter count);
* ``R.S.Semantic Feature`` (also "Sematic"): spoken semantic features;
* ``R.G.Left Semantic`` / ``R.G.Right Semantic`` (also "Sematic", dotted forms);
* an English word or sentence tier parallel to R.S.Form: a name containing "english" /
  "englisch" or ending in ``.en`` / ``_en`` (e.g. ``R.S.Form.en``);
* a tier named after a label group (``phase_right``, ``Spoken Entity``): that group's values
  (an unknown value is an error there).

Derived labels (the paper, section 3, "given the presence of an entity, relative position, or
gesture relative position label"): a semantic interval's *value* names its feature kind
(:func:`~gesturegen.corpora.readers.lexicons.semantic_kinds`). For an interval of a lexicon
kind, the words of R.S.Form within one second before and after it (``window_s``) are looked up
in that lexicon only (:mod:`~gesturegen.corpora.readers.lexicons`):

* spoken ``Entity`` -> ``spoken_entity`` (entity lexicon);
* spoken ``RelPos`` -> ``spoken_position`` (position lexicon);
* gesture ``RelPos`` (left / right) -> ``gesture_position_left`` / ``_right``;
* any other feature (``Shape``, ``Size``, ``Direction``, ..., and ``Entity`` on a gesture tier)
  gives no label; such intervals are counted per value.

The majority class labels the interval; a tie gives no label. Intervals that get no label are
dropped. The share classified is counted per kind and reported in the import summary and in
each clip's ``meta.json`` (``semantic_kinds``); the paper reached 96% over its entity and
position intervals. Every other label value goes through the schema (``load_schema().encode``);
unknown values are counted, reported and dropped.

Annotated groups (review L4): a clip annotates only the groups it has a tier for (the hand
label tiers found; ``spoken_entity``/``spoken_position`` when there is a spoken semantic tier
and a transcript; ``gesture_position_<hand>`` when there is that hand's semantic tier). Every
other group is ``-1`` (not given) in training, not ``0`` (nothing); ``meta.json`` lists the
annotated groups (``annotated_groups``).

Transcript: the German words are kept. An English translation comes from a parallel tier, the
sentence file, or the ``translator`` hook (a callable German sentence -> English sentence; none
is bundled). ``transcript="auto"`` writes English to ``words.tsv`` when there is one (the
reference trained on the translation) and German otherwise; the other language goes to
``words.<lang>.tsv`` in the clip folder. ``meta.json`` records ``language`` and ``transcripts``.

Splits: by recording, seeded shuffle, about 84/8/8 (the paper: 21/2/2 videos); an existing
``splits.json`` in OUT is kept.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gesturegen.corpora.readers.common import (
    DEFAULT_FPS_OUT,
    SAMPLE_RATE,
    ImportReport,
    assign_splits,
    clip_words,
    find_audio,
    fit_audio,
    load_audio_file,
    sanitize_id,
)
from gesturegen.corpora.readers.lexicons import (
    ENTITIES,
    POSITIONS,
    load_lexicon,
    semantic_kinds,
    vote,
)
from gesturegen.errors import UserError, one_line
from gesturegen.io.corpus_folder import motion_arrays, validate_clip, write_clip
from gesturegen.io.npz import numbers, read_npz
from gesturegen.io.saga_tiers import (
    SagaTiers,
    label_tier,
    open_eaf,
    resolve_tiers,
    tier_intervals,
)
from gesturegen.io.word_timings import spread_text
from gesturegen.labels import load_schema
from gesturegen.records import Clip, LabelInterval, WordTiming
from gesturegen.skeleton import UPPER_BODY, resample

Translator = Callable[[str], str]
"""German sentence -> English sentence (the pluggable translation hook)."""

PAPER_CLASSIFIED_SHARE = 0.96


SEMANTIC_KINDS = ("spoken_entity", "spoken_position", "gesture_position")
"""The counted kinds of semantic interval: (tier, lexicon) pairs that give a label group."""

KIND_TITLES = {
    "spoken_entity": "spoken entity",
    "spoken_position": "spoken relative position",
    "gesture_position": "gesture relative position",
}


@dataclass
class KindCount:
    """Semantic intervals of one kind: how many, how many the lexicon classified, ties."""

    intervals: int = 0
    classified: int = 0
    ties: int = 0

    @property
    def share(self) -> float:
        return self.classified / self.intervals if self.intervals else float("nan")


@dataclass
class SagaStats:
    """Lexicon coverage per semantic kind, other semantic features, dropped label values."""

    kinds: dict[str, KindCount] = field(
        default_factory=lambda: {k: KindCount() for k in SEMANTIC_KINDS}
    )
    other: Counter = field(default_factory=Counter)  # value of a feature of no lexicon kind
    unknown: Counter = field(default_factory=Counter)  # (group, value) -> count

    @property
    def semantic(self) -> int:
        """Entity and relative-position intervals (one per kind an interval names)."""
        return sum(k.intervals for k in self.kinds.values())

    @property
    def classified(self) -> int:
        return sum(k.classified for k in self.kinds.values())

    @property
    def ties(self) -> int:
        return sum(k.ties for k in self.kinds.values())

    @property
    def share(self) -> float:
        """Classified share over the entity and relative-position intervals (the paper: 96%)."""
        return self.classified / self.semantic if self.semantic else float("nan")

    def add(self, other: SagaStats) -> None:
        for name, count in other.kinds.items():
            mine = self.kinds.setdefault(name, KindCount())
            mine.intervals += count.intervals
            mine.classified += count.classified
            mine.ties += count.ties
        self.other.update(other.other)
        self.unknown.update(other.unknown)

    def to_json(self) -> dict:
        """Per kind ``{intervals, classified, ties}`` (for ``meta.json``)."""
        return {
            name: {"intervals": c.intervals, "classified": c.classified, "ties": c.ties}
            for name, c in self.kinds.items()
        }

    def summary(self) -> str:
        """One line: the classified share per kind, the overall share, the other features."""
        parts = [
            f"{KIND_TITLES.get(name, name)} {c.classified} of {c.intervals} ({100 * c.share:.1f}%)"
            for name, c in self.kinds.items()
            if c.intervals
        ]
        text = (
            f"semantic features classified by the lexicons: {self.classified} of "
            f"{self.semantic} ({100 * self.share:.1f}%; the paper: "
            f"{100 * PAPER_CLASSIFIED_SHARE:.0f}%): " + ", ".join(parts)
        )
        text += f"; {self.ties} tie(s); the rest dropped"
        if self.other:
            values = ", ".join(f"{v!r} x{n}" for v, n in self.other.most_common(6))
            text += f"; {sum(self.other.values())} interval(s) of other features give no label ({values})"
        return text


def _spread_interval(text: str, start: float, end: float) -> list[WordTiming]:
    return spread_text(text, end, voiced=[(start, end)]) if end > start else []


def words_from_intervals(items: Sequence[tuple[float, float, str]]) -> list[WordTiming]:
    """Word timings from ``(start, end, text)`` intervals (text spread by letter count)."""
    out: list[WordTiming] = []
    for start, end, text in items:
        if text.strip():
            out += _spread_interval(text, start, end)
    return sorted(out, key=lambda w: (w.start, w.end))


def read_sentence_file(
    path: str | Path, duration: float, units: str = "auto"
) -> list[tuple[float, float, str]]:
    """``start;end;sentence`` lines (an optional leading tag such as ``RS;`` is ignored).

    Args:
        path: the file.
        duration: the recording's duration in seconds (for ``units="auto"``).
        units: ``"s"``, ``"ms"`` or ``"auto"`` (ms when the largest end exceeds
            ``1.2 * duration + 5``).

    Returns:
        ``(start_s, end_s, sentence)`` tuples.

    Raises:
        UserError: a malformed line (file and line number in the message).
    """
    path = Path(path)
    rows = []
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split(";")
        try:
            float(parts[0])
        except ValueError:
            parts = parts[1:]  # a tag such as "RS"
        if len(parts) < 3:
            raise UserError(f"{path}:{n}: expected start;end;sentence, got {line!r}")
        try:
            start, end = float(parts[0]), float(parts[1])
        except ValueError:
            raise UserError(f"{path}:{n}: start/end are not numbers") from None
        if not (np.isfinite(start) and np.isfinite(end) and start >= 0):
            raise UserError(f"{path}:{n}: start/end must be finite times >= 0")
        if end < start:
            raise UserError(f"{path}:{n}: sentence ends before it starts")
        rows.append((start, end, ";".join(parts[2:]).strip()))
    if units not in ("auto", "s", "ms"):
        raise UserError(f"sentence time units must be auto, s or ms, got {units!r}")
    if units == "ms" or (units == "auto" and rows and max(r[1] for r in rows) > 1.2 * duration + 5):
        rows = [(s / 1000.0, e / 1000.0, t) for s, e, t in rows]
    return rows


def group_sentences(
    items: Sequence[tuple[float, float, str]], max_gap_s: float = 0.8, max_chars: int = 100
) -> list[tuple[float, float, str]]:
    """Join consecutive word intervals into sentences (split at pauses, punctuation, length)."""
    out: list[tuple[float, float, str]] = []
    cur: list[tuple[float, float, str]] = []
    for it in items:
        if not it[2].strip():
            continue
        if cur and (
            it[0] - cur[-1][1] > max_gap_s
            or sum(len(c[2]) + 1 for c in cur) + len(it[2]) > max_chars
            or cur[-1][2].rstrip().endswith((".", "?", "!"))
        ):
            out.append((cur[0][0], cur[-1][1], " ".join(c[2].strip() for c in cur)))
            cur = []
        cur.append(it)
    if cur:
        out.append((cur[0][0], cur[-1][1], " ".join(c[2].strip() for c in cur)))
    return out


def derive_semantic_labels(
    words: Sequence[WordTiming],
    spoken: Sequence[tuple[float, float, str]],
    gesture: dict[str, Sequence[tuple[float, float, str]]],
    language: str = "de",
    window_s: float = 1.0,
) -> tuple[list[LabelInterval], SagaStats]:
    """Entity / relative-position labels from semantic intervals and the words around them.

    Each interval's value names its feature kind (:func:`semantic_kinds`): a spoken entity
    interval is looked up in the entity lexicon only (``spoken_entity``), a spoken relative
    position in the position lexicon only (``spoken_position``), a gesture relative position
    in the position lexicon (``gesture_position_<hand>``); other features give no label.

    Args:
        words: the transcript the lexicons are applied to (sorted by start).
        spoken: ``(start, end, value)`` spoken semantic-feature intervals.
        gesture: ``"left"``/``"right"`` -> gesture semantic intervals.
        language: lexicon language (``de``/``en``).
        window_s: words overlapping ``[start - window_s, end + window_s]`` are looked up.

    Returns:
        The label intervals (spanning each classified semantic interval) and the counts per
        kind.
    """
    lexicons = {kind: load_lexicon(kind, language) for kind in (ENTITIES, POSITIONS)}
    stats = SagaStats()

    def window(start: float, end: float) -> list[str]:
        lo, hi = start - window_s, end + window_s
        return [w.word for w in words if w.end >= lo and w.start <= hi]

    def classify(found: list[str]) -> tuple[str | None, bool]:
        label = vote(found)
        counts = Counter(found).most_common(2)
        tie = len(counts) == 2 and counts[0][1] == counts[1][1]
        return label, tie

    # (intervals, {lexicon kind: (counted kind, label group)}) per tier side
    sides = [(spoken, {ENTITIES: ("spoken_entity",) * 2, POSITIONS: ("spoken_position",) * 2})]
    sides += [
        (items, {POSITIONS: ("gesture_position", f"gesture_position_{hand}")})
        for hand, items in gesture.items()
    ]
    out: list[LabelInterval] = []
    for items, targets in sides:
        for start, end, value in items:
            if not value.strip():
                continue
            named = semantic_kinds(value)
            kinds = [k for k in (ENTITIES, POSITIONS) if k in named and k in targets]
            if not kinds:
                stats.other[value.strip()] += 1
                continue
            ctx = window(start, end)
            for lexicon_kind in kinds:
                counted, group = targets[lexicon_kind]
                count = stats.kinds[counted]
                count.intervals += 1
                label, tie = classify(lexicons[lexicon_kind].match(ctx))
                if label is not None:
                    out.append(LabelInterval(group, start, end, label))
                    count.classified += 1
                elif tie:
                    count.ties += 1
    return out, stats


def encode_tier_labels(
    eaf, tiers: SagaTiers, stats: SagaStats, source: str = ""
) -> list[LabelInterval]:
    """Label intervals of the label tiers (:func:`gesturegen.io.saga_tiers.label_tier`).

    SaGA hand tiers: unknown values are counted in ``stats.unknown`` and dropped. Group tiers
    (named after a label group): an unknown value is an error. Empty values are skipped.
    """
    schema = load_schema()
    out = []
    for tier, group, strict in tiers.label_tiers():
        intervals, unknown = label_tier(eaf, tier, group, schema, strict, source)
        out += intervals
        stats.unknown.update({(group, value): n for value, n in unknown.items()})
    return out


def annotated_groups(tiers: SagaTiers, has_transcript: bool) -> tuple[str, ...]:
    """The label groups a recording with these tiers annotates, in schema order (review L4).

    A hand label group needs its tier; the spoken entity and position groups need a spoken
    semantic tier and a transcript to look words up in; a gesture position group needs that
    hand's semantic tier and a transcript. ``entity_occurrence`` is derived from them. Every
    other group is not given (``-1``).
    """
    groups = set(tiers.annotated)
    if has_transcript and tiers.spoken_semantic:
        groups |= {"spoken_entity", "spoken_position"}
    if has_transcript:
        groups |= {f"gesture_position_{h}" for h, names in tiers.gesture_semantic.items() if names}
    return tuple(n for n in load_schema().names if n in groups)


def _load_motion(rec: Path, stem: str, tracking_fps: float | None):
    npz = rec.parent / f"{stem}.motion.npz"
    npy = rec.parent / f"{stem}.npy"
    conf = None
    if npz.is_file():
        arrays = read_npz(npz, ("positions", "fps"), ("confidence", "joint_names"))
        positions, fps, conf = motion_arrays(npz, arrays)
        names = None
        if "joint_names" in arrays:
            names = tuple(str(n) for n in np.asarray(arrays["joint_names"]).reshape(-1))
        if names is not None and names != UPPER_BODY.names:
            raise UserError(f"{npz}: joint_names differ from the 53-joint layout")
        where = npz
    elif npy.is_file():
        if not tracking_fps:
            raise UserError(f"{npy}: a tracking .npy needs its frame rate (--tracking-fps)")
        try:
            tracked = np.load(npy, allow_pickle=False)
        except Exception as exc:  # EOFError, ValueError (pickle), OSError, ...
            raise UserError(f"{npy}: unreadable tracking array ({one_line(exc, 120)})") from None
        if not isinstance(tracked, np.ndarray):
            tracked.close()
            raise UserError(f"{npy}: an .npz archive, not a tracking array")
        positions = numbers(npy, "tracking array", tracked).astype(np.float32)
        fps, where = float(tracking_fps), npy
    else:
        raise UserError(
            f"{rec.parent / (stem + '.motion.npz')}: no keypoints for {rec.name} "
            f"(expected {stem}.motion.npz or {stem}.npy)"
        )
    if positions.ndim != 3 or positions.shape[1:] != (UPPER_BODY.n_joints, 3):
        raise UserError(
            f"{where}: positions must be (T, {UPPER_BODY.n_joints}, 3), got {positions.shape}"
        )
    if conf is not None and conf.shape != positions.shape[:2]:
        raise UserError(f"{where}: confidence must be (T, {UPPER_BODY.n_joints})")
    return positions, conf, fps


def _sentence_file(src_dir: Path, stem: str) -> Path | None:
    for p in (
        src_dir / f"{stem}.en.txt",
        src_dir / f"{stem}.english.txt",
        src_dir / "english" / f"{stem}.eaf.txt_converted.txt",
        src_dir / "english" / f"{stem}.txt",
    ):
        if p.is_file():
            return p
    return None


def read_saga_recording(
    eaf_path: str | Path,
    *,
    fps_out: float | None = DEFAULT_FPS_OUT,
    speaker: str | None = None,
    tracking_fps: float | None = None,
    transcript: str = "auto",
    window_s: float = 1.0,
    translator: Translator | None = None,
    sentence_units: str = "auto",
    corpus: str = "saga",
    report: ImportReport | None = None,
) -> tuple[Clip, dict[str, list[WordTiming]], SagaStats]:
    """One SaGA recording -> an annotated :class:`Clip` (not yet written).

    Args:
        eaf_path: ``<rec>.eaf`` (its side files are found by stem, see the module doc).
        fps_out: output frame rate (``None`` keeps the tracking rate).
        speaker: speaker id (default: the recording name).
        tracking_fps: frame rate of a ``<rec>.npy`` tracking array.
        transcript: ``auto``, ``de`` or ``en``: the language of ``words.tsv``.
        window_s: half width of the lexicon window around semantic intervals.
        translator: German sentence -> English sentence, used when no translation is given.
        sentence_units: units of the sentence file (``auto``/``s``/``ms``).
        corpus: the ``corpus`` field of ``meta.json``.
        report: receives notes (audio cut, words dropped).

    Returns:
        ``(clip, transcripts {lang: words}, stats)``.
    """
    eaf_path = Path(eaf_path)
    stem = eaf_path.name[: -len(".eaf")] if eaf_path.name.endswith(".eaf") else eaf_path.stem
    eaf = open_eaf(eaf_path)
    tiers = resolve_tiers(list(eaf.get_tier_names()), load_schema())
    if not tiers.found:
        raise UserError(
            f"{eaf_path}: no SaGA tiers found (tiers: {', '.join(eaf.get_tier_names())})"
        )

    positions, conf, fps = _load_motion(eaf_path, stem, tracking_fps)
    if fps_out and abs(fps - fps_out) > 1e-9:
        positions = resample(positions, fps, fps_out)
        conf = resample(conf, fps, fps_out) if conf is not None else None
        fps = float(fps_out)
    n_frames = positions.shape[0]
    duration = (n_frames - 1) / fps
    audio_path = find_audio(stem, [eaf_path.parent])
    if audio_path is None:
        raise UserError(f"{eaf_path.parent / (stem + '.wav')}: no audio or video for {stem}")
    audio = fit_audio(load_audio_file(audio_path), n_frames, fps, SAMPLE_RATE, report, stem)
    limit = max(len(audio) / SAMPLE_RATE, duration)

    # transcripts
    raw_de = tier_intervals(eaf, tiers.words) if tiers.words else []
    transcripts: dict[str, list[WordTiming]] = {}
    if raw_de:
        transcripts["de"] = words_from_intervals(raw_de)
    english_source = None
    if tiers.english:
        transcripts["en"] = words_from_intervals(tier_intervals(eaf, tiers.english))
        english_source = f"tier {tiers.english}"
    elif (sentences := _sentence_file(eaf_path.parent, stem)) is not None:
        rows = read_sentence_file(sentences, limit, sentence_units)
        transcripts["en"] = words_from_intervals(rows)
        english_source = sentences.name
    elif translator is not None and raw_de:
        rows = [(s, e, translator(t)) for s, e, t in group_sentences(raw_de)]
        transcripts["en"] = words_from_intervals(rows)
        english_source = "translator"
    transcripts = {k: clip_words(v, limit, report, f"{stem} ({k})") for k, v in transcripts.items()}
    if transcript == "auto":
        language = "en" if "en" in transcripts else "de"
    elif transcript in ("de", "en"):
        language = transcript
        if language not in transcripts:
            raise UserError(
                f"{eaf_path}: no {language!r} transcript (R.S.Form tier, an English "
                f"tier, {stem}.en.txt or a translator)"
            )
    else:
        raise UserError(f"transcript must be auto, de or en, got {transcript!r}")

    # labels
    stats = SagaStats()
    labels = encode_tier_labels(eaf, tiers, stats, str(eaf_path))
    lex_lang = "de" if "de" in transcripts else "en"
    spoken = [iv for t in tiers.spoken_semantic for iv in tier_intervals(eaf, t)]
    gesture = {
        h: [iv for t in names for iv in tier_intervals(eaf, t)]
        for h, names in tiers.gesture_semantic.items()
    }
    derived, sem = derive_semantic_labels(
        transcripts.get(lex_lang, []), spoken, gesture, lex_lang, window_s
    )
    stats.add(sem)
    annotated = annotated_groups(tiers, has_transcript=bool(transcripts))
    labels = [  # cut to the clip, as its words are
        LabelInterval(iv.group, max(iv.start, 0.0), min(iv.end, limit), iv.value)
        for iv in labels + derived
        if iv.start < limit and iv.end > 0
    ]
    labels.sort(key=lambda iv: (iv.group, iv.start))

    meta = {
        "source": eaf_path.name,
        "audio": audio_path.name,
        "transcripts": sorted(transcripts),
        "english_source": english_source,
        "semantic_intervals": stats.semantic,
        "semantic_classified": stats.classified,
        "semantic_kinds": stats.to_json(),
        "semantic_other": dict(stats.other.most_common()),
    }
    clip = Clip(
        clip_id=sanitize_id(stem),
        positions=positions,
        fps=fps,
        audio=audio,
        sample_rate=SAMPLE_RATE,
        words=transcripts.get(language, []),
        labels=labels,
        speaker=speaker or stem,
        corpus=corpus,
        language=language,
        confidence=conf,
        extra_meta=meta,
        annotated_groups=annotated,
    )
    others = {k: v for k, v in transcripts.items() if k != language}
    return clip, others, stats


def _write_words_file(path: Path, words: Sequence[WordTiming]) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text("".join(f"{w.start:.3f}\t{w.end:.3f}\t{w.word}\n" for w in words), "utf-8")
    os.replace(tmp, path)


def import_saga(
    src: str | Path,
    out: str | Path,
    *,
    fps_out: float | None = DEFAULT_FPS_OUT,
    speaker: str | None = None,
    split_seed: int = 0,
    tracking_fps: float | None = None,
    transcript: str = "auto",
    window_s: float = 1.0,
    translator: Translator | None = None,
    sentence_units: str = "auto",
    corpus: str = "saga",
    progress: bool = True,
) -> ImportReport:
    """Import every ``*.eaf`` in ``src`` (a folder, or one ``.eaf``) into the corpus ``out``.

    See the module docstring for the layout and the label derivation; the keyword arguments
    are those of :func:`read_saga_recording`, plus ``split_seed`` for the split by recording.

    Returns:
        The report; ``stats`` holds ``semantic_intervals`` and ``semantic_classified`` (entity
        and relative-position intervals), ``semantic_ties``, ``semantic_other`` (intervals of
        other features), per kind ``<kind>_intervals`` / ``<kind>_classified`` (kinds:
        :data:`SEMANTIC_KINDS`) and ``unknown_values``.
    """
    src, out = Path(src), Path(out)
    if not src.exists():
        raise UserError(f"{src}: not found")
    files = [src] if src.is_file() else sorted(src.glob("*.eaf"))
    if not files:
        raise UserError(f"{src}: no .eaf files found")
    report = ImportReport()
    total = SagaStats()
    recordings: dict[str, str] = {}
    for path in tqdm(files, desc="import saga", unit="recording", disable=not progress):
        try:
            clip, others, stats = read_saga_recording(
                path,
                fps_out=fps_out,
                speaker=speaker,
                tracking_fps=tracking_fps,
                transcript=transcript,
                window_s=window_s,
                translator=translator,
                sentence_units=sentence_units,
                corpus=corpus,
                report=report,
            )
            validate_clip(clip, out / clip.clip_id)
        except (UserError, ValueError) as exc:
            report.skip(path.name, str(exc))
            continue
        folder = write_clip(out, clip)
        for lang, words in others.items():
            _write_words_file(folder / f"words.{lang}.tsv", words)
        total.add(stats)
        report.written.append(clip.clip_id)
        recordings[clip.clip_id] = clip.clip_id
    if total.semantic or total.other:
        report.note(total.summary())
    if total.unknown:
        items = ", ".join(f"{g}={v!r} x{n}" for (g, v), n in total.unknown.most_common())
        report.note(f"unknown label values dropped: {items}")
    report.stats.update(
        {
            "semantic_intervals": float(total.semantic),
            "semantic_classified": float(total.classified),
            "semantic_ties": float(total.ties),
            "semantic_other": float(sum(total.other.values())),
            "unknown_values": float(sum(total.unknown.values())),
        }
    )
    for name, count in total.kinds.items():
        report.stats[f"{name}_intervals"] = float(count.intervals)
        report.stats[f"{name}_classified"] = float(count.classified)
    if recordings:
        assign_splits(out, recordings, split_seed, report=report)
    return report
