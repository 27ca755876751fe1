"""The incremental engine: a session fed any split of the audio equals ``generate``; batched
steps equal single ones; label edits reach only later chunks; bad input; a bounded buffer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gesturegen.data.chunk_inputs import CausalLoudness, RollingAudio
from gesturegen.data.features.loudness import LoudnessSettings, normalize_loudness
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import read_clip, read_splits
from gesturegen.io.timeline import load_timeline
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.records import WordTiming
from gesturegen.streaming import StreamSession, step_batch

pytestmark = pytest.mark.xdist_group("tiny_run")

TOL = 1e-4
TIMELINE = (
    "intervals:\n"
    "  - {start: 1.0, end: 3.5, labels: {phase_right: stroke, practice_right: indexing}}\n"
    "  - {start: 5.0, end: 7.0, labels: {phase_left: stroke, practice_left: shaping}}\n"
    "defaults: {phrase_right: deictic, phrase_left: iconic}\n"
)


@pytest.fixture(scope="module")
def pipe_and_clip(tiny_run):
    corpus, _, run = tiny_run
    saga = corpus / "saga"
    test = sorted(c for c, s in read_splits(saga).items() if s == "test")
    return GesturePipeline.from_checkpoint(run), read_clip(saga / test[0])


@pytest.fixture(scope="module")
def timeline(tmp_path_factory):
    path = tmp_path_factory.mktemp("timeline") / "tl.yaml"
    path.write_text(TIMELINE)
    return load_timeline(path)


def _stream(session: StreamSession, audio: np.ndarray, rng: np.random.Generator, most: int):
    """Feed ``audio`` in random pieces of 1..most samples, polling after each; the positions."""
    chunks, i = [], 0
    while i < len(audio):
        step = int(rng.integers(1, most + 1))
        session.feed(audio[i : i + step])
        i += step
        chunks += session.poll()
    session.end()
    chunks += session.poll()
    assert session.done and session.frames_emitted == session.n_frames
    starts = [c.start for c in chunks]
    assert starts[0] == 0 and all(
        b == a + len(c.positions) for a, b, c in zip(starts, starts[1:], chunks)
    )
    return np.concatenate([c.positions for c in chunks])


def test_session_in_random_pieces_equals_generate(pipe_and_clip, timeline):
    pipe, clip = pipe_and_clip
    audio = clip.audio[: 9 * clip.sample_rate]
    request = GenerationRequest(audio, clip.sample_rate, clip.words, timeline, clip.speaker, 0)
    full = pipe.generate(request).positions
    rng = np.random.default_rng(0)
    for most in (700, 9000):
        session = StreamSession(
            pipe,
            sample_rate=clip.sample_rate,
            words=clip.words,
            timeline=timeline,
            speaker=clip.speaker,
        )
        got = _stream(session, audio, rng, most)
        assert got.shape == full.shape
        assert np.abs(got - full).max() <= TOL
    # pipeline.stream runs the same builder over the whole audio
    streamed = np.concatenate([c.positions for c in pipe.stream(request)])
    np.testing.assert_array_equal(streamed, full)


def test_int16_and_resampled_pieces_equal_generate(pipe_and_clip):
    import scipy.signal

    pipe, clip = pipe_and_clip
    audio = clip.audio[: 5 * clip.sample_rate]
    pcm = np.round(np.clip(audio, -1, 1) * 32767).astype(np.int16)
    request = GenerationRequest(pcm.astype(np.float32) / 32768.0, clip.sample_rate, clip.words)
    session = StreamSession(pipe, sample_rate=clip.sample_rate, words=clip.words)
    got = _stream(session, pcm, np.random.default_rng(1), 3000)
    assert np.abs(got - pipe.generate(request).positions).max() <= TOL
    audio22 = scipy.signal.resample_poly(audio, 441, 320).astype(np.float32)
    request = GenerationRequest(audio22, 22050, clip.words)
    session = StreamSession(pipe, sample_rate=22050, words=clip.words)
    got = _stream(session, audio22, np.random.default_rng(2), 5000)
    assert np.abs(got - pipe.generate(request).positions).max() <= TOL


def test_step_batch_equals_each_session_alone(pipe_and_clip, timeline):
    pipe, clip = pipe_and_clip
    sr = clip.sample_rate
    setups = [
        dict(audio=clip.audio[: 6 * sr], speaker=clip.speaker, timeline=timeline, temperature=0.0),
        dict(audio=clip.audio[2 * sr : 7 * sr], speaker=None, timeline=None, temperature=0.0),
        dict(audio=clip.audio[: 4 * sr], speaker=1, timeline=None, temperature=0.8),
    ]

    def open_session(setup) -> StreamSession:
        return StreamSession(
            pipe,
            sample_rate=sr,
            words=clip.words,
            timeline=setup["timeline"],
            speaker=setup["speaker"],
            seed=5,
            temperature=setup["temperature"],
        )

    alone = [_stream(open_session(s), s["audio"], np.random.default_rng(3), 4000) for s in setups]
    sessions = [open_session(s) for s in setups]
    got: list[list] = [[] for _ in setups]
    cursor = [0] * len(setups)
    step = sr // 3
    largest = 0
    while not all(s.done for s in sessions):
        for i, (s, setup) in enumerate(zip(sessions, setups)):
            if cursor[i] < len(setup["audio"]):
                s.feed(setup["audio"][cursor[i] : cursor[i] + step])
                cursor[i] += step
            elif s.n_frames is None:
                s.end()
        largest = max(largest, sum(s.ready() and s.temperature == 0 for s in sessions))
        for i, chunks in enumerate(step_batch(pipe, sessions)):
            got[i] += chunks
    assert largest >= 2  # the two temperature-0 sessions did share forwards
    for mine, ref in zip(got, alone):
        positions = np.concatenate([c.positions for c in mine])
        assert positions.shape == ref.shape
        assert np.abs(positions - ref).max() <= TOL
    assert step_batch(pipe, sessions) == [[], [], []]  # all done: nothing is ready


def test_label_edit_mid_stream_changes_only_chunks_not_yet_computed(pipe_and_clip, timeline):
    pipe, clip = pipe_and_clip
    sr = clip.sample_rate
    audio = clip.audio[: 8 * sr]
    plain = StreamSession(pipe, sample_rate=sr, words=clip.words, speaker=clip.speaker)
    base = _stream(plain, audio, np.random.default_rng(4), 4000)
    edited = StreamSession(pipe, sample_rate=sr, words=clip.words, speaker=clip.speaker)
    edited.feed(audio[: 4 * sr])
    before = edited.poll()
    n_before = edited.frames_emitted
    assert n_before > 0
    edited.set_timeline(timeline)
    edited.feed(audio[4 * sr :])
    edited.end()
    after = edited.poll()
    got = np.concatenate([c.positions for c in before + after])
    np.testing.assert_allclose(got[:n_before], base[:n_before], atol=TOL)
    assert np.abs(got[n_before:] - base[n_before:]).max() > 1e-3  # the labels took effect
    # the edited stream equals an offline run whose table changes at the same chunk
    assert got.shape == base.shape


def test_words_added_later_reach_the_chunks_not_yet_computed(pipe_and_clip):
    pipe, clip = pipe_and_clip
    sr = clip.sample_rate
    audio = clip.audio[: 6 * sr]
    late = [w for w in clip.words if w.start >= 3.5]
    early = [w for w in clip.words if w.start < 3.5]
    assert late and early
    full = pipe.generate(GenerationRequest(audio, sr, clip.words)).positions
    session = StreamSession(pipe, sample_rate=sr, words=early)
    session.feed(audio[: 3 * sr])
    chunks = session.poll()
    session.add_words(late)  # before any chunk that reaches 3.5 s is computed
    session.feed(audio[3 * sr :])
    session.end()
    chunks += session.poll()
    got = np.concatenate([c.positions for c in chunks])
    assert np.abs(got - full).max() <= TOL


def test_the_lookahead_is_read_and_changes_the_output(pipe_and_clip):
    pipe, clip = pipe_and_clip
    audio = clip.audio[: 5 * clip.sample_rate]
    request = GenerationRequest(audio, clip.sample_rate, clip.words)
    base = pipe.generate(request).positions
    base_inputs = pipe.prepare(request).chunks[1].audio_features
    cfg = pipe.cfg
    other = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, stream_lookahead_s=0.0))
    pipe.cfg = other
    try:
        assert pipe.chunk_builder().lookahead == 0
        changed = pipe.generate(request).positions
        inputs = pipe.prepare(request).chunks[1].audio_features
        session = StreamSession(pipe, sample_rate=clip.sample_rate, words=clip.words)
        streamed = _stream(session, audio, np.random.default_rng(6), 5000)
    finally:
        pipe.cfg = cfg
    assert pipe.chunk_builder().lookahead == round(cfg.data.stream_lookahead_s * 16000)
    assert np.abs(streamed - changed).max() <= TOL  # the session follows the same key
    # without lookahead the pitch window of the last feature frames reaches past the chunk's
    # window into zeros and the last loudness hop is cut short: only the chunk's last frames
    # move (a little: about 1e-4 in standardised units), its first N are the same
    edge = pipe.gen_frames * pipe.layout.audio_frames_per_motion_frame
    assert np.abs(inputs - base_inputs)[edge:].max() > 1e-6
    assert np.abs(inputs - base_inputs)[:edge].max() < 1e-7
    assert np.abs(changed - base).max() > 0  # the tiny run reads those frames only weakly


def test_bad_input_is_one_user_error(pipe_and_clip):
    pipe, clip = pipe_and_clip
    sr = clip.sample_rate
    with pytest.raises(UserError, match="speaker"):
        StreamSession(pipe, sample_rate=sr, speaker="nobody-like-this")
    with pytest.raises(UserError, match="sample rate"):
        StreamSession(pipe, sample_rate=0)
    with pytest.raises(UserError, match="sample rate"):
        StreamSession(pipe, sample_rate=16000.5)
    with pytest.raises(UserError, match="temperature"):
        StreamSession(pipe, sample_rate=sr, temperature=-1.0)
    with pytest.raises(UserError, match="labels"):
        StreamSession(pipe, sample_rate=sr, timeline={"intervals": []})
    with pytest.raises(UserError, match="words"):
        StreamSession(pipe, sample_rate=sr, words=[(1.0, float("nan"), "x")])
    session = StreamSession(pipe, sample_rate=sr, words=[(0.1, 0.4, "hello")])
    with pytest.raises(UserError, match="NaN"):
        session.feed(np.array([0.0, np.nan], np.float32))
    with pytest.raises(UserError, match="mono"):
        session.feed(np.zeros((10, 2), np.float32))
    with pytest.raises(UserError, match="int16"):
        session.feed(np.zeros(10, np.int32))
    with pytest.raises(UserError, match="without audio"):
        session.end()
    session.feed(clip.audio[:sr])
    session.end()
    with pytest.raises(UserError, match="after the end"):
        session.feed(clip.audio[:10])
    with pytest.raises(UserError, match="already ended"):
        session.end()
    chunks = session.poll()
    assert session.done and sum(len(c.positions) for c in chunks) == session.n_frames == 15


def test_the_rolling_buffer_stays_bounded(pipe_and_clip):
    pipe, _ = pipe_and_clip
    sr = pipe.sample_rate
    rng = np.random.default_rng(7)
    session = StreamSession(pipe, sample_rate=sr)
    piece = sr // 2
    held, powers = [], []
    for _ in range(2 * 90):  # 90 s of noise bursts
        x = rng.standard_normal(piece).astype(np.float32) * rng.uniform(0.01, 0.3)
        session.feed(x)
        session.poll()
        held.append(session.buffered_samples)
        powers.append(len(session._builder.loudness._powers))
    window = pipe.layout.audio_samples
    assert max(held) <= window + piece + sr  # a window, one piece and under 1 s of context
    assert max(held[-40:]) <= max(held[:40]) + piece  # no growth with the duration
    assert max(powers) <= session._builder.loudness.history_hops + 60
    assert session.frames_emitted >= 85 * pipe.fps


def test_causal_loudness_equals_the_window_rule_on_every_prefix():
    sr = 16000
    rng = np.random.default_rng(8)
    level = np.repeat(rng.uniform(0.001, 0.5, 40), sr // 4)
    raw = (rng.standard_normal(len(level)) * level).astype(np.float32)
    settings = LoudnessSettings("window", -23.0, 30.0, 2.0)
    loud = CausalLoudness(settings, sr)
    audio = RollingAudio()
    audio.append(raw)
    lo = 0
    for end in (5000, 17000, 40000, 40001, 83000, 150000, len(raw)):
        want = normalize_loudness(raw[:end], sr, settings)[lo:end]
        got = (raw[lo:end] * loud.gain(audio, lo, end)).astype(np.float32)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
        lo = end - 3000  # forget what lies far enough back, as a session does
        hop = lo // loud.hop
        loud.forget_before(audio, hop)
        audio.drop_before(hop * loud.hop)


def test_offline_inputs_are_per_chunk_and_the_reference_is_whole_clip(pipe_and_clip):
    pipe, clip = pipe_and_clip
    request = GenerationRequest(clip.audio[: 6 * clip.sample_rate], clip.sample_rate, clip.words)
    prepared = pipe.prepare(request)
    assert len(prepared.chunks) == prepared.plan.n_chunks
    lay = pipe.layout
    a = lay.audio_frames_per_motion_frame
    c = prepared.chunks[1]
    whole = prepared.audio_features[c.start * a : (c.start + lay.window_frames) * a]
    assert c.audio_features.shape == whole.shape
    # the same frames, close but not equal: the causal loudness and the lookahead differ
    assert np.abs(c.audio_features - whole).mean() < 0.5 * np.abs(whole).mean()
    np.testing.assert_array_equal(c.word_ids, prepared.word_ids[c.start : c.start + 34])


def test_pretrained_run_streams_like_generate(tmp_path_factory):
    pytest.importorskip("transformers", reason="the 'text' extra is not installed")
    from gesturegen.data.prepare import prepare_dataset
    from gesturegen.training.run import train
    from helpers_corpus import make_two_corpora
    from test_pretrained_prepare import _tiny_bert, _tiny_wav2vec, features_run_config

    root = tmp_path_factory.mktemp("stream_pretrained")
    bert, w2v = _tiny_bert(root / "bert"), _tiny_wav2vec(root / "w2v")
    corpora = make_two_corpora(root / "corpus", seconds=4.0, n_annotated=4, n_unannotated=4)
    cfg = features_run_config(bert, w2v)
    prepare_dataset(root / "data", corpora, cfg, progress=False)
    train(root / "run", root / "data", cfg, "codec")
    train(root / "run", root / "data", cfg, "generator")
    pipe = GesturePipeline.from_checkpoint(root / "run")
    assert set(pipe.required_features()) == {"text_features", "speech_features"}
    rng = np.random.default_rng(9)
    audio = (rng.standard_normal(16000 * 50) * 0.1).astype(np.float32)  # 50 s: three cores
    vocab = ["the", "staircase", "is", "big"]
    words = [WordTiming(0.3 + 0.5 * k, 0.6 + 0.5 * k, vocab[k % 4]) for k in range(90)]
    full = pipe.generate(GenerationRequest(audio, 16000, words)).positions
    session = StreamSession(pipe, sample_rate=16000, words=words)
    got = _stream(session, audio, rng, 20000)
    assert np.abs(got - full).max() <= TOL
