"""The typed training batch: what ``prepare`` stores per window and the loaders hand to stages.

Shapes (B = batch, T = M + N window frames at ``data.fps``, J = 53 joints, G = 17 label
groups, Ta = T * ``data.audio_frames_per_motion_frame`` audio feature frames, S = audio samples
per window, F = audio feature channels):

=================  ===================  =======  =============================================
field              shape                dtype    meaning
=================  ===================  =======  =============================================
motion             (B, T, J, 3)         float32  normalised direction vectors (model space)
audio              (B, S)               float32  16 kHz waveform of the window
audio_features     (B, Ta, F)           float32  log-mel, onset strength, energy, pitch
onsets             (B, Ta)              float32  onset target (1 at detected onsets, else 0)
words              (B, T)               int64    word token id per frame (0 pad/silence, 1 unk)
labels             (B, G, T)            float32  -1 / 0 / class id; occurrence row in [0, 1]
speaker            (B,)                 int64    speaker id (vocab.json)
corpus             (B,)                 int64    corpus id (manifest order)
annotated          (B,)                 bool     whether the corpus carries labels
text_features      (B, T, Dt) or None   float32  optional pretrained word vectors per frame
speech_features    (B, T, Ds) or None   float32  optional pretrained speech features per frame
=================  ===================  =======  =============================================
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import torch

ARRAY_FIELDS = (
    "motion",
    "audio",
    "audio_features",
    "onsets",
    "words",
    "labels",
    "speaker",
    "corpus",
    "annotated",
)
OPTIONAL_FIELDS = ("text_features", "speech_features")


@dataclass
class GestureBatch:
    motion: torch.Tensor
    audio: torch.Tensor
    audio_features: torch.Tensor
    onsets: torch.Tensor
    words: torch.Tensor
    labels: torch.Tensor
    speaker: torch.Tensor
    corpus: torch.Tensor
    annotated: torch.Tensor
    text_features: torch.Tensor | None = None
    speech_features: torch.Tensor | None = None

    def _map(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> GestureBatch:
        """A batch with ``fn`` applied to every field that is present."""
        return dataclasses.replace(
            self,
            **{
                f.name: fn(getattr(self, f.name))
                for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None
            },
        )

    def to(self, device: torch.device | str) -> GestureBatch:
        return self._map(lambda t: t.to(device))

    def __len__(self) -> int:
        return self.motion.shape[0]

    def select(self, pick: torch.Tensor) -> GestureBatch:
        """The samples where ``pick (B,)`` (bool) is true, every field alike."""
        return self._map(lambda t: t[pick.to(t.device)])
