"""Steering: a requested right- or left-hand stroke moves that wrist more (tiny trained model)."""

import numpy as np
import pytest

from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.labels import load_schema
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST

pytestmark = pytest.mark.xdist_group("tiny_run")

INTERVALS = ((2.0, 4.0), (6.0, 8.0), (10.0, 12.0))  # seconds


def _stroke_table(schema, n_frames: int, hand: str, start: float, end: float) -> np.ndarray:
    """Every group annotated as 'nothing' except a ``hand`` indexing stroke in [start, end)."""
    table = np.zeros((schema.n_groups, n_frames), np.float32)
    s, e = int(start * 15), int(end * 15)
    for group, value in (("phase", "stroke"), ("practice", "indexing"), ("phrase", "deictic")):
        g = f"{group}_{hand}"
        table[schema.group(g).index, s:e] = schema.encode(g, value)
    return table


def _speed(positions: np.ndarray, joint: int, start: float, end: float) -> float:
    p = positions[int(start * 15) : int(end * 15), joint]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=-1).mean())


def test_requested_wrist_moves_more(tiny_run):
    corpus, _, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    schema = load_schema()
    saga = corpus / "saga"
    clip_id = sorted(c for c, s in read_splits(saga).items() if s == "test")[0]
    clip = read_clip(saga / clip_id)
    n = pipe.n_frames_for(clip.duration)
    speeds = {}
    for hand in ("right", "left"):
        right, left = [], []
        for start, end in INTERVALS:
            table = _stroke_table(schema, n, hand, start, end)
            request = GenerationRequest(
                clip.audio, clip.sample_rate, clip.words, table, clip.speaker
            )
            pos = pipe.generate(request).positions
            right.append(_speed(pos, RIGHT_WRIST, start, end))
            left.append(_speed(pos, LEFT_WRIST, start, end))
        speeds[hand] = (float(np.mean(right)), float(np.mean(left)))
    right_ratio = speeds["right"][0] / speeds["right"][1]
    left_ratio = speeds["left"][1] / speeds["left"][0]
    assert right_ratio >= 1.5, speeds
    assert left_ratio >= 1.5, speeds
    # and the same hand moves more when asked than when the other hand is asked
    assert speeds["right"][0] > speeds["left"][0] and speeds["left"][1] > speeds["right"][1]
