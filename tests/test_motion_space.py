"""The motion space (positions <-> normalised directions) and the chunk geometry."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gesturegen.config import DataConfig
from gesturegen.data.motion_space import MotionSpace
from gesturegen.data.normalization import Normalizer, clip_directions
from gesturegen.data.windows import (
    ChunkPlan,
    WindowLayout,
    sample_offsets,
    window_audio_samples,
    window_starts,
)
from gesturegen.skeleton import UPPER_BODY, template_pose


def _space(seed: int = 0) -> MotionSpace:
    rng = np.random.default_rng(seed)
    j = UPPER_BODY.n_joints
    return MotionSpace(Normalizer(0.05 * rng.standard_normal((j, 3)), np.full((j, 3), 0.2)))


def _poses(t: int = 6, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = 0.02 * rng.standard_normal((t, UPPER_BODY.n_joints, 3))
    return (template_pose()[None] + noise + 0.3).astype(np.float32)


def test_encode_is_what_prepare_stores_and_decode_inverts_it():
    space, pos = _space(), _poses()
    z = space.encode(pos)
    np.testing.assert_allclose(z, space.normalizer.normalize(clip_directions(pos)), atol=1e-6)
    back = space.decode(z)
    np.testing.assert_allclose(back, space.canonical(pos), atol=1e-5)
    np.testing.assert_allclose(space.encode(pos + 2.0), z, atol=1e-5)  # translation invariant
    batched = space.encode(np.stack([pos, pos[::-1]]))  # (..., T, J, 3)
    np.testing.assert_allclose(batched[0], z, atol=1e-6)
    with pytest.raises(ValueError, match="53, 3"):
        space.encode(pos[:, :10])


def test_torch_twins_match_numpy():
    space, pos = _space(), _poses()
    z = space.encode(pos) + 0.1  # off the template bone lengths
    zt = torch.from_numpy(z)
    np.testing.assert_allclose(space.denormalize(zt).numpy(), space.denormalize(z), atol=1e-6)
    np.testing.assert_allclose(space.normalize(space.denormalize(zt)).numpy(), z, atol=1e-5)
    for rebone in (True, False):
        want = space.decode(z, rebone=rebone)
        np.testing.assert_allclose(space.decode_torch(zt, rebone).numpy(), want, atol=1e-5)
        module = space.as_module()
        np.testing.assert_allclose(module.decode(zt, rebone).numpy(), want, atol=1e-5)
    np.testing.assert_allclose(module(zt).numpy(), space.denormalize(z), atol=1e-6)
    assert {n for n, _ in module.named_buffers()} == {"mean", "std"}


def test_load_reads_a_normaliser_file(tmp_path):
    space = _space()
    space.normalizer.save(tmp_path / "normalizer.npz")
    loaded = MotionSpace.load(tmp_path / "normalizer.npz")
    np.testing.assert_array_equal(loaded.mean, space.mean)
    np.testing.assert_array_equal(loaded.std, space.std)


def test_layout_matches_the_config_geometry():
    cfg = DataConfig()
    lay = WindowLayout.from_config(cfg)
    assert lay.window_frames == cfg.window_frames and lay.audio_fps == cfg.audio_fps
    assert window_audio_samples(lay) == window_audio_samples(cfg) == lay.audio_samples
    starts = np.array([0, 8, 16])
    np.testing.assert_array_equal(sample_offsets(starts, lay), sample_offsets(starts, cfg))
    np.testing.assert_array_equal(lay.window_starts(100), window_starts(100, 34, 8))
    assert lay.frames_for_duration(2.0) == 30 and lay.frames_for_duration(0.0) == 1


@pytest.mark.parametrize("n_out", [1, 4, 5, 34, 35, 64, 65, 100])
def test_chunk_plan_covers_the_output(n_out):
    lay = WindowLayout.from_config(DataConfig())  # M = 4, N = 30
    plan = ChunkPlan.for_frames(n_out, lay)
    m, n = lay.seed_frames, lay.gen_frames
    np.testing.assert_array_equal(plan.starts, np.arange(plan.n_chunks) * n)
    assert plan.total == (plan.n_chunks - 1) * n + m + n >= n_out
    assert plan.pad == plan.total - n_out
    assert plan.n_chunks == 1 or plan.starts[-1] + m < n_out  # no chunk only re-seeds
    table = np.arange(2 * n_out, dtype=np.float32).reshape(2, n_out)
    ext = plan.extend(table)
    assert ext.shape == (2, plan.total)
    np.testing.assert_array_equal(ext[:, :n_out], table)
    assert (ext[:, n_out:] == table[:, -1:]).all()
