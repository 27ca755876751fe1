"""MediaPipe legacy Holistic (pose + both hands per frame), imported only when used.

Only ``mediapipe==0.10.21`` ships the legacy solution's models inside its wheel. With
``model_complexity=1`` (the full pose model, ``pose_landmark_full.tflite``) nothing is
downloaded; the other complexities would fetch a model, so they are not offered. Install with
``pip install "gesturegen[tracking]"`` (see ``docs/tracking.md``: it downgrades numpy to 1.26).
"""

from __future__ import annotations

import importlib
import logging
import os
from pathlib import Path
from types import ModuleType

import numpy as np

from gesturegen.config import TrackingConfig
from gesturegen.corpora.tracking.mapping import N_HAND_LANDMARKS, N_POSE_LANDMARKS, FrameLandmarks
from gesturegen.errors import UserError

log = logging.getLogger(__name__)

MEDIAPIPE_VERSION = "0.10.21"
"""The one MediaPipe release whose wheel contains the legacy Holistic models."""

MODEL_COMPLEXITY = 1
"""Pose model of Holistic: 1 = ``pose_landmark_full.tflite``, shipped in the wheel."""

INSTALL_HINT = 'pip install "gesturegen[tracking]"'

SHIPPED_MODELS = (
    "modules/pose_detection/pose_detection.tflite",
    "modules/pose_landmark/pose_landmark_full.tflite",
    "modules/palm_detection/palm_detection_full.tflite",
    "modules/hand_landmark/hand_landmark_full.tflite",
    "modules/holistic_landmark/hand_recrop.tflite",
)
"""Model files (relative to the mediapipe package) that complexity-1 Holistic loads."""


def load_mediapipe() -> ModuleType:
    """Import ``mediapipe.python.solutions.holistic`` and check its models are on disk.

    Raises:
        UserError: MediaPipe is missing or broken (one line saying how to install it), or a
            model file is missing (MediaPipe would download it; we never do).
    """
    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's C++ log noise
    try:
        mp = importlib.import_module("mediapipe")
        holistic = importlib.import_module("mediapipe.python.solutions.holistic")
    except Exception as exc:  # ImportError, or numpy-ABI errors of a broken install
        reason = (
            "not installed"
            if isinstance(exc, ImportError) and "mediapipe" in str(exc)
            else f"not importable ({exc.__class__.__name__}: {exc})"
        )
        raise UserError(
            f"tracking needs MediaPipe {MEDIAPIPE_VERSION}, which is {reason}: "
            f"install the tracking extra with {INSTALL_HINT} (see docs/tracking.md)"
        ) from None
    version = getattr(mp, "__version__", "?")
    if version != MEDIAPIPE_VERSION:
        log.warning("mediapipe %s found; tracking is tested with %s", version, MEDIAPIPE_VERSION)
    root = Path(mp.__file__).parent
    missing = [m for m in SHIPPED_MODELS if not (root / m).is_file()]
    if missing:
        raise UserError(
            f"mediapipe {version} at {root} lacks {', '.join(missing)}; only "
            f"mediapipe=={MEDIAPIPE_VERSION} ships them and nothing is downloaded: "
            f"{INSTALL_HINT}"
        )
    return holistic


def mediapipe_available() -> bool:
    """True when :func:`load_mediapipe` would succeed."""
    try:
        load_mediapipe()
    except UserError:
        return False
    return True


def _landmarks(lms, n: int, scale: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    if lms is None:
        return np.full((n, 3), np.nan, np.float32), np.zeros(n, np.float32)
    pts = lms.landmark
    xyz = np.array([(p.x, p.y, p.z) for p in pts], np.float32)
    vis = np.array([p.visibility for p in pts], np.float32)
    return (xyz * scale if scale is not None else xyz), vis


class HolisticTracker:
    """MediaPipe Holistic over consecutive frames of one video (tracking state between frames).

    Args:
        cfg: detection / tracking confidences.

    Use :meth:`reset` at a scene cut, :meth:`close` (or ``with``) at the end.
    """

    description = f"mediapipe {MEDIAPIPE_VERSION} holistic, model_complexity {MODEL_COMPLEXITY}"

    def __init__(self, cfg: TrackingConfig | None = None) -> None:
        self.cfg = cfg or TrackingConfig()
        self._module = load_mediapipe()
        self._solution = None

    def _open(self):
        return self._module.Holistic(
            static_image_mode=False,
            model_complexity=MODEL_COMPLEXITY,
            smooth_landmarks=True,
            enable_segmentation=False,
            refine_face_landmarks=False,
            min_detection_confidence=self.cfg.min_detection_confidence,
            min_tracking_confidence=self.cfg.min_tracking_confidence,
        )

    def process(self, frame: np.ndarray) -> FrameLandmarks:
        """Track one ``(H, W, 3)`` uint8 RGB frame.

        Returns:
            :class:`FrameLandmarks` in MediaPipe axes; image landmarks in pixels.
        """
        if self._solution is None:
            self._solution = self._open()
        h, w = frame.shape[:2]
        result = self._solution.process(np.ascontiguousarray(frame))
        pixels = np.array([w, h, w], np.float32)  # MediaPipe z has the scale of x
        if result.pose_world_landmarks is None or result.pose_landmarks is None:
            return FrameLandmarks.empty()
        world, vis = _landmarks(result.pose_world_landmarks, N_POSE_LANDMARKS, None)
        image, _ = _landmarks(result.pose_landmarks, N_POSE_LANDMARKS, pixels)
        left, _ = _landmarks(result.left_hand_landmarks, N_HAND_LANDMARKS, pixels)
        right, _ = _landmarks(result.right_hand_landmarks, N_HAND_LANDMARKS, pixels)
        return FrameLandmarks(
            pose_world=world, pose_image=image, visibility=vis, left_hand=left, right_hand=right
        )

    def reset(self) -> None:
        """Forget the tracking state (next frame is detected afresh), e.g. after a scene cut."""
        self.close()

    def close(self) -> None:
        if self._solution is not None:
            self._solution.close()
            self._solution = None

    def __enter__(self) -> HolisticTracker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
