"""The study folder: its files, the design, and the response database (one contract).

``study make`` writes a folder; ``study serve`` and ``study simulate`` add responses to its
database; ``study analyze`` reads all of it. Everything a rater's browser may see is in
``study.json`` and ``stimuli/``; which condition a stimulus shows is only in ``private/key.json``,
which the server never serves.

::

    DIR/
      study.json          public design: type, question, trials of every sequence (opaque ids)
      stimuli/S0001.mp4   one video per stimulus (same camera, audio muxed in)
      private/key.json    stimulus id -> condition, clip, audio clip, kind; attention-check rules
      private/sources.json  where ``study make`` took each condition's motion and each clip's
                          audio, the frame rate and length of every stimulus (provenance only)
      responses.sqlite    raters and responses (SQLite, WAL)

Trials
    A *sequence* is the ordered list of trials one rater answers; rater ``r`` (in the order raters
    start) gets sequence ``r mod len(sequences)``, so a balanced set of sequences gives balanced
    raters. A trial shows one stimulus (``rating``) or two (``pairwise``, ``match``) and asks one
    question. Values a rater answers:

    * ``pairwise`` and ``match``: ``value`` in -2..2, negative = the first stimulus (``stimuli[0]``,
      shown left) is preferred, positive = the second; 0 = no preference.
    * ``match`` with ``descriptions`` (control: "which of two label descriptions does this gesture
      show?"): one stimulus, two descriptions; -2..2 towards ``descriptions[0]`` / ``[1]``.
    * ``rating``: ``value`` in 0..100 (human-likeness slider).

Attention checks are ordinary-looking trials whose key entry ``expect`` says what an attentive
rater answers: ``{"sign": -1}`` or ``{"sign": 1}`` (the preferred side, value must have that sign),
``{"max": 30}`` (a rating at most 30, e.g. a frozen figure).
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gesturegen.errors import UserError
from gesturegen.runtime import atomic_write_text

VERSION = 1
TYPES = ("pairwise", "rating", "match")
STUDY_FILE = "study.json"
KEY_FILE = "private/key.json"
DB_FILE = "responses.sqlite"
STIMULI_DIR = "stimuli"
SOURCES_FILE = "private/sources.json"

SCHEMA = """
CREATE TABLE IF NOT EXISTS raters (
    rater_id TEXT PRIMARY KEY,      -- opaque token (URL-safe)
    sequence INTEGER NOT NULL,      -- index into study.json "sequences"
    source   TEXT NOT NULL,         -- 'human' or 'simulated'
    started  REAL NOT NULL,         -- unix time
    finished REAL                   -- unix time of the last trial, NULL while open
);
CREATE TABLE IF NOT EXISTS responses (
    rater_id TEXT NOT NULL REFERENCES raters(rater_id),
    trial_id TEXT NOT NULL,         -- id of a trial of the rater's sequence
    position INTEGER NOT NULL,      -- 0-based place of the trial in the sequence
    value    REAL NOT NULL,         -- see the module docstring
    rt_ms    REAL,                  -- time from showing the trial to the answer
    created  REAL NOT NULL,         -- unix time
    PRIMARY KEY (rater_id, trial_id)
);
"""


@dataclass(frozen=True)
class Trial:
    """One screen a rater answers.

    Attributes:
        id: unique in the study, e.g. ``"T0007"``.
        stimuli: stimulus ids shown (one or two), left to right.
        descriptions: for control ``match`` trials, the two label descriptions offered.
    """

    id: str
    stimuli: tuple[str, ...]
    descriptions: tuple[str, ...] = ()


@dataclass
class StudyDesign:
    """The public part of a study (``study.json``).

    Attributes:
        type: ``pairwise``, ``rating`` or ``match``.
        question: the question every trial asks.
        instructions: the text of the instructions page.
        trials: every trial by id.
        sequences: the trial ids each rater answers, in order (one list per sequence).
        stimuli: stimulus id -> file under the study folder (``stimuli/S0001.mp4``).
        version: the folder format version.
    """

    type: str
    question: str
    instructions: str
    trials: dict[str, Trial]
    sequences: list[list[str]]
    stimuli: dict[str, str]
    version: int = VERSION

    def to_json(self) -> dict:
        d = asdict(self)
        d["trials"] = {k: asdict(t) for k, t in self.trials.items()}
        return d

    @classmethod
    def from_json(cls, d: dict) -> StudyDesign:
        trials = {
            k: Trial(t["id"], tuple(t["stimuli"]), tuple(t.get("descriptions", ())))
            for k, t in d["trials"].items()
        }
        return cls(
            d["type"],
            d["question"],
            d.get("instructions", ""),
            trials,
            [list(s) for s in d["sequences"]],
            dict(d["stimuli"]),
            int(d.get("version", VERSION)),
        )


@dataclass
class StimulusKey:
    """The private facts of one stimulus (``private/key.json`` -> ``stimuli``).

    Attributes:
        condition: the condition name (``--condition NAME=...``), or the check's own name.
        clip: the clip the motion comes from.
        audio_clip: the clip whose speech is heard (differs from ``clip`` when mismatched).
        kind: ``real``, ``frozen`` (attention check: a still figure), ``mismatched`` (another
            clip's speech).
    """

    condition: str
    clip: str
    audio_clip: str
    kind: str = "real"


@dataclass
class StudyKey:
    """The private part of a study (``private/key.json``).

    Attributes:
        stimuli: stimulus id -> its :class:`StimulusKey`.
        checks: trial id -> what an attentive rater answers (``{"sign": 1}``, ``{"max": 30}``).
        conditions: the compared conditions, in the order given to ``study make``.
        correct: for control ``match`` trials, trial id -> index (0/1) of the true description.
        seed: the seed of the randomisation.
    """

    stimuli: dict[str, StimulusKey]
    checks: dict[str, dict] = field(default_factory=dict)
    conditions: list[str] = field(default_factory=list)
    correct: dict[str, int] = field(default_factory=dict)
    seed: int = 0

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> StudyKey:
        return cls(
            {k: StimulusKey(**v) for k, v in d["stimuli"].items()},
            {k: dict(v) for k, v in d.get("checks", {}).items()},
            list(d.get("conditions", [])),
            {k: int(v) for k, v in d.get("correct", {}).items()},
            int(d.get("seed", 0)),
        )


def write_json_atomic(path: Path, data: dict) -> Path:
    """Write ``data`` as JSON at ``path`` through a temporary file and a rename."""
    return atomic_write_text(path, json.dumps(data, indent=1, ensure_ascii=False))


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise UserError(f"{path}: not found (is this a folder made by `gesturegen study make`?)")
    try:
        return json.loads(path.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: unreadable study file ({exc})") from None


def read_design(study_dir: str | Path) -> StudyDesign:
    """The public design of the study folder. Raises UserError for a missing or bad file."""
    path = Path(study_dir) / STUDY_FILE
    try:
        return StudyDesign.from_json(_read_json(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: malformed study design ({exc})") from None


def read_key(study_dir: str | Path) -> StudyKey:
    """The private key of the study folder. Raises UserError for a missing or bad file."""
    path = Path(study_dir) / KEY_FILE
    try:
        return StudyKey.from_json(_read_json(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: malformed study key ({exc})") from None


def open_db(study_dir: str | Path) -> sqlite3.Connection:
    """The response database (created when missing), WAL journal, autocommit off.

    Write with ``with conn:`` blocks (one atomic commit each).
    """
    path = Path(study_dir) / DB_FILE
    conn = sqlite3.connect(path, timeout=30, check_same_thread=False)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("PRAGMA synchronous=NORMAL")
    conn.executescript(SCHEMA)
    return conn


def add_rater(conn: sqlite3.Connection, rater_id: str, n_sequences: int, source: str) -> int:
    """Register ``rater_id`` (if new) and return its sequence index (round robin)."""
    with conn:
        row = conn.execute("SELECT sequence FROM raters WHERE rater_id = ?", (rater_id,)).fetchone()
        if row is not None:
            return int(row[0])
        (count,) = conn.execute("SELECT COUNT(*) FROM raters").fetchone()
        seq = int(count) % max(n_sequences, 1)
        conn.execute(
            "INSERT INTO raters (rater_id, sequence, source, started) VALUES (?, ?, ?, ?)",
            (rater_id, seq, source, time.time()),
        )
        return seq


def add_response(
    conn: sqlite3.Connection,
    rater_id: str,
    trial_id: str,
    position: int,
    value: float,
    rt_ms: float | None = None,
) -> None:
    """Store one answer (replacing an earlier answer of the same rater to the same trial)."""
    with conn:
        conn.execute(
            "INSERT OR REPLACE INTO responses "
            "(rater_id, trial_id, position, value, rt_ms, created) VALUES (?, ?, ?, ?, ?, ?)",
            (rater_id, trial_id, position, float(value), rt_ms, time.time()),
        )


@dataclass(frozen=True)
class Response:
    rater_id: str
    trial_id: str
    position: int
    value: float
    rt_ms: float | None
    source: str


def read_responses(study_dir: str | Path) -> list[Response]:
    """Every stored answer, with its rater's source, in rater and position order."""
    path = Path(study_dir) / DB_FILE
    if not path.is_file():
        return []
    conn = open_db(study_dir)
    try:
        rows = conn.execute(
            "SELECT r.rater_id, r.trial_id, r.position, r.value, r.rt_ms, t.source "
            "FROM responses r JOIN raters t USING (rater_id) ORDER BY r.rater_id, r.position"
        ).fetchall()
    finally:
        conn.close()
    return [Response(*row) for row in rows]


@dataclass(frozen=True)
class RaterState:
    """One row of ``raters`` plus the trials this rater has answered.

    Attributes:
        rater_id: the rater's token.
        sequence: index into ``study.json`` ``sequences``.
        source: ``human`` or ``simulated``.
        started: unix time the rater started.
        finished: unix time of the last answer of the sequence, None while open.
        answered: trial id -> value of every stored answer.
    """

    rater_id: str
    sequence: int
    source: str
    started: float
    finished: float | None
    answered: dict[str, float]


def get_rater(conn: sqlite3.Connection, rater_id: str) -> RaterState | None:
    """The state of ``rater_id``, or None when no such rater is registered."""
    row = conn.execute(
        "SELECT sequence, source, started, finished FROM raters WHERE rater_id = ?", (rater_id,)
    ).fetchone()
    if row is None:
        return None
    answers = conn.execute(
        "SELECT trial_id, value FROM responses WHERE rater_id = ?", (rater_id,)
    ).fetchall()
    return RaterState(
        rater_id,
        int(row[0]),
        str(row[1]),
        float(row[2]),
        None if row[3] is None else float(row[3]),
        {str(t): float(v) for t, v in answers},
    )


def mark_finished(conn: sqlite3.Connection, rater_id: str, when: float | None = None) -> None:
    """Set ``finished`` of ``rater_id`` (to ``when``, default now) unless it is set already."""
    with conn:
        conn.execute(
            "UPDATE raters SET finished = ? WHERE rater_id = ? AND finished IS NULL",
            (time.time() if when is None else float(when), rater_id),
        )


def rater_counts(conn: sqlite3.Connection) -> dict[str, tuple[int, int]]:
    """Per rater source: ``(started, finished)`` numbers of raters."""
    rows = conn.execute(
        "SELECT source, COUNT(*), COUNT(finished) FROM raters GROUP BY source"
    ).fetchall()
    return {str(s): (int(n), int(f)) for s, n, f in rows}
