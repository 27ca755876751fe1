"""Quality control of a tracked clip: missing body joints, missing hands, low confidence, stillness.

Pure numpy. Every measure is a share of frames in [0, 1]; a clip passes when no share exceeds
its ``max_*`` threshold of :class:`~gesturegen.config.TrackingConfig`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from gesturegen.config import ConfigError, TrackingConfig
from gesturegen.skeleton import UPPER_BODY, Skeleton, smooth

SIDES = ("left", "right")

STATIC_WINDOW_S = 0.5
"""Joint speeds are averaged over this many seconds before the static test (tracker jitter)."""


@dataclass(frozen=True)
class QualityReport:
    """Per-clip quality shares (fractions of frames) and the verdict.

    Attributes:
        n_frames: frames of the clip.
        missing_body: a required body joint below ``min_visibility``.
        missing_left_hand: the left hand was not tracked.
        missing_right_hand: the right hand was not tracked.
        missing_hands: at least one hand was not tracked.
        low_confidence: mean confidence over all joints below ``low_confidence``.
        static: the tracked joints move slower than ``static_speed`` (see :func:`static_frames`).
        passed: no share above its threshold.
        reasons: one text per failed check, e.g. ``"missing hands 0.95 > 0.50"``.
    """

    n_frames: int
    missing_body: float
    missing_left_hand: float
    missing_right_hand: float
    missing_hands: float
    low_confidence: float
    static: float
    passed: bool
    reasons: tuple[str, ...]

    def summary(self) -> str:
        """One line: the shares in percent and the verdict."""
        verdict = "passed" if self.passed else "FAILED: " + "; ".join(self.reasons)
        return (
            f"{self.n_frames} frames; missing body {self.missing_body:.0%}, hands "
            f"{self.missing_hands:.0%} (left {self.missing_left_hand:.0%}, right "
            f"{self.missing_right_hand:.0%}), low confidence {self.low_confidence:.0%}, "
            f"static {self.static:.0%}: {verdict}"
        )

    def to_dict(self) -> dict:
        """JSON-ready dict (shares rounded to 4 digits)."""
        out = asdict(self)
        out["reasons"] = list(self.reasons)
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}


def required_joint_indices(cfg: TrackingConfig, skeleton: Skeleton = UPPER_BODY) -> np.ndarray:
    """Indices of ``cfg.required_joints``; unknown names raise :class:`ConfigError`."""
    unknown = [n for n in cfg.required_joints if n not in skeleton.names]
    if unknown:
        raise ConfigError(
            f"tracking.required_joints: unknown joint(s) {unknown}; body joints are "
            f"{list(skeleton.names[skeleton.parts['body']])}"
        )
    return np.asarray([skeleton.index(n) for n in cfg.required_joints], np.int64)


def missing_body_frames(
    confidence: np.ndarray, cfg: TrackingConfig, skeleton: Skeleton = UPPER_BODY
) -> np.ndarray:
    """``(T,)`` bool: a required joint of confidence ``(T, J)`` is below ``cfg.min_visibility``."""
    idx = required_joint_indices(cfg, skeleton)
    if idx.size == 0:
        return np.zeros(len(confidence), bool)
    return (confidence[:, idx] < cfg.min_visibility).any(axis=1)


def missing_hand_frames(
    confidence: np.ndarray, side: str, cfg: TrackingConfig, skeleton: Skeleton = UPPER_BODY
) -> np.ndarray:
    """``(T,)`` bool: the mean confidence of the ``side`` hand is below ``cfg.min_visibility``."""
    return confidence[:, skeleton.parts[f"{side}_hand"]].mean(axis=1) < cfg.min_visibility


def joint_speed(positions: np.ndarray, fps: float, mask: np.ndarray | None = None) -> np.ndarray:
    """``(T,)`` mean joint speed (units per second) of positions ``(T, J, 3)``.

    Frame ``t`` uses the step from ``t - 1`` (frame 0 the step to frame 1).

    Args:
        mask: ``(T, J)`` bool, joints to average over (default all); a frame without any
            masked joint gets NaN.
    """
    if len(positions) < 2:
        return np.zeros(len(positions))
    step = np.linalg.norm(np.diff(positions.astype(np.float64), axis=0), axis=-1)
    step = np.concatenate([step[:1], step]) * fps
    if mask is None:
        return step.mean(axis=1)
    count = mask.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (step * mask).sum(axis=1) / count, np.nan)


def static_frames(
    positions: np.ndarray,
    confidence: np.ndarray,
    fps: float,
    cfg: TrackingConfig,
    skeleton: Skeleton = UPPER_BODY,
) -> np.ndarray:
    """``(T,)`` bool: the tracked joints hardly move.

    The speed of a frame is the mean over joints with confidence >= ``cfg.min_visibility``
    (the neck, always at the origin, is left out), averaged over ``STATIC_WINDOW_S``; a frame
    is static below ``cfg.static_speed``. Frames without any tracked joint are not static
    (they count as missing).
    """
    mask = confidence >= cfg.min_visibility
    mask[:, skeleton.index("neck")] = False
    speed = joint_speed(positions, fps, mask)
    seen = np.isfinite(speed)
    if seen.any():
        window = max(1, int(round(STATIC_WINDOW_S * fps)) // 2 * 2 + 1)
        filled = np.where(seen, speed, np.nanmean(speed))
        speed = np.where(seen, smooth(filled, window), np.nan)
    return seen & (np.nan_to_num(speed, nan=np.inf) < cfg.static_speed)


def quality_report(
    positions: np.ndarray,
    confidence: np.ndarray,
    fps: float,
    cfg: TrackingConfig,
    skeleton: Skeleton = UPPER_BODY,
) -> QualityReport:
    """Quality shares of one tracked clip.

    Args:
        positions: ``(T, J, 3)`` tracked positions (skeleton units).
        confidence: ``(T, J)`` per-joint confidence in [0, 1].
        fps: frame rate of both.
        cfg: thresholds.

    Returns:
        The :class:`QualityReport`; ``passed`` is False when any share exceeds its maximum.
    """
    positions, confidence = np.asarray(positions), np.asarray(confidence)
    if positions.ndim != 3 or confidence.shape != positions.shape[:2]:
        raise ValueError(
            f"positions (T, J, 3) and confidence (T, J) expected, got "
            f"{positions.shape} and {confidence.shape}"
        )
    n = len(positions)

    def share(mask: np.ndarray) -> float:
        return float(mask.mean()) if n else 1.0

    hands = {s: missing_hand_frames(confidence, s, cfg, skeleton) for s in SIDES}
    shares = {
        "missing_body": share(missing_body_frames(confidence, cfg, skeleton)),
        "missing_hands": share(hands["left"] | hands["right"]),
        "low_confidence": share(confidence.mean(axis=1) < cfg.low_confidence),
        "static": share(static_frames(positions, confidence, fps, cfg, skeleton)),
    }
    limits = {
        "missing_body": cfg.max_missing_body,
        "missing_hands": cfg.max_missing_hands,
        "low_confidence": cfg.max_low_confidence,
        "static": cfg.max_static,
    }
    reasons = tuple(
        f"{k.replace('_', ' ')} {shares[k]:.2f} > {limits[k]:.2f}"
        for k in limits
        if shares[k] > limits[k]
    )
    if n < 2:
        reasons += ("fewer than 2 frames",)
    return QualityReport(
        n_frames=n,
        missing_left_hand=share(hands["left"]),
        missing_right_hand=share(hands["right"]),
        passed=not reasons,
        reasons=reasons,
        **shares,
    )
