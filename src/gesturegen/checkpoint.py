"""The self-describing checkpoint directory (one per training run).

Layout::

    RUN/
      config.yaml            resolved ExperimentConfig
      meta.json              package version, per-stage step/epoch/best metrics, dims
      normalizer.npz         copied from the prepared dataset
      audio_stats.npz        copied from the prepared dataset (absent for older datasets)
      vocab.json             copied from the prepared dataset
      labels.json            label schema used for training
      manifest.json          the dataset manifest (for provenance)
      <module>.safetensors   weights: codec, audio_codec, apn, generator, critic, ...
      state/<stage>.pt       resumable training state (torch.save, loadable with weights_only)
      logs/<stage>.csv       metrics per step/epoch; tb/<stage>/ TensorBoard events

Every file is written to a temporary name and renamed.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from gesturegen import __version__
from gesturegen.config import ExperimentConfig, config_to_dict, load_config, save_config
from gesturegen.data.features.text import Vocabulary
from gesturegen.data.normalization import AUDIO_STATS, AudioStats, Normalizer
from gesturegen.dims import ModelDims
from gesturegen.errors import UserError
from gesturegen.labels import LabelSchema, load_schema, schema_difference
from gesturegen.runtime import atomic_write_json, portable_path

# the first three are required (check_files); the audio statistics are absent for older runs
DATASET_FILES = ("normalizer.npz", "vocab.json", "labels.json", "manifest.json", AUDIO_STATS)
_REUSABLE_SECTIONS = ("train", "name", "tracking")  # may change on --resume


def _differences(old: object, new: object, where: str = "", limit: int = 3) -> list[str]:
    """Up to ``limit`` phrases ``key: old -> new`` where two JSON-like values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in [*old, *(k for k in new if k not in old)]:
            at = f"{where}.{key}" if where else str(key)
            if key not in old or key not in new:
                out.append(
                    f"{at}: {'absent' if key not in old else old[key]!r} -> "
                    f"{'absent' if key not in new else new[key]!r}"
                )
            else:
                out += _differences(old[key], new[key], at, limit - len(out))
            if len(out) >= limit:
                return out[:limit]
        return out
    if old != new:
        shown = [repr(v) if len(repr(v)) <= 40 else repr(v)[:37] + "..." for v in (old, new)]
        return [f"{where or 'value'}: {shown[0]} -> {shown[1]}"]
    return []


class RunDir:
    """Read/write access to a checkpoint directory."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    # -- creation -------------------------------------------------------------------------
    def initialise(self, cfg: ExperimentConfig, data_dir: str | Path, dims) -> None:
        """Create the folder, write config, dims and copies of the dataset's metadata files."""
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = self.root / ".config.yaml.tmp"
        save_config(cfg, tmp)
        os.replace(tmp, self.root / "config.yaml")
        for name in DATASET_FILES:
            src = Path(data_dir) / name
            if src.is_file():
                shutil.copyfile(src, self.root / f".{name}.tmp")
                os.replace(self.root / f".{name}.tmp", self.root / name)
        meta = self.meta()
        meta.update(
            {
                "version": __version__,
                "dims": dims.to_json(),
                "data": portable_path(data_dir, self.root),
            }
        )
        meta.setdefault("stages", {})
        atomic_write_json(self.root / "meta.json", meta)

    def check_reuse(self, cfg: ExperimentConfig, data_dir: str | Path, resume: bool) -> None:
        """Refuse to build on stages trained under another dataset (or, on ``resume``, config).

        A run whose ``meta.json`` records finished or started stages keeps them only if the
        prepared dataset is the same (its ``manifest.json`` equals the run's copy). With
        ``resume`` the config must also be the same, except the ``train`` section (a resumed
        run may get more epochs), ``name`` and ``tracking``.

        Raises:
            UserError: naming the file and the first differences.
        """
        if not self.meta().get("stages"):
            return  # nothing trained yet: any config and dataset may start here
        ours, theirs = self.root / "manifest.json", Path(data_dir) / "manifest.json"
        if ours.is_file() and theirs.is_file():
            diff = _differences(
                json.loads(ours.read_text("utf-8")), json.loads(theirs.read_text("utf-8"))
            )
            if diff:
                raise UserError(
                    f"{ours}: the run's stages were trained on another prepared dataset than "
                    f"{data_dir} ({'; '.join(diff)}); train into a new run folder"
                )
        if resume and (self.root / "config.yaml").is_file():
            old, new = config_to_dict(self.config()), config_to_dict(cfg)
            for section in _REUSABLE_SECTIONS:
                old.pop(section, None)
                new.pop(section, None)
            diff = _differences(old, new)
            if diff:
                raise UserError(
                    f"{self.root / 'config.yaml'}: --resume with another config "
                    f"({'; '.join(diff)}); resume with the run's config or train into a new "
                    "run folder"
                )

    # -- metadata -------------------------------------------------------------------------
    def meta(self) -> dict:
        p = self.root / "meta.json"
        if not p.is_file():
            return {}
        return json.loads(p.read_text("utf-8"))

    def update_stage(self, stage: str, info: dict) -> None:
        meta = self.meta()
        meta.setdefault("stages", {})[stage] = info
        meta["version"] = __version__
        atomic_write_json(self.root / "meta.json", meta)

    def config(self) -> ExperimentConfig:
        p = self.root / "config.yaml"
        if not p.is_file():
            raise UserError(f"{p}: missing (not a gesturegen checkpoint directory)")
        return load_config(p)

    def schema(self) -> LabelSchema:
        """The label schema the run was trained under (its ``labels.json``), checked.

        The package encodes labels with its own packaged schema, so a run made under another
        schema would silently read every label table in the wrong rows or classes.

        Raises:
            UserError: ``labels.json`` is missing or differs from the packaged schema (the
                message names the first difference).
        """
        p = self.root / "labels.json"
        if not p.is_file():
            raise UserError(f"{p}: missing (the run does not record its label schema)")
        try:
            recorded = json.loads(p.read_text("utf-8"))
        except (OSError, ValueError) as exc:
            raise UserError(f"{p}: unreadable label schema ({exc})") from None
        schema = load_schema()
        diff = schema_difference(recorded, schema.to_json())
        if diff:
            raise UserError(
                f"{p}: the run was trained under another label schema ({diff}); "
                "use the gesturegen version that made it or retrain"
            )
        return schema

    def dims(self, schema: LabelSchema | None = None) -> ModelDims:
        """The data-derived model sizes recorded in ``meta.json`` (label groups: the schema's).

        Args:
            schema: the run's checked schema when the caller already has it (default:
                :meth:`schema`).
        """
        raw = self.meta().get("dims")
        if not isinstance(raw, dict):
            raise UserError(f"{self.root / 'meta.json'}: no model dims recorded")
        return ModelDims.from_json(raw, self.schema() if schema is None else schema)

    def vocab_json(self) -> dict:
        p = self.root / "vocab.json"
        if not p.is_file():
            raise UserError(f"{p}: missing from checkpoint directory")
        return json.loads(p.read_text("utf-8"))

    def vocab(self) -> Vocabulary:
        """The word vocabulary the run was trained with."""
        return Vocabulary.from_json(self.vocab_json())

    def speakers(self) -> list[str]:
        """Speaker names by id (``vocab.json``'s ``speakers``)."""
        return list(self.vocab_json().get("speakers", ["unknown"]))

    def normalizer(self) -> Normalizer:
        """The dataset's direction-vector normaliser copied into the run."""
        p = self.root / "normalizer.npz"
        if not p.is_file():
            raise UserError(f"{p}: missing from checkpoint directory")
        return Normalizer.load(p)

    def audio_stats(self) -> AudioStats | None:
        """The dataset's loudness rule and audio-feature statistics copied into the run; None
        (with a log line) for a run whose dataset was prepared before they were stored."""
        return AudioStats.load_or_none(self.root, note=True)

    def manifest(self) -> dict:
        """The dataset manifest copied into the run (empty when absent)."""
        p = self.root / "manifest.json"
        return json.loads(p.read_text("utf-8")) if p.is_file() else {}

    # -- weights --------------------------------------------------------------------------
    def weights_path(self, name: str) -> Path:
        return self.root / f"{name}.safetensors"

    def has_weights(self, name: str) -> bool:
        return self.weights_path(name).is_file()

    def save_weights(self, name: str, module: torch.nn.Module) -> None:
        state = {k: v.detach().cpu().contiguous().clone() for k, v in module.state_dict().items()}
        tmp = self.root / f".{name}.safetensors.tmp"
        save_file(state, str(tmp), metadata={"gesturegen_version": __version__})
        os.replace(tmp, self.weights_path(name))

    def load_weights(self, name: str, module: torch.nn.Module, strict: bool = True) -> None:
        p = self.weights_path(name)
        if not p.is_file():
            raise UserError(f"{p}: missing weights (train the stage that makes {name!r} first)")
        try:
            state = load_file(str(p))
        except Exception as exc:  # safetensors raises its own error types
            raise UserError(f"{p}: unreadable weights ({exc})") from None
        try:
            module.load_state_dict(state, strict=strict)
        except RuntimeError as exc:
            first = str(exc).splitlines()[0]
            raise UserError(
                f"{p}: weights do not match the model in config.yaml ({first})"
            ) from None

    # -- resumable state ------------------------------------------------------------------
    def state_path(self, stage: str) -> Path:
        return self.root / "state" / f"{stage}.pt"

    def save_state(self, stage: str, state: dict) -> None:
        p = self.state_path(stage)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(f".{p.name}.tmp")
        torch.save(state, tmp)
        os.replace(tmp, p)

    def load_state(self, stage: str) -> dict | None:
        p = self.state_path(stage)
        if not p.is_file():
            return None
        return torch.load(p, map_location="cpu", weights_only=True)

    def check_files(self, names: tuple[str, ...]) -> None:
        """Raise UserError naming the first missing file of a usable checkpoint."""
        for n in ("config.yaml", "meta.json", *DATASET_FILES[:3]):
            if not (self.root / n).is_file():
                raise UserError(f"{self.root / n}: missing from checkpoint directory")
        for n in names:
            if not self.has_weights(n):
                raise UserError(f"{self.weights_path(n)}: missing from checkpoint directory")
        version = self.meta().get("version", "")
        if version.split(".")[:2] != __version__.split(".")[:2]:
            raise UserError(
                f"{self.root / 'meta.json'}: checkpoint of gesturegen {version}, "
                f"this is {__version__}"
            )


def copy_without_generator(src: str | Path, dst: str | Path) -> Path:
    """Copy the run ``src`` to ``dst`` (which must not exist) without its generator stage.

    Every file named ``generator*`` or ``critic*`` is left out at every level (the weights,
    ``state/generator.pt``, ``logs/generator.csv``, ``tb/generator``) and ``stages.generator``
    is dropped from ``meta.json``, so training ``--stage generator`` into ``dst`` builds a new
    generator on ``src``'s codec, aPN, embedder and recogniser.

    Returns:
        ``dst`` as a path.
    """
    dst = Path(dst)
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("generator*", "critic*"))
    run = RunDir(dst)
    meta = run.meta()
    if meta.get("stages", {}).pop("generator", None) is not None:
        atomic_write_json(dst / "meta.json", meta)
    return dst
