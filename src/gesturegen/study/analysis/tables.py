"""Responses joined with the design and the key: flat arrays per kind of trial.

Attention-check trials and responses of excluded raters are left out. Indices: ``rater`` into
:attr:`StudyData.raters`, ``condition`` / ``first`` / ``second`` into :attr:`StudyData.conditions`
(the key's order), ``clip`` into :attr:`StudyData.clips`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gesturegen.errors import UserError
from gesturegen.study.layout import Response, StudyDesign, StudyKey


@dataclass(frozen=True)
class PairwiseData:
    """Pairwise trials, shape ``(n,)`` each: rater, clip, left and right condition, value -2..2."""

    rater: np.ndarray
    clip: np.ndarray
    first: np.ndarray
    second: np.ndarray
    value: np.ndarray


@dataclass(frozen=True)
class ConditionData:
    """Per-condition answers, shape ``(n,)`` each.

    ``value`` is the rating (0..100) for rating trials, the preference for the matched stimulus
    (-2..2, positive = matched preferred) for match trials, and for control trials 1 (true
    description chosen), 0 (foil chosen) or 0.5 (no preference).
    """

    rater: np.ndarray
    clip: np.ndarray
    condition: np.ndarray
    value: np.ndarray


@dataclass(frozen=True)
class StudyData:
    """The analysable responses of a study."""

    study_type: str
    conditions: list[str]
    clips: list[str]
    raters: list[str]
    pairwise: PairwiseData | None = None
    rating: ConditionData | None = None
    match: ConditionData | None = None
    control: ConditionData | None = None
    skipped: dict[str, int] = field(default_factory=dict)


def _arrays(rows: list[tuple], n: int) -> list[np.ndarray]:
    if not rows:
        return [np.zeros(0, dtype=int)] * (n - 1) + [np.zeros(0)]
    cols = list(zip(*rows, strict=True))
    return [np.asarray(c, dtype=int) for c in cols[:-1]] + [np.asarray(cols[-1], dtype=float)]


def study_tables(
    design: StudyDesign,
    key: StudyKey,
    responses: list[Response],
    *,
    excluded: set[str] | frozenset[str] = frozenset(),
) -> StudyData:
    """Join responses with the design and key.

    Args:
        design: the public design.
        key: the private key.
        responses: stored responses (any order).
        excluded: rater ids to leave out.

    Returns:
        A :class:`StudyData`; ``skipped`` counts responses left out for a reason other than
        exclusion or being a check (unknown trial, value out of range).

    Raises:
        UserError: the key lacks a stimulus the design uses, or a stimulus names a condition
            that is not in the key's ``conditions``.
    """
    conditions = list(key.conditions) or sorted({s.condition for s in key.stimuli.values()})
    cond_index = {c: i for i, c in enumerate(conditions)}
    clips = sorted(
        {s.clip for s in key.stimuli.values()} | {s.audio_clip for s in key.stimuli.values()}
    )
    clip_index = {c: i for i, c in enumerate(clips)}
    raters: dict[str, int] = {}
    pair_rows, rating_rows, match_rows, control_rows = [], [], [], []
    skipped = {"unknown trial": 0, "value out of range": 0}

    def stim(sid: str):  # noqa: ANN202
        s = key.stimuli.get(sid)
        if s is None:
            raise UserError(f"study key: stimulus {sid} of the design is missing from the key")
        if s.kind != "frozen" and s.condition not in cond_index:
            raise UserError(f"study key: stimulus {sid} names unknown condition {s.condition!r}")
        return s

    for r in responses:
        if r.rater_id in excluded or r.trial_id in key.checks:
            continue
        trial = design.trials.get(r.trial_id)
        if trial is None:
            skipped["unknown trial"] += 1
            continue
        v = float(r.value)
        limit = (0.0, 100.0) if design.type == "rating" else (-2.0, 2.0)
        if not limit[0] <= v <= limit[1]:
            skipped["value out of range"] += 1
            continue
        ri = raters.setdefault(r.rater_id, len(raters))
        stims = [stim(s) for s in trial.stimuli]
        if any(s.kind == "frozen" for s in stims):
            continue  # a check trial without an expectation: nothing to learn from it
        clip = clip_index[stims[0].clip]
        if trial.descriptions:
            correct = key.correct.get(r.trial_id)
            if correct is None:
                raise UserError(f"study key: control trial {r.trial_id} has no 'correct' entry")
            chosen_true = 0.5 if v == 0 else float((v > 0) == (correct == 1))
            control_rows.append((ri, clip, cond_index[stims[0].condition], chosen_true))
        elif design.type == "rating" or len(stims) == 1:
            rating_rows.append((ri, clip, cond_index[stims[0].condition], v))
        elif design.type == "match":
            matched = [s.audio_clip == s.clip for s in stims]
            if matched.count(True) != 1:
                skipped["unknown trial"] += 1
                continue
            score = v if matched[1] else -v
            match_rows.append((ri, clip, cond_index[stims[0].condition], score))
        else:
            a, b = cond_index[stims[0].condition], cond_index[stims[1].condition]
            pair_rows.append((ri, clip, a, b, v))
    return StudyData(
        study_type=design.type,
        conditions=conditions,
        clips=clips,
        raters=list(raters),
        pairwise=PairwiseData(*_arrays(pair_rows, 5)) if design.type == "pairwise" else None,
        rating=ConditionData(*_arrays(rating_rows, 4)) if design.type == "rating" else None,
        match=ConditionData(*_arrays(match_rows, 4)) if design.type == "match" else None,
        control=ConditionData(*_arrays(control_rows, 4)) if control_rows else None,
        skipped={k: v for k, v in skipped.items() if v},
    )
