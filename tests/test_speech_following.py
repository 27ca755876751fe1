"""The real-speech figures on motions whose answers are known in closed form."""

from __future__ import annotations

import numpy as np

from gesturegen.metrics.speech_following import speaking_mask, speech_following
from gesturegen.records import WordTiming
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, UPPER_BODY

FPS = 10.0


def _motion(n: int, right_step: np.ndarray, left_step: np.ndarray) -> np.ndarray:
    """Wrists moving along x by the given per-frame steps ``(n - 1,)``; other joints still."""
    p = np.zeros((n, UPPER_BODY.n_joints, 3))
    p[1:, RIGHT_WRIST, 0] = np.cumsum(right_step)
    p[1:, LEFT_WRIST, 0] = np.cumsum(left_step)
    return p


def test_masks_mark_words_and_pauses_half_a_second_away():
    words = [WordTiming(1.0, 2.0, "a")]
    speaking, pause = speaking_mask(words, 40, FPS)
    assert np.flatnonzero(speaking).tolist() == list(range(10, 20))
    # pause: at least 0.5 s from [1, 2]: t <= 0.5 or t >= 2.5
    assert np.flatnonzero(pause).tolist() == [0, 1, 2, 3, 4, 5, *range(25, 40)]
    assert not (speaking & pause).any()


def test_ratio_arm_balance_and_speed_in_closed_form():
    n = 40
    words = [WordTiming(1.0, 2.0, "a")]
    speaking, pause = speaking_mask(words, n, FPS)
    step = np.where(speaking[1:], 0.03, 0.01)  # 3x faster while speaking
    fig = speech_following(_motion(n, step, 0.5 * step), words, FPS)
    assert np.isclose(fig["speaking_over_pause"], 3.0)
    assert np.isclose(fig["slower_over_faster_arm"], 0.5)
    assert np.isclose(fig["right_speed"], 2 * fig["left_speed"])
    assert np.isclose(fig["mean_wrist_speed"], 0.75 * fig["right_speed"])


def test_frozen_arm_and_no_pauses():
    n = 20
    step = np.full(n - 1, 0.02)
    fig = speech_following(_motion(n, step, np.zeros(n - 1)), [WordTiming(0.0, 2.0, "a")], FPS)
    assert fig["slower_over_faster_arm"] == 0.0
    assert np.isnan(fig["speaking_over_pause"])  # no frame is 0.5 s from the word
