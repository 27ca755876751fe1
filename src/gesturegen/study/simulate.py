"""Simulated raters: answer a study's trials from known condition strengths (for tests and power).

The model (strengths ``s`` on the logit scale, one per condition; ``sigmoid(x) = 1 / (1 + e^-x)``):

* ``pairwise``: the second stimulus is preferred with ``P = sigmoid(s_b - s_a)`` (Bradley-Terry);
  the strength of the preference is 2 when ``|s_b - s_a| + noise * N(0, 1) > 1``, else 1.
  Attentive raters never answer 0 (no preference).
* ``match``: the stimulus with the motion's own speech is preferred over the same motion with
  another clip's speech with ``P = sigmoid(s_c)``: ``s_c = 0`` means the motion does not follow
  its speech at all (chance), ``s_c = 1.4`` gives 80 % matched preferences. Preference strength
  as in ``pairwise`` with margin ``|s_c|``.
* control (description) trials: the true description is chosen with ``P = sigmoid(s_c)``.
* ``rating``: a latent ``N(50 + RATING_SCALE * s_c + rater offset + clip offset, (15 noise)^2)``,
  rater offsets ``N(0, 10^2)``, clip offsets ``N(0, 5^2)``, rounded and clipped to 0..100.
* a still (``frozen``) figure has strength :data:`FROZEN_STRENGTH` (-6): attentive raters prefer
  a moving figure over it with ``P = sigmoid(s_c + 6)`` (about 0.998 at ``s_c = 0``) and rate it
  near 0, so they rarely fail a check.
* careless raters (each rater independently with probability ``careless``) answer uniformly at
  random: -2..2 for two-stimulus and description trials, 0..100 for ratings; they fail a
  ``{"sign": ±1}`` check with probability 3/5 and a ``{"max": 30}`` check with 70/101.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gesturegen.errors import UserError
from gesturegen.study.layout import (
    Response,
    StudyDesign,
    StudyKey,
    add_rater,
    add_response,
    mark_finished,
    open_db,
    read_design,
    read_key,
)

FROZEN_STRENGTH = -6.0  # logit strength of a still figure (a moving one wins with P ~ 0.998)
RATING_SCALE = 15.0  # rating points per unit of strength
RATING_MID = 50.0
RATER_SD = 10.0
CLIP_SD = 5.0
RATING_NOISE_SD = 15.0  # times ``noise``
STRONG_MARGIN = 1.0  # |margin| + noise above this -> preference strength 2


@dataclass(frozen=True)
class SimulationSummary:
    """What :func:`simulate_study` added.

    Attributes:
        study_dir: the study folder.
        raters: simulated raters added.
        careless: how many of them answered at random.
        responses: answers stored.
        seed: the seed used.
        rater_ids: the ids of the added raters.
    """

    study_dir: str
    raters: int
    careless: int
    responses: int
    seed: int
    rater_ids: tuple[str, ...] = ()

    def summary(self) -> str:
        """One line for the command to print."""
        return (
            f"simulated {self.raters} raters ({self.careless} careless, seed {self.seed}): "
            f"{self.responses} responses added to {self.study_dir}"
        )


@dataclass(frozen=True)
class SimulatedRater:
    """One simulated rater: its id, sequence, whether careless, and its answers in order."""

    rater_id: str
    sequence: int
    careless: bool
    answers: tuple[tuple[str, float], ...]  # (trial id, value) in sequence order


def parse_strengths(text: str) -> dict[str, float]:
    """Parse ``"a=1.0,b=0.5"`` into ``{"a": 1.0, "b": 0.5}``.

    Raises:
        UserError: an empty text, an item without ``=``, an empty name, a repeated name or a
            value that is not a finite number.
    """
    out: dict[str, float] = {}
    items = [p.strip() for p in str(text).split(",") if p.strip()]
    if not items:
        raise UserError("strengths: empty (expected NAME=VALUE,NAME=VALUE, e.g. 'a=1.0,b=0')")
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise UserError(f"strengths: {item!r} is not NAME=VALUE (e.g. 'a=1.0,b=0')")
        if name in out:
            raise UserError(f"strengths: condition {name!r} given twice")
        try:
            v = float(value)
        except ValueError:
            raise UserError(f"strengths: {name}={value.strip()!r} is not a number") from None
        if not math.isfinite(v):
            raise UserError(f"strengths: {name}={value.strip()} is not a finite number")
        out[name] = v
    return out


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def _check_strengths(key: StudyKey, strengths: dict[str, float]) -> None:
    missing = [c for c in key.conditions if c not in strengths]
    if missing:
        raise UserError(
            f"strengths: no strength for condition {', '.join(map(repr, missing))} "
            f"(the study compares {', '.join(key.conditions)})"
        )
    extra = [c for c in strengths if c not in key.conditions]
    if extra:
        raise UserError(
            f"strengths: {', '.join(map(repr, extra))} is not a condition of the study "
            f"(it compares {', '.join(key.conditions)})"
        )


def simulate_raters(
    design: StudyDesign,
    key: StudyKey,
    raters: int,
    seed: int,
    strengths: dict[str, float],
    *,
    careless: float = 0.1,
    noise: float = 1.0,
    first_index: int = 0,
) -> list[SimulatedRater]:
    """Answers of ``raters`` simulated raters (pure: no files). See the module docstring.

    Rater ``k`` gets id ``sim-<seed>-<first_index + k>`` and sequence ``(first_index + k) mod
    len(design.sequences)`` (what the database would give when ``first_index`` raters exist).

    Raises:
        UserError: a condition without strength, an unknown name, or bad counts.
    """
    _check_strengths(key, strengths)
    if raters < 0:
        raise UserError(f"raters: must be >= 0, got {raters}")
    if not 0.0 <= careless <= 1.0:
        raise UserError(f"careless: must be a share in 0..1, got {careless}")
    if noise < 0:
        raise UserError(f"noise: must be >= 0, got {noise}")
    if not design.sequences:
        raise UserError("study design: has no sequences")
    offsets = clip_offsets(key, seed)
    n_seq = len(design.sequences)
    return [
        simulate_rater(
            design,
            key,
            first_index + k,
            (first_index + k) % n_seq,
            seed,
            strengths,
            offsets,
            careless=careless,
            noise=noise,
        )  # fmt: skip
        for k in range(raters)
    ]


def clip_offsets(key: StudyKey, seed: int) -> dict[str, float]:
    """The simulated clip effects on ratings, ``N(0, CLIP_SD^2)`` per clip (seeded)."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xC11F])
    clips = sorted({s.clip for s in key.stimuli.values()})
    return dict(zip(clips, map(float, rng.normal(0.0, CLIP_SD, len(clips))), strict=True))


def simulate_rater(
    design: StudyDesign,
    key: StudyKey,
    index: int,
    sequence: int,
    seed: int,
    strengths: dict[str, float],
    clip_offset: dict[str, float],
    *,
    careless: float = 0.1,
    noise: float = 1.0,
) -> SimulatedRater:
    """The answers of rater number ``index`` (id ``sim-<seed>-<index>``) to one sequence.

    Its random stream depends only on ``(seed, index)``: whether it is careless (probability
    ``careless``), its rating offset, its answers.
    """
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, int(index), 0x5117])
    is_careless = bool(rng.random() < careless)
    offset = float(rng.normal(0.0, RATER_SD))
    answers = []
    for tid in design.sequences[sequence]:
        trial = design.trials[tid]
        if is_careless:
            value = _careless_answer(design.type, rng)
        else:
            value = _attentive_answer(
                design.type, trial.stimuli, bool(trial.descriptions), tid, key, strengths,
                noise, offset, clip_offset, rng,
            )  # fmt: skip
        answers.append((tid, float(value)))
    return SimulatedRater(f"sim-{seed}-{index}", sequence, is_careless, tuple(answers))


def _careless_answer(study_type: str, rng: np.random.Generator) -> float:
    if study_type == "rating":
        return float(rng.integers(0, 101))
    return float(rng.integers(-2, 3))


def _strength(stim_id: str, key: StudyKey, strengths: dict[str, float]) -> float:
    stim = key.stimuli[stim_id]
    return FROZEN_STRENGTH if stim.kind == "frozen" else strengths[stim.condition]


def _choice(margin: float, noise: float, rng: np.random.Generator) -> float:
    """-1/-2 (first) or 1/2 (second): second chosen with P = sigmoid(margin)."""
    sign = 1.0 if rng.random() < _sigmoid(margin) else -1.0
    strong = abs(margin) + noise * rng.normal() > STRONG_MARGIN
    return sign * (2.0 if strong else 1.0)


def _attentive_answer(
    study_type: str,
    stimuli: tuple[str, ...],
    is_control: bool,
    trial_id: str,
    key: StudyKey,
    strengths: dict[str, float],
    noise: float,
    rater_offset: float,
    clip_offset: dict[str, float],
    rng: np.random.Generator,
) -> float:
    if is_control:  # one stimulus, two descriptions; the value's sign points at the chosen one
        s_c = _strength(stimuli[0], key, strengths)
        return _choice(s_c if key.correct.get(trial_id, 0) == 1 else -s_c, noise, rng)
    if study_type == "rating" or len(stimuli) == 1:
        stim = key.stimuli[stimuli[0]]
        mean = RATING_MID + RATING_SCALE * _strength(stimuli[0], key, strengths)
        mean += rater_offset + clip_offset.get(stim.clip, 0.0)
        return float(np.clip(round(rng.normal(mean, RATING_NOISE_SD * noise)), 0, 100))
    a, b = (key.stimuli[x] for x in stimuli)
    if study_type == "match" and "frozen" not in (a.kind, b.kind):
        s_c = strengths[a.condition]
        return _choice(s_c if b.kind == "real" else -s_c, noise, rng)
    # pairwise trials, and checks of both kinds (a still figure has FROZEN_STRENGTH)
    return _choice(
        _strength(stimuli[1], key, strengths) - _strength(stimuli[0], key, strengths), noise, rng
    )


def simulate_study(
    study_dir: str,
    raters: int,
    seed: int,
    strengths: dict[str, float],
    *,
    careless: float = 0.1,
    noise: float = 1.0,
) -> SimulationSummary:
    """Add ``raters`` simulated raters to the study folder's database (source ``simulated``).

    Every rater answers every trial of its sequence (the database assigns sequences round robin,
    after any raters already there).

    Args:
        study_dir: a folder with ``study.json`` and ``private/key.json``.
        raters: how many raters to add.
        seed: the seed of the answers; rater ids are ``sim-<seed>-<k>``.
        strengths: condition -> strength on the logit scale (every condition of the study).
        careless: share of raters who answer at random.
        noise: scale of the rating noise and of the noise on preference strength.

    Returns:
        A :class:`SimulationSummary`.

    Raises:
        UserError: an unreadable study folder, a condition without strength, a strength for a
            name that is not a condition, or a rater id already in the database.
    """
    design, key = read_design(study_dir), read_key(study_dir)
    _check_strengths(key, strengths)
    if raters < 0:
        raise UserError(f"raters: must be >= 0, got {raters}")
    simulate_raters(design, key, 0, seed, strengths, careless=careless, noise=noise)  # checks
    offsets = clip_offsets(key, seed)
    conn = open_db(study_dir)
    added: list[SimulatedRater] = []
    try:
        (existing,) = conn.execute("SELECT COUNT(*) FROM raters").fetchone()
        ids = [f"sim-{seed}-{int(existing) + k}" for k in range(raters)]
        for rid in ids:
            if conn.execute("SELECT 1 FROM raters WHERE rater_id = ?", (rid,)).fetchone():
                raise UserError(
                    f"{study_dir}: rater {rid} already exists (simulate with another seed)"
                )
        n = 0
        for k, rid in enumerate(ids):
            seq = add_rater(conn, rid, len(design.sequences), "simulated")
            rater = simulate_rater(
                design, key, int(existing) + k, seq, seed, strengths, offsets,
                careless=careless, noise=noise,
            )  # fmt: skip
            for position, (tid, value) in enumerate(rater.answers):
                add_response(conn, rid, tid, position, value, rt_ms=None)
                n += 1
            mark_finished(conn, rid)
            added.append(rater)
    finally:
        conn.close()
    return SimulationSummary(
        str(study_dir),
        len(added),
        sum(r.careless for r in added),
        n,
        int(seed),
        tuple(r.rater_id for r in added),
    )


def as_responses(simulated: list[SimulatedRater]) -> list[Response]:
    """The answers as :class:`~gesturegen.study.layout.Response` rows (what the database gives)."""
    return [
        Response(r.rater_id, tid, pos, value, None, "simulated")
        for r in simulated
        for pos, (tid, value) in enumerate(r.answers)
    ]
