"""Finger configurations of the synthetic corpus: one per hand-shape class of the schema.

A hand shape is 8 numbers: the curl of thumb, index, middle, ring and pinky (0 extended ..
1 fist), the finger spread, the thumb abduction and the thumb opposition (0..1). Similar
classes get similar numbers (``C``, ``C_loose``, ``C_large``... differ in curl and spread), so
the shape label is visible in the finger joints. :func:`finger_directions` turns parameters
plus a hand frame (finger direction, palm normal) into direction vectors of the 21 hand joints.
"""

from __future__ import annotations

import numpy as np

from gesturegen.skeleton import UPPER_BODY

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
N_PARAMS = 8  # 5 curls, spread, thumb abduction, thumb opposition

# name: (curls thumb..pinky, spread, thumb abduction, thumb opposition)
_SHAPES: dict[str, tuple[tuple[float, ...], float, float, float]] = {
    "B": ((0.10, 0.00, 0.00, 0.00, 0.00), 0.05, 0.10, 0.0),
    "B_spread": ((0.00, 0.00, 0.00, 0.00, 0.00), 1.00, 0.80, 0.0),
    "B_loose": ((0.20, 0.20, 0.22, 0.24, 0.26), 0.15, 0.30, 0.0),
    "B_loose_spread": ((0.10, 0.20, 0.22, 0.24, 0.26), 0.80, 0.60, 0.0),
    "5": ((0.00, 0.00, 0.00, 0.00, 0.00), 1.00, 1.00, 0.0),
    "5_bent": ((0.30, 0.55, 0.55, 0.55, 0.55), 0.90, 0.80, 0.1),
    "5_loose": ((0.20, 0.25, 0.27, 0.29, 0.31), 0.70, 0.80, 0.0),
    "G": ((0.80, 0.00, 1.00, 1.00, 1.00), 0.00, 0.00, 0.8),
    "G_loose": ((0.50, 0.20, 0.80, 0.80, 0.80), 0.10, 0.20, 0.6),
    "G_bent": ((0.80, 0.55, 1.00, 1.00, 1.00), 0.00, 0.00, 0.8),
    "D": ((0.60, 0.00, 0.85, 0.85, 0.85), 0.00, 0.10, 1.0),
    "H_loose": ((0.70, 0.15, 0.15, 0.90, 0.90), 0.20, 0.10, 0.7),
    "C": ((0.30, 0.50, 0.50, 0.50, 0.50), 0.10, 0.50, 0.6),
    "C_loose": ((0.30, 0.45, 0.45, 0.45, 0.45), 0.30, 0.50, 0.5),
    "C_large": ((0.20, 0.35, 0.35, 0.35, 0.35), 0.10, 0.70, 0.5),
    "C_large_loose": ((0.20, 0.32, 0.32, 0.32, 0.32), 0.30, 0.70, 0.4),
    "C_small": ((0.40, 0.70, 0.70, 0.70, 0.70), 0.10, 0.40, 0.8),
    "O": ((0.50, 0.80, 0.80, 0.80, 0.80), 0.00, 0.30, 1.0),
}
_REST = ((0.25, 0.30, 0.35, 0.40, 0.45), 0.20, 0.30, 0.2)
_OPEN = ((0.15, 0.15, 0.15, 0.15, 0.15), 0.60, 0.70, 0.0)  # open hand before a grasp

# lateral offsets of the fingers (index side positive), as in the template pose
_LATERAL = np.array([0.35, 0.10, -0.15, -0.40])
_FLEX = np.radians([80.0, 180.0, 250.0])  # cumulative flexion of the 3 phalanges at curl 1
_THUMB_FLEX = np.radians([40.0, 80.0, 120.0])


def _vector(entry: tuple[tuple[float, ...], float, float, float]) -> np.ndarray:
    curls, spread, abduct, oppose = entry
    return np.asarray((*curls, spread, abduct, oppose), np.float64)


def hand_shape_names() -> tuple[str, ...]:
    """Every hand shape with a finger configuration (the schema's hand-shape classes)."""
    return tuple(_SHAPES)


def hand_shape_params(name: str | None) -> np.ndarray:
    """Finger parameters ``(8,)`` of a hand-shape class name; ``None``/``""`` -> relaxed."""
    if not name:
        return _vector(_REST)
    if name not in _SHAPES:
        raise KeyError(f"no finger configuration for hand shape {name!r}")
    return _vector(_SHAPES[name])


def rest_params() -> np.ndarray:
    """The relaxed hand ``(8,)`` used at rest."""
    return _vector(_REST)


def open_params() -> np.ndarray:
    """An open hand ``(8,)``: the start of a grasping stroke."""
    return _vector(_OPEN)


def hand_joint_indices(side: str) -> np.ndarray:
    """Skeleton indices ``(21,)`` of one hand: hand wrist, then thumb..pinky keypoints 1-4."""
    names = [f"{side}_hand_wrist"] + [f"{side}_{f}_{k}" for f in FINGERS for k in range(1, 5)]
    return np.asarray([UPPER_BODY.index(n) for n in names])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def finger_directions(
    params: np.ndarray, hand_dir: np.ndarray, palm: np.ndarray, side: str
) -> np.ndarray:
    """Unit direction vectors ``(T, 21, 3)`` of one hand's joints (order of
    :func:`hand_joint_indices`).

    Args:
        params: finger parameters ``(T, 8)``.
        hand_dir: unit direction from the wrist toward the fingers ``(T, 3)``.
        palm: unit palm normal ``(T, 3)`` orthogonal to ``hand_dir`` (fingers curl toward it).
        side: ``"left"`` or ``"right"`` (decides on which side the thumb sits).
    """
    a, n = hand_dir[:, None, :], palm[:, None, :]
    handed = 1.0 if side == "left" else -1.0
    lat = handed * np.cross(palm, hand_dir)[:, None, :]  # toward the index / thumb side
    curls, spread = params[:, :5], params[:, 5:6]
    abduct, oppose = params[:, 6:7, None], params[:, 7:8, None]
    out = np.empty((params.shape[0], 21, 3))
    out[:, 0] = hand_dir
    # four fingers: metacarpal (fixed fan), then three phalanges flexing toward the palm
    meta_angle = _LATERAL * 0.8
    meta = np.cos(meta_angle)[None, :, None] * a + np.sin(meta_angle)[None, :, None] * lat
    ph_angle = (_LATERAL[None, :] * (0.3 + 1.2 * spread))[..., None]  # (T, 4, 1)
    base = np.cos(ph_angle) * a + np.sin(ph_angle) * lat  # (T, 4, 3)
    phi = curls[:, 1:, None, None] * _FLEX[None, None, :, None]  # (T, 4, 3, 1)
    phal = np.cos(phi) * base[:, :, None, :] + np.sin(phi) * n[:, :, None, :]  # (T, 4, 3, 3)
    for f in range(4):
        j = 5 + 4 * f
        out[:, j] = meta[:, f]
        out[:, j + 1 : j + 4] = phal[:, f]
    # thumb: base swings out (abduction) or across the palm (opposition), then flexes
    t_base = _unit(0.7 * a + (0.6 + 0.6 * abduct) * lat + (0.2 + 0.8 * oppose) * n)[:, 0]
    bend = _unit(n - 0.7 * lat)[:, 0]
    psi = curls[:, 0:1, None] * _THUMB_FLEX[None, :, None]  # (T, 3, 1)
    out[:, 1] = t_base
    out[:, 2:5] = np.cos(psi) * t_base[:, None, :] + np.sin(psi) * bend[:, None, :]
    return _unit(out)
