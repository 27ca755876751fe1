"""The evaluation networks of a run: the FGD motion embedder and the control label recogniser.

Both are trained by the ``embedder`` stage (``gesturegen train RUN --stage embedder``) and stored
with the checkpoint as ``RUN/embedder.safetensors`` and ``RUN/recognizer.safetensors``. Sizes
come from the run's config (``cfg.embedder``, ``cfg.recognizer``, ``cfg.data``), the skeleton
and the label schema; nothing is hard-coded here.
"""

from __future__ import annotations

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.errors import UserError
from gesturegen.labels import LabelSchema, load_schema
from gesturegen.models.apn import categorical_class_counts
from gesturegen.models.label_recognizer import LabelRecognizer
from gesturegen.models.motion_embedder import MotionEmbedder

EMBEDDER = "embedder"  # weight-file names inside the run directory
RECOGNIZER = "recognizer"


def build_embedder(cfg: ExperimentConfig, n_joints: int) -> MotionEmbedder:
    """A fresh :class:`MotionEmbedder` over ``N = cfg.data.gen_frames`` frames of ``n_joints``."""
    return MotionEmbedder(cfg.embedder, n_joints, cfg.data.seed_frames, cfg.data.gen_frames)


def build_recognizer(
    cfg: ExperimentConfig, n_joints: int, schema: LabelSchema | None = None
) -> LabelRecognizer:
    """A fresh :class:`LabelRecognizer` with one head per categorical group of ``schema``."""
    return LabelRecognizer(cfg.recognizer, n_joints, categorical_class_counts(schema))


def load_embedder(run: RunDir, cfg: ExperimentConfig, n_joints: int) -> MotionEmbedder:
    """The trained embedder of ``run`` in eval mode.

    Raises:
        UserError: naming ``RUN/embedder.safetensors`` when it is missing or does not match.
    """
    if not run.has_weights(EMBEDDER):
        raise UserError(
            f"{run.weights_path(EMBEDDER)}: missing (train the embedder stage: "
            f"gesturegen train {run.root} --data DATA --stage embedder)"
        )
    model = build_embedder(cfg, n_joints)
    run.load_weights(EMBEDDER, model)
    return model.eval()


def load_recognizer(run: RunDir, cfg: ExperimentConfig, n_joints: int) -> LabelRecognizer | None:
    """The trained label recogniser of ``run`` in eval mode, or ``None`` when the run has none
    (the embedder stage skips it without an annotated training corpus)."""
    if not run.has_weights(RECOGNIZER):
        return None
    model = build_recognizer(cfg, n_joints, load_schema())
    run.load_weights(RECOGNIZER, model)
    return model.eval()
