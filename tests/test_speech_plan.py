"""A timeline planned from the speech (``generate`` without ``--labels``): the words'
classification and accents, the plan's properties, its timeline file, and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import fixture_path
from gesturegen.corpora.speech_plan import (
    plan_timeline,
    plan_timeline_json,
    speech_utterance,
)
from gesturegen.corpora.synthetic import grammar as g
from gesturegen.corpora.synthetic.planner import ENTITY_PRACTICES
from gesturegen.io.timeline import parse_timeline
from gesturegen.labels import load_schema, rasterise
from gesturegen.records import WordTiming


def _words(text: str, start: float = 0.5, step: float = 0.4, gap_every: int = 0):
    """Evenly spoken words (``step`` s each, 90% voiced); a 1.5 s pause every ``gap_every``."""
    out, t = [], start
    for k, w in enumerate(text.split()):
        if gap_every and k and k % gap_every == 0:
            t += 1.5
        out.append(WordTiming(t, t + 0.9 * step, w))
        t += step
    return out


def test_words_are_classified_by_the_schema_lexicon_and_word_lists():
    words = _words("go left at the big church and three windows next to the town hall")
    utt = speech_utterance(words, 10.0)
    kinds = {it.gloss: it for it in utt.items}
    assert kinds["go"].kind == g.VERB
    assert kinds["left"].kind == g.POSITION
    assert kinds["the"].kind == g.FUNCTION and kinds["the"].accent is None
    church = kinds["church"]
    assert church.kind == g.ENTITY and church.size == "large"
    window = kinds["window"]  # the plural is the schema's singular gloss, counted
    assert window.kind == g.ENTITY and window.count == 3
    assert kinds["next to"].kind == g.POSITION and len(kinds["next to"].words) == 2
    assert kinds["town hall"].kind == g.ENTITY
    # every word is spoken once, and points at its item
    assert [w.text for w in utt.words] == [w.word for w in words]
    for w in utt.words:
        assert w.text.lower() in " ".join(words_of(utt, w.item))


def words_of(utt, item: int) -> list[str]:
    return [utt.words[k].text.lower() for k in utt.items[item].words]


def test_accent_is_the_loudest_part_of_the_word():
    sr = 16000
    words = [WordTiming(1.0, 1.6, "building"), WordTiming(2.0, 2.5, "window")]
    audio = np.full(3 * sr, 1e-3, np.float32)
    burst = slice(int(1.42 * sr), int(1.45 * sr))
    audio[burst] = 0.5
    utt = speech_utterance(words, 3.0, audio, sr)
    assert abs(utt.items[0].accent - 1.435) <= 0.011
    # the second word is flat: its loudest frame is its first; without audio 35% into the word
    no_audio = speech_utterance(words, 3.0)
    assert no_audio.items[1].accent == pytest.approx(2.0 + 0.35 * 0.5)


def test_phrases_break_at_pauses():
    words = _words("the church is there and the tower is here", gap_every=5)
    utt = speech_utterance(words, 10.0)
    assert len(utt.phrases) == 2
    assert {it.phrase for it in utt.items if it.gloss == "church"} == {0}
    assert {it.phrase for it in utt.items if it.gloss == "tower"} == {1}


def _text(n: int = 60) -> str:
    base = (
        "so you walk along the street and then the church is on the left with a roof "
        "that is really tall and maybe a fountain in front of the building right here"
    ).split()
    return " ".join(base[k % len(base)] for k in range(n))


def test_plan_is_seeded_valid_and_sits_on_the_words():
    words = _words(_text(), gap_every=12)
    duration = words[-1].end + 1.0
    a = plan_timeline(words, duration, seed=0)
    assert a == plan_timeline(words, duration, seed=0)
    assert a != plan_timeline(words, duration, seed=1)
    schema = load_schema()
    for iv in a:
        schema.encode(iv.group, iv.value)  # every value is a class of its group
        assert 0.0 <= iv.start < iv.end <= duration
    strokes = [iv for iv in a if iv.group.startswith("phase_") and iv.value == "stroke"]
    phrases = [iv for iv in a if iv.group.startswith("phrase_")]
    assert len(strokes) >= 12
    for st in strokes:
        mid = 0.5 * (st.start + st.end)
        near = min(max(w.start - mid, mid - w.end, 0.0) for w in words)
        hand = st.group.removeprefix("phase_")
        (phrase,) = [
            p.value for p in phrases if p.group == f"phrase_{hand}" and p.start <= mid < p.end
        ]
        assert near <= 0.5 or phrase == "move", (st, near, phrase)  # adaptors sit in pauses
    hands = [st.group for st in strokes]
    assert 0.3 <= hands.count("phase_left") / len(hands) <= 0.7


def test_an_entity_word_gets_a_representational_gesture():
    words = _words("and there you see the church")
    church = words[-1]
    plans = [plan_timeline(words, 4.0, seed=s) for s in range(6)]
    practices = set()
    for plan in plans:
        for iv in plan:
            if iv.group.startswith("practice_") and iv.start < church.end + 0.5:
                if iv.end > church.start - 0.5:
                    practices.add(iv.value)
    assert practices and practices <= set(ENTITY_PRACTICES["church"]) | {"counting", "sizing"}


def test_no_words_no_plan():
    assert plan_timeline([], 5.0) == []
    assert plan_timeline(_words("the church"), 0.0) == []


def test_plan_timeline_file_rasterises_to_the_same_table():
    words = _words(_text(40))
    duration = words[-1].end + 0.5
    plan = plan_timeline(words, duration)
    schema = load_schema()
    n = int(duration * 15)
    direct = rasterise(plan, words, n, 15.0, schema)
    data = json.loads(json.dumps(plan_timeline_json(plan)))
    again = rasterise(parse_timeline(data, "plan", schema), words, n, 15.0, schema)
    np.testing.assert_array_equal(direct, again)
    # every hand group is annotated: "none" (0) outside the planned gestures, never -1
    rows = [schema.names.index(f"phase_{h}") for h in ("left", "right")]
    assert (direct[rows] >= 0).all() and (direct[rows] > 0).any()


def test_real_speech_fixture_plan_uses_both_hands_and_rests_in_pauses():
    from gesturegen.config import DataConfig
    from gesturegen.data.features.audio import load_audio
    from gesturegen.io.word_timings import read_word_timings
    from gesturegen.metrics.speech_following import speaking_mask

    wav = fixture_path("speech", "2_scott_0_2_2.wav")
    words = read_word_timings(fixture_path("speech", "2_scott_0_2_2.TextGrid"))
    audio = load_audio(wav, DataConfig())
    duration = len(audio) / 16000
    plan = plan_timeline(words, duration, audio, 16000)
    schema = load_schema()
    n = int(duration * 15)
    table = rasterise(plan, words, n, 15.0, schema)
    speaking, pause = speaking_mask(words, n, 15.0)
    stroke = schema.encode("phase_right", "stroke")
    for hand in ("left", "right"):
        row = table[schema.names.index(f"phase_{hand}")]
        assert (row[speaking] == stroke).mean() >= 0.1
    active = (table[[schema.names.index(f"phase_{h}") for h in ("left", "right")]] > 0).any(0)
    assert active[speaking].mean() > 2 * active[pause].mean()


pytestmark_cli = pytest.mark.xdist_group("tiny_run")


@pytest.fixture(scope="module")
def clip_files(tiny_run):
    from gesturegen.io.corpus_folder import read_splits

    corpus, _, run = tiny_run
    saga = corpus / "saga"
    test = sorted(c for c, s in read_splits(saga).items() if s == "test")
    return run, saga / test[0]


@pytestmark_cli
def test_generate_plans_from_the_words_and_the_plan_file_round_trips(clip_files, tmp_path, capsys):
    from gesturegen.cli import main

    run, clip = clip_files
    base = ["generate", "--checkpoint", str(run), "--audio", str(clip / "audio.wav")]
    base += ["--words", str(clip / "words.tsv")]
    plan_file = tmp_path / "plan.json"
    assert main([*base, "--out", str(tmp_path / "a.npz"), "--plan-out", str(plan_file)]) == 0
    said = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("labels:")]
    assert len(said) == 1 and "planned from the words" in said[0]
    a = np.load(tmp_path / "a.npz")
    meta = json.loads(str(a["meta_json"]))
    assert meta["labels_from"] == "plan (speech, seed 0)"
    schema = load_schema()
    phase = a["labels"][schema.names.index("phase_right")]
    assert (phase == schema.encode("phase_right", "stroke")).any()
    # the written plan, passed back with --labels, steers exactly the same
    assert main([*base, "--out", str(tmp_path / "b.npz"), "--labels", str(plan_file)]) == 0
    b = np.load(tmp_path / "b.npz")
    np.testing.assert_array_equal(a["positions"], b["positions"])
    np.testing.assert_array_equal(a["labels"], b["labels"])
    # --plan none: the label-free model (every group unannotated), other motion
    assert main([*base, "--out", str(tmp_path / "c.npz"), "--plan", "none"]) == 0
    c = np.load(tmp_path / "c.npz")
    assert (c["labels"] == -1).all()
    assert json.loads(str(c["meta_json"]))["labels_from"] == "none"
    assert np.abs(c["positions"] - a["positions"]).max() > 1e-3
    # another plan seed, another plan
    assert main([*base, "--out", str(tmp_path / "d.npz"), "--plan-seed", "3"]) == 0
    assert not np.array_equal(np.load(tmp_path / "d.npz")["labels"], a["labels"])


@pytestmark_cli
def test_planned_gestures_move_the_wrists_more_than_planned_rest(tiny_run):
    """Median over the corpus's clips (the tiny test model follows labels loosely per clip)."""
    from gesturegen.io.corpus_folder import read_clip, read_splits
    from gesturegen.metrics.speech_following import wrist_speeds
    from gesturegen.pipeline import GenerationRequest, GesturePipeline

    corpus, _, run = tiny_run
    pipe = GesturePipeline.from_checkpoint(run)
    rows = [pipe.schema.names.index(f"phase_{hand}") for hand in ("right", "left")]
    ratios = []
    for name in sorted(read_splits(corpus / "saga")):
        clip = read_clip(corpus / "saga" / name)
        plan = plan_timeline(clip.words, clip.duration, clip.audio, clip.sample_rate)
        res = pipe.generate(GenerationRequest(clip.audio, clip.sample_rate, clip.words, plan))
        speed = wrist_speeds(res.positions).mean(axis=1)
        phase = res.labels[rows][:, : len(speed)]
        gesture, rest = (phase > 0).any(axis=0), (phase == 0).all(axis=0)
        if gesture.sum() >= 10 and rest.sum() >= 10:
            ratios.append(speed[gesture].mean() / speed[rest].mean())
    assert len(ratios) >= 8
    assert np.median(ratios) > 1.2, ratios


@pytest.mark.parametrize(
    "extra", [["--plan", "none"], ["--labels", "LABELS"], ["--words", "EMPTY"]]
)
@pytestmark_cli
def test_plan_out_without_a_plan_is_refused(clip_files, tmp_path, capsys, extra):
    from gesturegen.cli import main

    run, clip = clip_files
    labels = tmp_path / "tl.json"
    labels.write_text('{"defaults": {"phase_right": "stroke"}}')
    (tmp_path / "empty.tsv").write_text("")  # no words: nothing to plan on
    names = {"LABELS": str(labels), "EMPTY": str(tmp_path / "empty.tsv")}
    extra = [names.get(a, a) for a in extra]
    argv = ["generate", "--checkpoint", str(run), "--audio", str(clip / "audio.wav")]
    argv += ["--out", str(tmp_path / "m.npz"), "--plan-out", str(tmp_path / "p.json"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--plan-out" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "m.npz").exists() and not (tmp_path / "p.json").exists()
