"""Words -> frames (review L17): a word shorter than a frame still owns a frame."""

from __future__ import annotations

import numpy as np

from conftest import fixture_path
from gesturegen.data.features.pretrained import words_to_frame_index as pretrained_index
from gesturegen.data.features.text import Vocabulary, words_to_frame_index, words_to_frames
from gesturegen.io.word_timings import read_textgrid
from gesturegen.records import WordTiming

VOCAB = Vocabulary(("<pad>", "<unk>", "a", "big", "house", "i"))


def test_short_word_owns_its_nearest_free_frame():
    # fps 10: frames at 0.0, 0.1, ...; "a" (30 ms) holds no frame time
    words = [
        WordTiming(0.0, 0.2, "big"),
        WordTiming(0.23, 0.26, "a"),
        WordTiming(0.3, 0.6, "house"),
    ]
    index = words_to_frame_index(words, 8, 10.0)
    np.testing.assert_array_equal(index, [0, 0, 1, 2, 2, 2, -1, -1])  # "a": frame 0.2 (free)
    np.testing.assert_array_equal(words_to_frames(words, 8, 10.0, VOCAB), [3, 3, 2, 4, 4, 4, 0, 0])


def test_short_word_takes_a_frame_from_a_longer_neighbour_but_never_the_last_one():
    # "a" sits at 0.27-0.29 between "big" (owns 0.1, 0.2) and "i" (owns only 0.3)
    words = [WordTiming(0.1, 0.27, "big"), WordTiming(0.27, 0.29, "a"), WordTiming(0.29, 0.31, "i")]
    index = words_to_frame_index(words, 5, 10.0)
    assert set(index[index >= 0]) == {0, 1, 2}  # every word keeps a frame
    np.testing.assert_array_equal(index, [-1, 0, 1, 2, -1])
    # a word outside the clip owns nothing
    assert (words_to_frame_index([WordTiming(9.0, 9.01, "a")], 5, 10.0) == -1).all()


def test_every_word_of_real_speech_owns_a_frame():
    real = read_textgrid(fixture_path("speech", "2_scott_0_2_2.TextGrid"))
    fps = 15.0
    assert sum(w.end - w.start < 1 / fps for w in real) >= 3  # words shorter than a frame
    frameless = 0
    for shift in (0.0, 0.5 / fps):  # as aligned, and half a frame later
        words = [WordTiming(w.start + shift, w.end + shift, w.word) for w in real]
        n = int(words[-1].end * fps) + 2
        times = np.arange(n) / fps
        index = words_to_frame_index(words, n, fps)
        np.testing.assert_array_equal(pretrained_index(words, n, fps), index)  # one rule
        assert set(index[index >= 0].tolist()) == set(range(len(words)))
        frameless += sum(not ((times >= w.start) & (times < w.end)).any() for w in words)
        for i, w in enumerate(words):  # a long word keeps the frames inside it
            inside = np.flatnonzero((times >= w.start) & (times < w.end))
            if len(inside) >= 3:
                assert (index[inside[1:-1]] == i).all()
    assert frameless >= 1  # a word holding no frame time, which owned no frame before L17
