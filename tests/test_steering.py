"""Steering: a requested right- or left-hand stroke moves that wrist more (tiny trained model)."""

import numpy as np
import pytest

from gesturegen.evaluation.steering import STROKE_INTERVALS, handedness, stroke_table, wrist_speed
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.labels import load_schema
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST

pytestmark = pytest.mark.xdist_group("tiny_run")


def test_requested_wrist_moves_more(tiny_run):
    """Median over the held-out annotated clips: the asked wrist moves >= 1.5x the other."""
    corpus, _, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    saga = corpus / "saga"
    clips = [read_clip(saga / c) for c, s in sorted(read_splits(saga).items()) if s == "test"]
    results = [handedness(pipe, clip, STROKE_INTERVALS) for clip in clips]
    assert len(results) >= 2 and all(r.intervals == STROKE_INTERVALS for r in results)
    speeds = [r.speeds for r in results]
    assert np.median([r.ratio("right") for r in results]) >= 1.5, speeds
    assert np.median([r.ratio("left") for r in results]) >= 1.5, speeds
    # and the same hand moves more when asked than when the other hand is asked
    assert np.median([s["right"]["right"] - s["left"]["right"] for s in speeds]) > 0
    assert np.median([s["left"]["left"] - s["right"]["left"] for s in speeds]) > 0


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


# the groups a partial steering timeline names (both hands); every other group stays -1
_PARTIAL_GROUPS = ("phase", "practice", "phrase")


def _partial_handedness(pipe, clip) -> dict[str, float]:
    """The handedness protocol with a partial table: only phase/practice/phrase are named."""
    named = {f"{g}_{h}" for g in _PARTIAL_GROUPS for h in ("right", "left")}
    unnamed = [g.index for g in pipe.schema.groups if g.name not in named]
    assert len(unnamed) == pipe.schema.n_groups - 6
    n = pipe.frames_for_samples(len(clip.audio), clip.sample_rate)
    inside = [(s, e) for s, e in STROKE_INTERVALS if e <= clip.duration]
    speaker = clip.speaker if pipe.knows_speaker(clip.speaker) else None
    wrists = {"right": RIGHT_WRIST, "left": LEFT_WRIST}
    ratios = {}
    for hand, other in (("right", "left"), ("left", "right")):
        asked, rest = [], []
        for start, end in inside:
            table = stroke_table(pipe.schema, n, pipe.fps, hand, start, end)
            table[unnamed] = -1.0  # unspecified, as a timeline leaves the groups it omits
            span = slice(int(start * pipe.fps), int(end * pipe.fps))
            request = GenerationRequest(clip.audio, clip.sample_rate, clip.words, table, speaker)
            positions = pipe.generate(request).positions
            asked.append(wrist_speed(positions, wrists[hand], span))
            rest.append(wrist_speed(positions, wrists[other], span))
        ratios[hand] = float(np.mean(asked)) / max(float(np.mean(rest)), 1e-12)
    return ratios


def test_requested_wrist_moves_more_with_a_partial_timeline(tiny_run):
    """M4: a timeline naming only phase_*, practice_* and phrase_* (the other 11 groups -1)
    steers the hands: the median over the annotated test clips of the asked wrist's speed over
    the other wrist's is at least 1.5 for both hands."""
    corpus, _, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    saga = corpus / "saga"
    per_clip = {}
    for clip_id in sorted(c for c, s in read_splits(saga).items() if s == "test"):
        clip = read_clip(saga / clip_id)
        if clip.annotated and clip.duration >= STROKE_INTERVALS[0][1]:
            per_clip[clip_id] = _partial_handedness(pipe, clip)
    assert per_clip
    medians = {h: float(np.median([r[h] for r in per_clip.values()])) for h in ("right", "left")}
    assert medians["right"] >= 1.5, (medians, per_clip)
    assert medians["left"] >= 1.5, (medians, per_clip)


def test_shape_table_and_fingertip_ratio_closed_form():
    from gesturegen.evaluation.steering import fingertip_ratio, shape_table
    from gesturegen.skeleton import UPPER_BODY

    schema = load_schema()
    t = shape_table(schema, 60, 15.0, "right", 1.0, 2.0, "G")
    shape = schema.group("hand_shape_right").index
    assert (t[shape, 15:30] == schema.encode("hand_shape_right", "G")).all()
    assert (t[shape, :15] == 0).all()
    assert (t[schema.group("phase_left").index] == 0).all()
    assert (t[schema.group("practice_right").index] == -1).all()  # a partial timeline
    pos = np.zeros((10, 53, 3), np.float32)
    w = UPPER_BODY.index("right_hand_wrist")
    pos[:, UPPER_BODY.index("right_index_4"), 0] = 0.08  # index tip 0.08 from the wrist
    pos[:, UPPER_BODY.index("right_middle_4"), 1] = 0.04  # middle tip 0.04
    pos[:, w] = 0.0
    assert fingertip_ratio(pos, "right", slice(0, 10)) == pytest.approx(2.0)


@pytest.fixture(scope="module")
def finger_run(tiny_run, tmp_path_factory):
    """The tiny run's codec, aPN, embedder and recogniser with a generator trained anew with
    the finger head (``generator.finger_head``, ``loss.hand_shape``, few-group timelines: the
    demo config's generator settings), two short epochs."""
    from gesturegen.checkpoint import copy_without_generator
    from gesturegen.config import load_config
    from gesturegen.training.run import train

    _, data, run = tiny_run
    dst = copy_without_generator(run, tmp_path_factory.mktemp("finger_head") / "run")
    overrides = [
        "generator.finger_head=true",
        "loss.hand_shape=20",
        "generator.label_few_groups_prob=0.5",
        "train.generator.epochs=2",
        "train.gan_warmup_epochs=1",
    ]
    train(dst, data, load_config(run / "config.yaml", overrides), "generator")
    return dst


def test_requested_hand_shape_reaches_the_fingers(tiny_run, finger_run):
    """Issue 11: a right-hand (and left-hand) stroke asked with hand shape ``G`` vs ``B`` on the
    held-out annotated clips: the median index/middle fingertip ratio is >= 1.5 for ``G`` and
    <= 1.2 for ``B`` (the synthetic ground truth: 2.0 and 1.0)."""
    from gesturegen.evaluation.steering import shape_contrast

    corpus, _, _ = tiny_run
    pipe = GesturePipeline.from_checkpoint(finger_run)
    saga = corpus / "saga"
    clips = [read_clip(saga / c) for c, s in sorted(read_splits(saga).items()) if s == "test"]
    for hand in ("right", "left"):
        ratios = [shape_contrast(pipe, clip, hand) for clip in clips]
        g = float(np.median([r["G"] for r in ratios]))
        b = float(np.median([r["B"] for r in ratios]))
        assert g >= 1.5 and b <= 1.2, (hand, ratios)
