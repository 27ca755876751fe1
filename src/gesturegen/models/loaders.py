"""Loaders: the only place where a run directory becomes built, loaded, frozen modules.

Each loader builds the module with :mod:`gesturegen.models.builders` from the run's config and
dims, loads its weights from ``RUN/<name>.safetensors`` and returns it frozen in eval mode.
Training stages (frozen parts of earlier stages), inference and evaluation all call these, so
"checkpoint -> module" is written once. A missing weight file is a :class:`UserError` naming
the file and the stage that makes it.
"""

from __future__ import annotations

from torch import nn

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.dims import ModelDims
from gesturegen.errors import UserError
from gesturegen.labels import LabelSchema
from gesturegen.models import builders
from gesturegen.models.apn import LabelPredictor
from gesturegen.models.audio_codec import AudioCodec
from gesturegen.models.generator import GestureGenerator
from gesturegen.models.label_recognizer import LabelRecognizer
from gesturegen.models.motion_codec import MotionCodec
from gesturegen.models.motion_embedder import MotionEmbedder

# weight-file name -> (stage that makes it, the config switch that makes it unnecessary)
_MADE_BY = {
    "codec": ("codec", ""),
    "audio_codec": ("codec", "generator.use_audio_codec=false"),
    "apn": ("apn", "generator.use_apn=false"),
    "generator": ("generator", ""),
    builders.EMBEDDER: ("embedder", ""),
    builders.RECOGNIZER: ("embedder", ""),
    builders.GUIDE: ("embedder", "loss.control=0"),
}


def _load(run: RunDir, name: str, module: nn.Module, needed_by: str = "") -> nn.Module:
    if not run.has_weights(name):
        made_by = _MADE_BY[builders.GUIDE] if name.startswith(f"{builders.GUIDE}_") else None
        stage, switch = made_by or _MADE_BY.get(name, (name, ""))
        why = f"{needed_by} needs it; " if needed_by else ""
        alt = f" (or set {switch})" if switch else ""
        raise UserError(
            f"{run.weights_path(name)}: missing; {why}train the {stage} stage first: "
            f"gesturegen train {run.root} --data DATA --stage {stage}{alt}"
        )
    run.load_weights(name, module)
    freeze = getattr(module, "freeze", None)
    if callable(freeze):  # codecs and the aPN: eval for good, codebooks fixed
        return freeze()
    module.requires_grad_(False)
    return module.eval()


def load_codec(
    run: RunDir, cfg: ExperimentConfig, dims: ModelDims, needed_by: str = ""
) -> MotionCodec:
    """The trained motion codec VQ_G, frozen."""
    return _load(run, "codec", builders.build_codec(cfg, dims), needed_by)


def load_audio_codec(
    run: RunDir, cfg: ExperimentConfig, dims: ModelDims, needed_by: str = ""
) -> AudioCodec:
    """The trained audio codec VQ_A, frozen."""
    return _load(run, "audio_codec", builders.build_audio_codec(cfg, dims), needed_by)


def load_apn(
    run: RunDir, cfg: ExperimentConfig, dims: ModelDims, codec: MotionCodec, needed_by: str = ""
) -> LabelPredictor:
    """The trained aPN (label predictor over the codec ids of the seed frames), frozen."""
    return _load(run, "apn", builders.build_apn(cfg, dims, codec), needed_by)


def load_generator_parts(
    run: RunDir, cfg: ExperimentConfig, dims: ModelDims, needed_by: str = "the generator"
) -> tuple[MotionCodec, AudioCodec | None, LabelPredictor | None]:
    """The frozen parts the generator is built around: ``(codec, audio codec | None, aPN | None)``
    as the config asks for them."""
    codec = load_codec(run, cfg, dims, needed_by)
    audio_codec = (
        load_audio_codec(run, cfg, dims, needed_by) if cfg.generator.use_audio_codec else None
    )
    apn = load_apn(run, cfg, dims, codec, needed_by) if cfg.generator.use_apn else None
    return codec, audio_codec, apn


def load_generator(
    run: RunDir, cfg: ExperimentConfig | None = None, dims: ModelDims | None = None
) -> GestureGenerator:
    """The trained generator with its frozen parts, in eval mode.

    The frozen codec, audio codec and aPN are part of ``generator.safetensors`` (the generator
    owns them as submodules), so only that file is needed.
    """
    cfg = run.config() if cfg is None else cfg
    dims = run.dims() if dims is None else dims
    codec = builders.build_codec(cfg, dims)
    audio_codec = builders.build_audio_codec(cfg, dims) if cfg.generator.use_audio_codec else None
    apn = builders.build_apn(cfg, dims, codec) if cfg.generator.use_apn else None
    generator = builders.build_generator(cfg, dims, codec, apn, audio_codec)
    return _load(run, "generator", generator)


def load_embedder(run: RunDir, cfg: ExperimentConfig, n_joints: int) -> MotionEmbedder:
    """The trained FGD motion embedder of ``run``, frozen."""
    return _load(run, builders.EMBEDDER, builders.build_embedder(cfg, n_joints))


def load_recognizer(
    run: RunDir, cfg: ExperimentConfig, n_joints: int, schema: LabelSchema | None = None
) -> LabelRecognizer | None:
    """The trained label recogniser of ``run``, frozen, or ``None`` when the run has none (the
    embedder stage skips it without an annotated training corpus)."""
    if not run.has_weights(builders.RECOGNIZER):
        return None
    schema = run.schema() if schema is None else schema
    return _load(run, builders.RECOGNIZER, builders.build_recognizer(cfg, n_joints, schema))


def load_guides(
    run: RunDir, cfg: ExperimentConfig, n_joints: int, schema: LabelSchema, needed_by: str = ""
) -> list[LabelRecognizer]:
    """The ``recognizer.guides`` guide recognisers of ``run`` (``loss.control > 0``), frozen:
    the generator's control term reads them; evaluation scores with the judge
    (:func:`load_recognizer`)."""
    return [
        _load(run, name, builders.build_recognizer(cfg, n_joints, schema), needed_by)
        for name in builders.guide_names(cfg.recognizer.guides)
    ]
