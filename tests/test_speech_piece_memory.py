"""Speech features of a chunk piece are encoded once per distinct audio and range."""

from collections import OrderedDict
from pathlib import Path

import numpy as np

from gesturegen.data.features import pretrained_cache as pc


class CountingExtractor:
    """A stand-in speech encoder: features are a pure function of (audio, range)."""

    dim = 3

    def __init__(self) -> None:
        self.calls = 0

    def range_features(self, audio: np.ndarray, a: int, b: int, fps: float) -> np.ndarray:
        self.calls += 1
        base = float(np.abs(audio).sum())
        return np.stack([np.full(3, base + k) for k in range(a, b)]).astype(np.float32)


def _features(ex: CountingExtractor) -> pc.PretrainedFeatures:
    feats = object.__new__(pc.PretrainedFeatures)
    feats.sources = {pc.SPEECH_FIELD: pc._Source(Path("."), "", ex, ex.dim, "whisper")}
    feats.cache = None
    feats._pieces = OrderedDict()
    return feats


def test_the_same_piece_is_encoded_once_and_other_audio_is_not_confused():
    ex = CountingExtractor()
    feats = _features(ex)
    audio = np.random.default_rng(0).normal(0, 0.1, 16000 * 3).astype(np.float32)
    pieces = [(0, 10), (10, 20)]
    first = feats.clip_features([], audio, 16000, 20, 15.0, speech_pieces=pieces)
    assert ex.calls == 2
    again = feats.clip_features([], audio, 16000, 20, 15.0, speech_pieces=pieces)
    assert ex.calls == 2  # remembered
    np.testing.assert_array_equal(first[pc.SPEECH_FIELD], again[pc.SPEECH_FIELD])
    other = audio.copy()
    other[100] += 0.5  # one sample differs: a new piece
    changed = feats.clip_features([], other, 16000, 20, 15.0, speech_pieces=pieces)
    assert ex.calls == 4
    assert not np.array_equal(changed[pc.SPEECH_FIELD], first[pc.SPEECH_FIELD])


def test_the_memory_is_bounded():
    ex = CountingExtractor()
    feats = _features(ex)
    audio = np.zeros(1600, np.float32)
    for k in range(pc.PIECE_MEMORY + 10):
        feats.clip_features([], audio, 16000, k + 1, 15.0, speech_pieces=[(0, k + 1)])
    assert len(feats._pieces) == pc.PIECE_MEMORY
