"""Counterfactual control accuracy: does the motion follow an *edited* request?

Scoring generated motion against a clip's own labels cannot tell a model that obeys its labels
from one that predicts them from the speech (on the synthetic corpus the labels are largely
predictable from the words). Here every annotated clip is generated again under edited label
tables, the recogniser reads the edited generations, and each is scored against the *edited*
request. Three kinds of edit (:func:`counterfactual_edits`):

- ``swap_hands``: every left-hand group takes the right hand's row and vice versa;
- ``set_class``: one categorical group is set to another class on every run of frames where it
  holds a class (``> 0``); the new class of each run is drawn without replacement from a
  seeded cycle over the group's classes (so every class is requested about equally often:
  stratified), skipping the run's own class. Not for a *sequential* group (gesture phase:
  :attr:`~gesturegen.labels.LabelGroup.sequential`), whose classes are the successive phases
  of one movement: a run set to another phase asks for a sequence no movement has (a
  retraction from rest, a post-stroke hold with no stroke before it);
- ``retime``: every group of one hand shifted in time by ``shift`` frames (earlier or later,
  seeded), the vacated frames asked for nothing: the same gestures, each moved off the words
  it was planned on. This is the phase group's own edit (when does the stroke come?);
- ``other_clip``: the whole label table of another annotated clip (cropped, or padded with
  "nothing").

Scores per group (:func:`score_counterfactual`), pooled over every edit that changed that
group's row (and, in ``per_kind``, per group for each kind of edit alone, so a group that
follows swapped hands but not a one-group edit shows it):

- ``accuracy`` / ``macro_f1``: the recognised class against the edited request on all
  annotated frames of those generations (the definition of the original-label control score,
  so the recogniser's ceiling on ground truth and the majority rate compare with it);
- ``edited_accuracy``: the same on the frames the edit changed only (the strict reading);
- ``changed_to_requested``: of the changed frames where the recognised class of the
  *original* generation was not the requested one, the fraction where the edited generation's
  is (how often an edit moved the motion to what was asked);
- ``n`` (frames scored), ``n_edited`` (changed frames), ``n_edits`` (generations).

Everything except :func:`counterfactual_control` is pure numpy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gesturegen.labels import UNANNOTATED, LabelSchema
from gesturegen.metrics.control import confusion_matrix, control_scores

SWAP_HANDS, SET_CLASS, RETIME, OTHER_CLIP = "swap_hands", "set_class", "retime", "other_clip"
EDIT_KINDS = (SWAP_HANDS, SET_CLASS, RETIME, OTHER_CLIP)
RETIME_S = 0.5  # how far ``retime`` moves a hand's gestures (seconds)
HANDS = ("left", "right")
# the per-group scores kept for each edit kind (``per_kind.KIND.per_group.GROUP``)
KIND_GROUP_KEYS = ("edited_accuracy", "changed_to_requested", "n_edited", "n_edits")


@dataclass(frozen=True)
class Edit:
    """One edited request of one clip.

    Attributes:
        kind: one of :data:`EDIT_KINDS`.
        group: the edited group for ``set_class`` (else None).
        labels: ``(G, T)`` the edited label table.
    """

    kind: str
    group: str | None
    labels: np.ndarray


def hand_groups(schema: LabelSchema) -> list[str]:
    """Names of the categorical groups that belong to one hand (``*_left`` / ``*_right``)."""
    return [g.name for g in schema.categorical_groups if g.hand is not None]


def retime_frames(fps: float) -> int:
    """Frames a ``retime`` edit moves a hand's gestures at ``fps`` (:data:`RETIME_S`)."""
    return round(RETIME_S * fps)


def settable_groups(schema: LabelSchema) -> list[str]:
    """The hand groups ``set_class`` edits: every one with >= 2 classes that is not
    sequential (gesture phase keeps its order; ``retime`` edits it)."""
    return [
        n
        for n in hand_groups(schema)
        if schema.group(n).n_classes >= 2 and not schema.group(n).sequential
    ]


def swap_hands(labels: np.ndarray, schema: LabelSchema) -> np.ndarray:
    """``(G, T)`` labels with the left- and right-hand rows exchanged."""
    return np.asarray(labels)[schema.mirror_order].copy()


def class_runs(row: np.ndarray) -> list[tuple[int, int, int]]:
    """``[(start, end, class)]`` of maximal runs of one class ``> 0`` in a ``(T,)`` row."""
    ids = np.rint(np.asarray(row, np.float64)).astype(np.int64)
    runs = []
    t, n = 0, len(ids)
    while t < n:
        if ids[t] <= 0:
            t += 1
            continue
        e = t
        while e < n and ids[e] == ids[t]:
            e += 1
        runs.append((t, e, int(ids[t])))
        t = e
    return runs


class ClassCycle:
    """Seeded stratified draws of "another class" for one group.

    Classes ``1..n_classes`` are dealt from a shuffled deck; the top card that is not the
    run's own class is dealt (a new shuffled deck goes under when only the own class is left). Over many draws every class is requested equally
    often (up to one deck).
    """

    def __init__(self, n_classes: int, rng: np.random.Generator) -> None:
        if n_classes < 2:
            raise ValueError("a group needs at least 2 classes to be set to another one")
        self.n_classes = n_classes
        self.rng = rng
        self.deck: list[int] = []

    def draw(self, own: int) -> int:
        """A class in ``1..n_classes`` other than ``own``."""
        if all(c == own for c in self.deck):  # empty, or only the own class left
            fresh = [int(c) for c in self.rng.permutation(self.n_classes) + 1]
            self.deck = fresh + self.deck
        for k in range(len(self.deck) - 1, -1, -1):  # the top card that is not ``own``
            if self.deck[k] != own:
                return self.deck.pop(k)
        raise AssertionError("unreachable: a fresh deck of >= 2 classes holds another class")


def set_other_class(labels: np.ndarray, row: int, cycle: ClassCycle) -> np.ndarray | None:
    """``labels`` with every class run of ``row`` set to another class (None: no run)."""
    runs = class_runs(labels[row])
    if not runs:
        return None
    out = np.array(labels, copy=True)
    for s, e, c in runs:
        out[row, s:e] = cycle.draw(c)
    return out


def retime_hand(labels: np.ndarray, schema: LabelSchema, hand: str, shift: int) -> np.ndarray:
    """``(G, T)`` labels with every categorical group of ``hand`` moved ``shift`` frames later
    (earlier when negative); a frame it vacates is asked for nothing (0), or stays "not given"
    (-1) where the row's edge frame is not given."""
    out = np.array(labels, np.float32, copy=True)
    rows = [g.index for g in schema.categorical_groups if g.hand == hand]
    n = out.shape[1]
    k = max(-n, min(n, int(shift)))
    edge = out[rows, 0] if k > 0 else out[rows, -1]
    moved = np.repeat(np.where(edge < 0, -1.0, 0.0)[:, None], n, axis=1).astype(np.float32)
    if k >= 0:
        moved[:, k:] = out[rows, : n - k]
    else:
        moved[:, : n + k] = out[rows, -k:]
    out[rows] = moved
    return out


def fit_length(labels: np.ndarray, n_frames: int) -> np.ndarray:
    """``(G, T')`` -> ``(G, n_frames)``: cropped, or padded with "nothing" (0)."""
    labels = np.asarray(labels, np.float32)
    if labels.shape[1] >= n_frames:
        return labels[:, :n_frames].copy()
    pad = np.zeros((labels.shape[0], n_frames - labels.shape[1]), np.float32)
    return np.concatenate([labels, pad], axis=1)


def counterfactual_edits(
    labels: np.ndarray,
    other: np.ndarray | None,
    schema: LabelSchema,
    cycles: dict[str, ClassCycle],
    draws: int = 1,
    shifts: Sequence[int] = (),
) -> list[Edit]:
    """The edited requests of one clip.

    Args:
        labels: ``(G, T)`` the clip's own request.
        other: ``(G, T')`` the labels of another annotated clip (None: no ``other_clip``).
        schema: the label schema.
        cycles: one :class:`ClassCycle` per group ``set_class`` edits (shared across clips so
            the stratification holds over the whole split; :func:`settable_groups`).
        draws: ``set_class`` edits per group.
        shifts: one ``retime`` shift in frames per hand, in the order of the schema's hands
            (left, right); empty: no ``retime`` edit.

    Returns:
        The edits whose table differs from ``labels`` (an edit that changes nothing, e.g. a
        swap on a clip whose hands agree, is left out).
    """
    labels = np.asarray(labels, np.float32)
    out = [Edit(SWAP_HANDS, None, swap_hands(labels, schema))]
    for name, cycle in cycles.items():
        row = schema.group(name).index
        for _ in range(draws):
            edited = set_other_class(labels, row, cycle)
            if edited is not None:
                out.append(Edit(SET_CLASS, name, edited))
    for hand, shift in zip(HANDS, shifts):
        out.append(Edit(RETIME, None, retime_hand(labels, schema, hand, shift)))
    if other is not None:
        out.append(Edit(OTHER_CLIP, None, fit_length(other, labels.shape[1])))
    return [e for e in out if not np.array_equal(e.labels, labels)]


@dataclass
class _Pool:
    requested: list[np.ndarray]
    recognised: list[np.ndarray]
    changed: list[np.ndarray]
    recognised_original: list[np.ndarray]
    n_edits: int = 0


def score_counterfactual(
    cases: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    schema: LabelSchema,
    groups: Sequence[str] | None = None,
) -> dict[str, dict[str, float | int]]:
    """Per-group counterfactual scores of edited generations (see the module docstring).

    Args:
        cases: ``(original_request, edited_request, recognised_original, recognised_edited)``
            per edited generation, each ``(G, T)`` in the label-array layout (recognised rows
            hold class ids ``0..C_g``).
        schema: the label schema.
        groups: the groups to score (default: every categorical group).

    Returns:
        ``{group: {"accuracy", "macro_f1", "majority_rate", "edited_accuracy",
        "changed_to_requested", "n", "n_edited", "n_edits"}}`` for groups that some edit
        changed; ``changed_to_requested`` is None when no changed frame was missed by the
        original generation.
    """
    names = list(groups) if groups is not None else [g.name for g in schema.categorical_groups]
    pools = {n: _Pool([], [], [], []) for n in names}
    for original, edited, rec_orig, rec_edit in cases:
        for name in names:
            r = schema.group(name).index
            req = np.rint(edited[r]).astype(np.int64)
            changed = (np.rint(original[r]).astype(np.int64) != req) & (req != UNANNOTATED)
            if not changed.any():
                continue
            p = pools[name]
            p.requested.append(req)
            p.recognised.append(np.asarray(rec_edit[r], np.int64))
            p.recognised_original.append(np.asarray(rec_orig[r], np.int64))
            p.changed.append(changed)
            p.n_edits += 1
    out: dict[str, dict[str, float | int]] = {}
    for name, p in pools.items():
        if not p.n_edits:
            continue
        g = schema.group(name)
        req = np.concatenate(p.requested)
        rec = np.concatenate(p.recognised)
        rec0 = np.concatenate(p.recognised_original)
        changed = np.concatenate(p.changed)
        base = control_scores(req, rec, g.n_classes)
        missed = changed & (rec0 != req)
        out[name] = {
            "accuracy": base["accuracy"],
            "macro_f1": base["macro_f1"],
            "majority_rate": base["majority_rate"],
            "edited_accuracy": float((rec[changed] == req[changed]).mean()),
            "changed_to_requested": (
                float((rec[missed] == req[missed]).mean()) if missed.any() else None
            ),
            "n": int(base["support"]),
            "n_edited": int(changed.sum()),
            "n_edits": p.n_edits,
        }
    return out


def summarise(per_group: dict[str, dict], groups: Sequence[str]) -> dict[str, float | None]:
    """Means over ``groups`` (those present) of accuracy, edited accuracy and moves."""

    def mean(key: str) -> float | None:
        vals = [per_group[g][key] for g in groups if g in per_group]
        vals = [v for v in vals if v is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "accuracy": mean("accuracy"),
        "macro_f1": mean("macro_f1"),
        "edited_accuracy": mean("edited_accuracy"),
        "changed_to_requested": mean("changed_to_requested"),
        "n_groups": sum(1 for g in groups if g in per_group),
    }


Case = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def counterfactual_cases(
    generate_tables: Callable[[int, np.ndarray], np.ndarray],
    recognise_positions: Callable[[np.ndarray], np.ndarray],
    clip_labels: Sequence[np.ndarray],
    schema: LabelSchema,
    seed: int = 0,
    draws: int = 1,
    shift: int = 0,
) -> dict[str, list[Case]]:
    """Generate every annotated clip under its edits and recognise the results.

    Args: as :func:`counterfactual_control`.

    Returns:
        ``{kind: [(original_request, edited_request, recognised_original,
        recognised_edited), ...]}`` for every kind of :data:`EDIT_KINDS`, each ``(G, T)``.
    """
    rng = np.random.default_rng(seed)
    cycles = {n: ClassCycle(schema.group(n).n_classes, rng) for n in settable_groups(schema)}
    directions = np.random.default_rng([seed, 1])  # retime: earlier or later, per clip and hand
    cases: dict[str, list[Case]] = {k: [] for k in EDIT_KINDS}
    n = len(clip_labels)
    for i, labels in enumerate(clip_labels):
        other = clip_labels[(i + 1) % n] if n > 1 else None
        signs = directions.choice([-1, 1], size=len(HANDS))
        shifts = [int(s) * shift for s in signs] if shift > 0 else []
        edits = counterfactual_edits(labels, other, schema, cycles, draws, shifts)
        if not edits:
            continue
        tables = np.stack([labels, *[e.labels for e in edits]]).astype(np.float32)
        positions = generate_tables(i, tables)
        recognised = [recognise_positions(p) for p in positions]
        for e, rec in zip(edits, recognised[1:]):
            cases[e.kind].append((labels, e.labels, recognised[0], rec))
    return cases


def edited_confusion(cases: Sequence[Case], schema: LabelSchema, group: str) -> np.ndarray:
    """``(C + 1, C + 1)`` counts of the frames an edit changed in ``group``'s row: rows the
    edited request's class (0 "none"), columns the class recognised in the edited
    generation. Its diagonal over its row sums is the per-class ``edited_accuracy``."""
    g = schema.group(group)
    out = np.zeros((g.n_classes + 1, g.n_classes + 1), np.int64)
    for original, edited, _, recognised in cases:
        req = np.rint(np.asarray(edited[g.index], np.float64)).astype(np.int64)
        changed = (req != np.rint(np.asarray(original[g.index]))) & (req >= 0)
        got = np.rint(np.asarray(recognised[g.index], np.float64)).astype(np.int64)
        out += confusion_matrix(req[changed], got[changed], g.n_classes)
    return out


def counterfactual_control(
    generate_tables: Callable[[int, np.ndarray], np.ndarray],
    recognise_positions: Callable[[np.ndarray], np.ndarray],
    clip_labels: Sequence[np.ndarray],
    schema: LabelSchema,
    seed: int = 0,
    draws: int = 1,
    ceiling: dict[str, dict] | None = None,
    shift: int = 0,
) -> dict:
    """Generate every annotated clip under its edits, recognise, score.

    Args:
        generate_tables: ``(clip index, tables (B, G, T)) -> positions (B, T, J, 3)``; row 0
            of every call is the clip's own request (the original generation).
        recognise_positions: ``positions (T, J, 3) -> (G, T)`` recognised labels.
        clip_labels: ``(G, T_i)`` requested labels of the annotated clips.
        schema: the label schema.
        seed: seed of the stratified class draws.
        draws: ``set_class`` edits per group and clip.
        shift: frames a ``retime`` edit moves a hand's gestures (0: no ``retime`` edits).
        ceiling: the ground-truth row's per-group control scores (their ``accuracy`` is the
            ceiling printed beside each group).

    Returns:
        ``{"per_group": {group: scores + "ceiling"}, "per_kind": {kind: {...summary over the
        hand groups, "n_edits", "per_group": {hand group: the KIND_GROUP_KEYS scores of that
        kind's edits alone}}},
        "hand_groups": summary over the hand groups, "n_clips", "draws", "seed"}``.
    """
    hands = hand_groups(schema)
    cases = counterfactual_cases(
        generate_tables, recognise_positions, clip_labels, schema, seed, draws, shift
    )
    n = len(clip_labels)
    every = [c for k in EDIT_KINDS for c in cases[k]]
    per_group = score_counterfactual(every, schema)
    for name, scores in per_group.items():
        scores["ceiling"] = (ceiling or {}).get(name, {}).get("accuracy")
    per_kind = {}
    for kind in EDIT_KINDS:
        if cases[kind]:
            scores = score_counterfactual(cases[kind], schema, hands)
            per_kind[kind] = {
                **summarise(scores, hands),
                "n_edits": len(cases[kind]),
                "per_group": {
                    g: {k: scores[g][k] for k in KIND_GROUP_KEYS} for g in hands if g in scores
                },
            }
    return {
        "per_group": per_group,
        "per_kind": per_kind,
        "hand_groups": summarise(per_group, hands),
        "n_clips": n,
        "draws": draws,
        "shift_frames": shift,
        "seed": seed,
    }
