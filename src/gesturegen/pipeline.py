"""Inference: speech (+ words, + label timeline) -> motion, chunk by chunk.

``GesturePipeline.from_checkpoint(RUN)`` rebuilds the generator from a checkpoint directory.
Long audio is generated in chunks of ``M + N`` frames at 15 fps; chunk ``k`` starts at frame
``k * N`` and is seeded with the last ``M`` frames of the motion so far. Joins are seamless
in position and velocity (:func:`continue_chunk`): the overlap keeps the previous chunk's
frames, then the motion hands over smoothly to the new chunk. The output has
``round(duration * fps)`` frames.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gesturegen.checkpoint import RunDir
from gesturegen.config import ExperimentConfig
from gesturegen.data.features.audio import compute_audio_features, resample_audio
from gesturegen.data.features.pretrained_cache import (
    SPEECH_FIELD,
    TEXT_FIELD,
    PretrainedFeatures,
    features_for_checkpoint,
)
from gesturegen.data.features.text import Vocabulary, words_to_frames
from gesturegen.data.normalization import Normalizer
from gesturegen.data.windows import gather_windows, sample_offsets, window_audio_samples
from gesturegen.errors import UserError
from gesturegen.labels import load_schema
from gesturegen.models import builders
from gesturegen.models.builders import ModelDims
from gesturegen.models.generator import GeneratorInputs, GestureGenerator
from gesturegen.records import WordTiming
from gesturegen.skeleton import UPPER_BODY, directions_to_positions

log = logging.getLogger(__name__)

REQUIRED_WEIGHTS = ("generator",)


def continue_chunk(
    out: torch.Tensor,
    pending: torch.Tensor | None,
    seed_frames: int,
    gen_frames: int,
    momentum: float = 0.7,
) -> torch.Tensor:
    """Join a new chunk to the motion so far (the one join rule of the project).

    The ``M`` overlap frames keep the previous chunk's motion (``pending``). Over the next
    ``K = N // 2`` frames the result hands over, with smoothstep weights, from a continuation
    of the previous motion (its last velocity, decaying by ``momentum`` per frame) to the new
    chunk shifted by the offset between ``pending``'s last frame and the new chunk's last seed
    row (the shift itself fades out linearly over the same ``K`` frames). So position and
    velocity are continuous at the join, whatever the new chunk's reproduction of its seed.

    Args:
        out: ``(..., M + N, J, 3)`` the new chunk's output (model space); its first ``M``
            rows are the model's reproduction of the seed.
        pending: ``(..., M, J, 3)`` the previous chunk's last ``M`` frames (not emitted yet),
            or None for the first chunk.
        seed_frames: M.
        gen_frames: N.
        momentum: per-frame decay of the continued velocity.

    Returns:
        ``(..., M + N, J, 3)``: ``pending`` followed by the joined new frames.
    """
    if pending is None:
        return out
    m, n = seed_frames, gen_frames
    k_max = max(1, n // 2)
    k = torch.arange(1, n + 1, dtype=out.dtype, device=out.device)[:, None, None]  # (N, 1, 1)
    last = pending[..., -1:, :, :]
    velocity = last - pending[..., -2:-1, :, :] if m > 1 else torch.zeros_like(last)
    x = (k / k_max).clamp(max=1.0)
    offset = (last - out[..., m - 1 : m, :, :]) * (1 - x)
    shifted = out[..., m:, :, :] + offset
    decay = torch.cumsum(momentum**k, dim=0)  # sum_{i<=k} momentum^i
    continued = last + velocity * decay
    w = x * x * (3 - 2 * x)  # smoothstep: 0 at the join, 1 after K frames
    return torch.cat([pending, (1 - w) * continued + w * shifted], dim=-3)


@dataclass
class MotionChunk:
    """Frames ``[start, start + len(positions))`` of the output, final (already blended)."""

    start: int
    positions: np.ndarray  # (n, J, 3)
    directions: np.ndarray  # (n, J, 3) model space (normalised)


@dataclass
class GenerationResult:
    positions: np.ndarray  # (T, J, 3) joint positions, neck at the origin, y up
    directions: np.ndarray  # (T, J, 3) normalised direction vectors (model space)
    labels: np.ndarray  # (G, T) the label table the model received
    words: list[WordTiming]
    fps: int
    speaker: str
    chunk_starts: list[int]  # first output frame of every chunk


class GesturePipeline:
    """A trained generator plus the data transforms it was trained with.

    Args:
        cfg: the checkpoint's experiment config.
        generator: the trained generator.
        normalizer: the dataset's direction-vector normaliser.
        vocab: the word vocabulary.
        speakers: speaker names by id.
        device: torch device string.
        pretrained: extractors of the pretrained features the generator takes (None: none).
    """

    def __init__(
        self,
        cfg: ExperimentConfig,
        generator: GestureGenerator,
        normalizer: Normalizer,
        vocab: Vocabulary,
        speakers: Sequence[str],
        device: str = "cpu",
        pretrained: PretrainedFeatures | None = None,
    ):
        self.cfg = cfg
        self.generator = generator.to(device).eval()
        self.normalizer = normalizer
        self.vocab = vocab
        self.speakers = list(speakers)
        self.device = device
        self.schema = load_schema()
        d = cfg.data
        self.fps, self.seed_frames, self.gen_frames = d.fps, d.seed_frames, d.gen_frames
        self.pretrained = pretrained
        if self.required_features():
            log.debug("generator uses pretrained features %s", self.required_features())

    def required_features(self) -> dict[str, int]:
        """Pretrained fields the generator takes: field name -> width (empty: none)."""
        out = {}
        text_dim = int(getattr(self.generator.text_encoder, "feature_dim", 0) or 0)
        if text_dim > 0:
            out[TEXT_FIELD] = text_dim
        if self.generator.speech_encoder is not None:
            out[SPEECH_FIELD] = int(self.generator.speech_encoder.feature_dim)
        return out

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_checkpoint(cls, run_dir: str | Path, device: str = "cpu") -> GesturePipeline:
        """Load a trained run (raises UserError naming a missing or mismatched file)."""
        run = RunDir(run_dir)
        if not run.root.is_dir():
            raise UserError(f"{run.root}: checkpoint directory not found")
        run.check_files(REQUIRED_WEIGHTS)
        cfg = run.config()
        meta = run.meta()
        dims_raw = dict(meta["dims"])
        dims_raw.pop("label_groups", None)
        dims = ModelDims(**dims_raw)
        codec = builders.build_codec(cfg, dims)
        audio_codec = (
            builders.build_audio_codec(cfg, dims) if cfg.generator.use_audio_codec else None
        )
        predictor = builders.build_apn(cfg, dims, codec) if cfg.generator.use_apn else None
        generator = builders.build_generator(cfg, dims, codec, predictor, audio_codec)
        run.load_weights("generator", generator)
        import json

        vocab_raw = json.loads((run.root / "vocab.json").read_text("utf-8"))
        normalizer = Normalizer.load(run.root / "normalizer.npz")
        pretrained = None
        feature_dims = {TEXT_FIELD: dims.text_feature_dim, SPEECH_FIELD: dims.speech_feature_dim}
        if any(d > 0 for d in feature_dims.values()):
            manifest_path = run.root / "manifest.json"
            manifest = (
                json.loads(manifest_path.read_text("utf-8")) if manifest_path.is_file() else {}
            )
            pretrained = features_for_checkpoint(cfg.data, manifest, feature_dims, device)
        return cls(
            cfg,
            generator,
            normalizer,
            Vocabulary.from_json(vocab_raw),
            vocab_raw.get("speakers", ["unknown"]),
            device,
            pretrained,
        )

    # -- inputs ---------------------------------------------------------------------------
    def speaker_id(self, speaker: str | int | None) -> tuple[int, str]:
        """Resolve a speaker name or id; default: the first training speaker."""
        if speaker is None or speaker == "":
            idx = 1 if len(self.speakers) > 1 else 0
            return idx, self.speakers[idx]
        if isinstance(speaker, int) or str(speaker).isdigit():
            idx = int(speaker)
            if not 0 <= idx < len(self.speakers):
                raise UserError(f"speaker id {idx} outside 0..{len(self.speakers) - 1}")
            return idx, self.speakers[idx]
        if speaker not in self.speakers:
            known = ", ".join(self.speakers[1:11])
            raise UserError(f"unknown speaker {speaker!r} (known: {known}, ...)")
        return self.speakers.index(speaker), str(speaker)

    def n_frames_for(self, duration_s: float) -> int:
        return max(1, int(round(duration_s * self.fps)))

    def label_table(self, labels, words: Sequence[WordTiming], n_frames: int) -> np.ndarray:
        """``(G, T)``: from a Timeline, an array, or None (all unannotated)."""
        g = self.schema.n_groups
        if labels is None:
            return np.full((g, n_frames), -1.0, np.float32)
        if isinstance(labels, np.ndarray):
            if labels.shape != (g, n_frames):
                raise UserError(f"label table must be ({g}, {n_frames}), got {labels.shape}")
            return labels.astype(np.float32)
        return labels.to_frames(list(words), n_frames, self.fps, self.schema)

    # -- generation -----------------------------------------------------------------------
    def stream(
        self,
        audio: np.ndarray,
        sr: int = 16000,
        words: Sequence[WordTiming] = (),
        labels=None,
        speaker: str | int | None = None,
        seed: int = 0,
    ) -> Iterator[MotionChunk]:
        """Yield the motion chunk by chunk as soon as each is final."""
        yield from self._run(audio, sr, words, labels, speaker, seed)[0]

    def generate(
        self,
        audio: np.ndarray,
        sr: int = 16000,
        words: Sequence[WordTiming] = (),
        labels=None,
        speaker: str | int | None = None,
        seed: int = 0,
    ) -> GenerationResult:
        """Generate the whole motion for ``audio`` (``(S,)`` mono at ``sr``)."""
        chunks, info = self._run(audio, sr, words, labels, speaker, seed)
        parts = list(chunks)
        positions = np.concatenate([c.positions for c in parts])
        directions = np.concatenate([c.directions for c in parts])
        return GenerationResult(
            positions=positions,
            directions=directions,
            labels=info["labels"],
            words=list(words),
            fps=self.fps,
            speaker=info["speaker"],
            chunk_starts=info["starts"],
        )

    def _run(self, audio, sr, words, labels, speaker, seed):
        d = self.cfg.data
        audio = np.asarray(audio, np.float32).reshape(-1)
        if audio.size == 0:
            raise UserError("audio is empty")
        if not np.isfinite(audio).all():
            raise UserError("audio contains NaN or inf samples")
        audio = resample_audio(audio, int(sr), d.sample_rate)
        duration = len(audio) / d.sample_rate
        n_out = self.n_frames_for(duration)
        m, n = self.seed_frames, self.gen_frames
        window = m + n
        n_chunks = max(1, math.ceil(max(n_out - m, 1) / n))
        total = (n_chunks - 1) * n + window  # frames covered by the chunk grid (>= n_out)
        r = d.audio_frames_per_motion_frame
        feats = compute_audio_features(audio, d.sample_rate, d, n_frames=total * r)
        word_ids = words_to_frames(list(words), total, self.fps, self.vocab)
        table = self.label_table(labels, words, n_out)
        table_full = (
            np.concatenate([table, np.repeat(table[:, -1:], total - n_out, axis=1)], axis=1)
            if total > n_out
            else table
        )
        starts = np.arange(n_chunks) * n
        chunk_audio = gather_windows(audio, sample_offsets(starts, d), window_audio_samples(d))
        spk_id, spk_name = self.speaker_id(speaker)
        extra = self._pretrained_features(audio, words, total)
        info = {"labels": table, "speaker": spk_name, "starts": starts.tolist()}
        return self._chunks(
            starts, feats, word_ids, table_full, chunk_audio, spk_id, seed, n_out, extra
        ), info

    def _pretrained_features(
        self, audio: np.ndarray, words: Sequence[WordTiming], total: int
    ) -> dict[str, np.ndarray]:
        """``{field: (total, D) float32}`` the generator needs (``audio`` at data.sample_rate)."""
        needed = self.required_features()
        if not needed:
            return {}
        have = {} if self.pretrained is None else self.pretrained.dims
        lacking = [f for f in needed if f not in have]
        if lacking:
            raise UserError(
                f"the generator takes pretrained {', '.join(lacking)} but the "
                "pipeline has no extractor for them (load it with "
                "GesturePipeline.from_checkpoint)"
            )
        out = self.pretrained.clip_features(
            list(words), audio, self.cfg.data.sample_rate, total, self.fps
        )
        return {f: out[f] for f in needed}

    @torch.no_grad()
    def _chunks(self, starts, feats, word_ids, table, chunk_audio, spk_id, seed, n_out, extra=None):
        m, n = self.seed_frames, self.gen_frames
        window = m + n
        r = self.cfg.data.audio_frames_per_motion_frame
        j = UPPER_BODY.n_joints
        dev = self.device
        torch.manual_seed(seed)
        seed_frames = torch.zeros(1, m, j, 3, device=dev)  # the mean pose in model space
        pending = None  # (M, J, 3) frames of the previous chunk not emitted yet (its tail)
        extra = extra or {}
        for k, s in enumerate(starts):
            pre = {
                f: torch.from_numpy(np.ascontiguousarray(a[s : s + window][None])).to(dev)
                for f, a in extra.items()
            }
            inputs = GeneratorInputs(
                seed=seed_frames,
                audio_features=torch.from_numpy(feats[s * r : (s + window) * r][None]).to(dev),
                words=torch.from_numpy(word_ids[s : s + window][None]).long().to(dev),
                labels=torch.from_numpy(table[:, s : s + window][None]).to(dev),
                speaker=torch.tensor([spk_id], device=dev),
                audio=torch.from_numpy(chunk_audio[k][None].astype(np.float32)).to(dev),
                text_features=pre.get(TEXT_FIELD),
                speech_features=pre.get(SPEECH_FIELD),
            )
            out = self.generator(inputs).motion[0]  # (window, J, 3)
            out = continue_chunk(out, pending, m, n)
            body = out[:n]
            last = k == len(starts) - 1
            emit = torch.cat([body, out[n:]]) if last else body
            seed_frames = out[n : n + m][None]
            pending = out[n : n + m]
            begin = int(s)
            stop = min(n_out, begin + emit.shape[0])
            if stop <= begin:
                break
            emit = emit[: stop - begin]
            yield self._finish(begin, emit)
            if stop >= n_out:
                break

    def _finish(self, start: int, directions: torch.Tensor) -> MotionChunk:
        dirs = directions.cpu().numpy().astype(np.float32)
        raw = self.normalizer.denormalize(dirs)
        pos = directions_to_positions(raw, UPPER_BODY, rebone=True).astype(np.float32)
        return MotionChunk(start=start, positions=pos, directions=dirs)
