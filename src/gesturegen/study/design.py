"""The balanced, randomised design of a study: which rater sees which stimuli, in which order.

:func:`build_design` turns a list of conditions and clips into the public
:class:`~gesturegen.study.layout.StudyDesign` (``study.json``) and the private
:class:`~gesturegen.study.layout.StudyKey` (``private/key.json``). It renders nothing; ``study
make`` renders one video per stimulus of the key.

Balance (``k`` conditions, ``n`` clips, sequence ``s``, slot ``j`` of a sequence):

* ``rating``: a sequence has ``k * r`` trials, ``r = ceil(n / k)``; slot ``j`` shows condition
  ``j mod k`` on clip ``(j + s) mod n``. Every sequence sees every condition ``r`` times and
  every clip ``floor`` or ``ceil(k r / n)`` times; over ``n`` sequences (a full set) every
  (condition, clip) appears exactly ``r`` times.
* ``pairwise``: the ``P = k (k - 1) / 2`` condition pairs take the place of the conditions
  (``r = ceil(n / P)``; ``P * r`` trials, pair ``j mod P``, clip ``(j + s) mod n``). The side of a
  pair flips with ``(j // P + s // n) mod 2``, so over ``2 n`` sequences every (pair, clip) is
  shown as often in one order as in the other.
* ``match``: like ``rating`` (condition ``j mod k``, clip ``(j + s) mod n``); the trial shows that
  motion twice, once with its own speech and once with the speech of clip ``(clip + d) mod n``,
  ``d = 1 + (s + j // k) mod (n - 1)``; the matched side flips as in ``pairwise``. With
  ``descriptions``, a sequence also gets one control trial (one stimulus, two descriptions) for
  each of its (condition, clip) stimuli that has a description; which position holds the true
  description flips the same way.

The seed permutes conditions and clips before the rotation (so different seeds give different
Latin squares), shuffles the trial order of every sequence, and numbers trials and stimuli in a
random order, so that an id says nothing about a trial's role.

Attention checks (``checks_per_sequence`` per sequence, ordinary-looking trials; key ``checks``
says what an attentive rater answers):

* ``pairwise``: a real stimulus vs a still (``kind="frozen"``) figure of the same motion and
  speech; ``{"sign": -1}`` when the real one is left, ``{"sign": 1}`` when right.
* ``rating``: a still figure alone; ``{"max": 30}``.
* ``match``: the matched real stimulus vs a still figure of the same motion with the same speech.
  Both play the same speech, so the rater's task looks exactly like a real trial, and a figure
  that does not move cannot fit the speech better than one that gestures to it: an attentive
  rater picks the moving one (``{"sign": ±1}``). A silent stimulus was rejected: with the audio
  gone the question "which fits the speech" has no honest answer, and a rater would notice.

A frozen stimulus's key names the condition and clip whose first pose is held still (``study
make`` renders it), with the clip's own speech.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from gesturegen.errors import UserError
from gesturegen.study.layout import TYPES, StimulusKey, StudyDesign, StudyKey, Trial

QUESTIONS = {
    "pairwise": "Which character's motion looks more like the motion of a real person?",
    "rating": "How human-like does the character's motion look? (0 = not at all, 100 = completely)",
    "match": "In which video do the character's gestures fit the speech better?",
}
INSTRUCTIONS = {
    "pairwise": (
        "You will see pairs of short videos of a talking character. Watch both videos of a pair "
        "to the end, then say which character moves more like a real person, and how clearly. "
        "Judge the motion only, not the look of the character. There are no right or wrong "
        "answers, but some pairs check that you are watching."
    ),
    "rating": (
        "You will see short videos of a talking character, one at a time. Watch each video to the "
        "end, then rate how human-like the motion looks on a slider from 0 (not at all) to 100 "
        "(completely). Judge the motion only, not the look of the character. Some videos check "
        "that you are watching."
    ),
    "match": (
        "You will see pairs of short videos of a talking character. Both videos of a pair show the "
        "same kind of motion; listen to the speech and say in which video the gestures fit the "
        "speech better (its rhythm and its content), and how clearly. Some screens instead show "
        "one video and two descriptions: pick the description that fits the gestures. Some "
        "screens check that you are watching."
    ),
}
CHECK_RATING_MAX = 30  # a still figure rated above this fails the check (out of 100)


@dataclass(frozen=True)
class _Slot:
    """One trial before numbering: stimulus keys left to right, optional descriptions and role."""

    stimuli: tuple[StimulusKey, ...]
    descriptions: tuple[str, ...] = ()
    check: dict | None = None
    correct: int | None = None


def build_design(
    study_type: str,
    conditions: list[str] | tuple[str, ...],
    clips: list[str] | tuple[str, ...],
    *,
    seed: int = 0,
    n_sequences: int | None = None,
    checks_per_sequence: int = 2,
    descriptions: dict[str, tuple[str, str]] | None = None,
    question: str | None = None,
    instructions: str | None = None,
) -> tuple[StudyDesign, StudyKey]:
    """Build a balanced, randomised study design and its private key.

    Args:
        study_type: ``pairwise``, ``rating`` or ``match``.
        conditions: the compared conditions (names, unique, no ``/``), in the order the user gave.
        clips: the clips every condition was generated for (names, unique, no ``/``).
        seed: the seed of every random choice (same seed, same design).
        n_sequences: how many sequences (one per rater, round robin); default one full set,
            ``2 * len(clips)`` for ``pairwise`` and ``match``, ``len(clips)`` for ``rating``.
            Other counts keep each sequence balanced but the full-set balance only as far as the
            count allows.
        checks_per_sequence: attention-check trials per sequence (0 for none).
        descriptions: ``match`` only: ``"<condition>/<clip>" -> (true description, foil)`` for
            control trials.
        question: the question every trial asks (default: one per type).
        instructions: the instructions page (default: one per type).

    Returns:
        ``(design, key)``: stimulus ids ``S0001...`` with files ``stimuli/S0001.mp4``, trial ids
        ``T0001...``; every trial belongs to one sequence.

    Raises:
        UserError: unknown type, no clips, fewer than 2 conditions (pairwise) or clips (match),
            duplicate or malformed names, bad counts, or descriptions that name an unknown
            condition or clip or are not two different texts.
    """
    conditions, clips = _check_inputs(
        study_type, conditions, clips, n_sequences, checks_per_sequence, descriptions
    )
    rng = np.random.default_rng(seed)
    cond_order = [conditions[i] for i in rng.permutation(len(conditions))]
    clip_order = [clips[i] for i in rng.permutation(len(clips))]
    n_clips = len(clips)
    full_set = n_clips if study_type == "rating" else 2 * n_clips
    n_seq = full_set if n_sequences is None else n_sequences

    sequences: list[list[_Slot]] = []
    for s in range(n_seq):
        if study_type == "pairwise":
            slots = _pairwise_slots(cond_order, clip_order, s)
        elif study_type == "rating":
            slots = _rating_slots(cond_order, clip_order, s)
        else:
            slots = _match_slots(cond_order, clip_order, s, descriptions or {})
        slots += _check_slots(study_type, cond_order, clip_order, s, checks_per_sequence)
        sequences.append([slots[i] for i in rng.permutation(len(slots))])

    return _number(study_type, sequences, conditions, seed, rng, question, instructions)


def _check_inputs(
    study_type: str,
    conditions: list[str] | tuple[str, ...],
    clips: list[str] | tuple[str, ...],
    n_sequences: int | None,
    checks_per_sequence: int,
    descriptions: dict[str, tuple[str, str]] | None,
) -> tuple[list[str], list[str]]:
    if study_type not in TYPES:
        raise UserError(f"study type {study_type!r}: unknown (use one of {', '.join(TYPES)})")
    conditions, clips = [str(c) for c in conditions], [str(c) for c in clips]
    for what, names in (("condition", conditions), ("clip", clips)):
        for name in names:
            if not name.strip() or "/" in name:
                raise UserError(f"{what} name {name!r}: must be non-empty and contain no '/'")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise UserError(f"{what} names must be unique: {', '.join(dup)} given more than once")
    if not conditions:
        raise UserError("study: no conditions given")
    if not clips:
        raise UserError("study: no clips given")
    if study_type == "pairwise" and len(conditions) < 2:
        raise UserError(f"pairwise study: needs at least 2 conditions, got {len(conditions)}")
    if study_type == "match" and len(clips) < 2:
        raise UserError(
            f"match study: needs at least 2 clips (mismatched speech comes from another clip), "
            f"got {len(clips)}"
        )
    if n_sequences is not None and (not isinstance(n_sequences, int) or n_sequences < 1):
        raise UserError(f"n_sequences: must be a positive integer, got {n_sequences!r}")
    if not isinstance(checks_per_sequence, int) or checks_per_sequence < 0:
        raise UserError(
            f"checks_per_sequence: must be an integer >= 0, got {checks_per_sequence!r}"
        )
    if descriptions:
        if study_type != "match":
            raise UserError(f"descriptions: only for match studies, not {study_type}")
        for name, pair in descriptions.items():
            cond, _, clip = str(name).partition("/")
            if cond not in conditions or clip not in clips:
                raise UserError(
                    f"descriptions: key {name!r} must be '<condition>/<clip>' with a known "
                    f"condition and clip"
                )
            if (
                not isinstance(pair, (tuple, list))
                or len(pair) != 2
                or not all(isinstance(t, str) and t.strip() for t in pair)
                or pair[0].strip() == pair[1].strip()
            ):
                raise UserError(
                    f"descriptions[{name!r}]: must be two different non-empty texts (true, foil)"
                )
    return conditions, clips


def _real(condition: str, clip: str, audio_clip: str | None = None) -> StimulusKey:
    return StimulusKey(condition, clip, clip if audio_clip is None else audio_clip, "real")


def _ident(stim: StimulusKey) -> tuple[str, str, str, str]:
    """What makes two stimuli the same video: (condition, clip, audio clip, kind)."""
    return (stim.condition, stim.clip, stim.audio_clip, stim.kind)


def _pairwise_slots(conds: list[str], clips: list[str], s: int) -> list[_Slot]:
    pairs = list(itertools.combinations(conds, 2))
    n = len(clips)
    reps = math.ceil(n / len(pairs))
    slots = []
    for j in range(len(pairs) * reps):
        a, b = pairs[j % len(pairs)]
        clip = clips[(j + s) % n]
        if (j // len(pairs) + s // n) % 2:
            a, b = b, a
        slots.append(_Slot((_real(a, clip), _real(b, clip))))
    return slots


def _rating_slots(conds: list[str], clips: list[str], s: int) -> list[_Slot]:
    k, n = len(conds), len(clips)
    reps = math.ceil(n / k)
    return [_Slot((_real(conds[j % k], clips[(j + s) % n]),)) for j in range(k * reps)]


def _match_slots(
    conds: list[str], clips: list[str], s: int, descriptions: dict[str, tuple[str, str]]
) -> list[_Slot]:
    k, n = len(conds), len(clips)
    reps = math.ceil(n / k)
    slots = []
    for j in range(k * reps):
        cond, clip_i = conds[j % k], (j + s) % n
        clip = clips[clip_i]
        other = clips[(clip_i + 1 + (s + j // k) % (n - 1)) % n]
        matched, mismatched = _real(cond, clip), StimulusKey(cond, clip, other, "mismatched")
        flip = (j // k + s // n) % 2 == 1
        slots.append(_Slot((mismatched, matched) if flip else (matched, mismatched)))
        pair = descriptions.get(f"{cond}/{clip}")
        if pair is not None:
            true, foil = pair[0].strip(), pair[1].strip()
            slots.append(
                _Slot(
                    (matched,),
                    (foil, true) if flip else (true, foil),
                    correct=1 if flip else 0,
                )
            )
    return slots


def _check_slots(
    study_type: str, conds: list[str], clips: list[str], s: int, count: int
) -> list[_Slot]:
    k, n = len(conds), len(clips)
    slots = []
    for i in range(count):
        t = s * count + i
        cond, clip = conds[t % k], clips[(t + s) % n]
        frozen = StimulusKey(cond, clip, clip, "frozen")
        if study_type == "rating":
            slots.append(_Slot((frozen,), check={"max": CHECK_RATING_MAX}))
        elif (s + i) % 2:
            slots.append(_Slot((frozen, _real(cond, clip)), check={"sign": 1}))
        else:
            slots.append(_Slot((_real(cond, clip), frozen), check={"sign": -1}))
    return slots


def _number(
    study_type: str,
    sequences: list[list[_Slot]],
    conditions: list[str],
    seed: int,
    rng: np.random.Generator,
    question: str | None,
    instructions: str | None,
) -> tuple[StudyDesign, StudyKey]:
    """Give stimuli and trials ids in a random order; build the design and the key."""
    unique: dict[tuple[str, str, str, str], StimulusKey] = {}
    for slots in sequences:
        for slot in slots:
            for stim in slot.stimuli:
                unique.setdefault(_ident(stim), stim)
    order = list(unique)
    stim_ids = {order[i]: f"S{n + 1:04d}" for n, i in enumerate(rng.permutation(len(order)))}
    flat = [(q, p) for q, slots in enumerate(sequences) for p in range(len(slots))]
    trial_no = {flat[i]: n + 1 for n, i in enumerate(rng.permutation(len(flat)))}
    width = max(4, len(str(len(flat))))

    trials: dict[str, Trial] = {}
    seq_ids: list[list[str]] = []
    checks: dict[str, dict] = {}
    correct: dict[str, int] = {}
    for q, slots in enumerate(sequences):
        ids = []
        for p, slot in enumerate(slots):
            tid = f"T{trial_no[(q, p)]:0{width}d}"
            stims = tuple(stim_ids[_ident(x)] for x in slot.stimuli)
            trials[tid] = Trial(tid, stims, slot.descriptions)
            if slot.check is not None:
                checks[tid] = dict(slot.check)
            if slot.correct is not None:
                correct[tid] = slot.correct
            ids.append(tid)
        seq_ids.append(ids)
    trials = dict(sorted(trials.items()))
    by_id = sorted((sid, unique[ident]) for ident, sid in stim_ids.items())
    design = StudyDesign(
        type=study_type,
        question=question if question is not None else QUESTIONS[study_type],
        instructions=instructions if instructions is not None else INSTRUCTIONS[study_type],
        trials=trials,
        sequences=seq_ids,
        stimuli={sid: f"stimuli/{sid}.mp4" for sid, _ in by_id},
    )
    key = StudyKey(
        stimuli=dict(by_id),
        checks=dict(sorted(checks.items())),
        conditions=list(conditions),
        correct=dict(sorted(correct.items())),
        seed=int(seed),
    )
    return design, key
