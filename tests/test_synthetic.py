"""The embedded synthetic corpus: determinism, format, label coverage, splits, audio rhythm,
and that the rendered motion follows the labels (hand, hand shape, extent, direction)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from gesturegen.cli import main
from gesturegen.corpora.synthetic import (
    ANNOTATED_CORPUS,
    SOURCE_FPS,
    UNANNOTATED_CORPUS,
    assign_splits,
    corpus_speakers,
    count_syllables,
    default_style,
    generate_utterance,
    hand_shape_params,
    motion_from_labels,
    plan_corpus,
    speaker_style,
    synthesize_corpora,
    synthesize_speech,
)
from gesturegen.corpora.synthetic.grammar import ACCENTED, UNSTRESSED, lexicon
from gesturegen.corpora.synthetic.hands import hand_shape_names
from gesturegen.corpora.synthetic.paths import ENTITY_SHAPES
from gesturegen.corpora.synthetic.planner import ENTITY_PRACTICES, plan_labels
from gesturegen.errors import UserError
from gesturegen.io.corpus_folder import SPLITS, list_clips, read_clip, read_splits
from gesturegen.labels import OCCURRENCE, load_schema
from gesturegen.records import LabelInterval
from gesturegen.skeleton import LEFT_WRIST, RIGHT_WRIST, UPPER_BODY, bone_lengths

SECONDS = 10.0


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    synthesize_corpora(out, annotated_clips=6, unannotated_clips=4, seconds=SECONDS, progress=False)
    return out


def _clips(root: Path):
    return [read_clip(root / cid) for cid in list_clips(root)]


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def _path_length(positions: np.ndarray, joint: int, a: float, b: float, fps: float) -> float:
    frames = slice(int(np.floor(a * fps)), int(np.ceil(b * fps)) + 1)
    return float(np.linalg.norm(np.diff(positions[frames, joint], axis=0), axis=1).sum())


def _stroke(side: str, **labels: str) -> list[LabelInterval]:
    """A right/left stroke at 1.0-1.5 s with a hold and the given form labels."""
    out = [
        LabelInterval(f"phase_{side}", 0.6, 1.0, "prep"),
        LabelInterval(f"phase_{side}", 1.0, 1.5, "stroke"),
        LabelInterval(f"phase_{side}", 1.5, 1.8, "post.hold"),
        LabelInterval(f"phase_{side}", 1.8, 2.3, "retr"),
    ]
    out += [LabelInterval(f"{g}_{side}", 1.0, 1.8, v) for g, v in labels.items()]
    return out


def _render(intervals, duration=3.0, seed=0) -> np.ndarray:
    return motion_from_labels(
        intervals, [], duration, SOURCE_FPS, default_style(), np.random.default_rng(seed)
    )


def test_same_seed_gives_identical_files_and_another_seed_differs(tmp_path):
    small = dict(annotated_clips=3, unannotated_clips=4, seconds=6.0, progress=False)
    synthesize_corpora(tmp_path / "a", seed=0, **small)
    synthesize_corpora(tmp_path / "b", seed=0, **small)
    synthesize_corpora(tmp_path / "c", seed=1, **small)
    a, b, c = (_files(tmp_path / k) for k in "abc")
    assert len(a) == 3 * 5 + 4 * 4 + 2, sorted(a)  # 5 files per annotated clip, 4 per other
    assert a == b
    assert a.keys() == c.keys()
    differ = [k for k in a if a[k] != c[k]]
    assert any(k.endswith("motion.npz") for k in differ)
    assert any(k.endswith("audio.wav") for k in differ)


def test_clips_validate_and_read_back(corpus):
    for folder, name, annotated in (
        ("saga", ANNOTATED_CORPUS, True),
        ("bige", UNANNOTATED_CORPUS, False),
    ):
        clips = _clips(corpus / folder)  # read_clip validates
        assert len(clips) == (6 if annotated else 4)
        for clip in clips:
            assert re.fullmatch(r"s\d\d_r\d\d_c\d\d\d", clip.clip_id)
            assert re.fullmatch(r"spk\d\d", clip.speaker) and clip.speaker[3:] == clip.clip_id[1:3]
            assert clip.corpus == name and clip.annotated is annotated
            assert clip.fps == SOURCE_FPS and clip.sample_rate == 16000
            assert clip.duration == pytest.approx(SECONDS)
            assert clip.positions.shape == (int(SECONDS * SOURCE_FPS) + 1, UPPER_BODY.n_joints, 3)
            np.testing.assert_allclose(
                bone_lengths(clip.positions),
                np.broadcast_to(UPPER_BODY.bone_lengths, clip.positions.shape[:2]),
                atol=1e-5,
            )
            np.testing.assert_allclose(clip.positions[:, UPPER_BODY.index("neck")], 0, atol=1e-5)
            meta = json.loads((corpus / folder / clip.clip_id / "meta.json").read_text())
            assert meta["annotated"] is annotated and meta["corpus"] == name
            assert (corpus / folder / clip.clip_id / "labels.tsv").exists() is annotated
            assert (clip.labels is not None) is annotated


def test_annotated_labels_use_schema_names_and_cover_every_group(corpus):
    schema = load_schema()
    seen: set[str] = set()
    for clip in _clips(corpus / "saga"):
        for iv in clip.labels:
            g = schema.group(iv.group)
            assert iv.value in {c.name for c in g.classes}, iv
            assert 0.0 <= iv.start < iv.end <= clip.duration + 1e-6, iv
            seen.add(iv.group)
    assert OCCURRENCE not in seen
    assert seen == {g.name for g in schema.categorical_groups}


def test_speakers_and_splits_by_recording(corpus):
    for folder in ("saga", "bige"):
        splits = read_splits(corpus / folder)
        assert sorted(splits) == list_clips(corpus / folder)
        assert set(splits.values()) <= set(SPLITS)
        by_rec: dict[str, set[str]] = {}
        for cid, split in splits.items():
            by_rec.setdefault(cid[:7], set()).add(split)
        assert all(len(v) == 1 for v in by_rec.values()), by_rec


def test_default_layout_gives_three_splits_and_two_test_clips():
    annotated_spk, all_spk = corpus_speakers(4)
    assert annotated_spk == [1, 2, 3] and all_spk == [1, 2, 3, 4]
    for n, spk, annotated in ((16, annotated_spk, True), (48, all_spk, False)):
        specs = plan_corpus("x", n, spk, 20.0, annotated)
        splits = assign_splits(specs)
        counts = {s: sum(v == s for v in splits.values()) for s in SPLITS}
        assert len(specs) == n and all(counts.values()), counts
        assert counts["test"] >= 2 and 0.7 <= counts["train"] / n <= 0.9, counts
        train_speakers = {s.speaker for s in specs if splits[s.clip_id] == "train"}
        assert train_speakers == set(spk)  # held-out recordings come from seen speakers
    big = plan_corpus("x", 3000, all_spk, 20.0, False)
    assert len({s.clip_id for s in big}) == 3000


def test_word_times_are_monotone_and_inside_the_clip(corpus):
    for clip in _clips(corpus / "saga") + _clips(corpus / "bige"):
        starts = np.array([w.start for w in clip.words])
        ends = np.array([w.end for w in clip.words])
        assert len(clip.words) > 5
        assert (ends > starts).all() and (starts[1:] >= ends[:-1] - 1e-9).all()
        assert starts[0] >= 0.0 and ends[-1] <= clip.duration


def test_grammar_speaks_every_entity_and_position_with_multiword_glosses():
    rng = np.random.default_rng(0)
    seen = {"entity": set(), "position": set()}
    for _ in range(40):
        utt = generate_utterance(20.0, 5.0, rng)
        for it in utt.mentions():
            seen[it.kind].add(it.gloss)
            if it.gloss in ("town hall", "next to", "in front", "on top"):
                assert len(it.words) == 2
                assert " ".join(utt.words[k].text for k in it.words).startswith(it.gloss)
    assert seen["entity"] == set(lexicon()["entity"]) and len(seen["entity"]) == 18
    assert seen["position"] == set(lexicon()["position"]) and len(seen["position"]) == 13
    assert set(ENTITY_SHAPES) == set(ENTITY_PRACTICES) == set(lexicon()["entity"])


def test_syllable_counts():
    counts = {
        "fountain": 2,
        "square": 1,
        "church": 1,
        "together": 3,
        "towards": 2,
        "building": 2,
        "the": 1,
        "roughly": 2,
        "sculpture": 2,
    }
    assert {w: count_syllables(w) for w in counts} == counts


def test_audio_has_rhythm_energy_and_pitch_accents(corpus):
    clip = _clips(corpus / "saga")[0]
    sr, audio = clip.sample_rate, clip.audio.astype(np.float64)
    in_word = np.zeros(len(audio), bool)
    for w in clip.words:
        in_word[int(w.start * sr) : int(w.end * sr)] = True
    rms_words = np.sqrt((audio[in_word] ** 2).mean())
    rms_pauses = np.sqrt((audio[~in_word] ** 2).mean())
    assert rms_words > 10 * rms_pauses, (rms_words, rms_pauses)
    # accented syllables are louder and higher than unstressed ones
    style = speaker_style(1)
    utt = generate_utterance(12.0, style.speaking_rate, np.random.default_rng(3))
    wav = synthesize_speech(utt, style, np.random.default_rng(4)).astype(np.float64)
    energy = {ACCENTED: [], UNSTRESSED: []}
    pitch = {ACCENTED: [], UNSTRESSED: []}
    for s in utt.syllables:
        if s.stress not in energy or s.end - s.start < 0.12:
            continue
        mid = 0.5 * (s.start + s.end)
        seg = wav[int((mid - 0.04) * sr) : int((mid + 0.04) * sr)]
        energy[s.stress].append(np.sqrt((seg**2).mean()))
        ac = np.correlate(seg, seg, "full")[len(seg) - 1 :]
        lo, hi = int(sr / 400), int(sr / 60)
        pitch[s.stress].append(sr / (lo + int(np.argmax(ac[lo:hi]))))
    assert np.median(energy[ACCENTED]) > 1.3 * np.median(energy[UNSTRESSED])
    assert np.median(pitch[ACCENTED]) > 1.05 * np.median(pitch[UNSTRESSED])


def test_labelled_stroke_hand_moves_more_in_generated_clips(corpus):
    ratios = []
    for clip in _clips(corpus / "saga"):
        strokes = {
            h: [
                (iv.start, iv.end)
                for iv in clip.labels
                if iv.group == f"phase_{h}" and iv.value == "stroke"
            ]
            for h in ("left", "right")
        }
        for hand, other, j_hand, j_other in (
            ("left", "right", LEFT_WRIST, RIGHT_WRIST),
            ("right", "left", RIGHT_WRIST, LEFT_WRIST),
        ):
            for a, b in strokes[hand]:
                if any(min(b, e) > max(a, s) for s, e in strokes[other]):
                    continue  # two-handed stroke
                moved = _path_length(clip.positions, j_hand, a, b, clip.fps)
                still = _path_length(clip.positions, j_other, a, b, clip.fps)
                ratios.append(moved / max(still, 1e-9))
    assert len(ratios) >= 10
    assert min(ratios) >= 1.5, sorted(ratios)[:5]


@pytest.mark.parametrize("side", ["left", "right"])
def test_motion_from_labels_moves_the_requested_hand(side):
    pos = _render(
        _stroke(
            side, practice="indexing", gesture_position="in front", hand_shape="G", extent="MEDIUM"
        )
    )
    j_hand, j_other = (LEFT_WRIST, RIGHT_WRIST) if side == "left" else (RIGHT_WRIST, LEFT_WRIST)
    moved = _path_length(pos, j_hand, 1.0, 1.5, SOURCE_FPS)
    still = _path_length(pos, j_other, 1.0, 1.5, SOURCE_FPS)
    assert moved > 1.5 * still and moved > 0.03, (moved, still)
    # before the preparation the hand rests
    assert _path_length(pos, j_hand, 0.0, 0.5, SOURCE_FPS) < 0.01


def test_indexing_points_toward_the_spoken_direction():
    wrist = UPPER_BODY.index("right_wrist")
    tip = UPPER_BODY.index("right_index_4")
    moves = {}
    for position in ("left", "right", "on top", "below"):
        pos = _render(
            _stroke(
                "right",
                practice="indexing",
                gesture_position=position,
                hand_shape="G",
                extent="LARGE",
            )
        )
        moves[position] = pos[int(1.5 * SOURCE_FPS), wrist] - pos[int(1.0 * SOURCE_FPS), wrist]
        finger = pos[int(1.6 * SOURCE_FPS), tip] - pos[int(1.6 * SOURCE_FPS), wrist]
        moves[position + " finger"] = finger / np.linalg.norm(finger)
    assert moves["left"][0] > 0.02 and moves["right"][0] < -0.02  # +x is the speaker's left
    assert moves["on top"][1] > 0.02 and moves["below"][1] < -0.01
    assert moves["left finger"][0] > 0.3 and moves["right finger"][0] < -0.3


def test_hand_shapes_give_distinct_finger_configurations():
    schema_shapes = {c.name for c in load_schema().group("hand_shape_right").classes}
    assert set(hand_shape_names()) == schema_shapes
    wrist = UPPER_BODY.index("right_wrist")
    tips = {}
    for shape in ("G", "5"):
        pos = _render(_stroke("right", practice="shaping", hand_shape=shape))
        f = int(1.6 * SOURCE_FPS)
        tips[shape] = np.array(
            [
                np.linalg.norm(pos[f, UPPER_BODY.index(f"right_{n}_4")] - pos[f, wrist])
                for n in ("index", "middle", "ring", "pinky")
            ]
        )
    assert abs(tips["G"][0] - tips["5"][0]) < 0.003  # index extended in both
    assert (tips["5"][1:] - tips["G"][1:] > 0.01).all(), tips  # the others curled in G
    c = hand_shape_params("C")
    assert np.linalg.norm(c - hand_shape_params("C_loose")) < np.linalg.norm(
        c - hand_shape_params("G")
    )


def test_extent_and_wrist_distance_follow_the_labels():
    wrist = UPPER_BODY.index("right_wrist")
    centre = np.array([0.0, -0.05, 0.0])
    size = {
        e: _path_length(
            _render(_stroke("right", practice="drawing", extent=e)), wrist, 1.0, 1.5, SOURCE_FPS
        )
        for e in ("SMALL", "MEDIUM", "LARGE")
    }
    assert size["SMALL"] < size["MEDIUM"] < size["LARGE"], size
    dist = {}
    for zone in ("D-KO", "D-C", "D-O"):
        pos = _render(_stroke("right", practice="shaping", wrist_distance=zone, extent="SMALL"))
        dist[zone] = np.linalg.norm(pos[30:45, wrist] - centre, axis=1).mean()
    assert dist["D-KO"] < dist["D-C"] < dist["D-O"], dist


def test_label_noise_changes_labels_but_not_motion(tmp_path):
    small = dict(annotated_clips=2, unannotated_clips=0, seconds=6.0, progress=False)
    synthesize_corpora(tmp_path / "clean", **small)
    synthesize_corpora(tmp_path / "noisy", label_noise=1.0, **small)
    clean, noisy = _files(tmp_path / "clean"), _files(tmp_path / "noisy")
    assert not (tmp_path / "clean" / "bige").exists()
    for k in clean:
        if k.endswith(("motion.npz", "audio.wav", "words.tsv")):
            assert clean[k] == noisy[k], k
    labels = [k for k in clean if k.endswith("labels.tsv")]
    assert labels and all(clean[k] != noisy[k] for k in labels)
    _clips(tmp_path / "noisy" / "saga")  # noisy values are still valid schema classes


def _practice_shape_pairs(share: float, clips: int = 30) -> list[tuple[str, str]]:
    style = speaker_style(1, 0)
    pairs = []
    for k in range(clips):
        utt = generate_utterance(20.0, style.speaking_rate, np.random.default_rng(k))
        labels = plan_labels(utt, style, np.random.default_rng(1000 + k), share)
        for hand in ("left", "right"):
            practice = {iv.start: iv.value for iv in labels if iv.group == f"practice_{hand}"}
            for iv in labels:
                if iv.group == f"hand_shape_{hand}" and iv.start in practice:
                    pairs.append((practice[iv.start], iv.value))
    return pairs


def _shape_given_practice_information(pairs: list[tuple[str, str]]) -> float:
    """Mutual information of practice and hand shape over the entropy of hand shape."""
    n = len(pairs)
    joint: dict[tuple[str, str], int] = {}
    for pair in pairs:
        joint[pair] = joint.get(pair, 0) + 1
    px: dict[str, int] = {}
    py: dict[str, int] = {}
    for (a, b), c in joint.items():
        px[a] = px.get(a, 0) + c
        py[b] = py.get(b, 0) + c
    mi = sum(c / n * np.log(c * n / (px[a] * py[b])) for (a, b), c in joint.items())
    hy = -sum(c / n * np.log(c / n) for c in py.values())
    return float(mi / hy)


def test_independent_forms_decouple_the_groups_and_zero_changes_nothing():
    style = speaker_style(2, 0)
    utt = generate_utterance(20.0, style.speaking_rate, np.random.default_rng(5))
    base = plan_labels(utt, style, np.random.default_rng(6))
    assert plan_labels(utt, style, np.random.default_rng(6), 0.0) == base  # no extra draws
    coupled, free = _practice_shape_pairs(0.0), _practice_shape_pairs(1.0)
    assert len(coupled) > 100 and len(free) > 100
    # words and practice pick the hand shape in the natural corpus, not with independent forms
    assert _shape_given_practice_information(coupled) > 0.4
    assert _shape_given_practice_information(free) < 0.5 * _shape_given_practice_information(
        coupled
    )

    # each group keeps its distribution: hand shapes as often as in the natural corpus
    def shares(pairs):
        names = [shape for _, shape in pairs]
        return {k: names.count(k) / len(names) for k in set(names)}

    nat, ind = shares(coupled), shares(free)
    total_variation = 0.5 * sum(abs(nat.get(k, 0) - ind.get(k, 0)) for k in set(nat) | set(ind))
    assert total_variation < 0.15, total_variation
    utt = generate_utterance(60.0, style.speaking_rate, np.random.default_rng(7))
    labels = plan_labels(utt, style, np.random.default_rng(8), 1.0)
    schema = load_schema()
    for iv in labels:
        assert iv.value in {c.name for c in schema.group(iv.group).classes}, iv
    for hand in ("left", "right"):
        strokes = [iv for iv in labels if iv.group == f"practice_{hand}"]
        for st in strokes:
            phrases = [
                iv.value
                for iv in labels
                if iv.group == f"phrase_{hand}" and iv.start <= st.start < iv.end
            ]
            if st.value in ("indexing", "grasping-indexing"):
                assert phrases == ["deictic"], (st, phrases)


def test_independent_forms_reach_the_annotated_corpus_only(tmp_path):
    small = dict(annotated_clips=2, unannotated_clips=2, seconds=6.0, progress=False)
    synthesize_corpora(tmp_path / "natural", **small)
    synthesize_corpora(tmp_path / "free", independent_forms=1.0, **small)
    natural, free = _files(tmp_path / "natural"), _files(tmp_path / "free")
    for k in natural:
        if "/bige/" in f"/{k}":
            assert natural[k] == free[k], k
    assert any(natural[k] != free[k] for k in natural if k.endswith("labels.tsv"))
    assert any(natural[k] != free[k] for k in natural if k.endswith("motion.npz"))
    _clips(tmp_path / "free" / "saga")  # still valid schema classes
    with pytest.raises(UserError, match="independent-forms"):
        synthesize_corpora(tmp_path / "bad", independent_forms=1.5, **small)


def test_cli_synth_and_bad_arguments(tmp_path, capsys):
    out = tmp_path / "corpus"
    args = [
        "synth",
        str(out),
        "--annotated-clips",
        "1",
        "--unannotated-clips",
        "2",
        "--speakers",
        "2",
        "--seconds",
        "4",
        "--seed",
        "3",
        "--no-progress",
    ]
    assert main(args) == 0
    assert capsys.readouterr().out.startswith("synth: wrote 1 annotated clips")
    assert len(list_clips(out / "saga")) == 1 and len(list_clips(out / "bige")) == 2
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary folders
    assert main(["synth", str(out), "--label-noise", "2"]) == 2
    assert "--label-noise" in capsys.readouterr().err
    assert main(["synth", str(out), "--independent-forms", "-0.1"]) == 2
    assert "--independent-forms" in capsys.readouterr().err
