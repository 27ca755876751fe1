"""Steering: a requested right- or left-hand stroke moves that wrist more (tiny trained model)."""

import numpy as np
import pytest

from gesturegen.evaluation.steering import STROKE_INTERVALS, handedness, stroke_table, wrist_speed
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.labels import load_schema
from gesturegen.pipeline import GesturePipeline

pytestmark = pytest.mark.xdist_group("tiny_run")


def test_requested_wrist_moves_more(tiny_run):
    corpus, _, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    saga = corpus / "saga"
    clip_id = sorted(c for c, s in read_splits(saga).items() if s == "test")[0]
    clip = read_clip(saga / clip_id)
    result = handedness(pipe, clip, STROKE_INTERVALS)
    assert result.intervals == STROKE_INTERVALS
    speeds = result.speeds
    assert result.ratio("right") >= 1.5, speeds
    assert result.ratio("left") >= 1.5, speeds
    # and the same hand moves more when asked than when the other hand is asked
    assert speeds["right"]["right"] > speeds["left"]["right"]
    assert speeds["left"]["left"] > speeds["right"]["left"]


def test_stroke_table_and_wrist_speed_closed_form():
    schema = load_schema()
    table = stroke_table(schema, 60, 15.0, "left", 1.0, 2.0)
    phase = schema.group("phase_left").index
    assert (table[phase, 15:30] == schema.encode("phase_left", "stroke")).all()
    assert (table[phase, :15] == 0).all() and (table[phase, 30:] == 0).all()
    assert (table[schema.group("phase_right").index] == 0).all()  # the other hand: nothing
    positions = np.zeros((60, 53, 3), np.float32)
    positions[:, 7, 0] = np.arange(60) * 0.5  # joint 7 moves 0.5 per frame
    assert wrist_speed(positions, 7, slice(15, 30)) == pytest.approx(0.5)
    assert wrist_speed(positions, 8, slice(15, 30)) == 0.0
    assert wrist_speed(positions, 7, slice(15, 16)) == 0.0  # one frame: no speed
