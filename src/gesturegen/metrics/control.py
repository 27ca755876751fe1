"""Control accuracy: does generated motion show the labels that were requested?

A label recogniser (motion -> per-frame class per categorical group) is applied to generated
motion; these functions compare its output with the *requested* labels. No peer measures this
(``peers-and-metrics.md`` §4 item 4).

Definitions (per group):

* Frames whose requested label is ``-1`` (unannotated: nothing was requested) are ignored.
* **Class 0 ("none") is a class like any other.** Requesting "no gesture phase here" is a real
  instruction, so obeying it counts as correct and a gesture where none was asked is an error.
* ``accuracy`` = share of scored frames where recognised == requested.
* ``macro_f1`` = unweighted mean of per-class F1 = 2 TP / (2 TP + FP + FN) over the classes
  that occur in the requested **or** the recognised labels of the scored frames (a class absent
  from both has undefined F1 and is not counted; a class only ever recognised, never requested,
  scores F1 = 0 and pulls the mean down).
* ``majority_rate`` = accuracy of always answering the most frequent requested class, the floor
  to compare ``accuracy`` with.
"""

from __future__ import annotations

import logging

import numpy as np

from gesturegen.labels import UNANNOTATED, LabelSchema

log = logging.getLogger(__name__)


def _as_class_ids(values: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(values)
    if x.dtype.kind == "f":
        if not np.isfinite(x).all():
            raise ValueError(f"{name}: labels contain NaN or inf")
        r = np.round(x)
        if np.abs(x - r).max(initial=0.0) > 1e-6:
            raise ValueError(f"{name}: class ids must be integers")
        x = r
    return x.astype(np.int64)


def confusion_matrix(requested: np.ndarray, recognised: np.ndarray, n_classes: int) -> np.ndarray:
    """``(C + 1, C + 1)`` frame counts, rows the requested class id, columns the recognised one.

    Args:
        requested: ``(N,)`` integer class ids ``0..n_classes`` (unannotated frames removed).
        recognised: ``(N,)`` integer class ids ``0..n_classes``.
        n_classes: number of real classes C of the group.
    """
    k = n_classes + 1
    req = np.asarray(requested, np.int64).reshape(-1)
    rec = np.asarray(recognised, np.int64).reshape(-1)
    return np.bincount(req * k + rec, minlength=k * k).reshape(k, k)


def control_scores(
    requested: np.ndarray,
    recognised: np.ndarray,
    n_classes: int,
    ignore_unannotated: bool = True,
) -> dict[str, float]:
    """Accuracy and macro-F1 of recognised against requested labels for one group.

    Args:
        requested: ``(N,)`` requested class ids per frame: ``-1`` unannotated, ``0`` none,
            ``1..n_classes`` a class (int, or float holding integers as in label arrays).
        recognised: ``(N,)`` recognised class ids ``0..n_classes``.
        n_classes: number of real classes C of the group (``LabelGroup.n_classes``); the
            valid ids are ``0..C``.
        ignore_unannotated: drop frames with ``requested == -1`` (if False they are an error).

    Returns:
        ``{"accuracy", "macro_f1", "majority_rate", "support", "n_classes_scored"}``; support is
        the number of scored frames.

    Raises:
        ValueError: on shape mismatch, ids out of range, or no frame left to score.
    """
    req = _as_class_ids(requested, "requested").reshape(-1)
    rec = _as_class_ids(recognised, "recognised").reshape(-1)
    if req.shape != rec.shape:
        raise ValueError(f"requested {req.shape} and recognised {rec.shape} lengths differ")
    keep = req != UNANNOTATED if ignore_unannotated else np.ones(req.shape, dtype=bool)
    req, rec = req[keep], rec[keep]
    if req.size == 0:
        raise ValueError("no annotated frame to score")
    for name, arr in (("requested", req), ("recognised", rec)):
        if arr.min() < 0 or arr.max() > n_classes:
            raise ValueError(f"{name}: class ids must lie in 0..{n_classes}")
    confusion = confusion_matrix(req, rec, n_classes)  # rows requested
    tp = np.diag(confusion).astype(np.float64)
    fp = confusion.sum(axis=0) - tp
    fn = confusion.sum(axis=1) - tp
    present = (confusion.sum(axis=0) + confusion.sum(axis=1)) > 0
    f1 = 2 * tp[present] / (2 * tp[present] + fp[present] + fn[present])
    return {
        "accuracy": float(tp.sum() / req.size),
        "macro_f1": float(f1.mean()),
        "majority_rate": float(confusion.sum(axis=1).max() / req.size),
        "support": int(req.size),
        "n_classes_scored": int(present.sum()),
    }


def per_group_control(
    requested: np.ndarray, recognised: np.ndarray, schema: LabelSchema
) -> dict[str, dict[str, float]]:
    """:func:`control_scores` for every categorical group of the schema.

    Args:
        requested: ``(G, N)`` requested labels (the label-array layout, ``-1`` unannotated).
        recognised: ``(G, N)`` recognised labels in the same layout; rows of continuous groups
            (``entity_occurrence``) are ignored in both.
        schema: the label schema (G groups).

    Returns:
        ``{group_name: scores}`` for categorical groups with at least one annotated frame;
        groups without annotated frames are left out (and logged).
    """
    req = np.asarray(requested)
    rec = np.asarray(recognised)
    if req.ndim != 2 or req.shape[0] != schema.n_groups or req.shape != rec.shape:
        raise ValueError(
            f"expected requested and recognised of shape ({schema.n_groups}, N), "
            f"got {req.shape} and {rec.shape}"
        )
    out: dict[str, dict[str, float]] = {}
    for group in schema.categorical_groups:
        row = _as_class_ids(req[group.index], f"requested[{group.name}]")
        if not (row != UNANNOTATED).any():
            log.info("control accuracy: group %s has no annotated frame; skipped", group.name)
            continue
        out[group.name] = control_scores(row, rec[group.index], group.n_classes)
    return out
