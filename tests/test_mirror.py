"""Left-right mirror of motion and labels (the recogniser's and generator's augmentation)."""

from types import SimpleNamespace

import numpy as np
import torch

from gesturegen.config import load_config, packaged_config_path
from gesturegen.data.batch import GestureBatch
from gesturegen.labels import load_schema
from gesturegen.modules.motion_space import MotionMirror, MotionSpaceModule
from gesturegen.skeleton import (
    LEFT_WRIST,
    RIGHT_WRIST,
    UPPER_BODY,
    directions_to_positions,
    mirror_directions,
    positions_to_directions,
    template_pose,
)
from gesturegen.training.generator_stage import GeneratorStage, MirrorRule
from helpers_batch import random_batch


def test_mirror_reflects_positions_and_is_an_involution():
    rng = np.random.default_rng(0)
    pose = template_pose() + rng.normal(0, 0.01, (53, 3))
    pose[RIGHT_WRIST, 1] += 0.2  # raise the right wrist
    dirs = positions_to_directions(pose[None])[0]
    mirrored = mirror_directions(dirs, UPPER_BODY)
    back = mirror_directions(mirrored, UPPER_BODY)
    lengths = UPPER_BODY.bone_lengths
    # bone lengths are exchanged by the twin rescaling; template-length vectors stay templates
    tmpl = positions_to_directions(template_pose()[None])[0]
    t2 = mirror_directions(tmpl, UPPER_BODY)
    assert np.allclose(np.linalg.norm(t2[1:], axis=-1), lengths[1:], atol=1e-6)
    # the mirror image of the template is the template (it is symmetric up to the thumbs)
    pos = directions_to_positions(t2[None])[0]
    assert np.allclose(pos[LEFT_WRIST], template_pose()[LEFT_WRIST], atol=1e-6)
    # the raised right wrist becomes a raised left wrist, x negated
    mp = directions_to_positions(mirrored[None])[0]
    p = directions_to_positions(dirs[None])[0]
    assert np.isclose(mp[LEFT_WRIST, 1], p[RIGHT_WRIST, 1], atol=1e-6)
    assert np.isclose(mp[LEFT_WRIST, 0], -p[RIGHT_WRIST, 0], atol=1e-6)
    assert np.allclose(back, dirs, atol=1e-6)


def test_motion_mirror_module_matches_numpy_and_swaps_label_rows():
    schema = load_schema()
    rng = np.random.default_rng(1)
    mean = rng.normal(0, 0.01, (53, 3)).astype(np.float32)
    std = rng.uniform(0.5, 2.0, (53, 3)).astype(np.float32)
    mirror = MotionMirror(MotionSpaceModule(mean, std, UPPER_BODY), schema.mirror_order)
    motion = torch.randn(2, 5, 53, 3)
    labels = torch.arange(2 * schema.n_groups * 5, dtype=torch.float32).reshape(2, -1, 5)
    m, lab = mirror(motion, labels)
    raw = motion.numpy() * std + mean
    expect = (mirror_directions(raw, UPPER_BODY) - mean) / std
    assert np.allclose(m.numpy(), expect, atol=1e-5)
    left, right = schema.group("hand_shape_left").index, schema.group("hand_shape_right").index
    assert torch.equal(lab[:, left], labels[:, right]) and torch.equal(
        lab[:, right], labels[:, left]
    )
    spoken = schema.group("spoken_entity").index
    assert torch.equal(lab[:, spoken], labels[:, spoken])
    m2, lab2 = mirror(m, lab)
    assert torch.allclose(m2, motion, atol=1e-4) and torch.equal(lab2, labels)


def _random_mirror(seed: int) -> MotionMirror:
    """A motion mirror around a random normaliser."""
    rng = np.random.default_rng(seed)
    mean = rng.normal(0, 0.01, (53, 3)).astype(np.float32)
    std = rng.uniform(0.5, 2.0, (53, 3)).astype(np.float32)
    return MotionMirror(MotionSpaceModule(mean, std, UPPER_BODY), load_schema().mirror_order)


def _batch(speakers: list[int], annotated: list[bool] | None = None, t: int = 5) -> GestureBatch:
    """A random batch; the samples of unannotated clips have every label at -1."""
    return random_batch(speakers, annotated, t)


def _stage(mirror: MotionMirror, overrides: list[str]) -> SimpleNamespace:
    """The attributes ``GeneratorStage.mirrored`` reads, from the tiny config and overrides."""
    train = load_config(packaged_config_path("tiny"), overrides).train
    return SimpleNamespace(mirror_rule=MirrorRule.from_config(train), mirror=mirror)


def test_generator_stage_mirrors_a_share_of_samples_as_the_unknown_speaker():
    """``train.mirror_prob``: 0 leaves the batch alone; 1 mirrors every sample, swaps its hand
    label rows and gives it the unknown speaker id 0 (audio and words stay)."""
    mirror = _random_mirror(2)
    batch = _batch([1, 2, 3, 1], t=6)
    off = GeneratorStage.mirrored(_stage(mirror, ["train.mirror_prob=0"]), batch)
    assert off is batch
    on = GeneratorStage.mirrored(_stage(mirror, ["train.mirror_prob=1"]), batch)
    m, lab = mirror(batch.motion, batch.labels)
    assert torch.allclose(on.motion, m) and torch.equal(on.labels, lab)
    assert torch.equal(on.speaker, torch.zeros(4, dtype=torch.long))
    assert torch.equal(on.audio, batch.audio) and torch.equal(on.words, batch.words)
    torch.manual_seed(0)
    half = GeneratorStage.mirrored(_stage(mirror, ["train.mirror_prob=0.5"]), batch)
    picked = half.speaker == 0
    assert 0 < int(picked.sum()) < 4  # seed 0 picks some, not all, of the four
    assert torch.equal(half.motion[~picked], batch.motion[~picked])
    assert torch.allclose(half.motion[picked], m[picked])


def test_unannotated_samples_take_their_own_mirror_share():
    """``train.mirror_unlabelled_prob``: with the annotated share 0 and the unannotated share 1,
    exactly the samples of unannotated clips are mirrored; unset, it follows
    ``train.mirror_prob``."""
    mirror = _random_mirror(3)
    annotated = [True, False, True, False, False, True]
    batch = _batch([1, 2, 3, 1, 2, 3], annotated)
    mask = torch.tensor(annotated)
    for overrides, expected in (
        (["train.mirror_prob=0", "train.mirror_unlabelled_prob=1"], ~mask),
        (["train.mirror_prob=1", "train.mirror_unlabelled_prob=0"], mask),
        (["train.mirror_prob=1"], torch.ones(6, dtype=torch.bool)),
    ):
        out = GeneratorStage.mirrored(_stage(mirror, overrides), batch)
        assert torch.equal(out.speaker == 0, expected), overrides
        assert torch.equal(out.motion[~expected], batch.motion[~expected])


def test_mirrored_samples_keep_their_speaker_when_asked():
    """``train.mirror_speaker: keep``: every sample mirrored, no speaker id changed."""
    mirror = _random_mirror(4)
    batch = _batch([1, 2, 3])
    for value, speakers in (("keep", [1, 2, 3]), ("unknown", [0, 0, 0])):
        stage = _stage(mirror, ["train.mirror_prob=1", f"train.mirror_speaker={value}"])
        out = GeneratorStage.mirrored(stage, batch)
        assert out.speaker.tolist() == speakers, value
        assert torch.allclose(out.motion, mirror(batch.motion, batch.labels)[0])
