import numpy as np
import pytest

from gesturegen import skeleton as sk


def test_tree_is_single_and_consistent():
    s = sk.UPPER_BODY
    assert s.n_joints == 53
    assert len(s.parents) == 53 and s.parents[0] == -1
    assert (s.parents[1:] < np.arange(1, 53)).all()  # parents precede children
    # ring and pinky bases hang from the hand wrist, thumb/index/middle from the body wrist
    for side, wrist in (("left", 7), ("right", 10)):
        hw = s.index(f"{side}_hand_wrist")
        assert s.parents[hw] == wrist
        assert s.parents[s.index(f"{side}_thumb_1")] == wrist
        assert s.parents[s.index(f"{side}_ring_1")] == hw
        assert s.parents[s.index(f"{side}_pinky_1")] == hw
    assert s.parts["left_hand"] == slice(11, 32) and s.parts["right_hand"] == slice(32, 53)


def test_round_trip_exact_for_template_lengths():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(7, 53, 3))
    pos = sk.directions_to_positions(d, rebone=True)  # any pose with template lengths
    np.testing.assert_allclose(
        sk.bone_lengths(pos), np.broadcast_to(sk.UPPER_BODY.bone_lengths, (7, 53)), rtol=1e-6
    )
    back = sk.directions_to_positions(sk.positions_to_directions(pos), rebone=True)
    np.testing.assert_allclose(back, pos, atol=1e-12)
    plain = sk.directions_to_positions(sk.positions_to_directions(pos))
    np.testing.assert_allclose(plain, pos, atol=1e-12)


def test_rebone_keeps_directions():
    rng = np.random.default_rng(1)
    pos = rng.normal(size=(53, 3))
    rb = sk.rebone(pos)
    d0, d1 = sk.positions_to_directions(pos), sk.positions_to_directions(rb)
    cos = (d0 * d1).sum(-1) / np.linalg.norm(d0, axis=-1) / np.linalg.norm(d1, axis=-1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_resample_linear_and_length():
    t = np.arange(0, 61) / 30.0  # 2 s at 30 fps
    x = np.stack([t, 2 * t], axis=1)
    y = sk.resample(x, 30, 15)
    assert y.shape == (31, 2)
    np.testing.assert_allclose(y[:, 0], np.arange(31) / 15.0, atol=1e-12)
    z = sk.resample(np.arange(0, 121) / 120.0, 120, 15)  # any fps to 15
    np.testing.assert_allclose(z, np.arange(16) / 15.0, atol=1e-12)
    up = sk.resample(np.arange(11) / 10.0, 10, 15)
    np.testing.assert_allclose(up, np.arange(16) / 15.0, atol=1e-12)


def test_smooth_constant_and_mean():
    x = np.ones((10, 3))
    np.testing.assert_allclose(sk.smooth(x, 5), x)
    y = np.array([0.0, 0, 3, 0, 0])
    np.testing.assert_allclose(sk.smooth(y, 3), [0, 1, 1, 1, 0])
    with pytest.raises(ValueError):
        sk.smooth(y, 4)


def test_template_pose_neck_at_origin_y_up():
    p = sk.template_pose()
    np.testing.assert_allclose(p[sk.NECK], 0, atol=1e-7)
    assert p[sk.UPPER_BODY.index("head_top"), 1] > 0 > p[0, 1]
    np.testing.assert_allclose(sk.bone_lengths(p)[1:], sk.UPPER_BODY.bone_lengths[1:], rtol=1e-5)
