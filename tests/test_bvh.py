"""BVH export by inverse kinematics and the generic BVH reader."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import fixture_path
from gesturegen.errors import UserError
from gesturegen.io.bvh import read_bvh, write_bvh
from gesturegen.skeleton import (
    UPPER_BODY as S,
)
from gesturegen.skeleton import (
    directions_to_positions,
    positions_to_directions,
    template_pose,
)

ARM = float(sum(S.bone_lengths[S.index(n)] for n in ("left_elbow", "left_wrist")))  # 0.175
FPS = 15.0


def _subtree(j: int) -> list[int]:
    out = []
    for k in range(S.n_joints):
        a = k
        while a >= 0 and a != j:
            a = S.parents[a]
        if a == j:
            out.append(k)
    return out


def _smooth_rotations(rng, n_frames: int, scale: float) -> np.ndarray:
    """(T, 3, 3) rotations varying smoothly over time (sum of three sinusoids per axis)."""
    t = np.linspace(0, 1, n_frames)[:, None, None]
    amp = rng.normal(size=(1, 3, 3)) * scale
    phase = rng.uniform(size=(1, 3, 1))
    rotvec = (np.sin(2 * np.pi * (t * np.arange(1, 4)[None, :, None] + phase)) * amp).sum(1)
    return Rotation.from_rotvec(rotvec).as_matrix()


def generated_like(n_frames=40, seed=0, rigid=False) -> np.ndarray:
    """Template pose with smooth random rotations of arms and fingers, re-boned.

    ``rigid``: the neck's and wrists' children keep their relative layout (no shrug, palm
    rotates as a whole), the case a rotation-only BVH can match exactly.
    """
    rng = np.random.default_rng(seed)
    d = np.repeat(positions_to_directions(template_pose().astype(np.float64))[None], n_frames, 0)

    def rotate(joint: int, scale: float, include_self: bool = True) -> None:
        rot = _smooth_rotations(rng, n_frames, scale)
        for k in _subtree(joint):
            if include_self or k != joint:
                d[:, k] = np.einsum("tij,tj->ti", rot, d[:, k])

    rotate(S.index("spine"), 0.15)
    for side in ("left", "right"):
        rotate(S.index(f"{side}_shoulder"), 0.6, include_self=not rigid)  # shrug when not rigid
        rotate(S.index(f"{side}_elbow"), 0.8)
        if rigid:  # the whole hand turns about the wrist
            rot = _smooth_rotations(rng, n_frames, 0.6)
            for k in range(S.parts[f"{side}_hand"].start, S.parts[f"{side}_hand"].stop):
                d[:, k] = np.einsum("tij,tj->ti", rot, d[:, k])
        else:
            rotate(S.index(f"{side}_wrist"), 0.6)
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            for k in range(1 if not rigid else 2, 5):
                rotate(S.index(f"{side}_{finger}_{k}"), 0.4)
    if not rigid:
        rotate(S.index("nose"), 0.4)  # head turns independently of the shoulders
    return directions_to_positions(d, rebone=True).astype(np.float32)


def _error(path, positions) -> float:
    got, fps, names, parents = read_bvh(path)
    assert fps == pytest.approx(FPS, rel=1e-6)
    assert sorted(names) == sorted(S.names)
    idx = [names.index(n) for n in S.names]
    assert [names[parents[i]] if parents[i] >= 0 else None for i in idx] == [
        S.names[p] if p >= 0 else None for p in S.parents
    ]
    return float(np.linalg.norm(got[:, idx] - positions, axis=-1).max())


def test_round_trip_exact_on_free_motion(tmp_path):
    pos = generated_like()
    path = write_bvh(tmp_path / "m.bvh", pos, FPS)
    assert _error(path, pos) < 1e-3 * ARM
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left


def test_round_trip_rotation_only_on_rigid_motion(tmp_path):
    pos = generated_like(seed=1, rigid=True)
    path = write_bvh(tmp_path / "r.bvh", pos, FPS, exact=False)
    assert _error(path, pos) < 0.01 * ARM
    text = path.read_text()
    assert text.count("CHANNELS 6") == 1 and text.count("CHANNELS 3") == S.n_joints - 1
    free = generated_like(seed=1)  # shrugs and head turns cannot be matched by rotations alone
    write_bvh(tmp_path / "f.bvh", free, FPS, exact=False)
    assert _error(tmp_path / "f.bvh", free) > _error(write_bvh(tmp_path / "g.bvh", free, FPS), free)


def test_rest_pose_has_zero_rotations(tmp_path):
    rest = np.repeat(template_pose()[None], 3, 0)
    text = write_bvh(tmp_path / "rest.bvh", rest, FPS, exact=False).read_text()
    motion = text.split("Frame Time:")[1].splitlines()[1:]
    values = np.array([[float(v) for v in line.split()] for line in motion])
    assert values.shape == (3, 3 + 3 * S.n_joints)
    assert np.abs(values[:, 3:]).max() < 1e-3  # degrees
    assert "End Site" in text and text.count("End Site") == 11  # head top + 10 finger tips


def test_bvhio_reads_ours(tmp_path):
    bvhio = pytest.importorskip("bvhio")
    pos = generated_like(n_frames=20, seed=2)
    path = write_bvh(tmp_path / "m.bvh", pos, FPS)
    container = bvhio.readAsBvh(str(path))
    assert container.FrameCount == 20
    assert container.FrameTime == pytest.approx(1 / FPS, rel=1e-6)
    hierarchy = bvhio.readAsHierarchy(str(path))
    hierarchy.loadPose(7)
    world = {j.Name: np.array(list(j.PositionWorld)) for j, _, _ in hierarchy.layout()}
    assert len(world) == S.n_joints
    err = max(np.linalg.norm(world[n] - pos[7, k]) for k, n in enumerate(S.names))
    assert err < 1e-3 * ARM  # an independent parser sees the same positions


def test_cmu_fixture_matches_bvhio():
    path = fixture_path("bvh", "cmu_01_01.bvh")
    pos, fps, names, parents = read_bvh(path)
    assert pos.shape == (2752, 31, 3)
    assert fps == pytest.approx(120.0, rel=1e-4)
    assert names[0] == "Hips" and parents[0] == -1 and (parents[1:] >= 0).all()
    bvhio = pytest.importorskip("bvhio")
    hierarchy = bvhio.readAsHierarchy(str(path))
    for frame in (0, 1000):
        hierarchy.loadPose(frame)
        world = {j.Name: np.array(list(j.PositionWorld)) for j, _, _ in hierarchy.layout()}
        err = max(np.linalg.norm(world[n] - pos[frame, k]) for k, n in enumerate(names))
        assert err < 1e-3


@pytest.mark.parametrize("name", ["bandai_bye_normal_001.bvh", "bandai_guide_normal_001.bvh"])
def test_bandai_fixture_position_channels_on_every_joint(name):
    path = fixture_path("bvh", name)
    pos, fps, names, _ = read_bvh(path)
    assert pos.shape[1] == 22 and fps == pytest.approx(30.0, rel=1e-4)
    bvhio = pytest.importorskip("bvhio")
    hierarchy = bvhio.readAsHierarchy(str(path))
    hierarchy.loadPose(pos.shape[0] // 2)
    world = {j.Name: np.array(list(j.PositionWorld)) for j, _, _ in hierarchy.layout()}
    err = max(np.linalg.norm(world[n] - pos[pos.shape[0] // 2, k]) for k, n in enumerate(names))
    assert err < 1e-2  # centimetres


SMALL = """HIERARCHY
ROOT a
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT b
  {
    OFFSET 1 0 0
    CHANNELS 1 Zrotation
    End Site
    {
      OFFSET 1 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0 0
1 2 3 90 0 0 0
"""


def test_small_file_forward_kinematics_and_errors(tmp_path):
    p = tmp_path / "s.bvh"
    p.write_text(SMALL)
    pos, fps, names, parents = read_bvh(p)
    assert fps == 2.0 and names == ["a", "b"] and parents.tolist() == [-1, 0]
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [1, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(pos[1], [[1, 2, 3], [1, 3, 3]], atol=1e-9)  # 90 deg about z
    (tmp_path / "short.bvh").write_text(SMALL.rsplit("\n", 2)[0] + "\n")
    with pytest.raises(UserError, match="short.bvh: motion data has 7 values, expected 2 frames"):
        read_bvh(tmp_path / "short.bvh")
    (tmp_path / "bad.bvh").write_text(SMALL.replace("CHANNELS 1 Zrotation", "CHANNELS 1 Wrot"))
    with pytest.raises(UserError, match=r"bad.bvh:9: unknown channel 'Wrot'"):
        read_bvh(tmp_path / "bad.bvh")
    with pytest.raises(UserError, match="file not found"):
        read_bvh(tmp_path / "none.bvh")


def test_write_rejects_wrong_shapes(tmp_path):
    with pytest.raises(ValueError, match="positions must be"):
        write_bvh(tmp_path / "x.bvh", np.zeros((4, 10, 3)), FPS)
    assert not (tmp_path / "x.bvh").exists()


def test_a_finger_curled_near_a_half_turn_keeps_steady_rotations():
    """A single-child bone swings from its rest direction as the parent carries it: a finger
    curled almost a half turn from the rest pose (two joints bent by 89.99 degrees each) gets
    an unbent distal joint, the same in every frame, however the positions are rounded."""
    from gesturegen.io.bvh import local_rotations, world_rotations
    from gesturegen.skeleton import UPPER_BODY, template_pose

    rest = template_pose(UPPER_BODY).astype(np.float64)
    chain = [UPPER_BODY.names.index(f"right_index_{k}") for k in (1, 2, 3, 4)]
    bone = rest[chain[1]] - rest[chain[0]]
    axis = np.cross(bone, [0.0, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    bend = Rotation.from_rotvec(np.deg2rad(89.99) * axis).as_matrix()
    pose = rest.copy()
    for joint in chain[:2]:  # bend at index_1 and at index_2: the last bone nearly reversed
        below = chain[chain.index(joint) + 1 :]
        pose[below] = (pose[below] - pose[joint]) @ bend.T + pose[joint]
    last = pose[chain[3]] - pose[chain[2]]
    rest_last = rest[chain[3]] - rest[chain[2]]
    cos = last @ rest_last / np.linalg.norm(last) / np.linalg.norm(rest_last)
    assert cos < -0.999  # the distal bone points back along its rest direction
    rng = np.random.default_rng(0)
    frames = pose[None] + 1e-7 * rng.standard_normal((20, *pose.shape))
    local = local_rotations(world_rotations(frames))
    angle = np.linalg.norm(Rotation.from_matrix(local[:, chain[2]]).as_rotvec(), axis=-1)
    assert angle.max() < 1e-3  # index_3 is not bent
    for joint in chain[:2]:
        bent = Rotation.from_matrix(local[:, joint]).as_rotvec()
        assert np.allclose(np.linalg.norm(bent, axis=-1), np.deg2rad(89.99), atol=1e-3)
        assert np.abs(bent - bent[0]).max() < 2e-3  # the same rotation in every frame (no flip)
