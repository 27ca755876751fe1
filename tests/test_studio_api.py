"""The studio's backend: every HTTP endpoint, the project folder, the command, timeline export.

Runs against the trained tiny run (``conftest.tiny_run``) and its synthetic SaGA-style corpus.
A generated version is checked against ``pipe.generate`` of the same request; a project is
reopened by a second app on the same folder; exports are read back by the project's readers.
"""

from __future__ import annotations

import io
import json
import re
import threading
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

from fastapi.testclient import TestClient  # noqa: E402

from gesturegen.cli import main  # noqa: E402
from gesturegen.errors import UserError  # noqa: E402
from gesturegen.io.bvh import read_bvh  # noqa: E402
from gesturegen.io.corpus_folder import list_clips, read_clip, read_splits  # noqa: E402
from gesturegen.io.motion_file import load_motion_npz  # noqa: E402
from gesturegen.io.timeline import load_timeline, parse_timeline  # noqa: E402
from gesturegen.io.timeline_export import (  # noqa: E402
    label_intervals_to_json,
    timeline_to_json,
    write_timeline,
)
from gesturegen.labels import load_schema, rasterise  # noqa: E402
from gesturegen.pipeline import GenerationRequest, GesturePipeline  # noqa: E402
from gesturegen.records import WordTiming  # noqa: E402
from gesturegen.skeleton import UPPER_BODY, resample  # noqa: E402
from gesturegen.studio import create_studio_app  # noqa: E402
from gesturegen.studio.waveform import waveform_peaks  # noqa: E402

pytestmark = pytest.mark.xdist_group("tiny_run")

TIMELINE = {
    "intervals": [
        {
            "start": 0.5,
            "end": 1.8,
            "labels": {"phase_right": "stroke", "practice_right": "shaping"},
        },
        {"start": 1.0, "end": 1.4, "labels": {"phase_right": "prep"}},
        {"start": 2.0, "end": 2.6, "labels": {"spoken_entity": "Kirche", "hand_shape_left": "C"}},
    ],
    "words": [],
    "defaults": {"phrase_right": "iconic", "extent_left": "none"},
}


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def pipe(tiny_run) -> GesturePipeline:
    return GesturePipeline.from_checkpoint(tiny_run[2])


@pytest.fixture(scope="module")
def saga(tiny_run) -> Path:
    return tiny_run[0] / "saga"


@pytest.fixture(scope="module")
def clip_id(saga) -> str:
    """An annotated test clip of the corpus."""
    return sorted(c for c, s in read_splits(saga).items() if s == "test")[0]


def client(pipe, project: Path, corpus: Path | None = None) -> TestClient:
    return TestClient(create_studio_app(pipe, project, corpus))


def wav_bytes(audio: np.ndarray, sr: int) -> bytes:
    buf = io.BytesIO()
    sf.write(buf, audio, sr, format="WAV", subtype="PCM_16")
    return buf.getvalue()


def short_wav(saga: Path, clip_id: str, seconds: float, sr: int = 16000) -> bytes:
    """The first ``seconds`` of a corpus clip's audio as a wav at ``sr``."""
    from gesturegen.data.features.audio import resample_audio

    audio, src = sf.read(saga / clip_id / "audio.wav", dtype="float32")
    return wav_bytes(resample_audio(audio[: int(seconds * src)], src, sr), sr)


def finish(c: TestClient, job: str) -> dict:
    """Wait for the job (joins the worker thread) and return its state."""
    c.app.state.jobs.join(120)
    return c.get(f"/api/jobs/{job}").json()


def error_of(response, status: int = 400) -> str:
    """The one-line error of a refused request."""
    assert response.status_code == status, response.text
    msg = response.json()["error"]
    assert isinstance(msg, str) and msg and "\n" not in msg
    return msg


def table(data: dict, words, n: int, pipe) -> np.ndarray:
    return rasterise(parse_timeline(data, "t", pipe.schema), words, n, pipe.fps, pipe.schema)


# ----------------------------------------------------------------------------- page, info


def test_page_and_static_files_are_served_with_their_media_types(pipe, tmp_path):
    with client(pipe, tmp_path / "p") as c:
        page = c.get("/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert "<html" in page.text.lower()
        three = c.get("/static/vendor/three/three.module.min.js")
        assert three.status_code == 200
        assert three.headers["content-type"].startswith("text/javascript")
        assert not re.search(r"(src|href)=[\"']?(https?:)?//", page.text)  # nothing from a CDN
        error_of(c.get("/static/no-such-file.js"), 404)
        error_of(c.get("/static/%2e%2e/app.py"), 404)


def test_info_describes_the_model_skeleton_groups_and_lanes(pipe, saga, tmp_path):
    with client(pipe, tmp_path / "p", saga) as c:
        info = c.get("/api/info").json()
    assert info["fps"] == 15 and info["sample_rate"] == pipe.sample_rate
    assert info["joints"] == list(UPPER_BODY.names) and len(info["joints"]) == 53
    assert info["parents"] == UPPER_BODY.parents.tolist() and info["parents"][0] == -1
    assert info["joints"][info["hands"]["left_wrist"]] == "left_wrist"
    assert info["joints"][info["hands"]["right_wrist"]] == "right_wrist"
    schema = load_schema()
    assert [g["name"] for g in info["groups"]] == list(schema.names)
    kinds = {g["name"]: g["kind"] for g in info["groups"]}
    assert kinds["entity_occurrence"] == "float" and kinds["phase_right"] == "categorical"
    sides = {g["name"]: g["side"] for g in info["groups"]}
    assert sides["phase_left"] == "left" and sides["spoken_entity"] is None
    phase = next(g for g in info["groups"] if g["name"] == "phase_right")
    assert {"name": "stroke", "gloss": "stroke"} in phase["classes"]
    stems = ["phase", "phrase", "practice", "hand_shape", "extent", "wrist_distance"]
    hands = [f"{s}_{h}" for h in ("right", "left") for s in [*stems, "gesture_position"]]
    assert info["lanes"] == [*hands, "spoken_entity", "spoken_position"]
    assert info["corpus"] == {"path": str(saga), "clips": len(list_clips(saga))}
    assert info["speakers"] == list(pipe.speakers)
    assert isinstance(info["asr"], bool)
    assert info["project"] == str(tmp_path / "p")


def test_clips_lists_the_corpus_and_is_empty_without_one(pipe, saga, tmp_path):
    with client(pipe, tmp_path / "p", saga) as c:
        clips = c.get("/api/clips").json()["clips"]
    assert [x["id"] for x in clips] == list_clips(saga)
    first = read_clip(saga / clips[0]["id"])
    assert clips[0]["duration"] == pytest.approx(first.duration, abs=1e-3)
    assert clips[0]["words"] == len(first.words)
    assert clips[0]["annotated"] is first.annotated
    assert clips[0]["split"] == read_splits(saga)[clips[0]["id"]]
    with client(pipe, tmp_path / "q") as c:
        assert c.get("/api/clips").json() == {"clips": []}
        assert c.get("/api/info").json()["corpus"] is None


def test_a_new_project_starts_empty(pipe, tmp_path):
    with client(pipe, tmp_path / "new") as c:
        state = c.get("/api/project").json()
    assert state["name"] == "new" and state["audio"] is None and state["peaks"] == []
    assert state["words"] == [] and state["words_from"] == "none"
    assert state["timeline"] == {"intervals": [], "words": [], "defaults": {}}
    assert state["versions"] == [] and state["ground_truth"] is False
    assert state["settings"] == {"seed": 0, "temperature": 0.0, "speaker": None}
    assert (tmp_path / "new" / "project.json").is_file()
    assert (tmp_path / "new" / "timeline.json").is_file()


# ----------------------------------------------------------------------------- clip, audio, words


def test_clip_loads_audio_words_labels_and_ground_truth(pipe, saga, clip_id, tmp_path):
    clip = read_clip(saga / clip_id)
    with client(pipe, tmp_path / "p", saga) as c:
        state = c.post("/api/clip", json={"clip": clip_id}).json()
        gt = c.get("/api/versions/ground_truth/motion").json()
    assert state["audio"]["source"] == f"clip:{clip_id}"
    assert state["audio"]["duration"] == pytest.approx(clip.duration, abs=1e-3)
    assert state["words_from"] == "clip" and len(state["words"]) == len(clip.words)
    assert state["words"][0] == [
        round(clip.words[0].start, 3),
        round(clip.words[0].end, 3),
        clip.words[0].word,
    ]
    assert state["ground_truth"] is True
    # the model knows the clip's speaker (a training speaker): the settings take it
    assert pipe.knows_speaker(clip.speaker) and state["settings"]["speaker"] == clip.speaker
    assert abs(len(state["peaks"]) - 50 * clip.duration) <= 1
    # the timeline rasterises to the table prepare trained on, one interval per label interval
    n = pipe.n_frames_for(clip.duration)
    ref = rasterise(clip.labels, clip.words, n, pipe.fps, pipe.schema, clip.annotated_groups)
    np.testing.assert_array_equal(table(state["timeline"], clip.words, n, pipe), ref)
    assert len(state["timeline"]["intervals"]) == sum(iv.end > iv.start for iv in clip.labels)
    expected = resample(clip.positions, clip.fps, pipe.fps)
    assert gt["fps"] == pipe.fps and gt["frames"] == len(expected)
    np.testing.assert_allclose(np.asarray(gt["positions"]), expected, atol=6e-5)


def test_plan_replaces_the_score_by_the_gestures_planned_from_the_words(
    pipe, saga, clip_id, tmp_path
):
    from gesturegen.corpora.speech_plan import planned_timeline_json

    clip = read_clip(saga / clip_id)
    app = create_studio_app(pipe, tmp_path / "p", saga, planner=planned_timeline_json)
    with TestClient(app) as c:
        no_audio = c.post("/api/timeline/plan")
        c.post("/api/clip", json={"clip": clip_id})
        state = c.post("/api/timeline/plan").json()
    assert "no audio" in error_of(no_audio)
    audio, sr = sf.read(tmp_path / "p" / "audio.wav", dtype="float32")
    words = [WordTiming(a, b, w) for a, b, w in state["words"]]
    want = planned_timeline_json(words, len(audio) / sr, audio, sr)
    n = pipe.n_frames_for(clip.duration)
    got = table(state["timeline"], clip.words, n, pipe)
    np.testing.assert_array_equal(got, table(want, clip.words, n, pipe))
    stroke = pipe.schema.encode("phase_right", "stroke")
    phases = got[[pipe.schema.names.index(f"phase_{h}") for h in ("left", "right")]]
    assert (phases == stroke).any()
    # a studio without a planner refuses in one line
    with client(pipe, tmp_path / "q", saga) as c:
        c.post("/api/clip", json={"clip": clip_id})
        assert "no gesture planner" in error_of(c.post("/api/timeline/plan"))


def test_clip_refuses_unknown_ids_and_bad_bodies(pipe, saga, tmp_path):
    with client(pipe, tmp_path / "p", saga) as c:
        assert "nope" in error_of(c.post("/api/clip", json={"clip": "nope"}), 404)
        assert "clip" in error_of(c.post("/api/clip", json={}))
        assert "JSON" in error_of(c.post("/api/clip", content=b"{not json"))
        error_of(c.post("/api/clip", json={"clip": "x", "other": 1}))
    with client(pipe, tmp_path / "q") as c:
        assert "--corpus" in error_of(c.post("/api/clip", json={"clip": "x"}), 404)


def test_audio_upload_stores_16k_wav_and_clears_words_and_ground_truth(
    pipe, saga, clip_id, tmp_path
):
    with client(pipe, tmp_path / "p", saga) as c:
        c.post("/api/clip", json={"clip": clip_id})
        timeline = c.get("/api/project").json()["timeline"]
        body = short_wav(saga, clip_id, 3.0, sr=22050)
        r = c.post("/api/audio", files={"audio": ("speech.wav", body, "audio/wav")})
        assert r.status_code == 200, r.text
        state = r.json()
        assert state["audio"] == {
            "file": "speech.wav",
            "duration": pytest.approx(3.0, abs=1e-3),
            "sample_rate": pipe.sample_rate,
            "source": "upload",
        }
        assert state["words"] == [] and state["words_from"] == "none"
        assert state["ground_truth"] is False and state["timeline"] == timeline
        assert len(state["peaks"]) == 150
        peaks = np.asarray(state["peaks"])
        assert (peaks[:, 0] <= peaks[:, 1]).all() and peaks.max() > 0.01
        error_of(c.get("/api/versions/ground_truth/motion"), 404)
        info = sf.info(str(tmp_path / "p" / "audio.wav"))
        assert info.samplerate == 16000 and info.channels == 1
        wav = c.get("/api/audio")
        assert wav.status_code == 200 and wav.headers["content-type"] == "audio/wav"
        part = c.get("/api/audio", headers={"Range": "bytes=0-99"})
        assert part.status_code == 206 and len(part.content) == 100


def test_audio_upload_refuses_what_is_not_audio(pipe, tmp_path):
    with client(pipe, tmp_path / "p") as c:
        msg = error_of(c.post("/api/audio", files={"audio": ("notes.wav", b"hello", "audio/wav")}))
        assert "notes.wav" in msg and "gesturegen-studio-" not in msg
        error_of(c.post("/api/audio", files={"other": ("a.wav", b"x", "audio/wav")}))
        assert "audio" in error_of(c.post("/api/audio", data={"x": "1"}))
        error_of(c.get("/api/audio"), 404)
        assert c.get("/api/project").json()["audio"] is None


def test_words_from_a_file_or_a_text_and_transcription_without_the_extra(
    pipe, saga, clip_id, tmp_path, monkeypatch
):
    with client(pipe, tmp_path / "p") as c:
        c.post("/api/audio", files={"audio": ("a.wav", short_wav(saga, clip_id, 4.0), "audio/wav")})
        tsv = b"0.5\t0.9\thello\n1.0\t1.6\tchurch\n"
        state = c.post("/api/words", files={"words": ("w.tsv", tsv, "text/plain")}).json()
        assert state["words"] == [[0.5, 0.9, "hello"], [1.0, 1.6, "church"]]
        assert state["words_from"] == "file"
        state = c.post("/api/words", data={"text": "go straight to the church"}).json()
        assert [w[2] for w in state["words"]] == ["go", "straight", "to", "the", "church"]
        assert state["words_from"].startswith("text (")
        starts = [w[0] for w in state["words"]]
        assert starts == sorted(starts) and state["words"][-1][1] <= 4.0 + 1e-6
        # bad input
        error_of(c.post("/api/words", data={}))
        both = c.post(
            "/api/words", data={"text": "x"}, files={"words": ("w.tsv", tsv, "text/plain")}
        )
        assert "one of" in error_of(both)
        bad = c.post("/api/words", files={"words": ("w.tsv", b"0.5\tx\tword\n", "text/plain")})
        assert "w.tsv" in error_of(bad)
        empty = c.post("/api/words", files={"words": ("w.tsv", b"x\ty\n", "text/plain")})
        assert error_of(empty) == "w.tsv: no word timings in the file"
        error_of(c.post("/api/words", data={"transcribe": "maybe"}))
        import gesturegen.data.transcription as transcription

        heard = []  # transcription itself is tested in test_transcription.py: a stand-in here

        def fake_transcribe(audio, sr, model_dir=None, device="cpu", **kw):
            heard.append((len(audio), sr, device))
            return transcription.Transcript([WordTiming(0.2, 0.6, "hello")], "tiny", "en", 0.1)

        monkeypatch.setattr(transcription, "asr_available", lambda: True)
        monkeypatch.setattr(transcription, "transcribe", fake_transcribe)
        state = c.post("/api/words", data={"transcribe": "1"}).json()
        assert (
            state["words"] == [[0.2, 0.6, "hello"]] and state["words_from"] == "transcribed (tiny)"
        )
        assert heard == [(4 * pipe.sample_rate, pipe.sample_rate, pipe.device)]
        c.post("/api/words", data={"text": "go straight to the church"})
        monkeypatch.setattr(transcription, "asr_available", lambda: False)
        assert "gesturegen[asr]" in error_of(c.post("/api/words", data={"transcribe": "1"}))
        assert c.get("/api/project").json()["words_from"].startswith("text (")
    with client(pipe, tmp_path / "q") as c:  # no audio: nothing to align
        assert "no audio" in error_of(c.post("/api/words", data={"text": "hello"}))


# ----------------------------------------------------------------------------- timeline, settings


def test_timeline_put_validates_and_saves_atomically(pipe, tmp_path):
    with client(pipe, tmp_path / "p") as c:
        rev0 = c.get("/api/project").json()["revision"]
        r = c.put("/api/timeline", json={"timeline": TIMELINE})
        assert r.status_code == 200 and r.json() == {"revision": rev0 + 1}
        saved = json.loads((tmp_path / "p" / "timeline.json").read_text("utf-8"))
        assert saved == TIMELINE
        assert load_timeline(tmp_path / "p" / "timeline.json").groups  # a --labels file
        bad = json.loads(json.dumps(TIMELINE))
        bad["intervals"][0]["labels"]["phase_right"] = "strok"
        msg = error_of(c.put("/api/timeline", json={"timeline": bad}))
        assert "strok" in msg and "intervals[0]" in msg
        msg = error_of(c.put("/api/timeline", json={"timeline": {"intervals": [], "colour": 1}}))
        assert "colour" in msg
        error_of(c.put("/api/timeline", json={"timeline": {"defaults": {"no_group": "x"}}}))
        error_of(c.put("/api/timeline", json={"other": {}}))
        state = c.get("/api/project").json()
        assert state["timeline"] == TIMELINE and state["revision"] == rev0 + 1
        assert json.loads((tmp_path / "p" / "timeline.json").read_text("utf-8")) == TIMELINE
        assert not [p for p in (tmp_path / "p").iterdir() if p.name.endswith(".tmp")]


def test_settings_are_checked_and_saved(pipe, tmp_path):
    speaker = pipe.speakers[1]
    with client(pipe, tmp_path / "p") as c:
        state = c.put(
            "/api/settings", json={"seed": 7, "temperature": 0.5, "speaker": speaker}
        ).json()
        assert state["settings"] == {"seed": 7, "temperature": 0.5, "speaker": speaker}
        state = c.put("/api/settings", json={"speaker": None}).json()
        assert state["settings"] == {"seed": 7, "temperature": 0.5, "speaker": None}
        assert "temperature" in error_of(c.put("/api/settings", json={"temperature": -1}))
        assert "seed" in error_of(c.put("/api/settings", json={"seed": 1.5}))
        assert "seed" in error_of(c.put("/api/settings", json={"seed": True}))
        assert "nobody" in error_of(c.put("/api/settings", json={"speaker": "nobody"}))
        assert "colour" in error_of(c.put("/api/settings", json={"colour": "red"}))
        assert c.get("/api/project").json()["settings"]["seed"] == 7


def test_timeline_export_and_import_in_all_three_formats(pipe, saga, clip_id, tmp_path):
    with client(pipe, tmp_path / "p", saga) as c:
        c.post("/api/clip", json={"clip": clip_id})
        c.put("/api/timeline", json={"timeline": TIMELINE})
        state = c.get("/api/project").json()
        words = [WordTiming(*w) for w in state["words"]]
        n = pipe.n_frames_for(state["audio"]["duration"])
        ref = table(TIMELINE, words, n, pipe)
        for fmt in ("yaml", "json", "eaf"):
            r = c.get(f"/api/timeline/export?format={fmt}")
            assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
            path = tmp_path / f"exported.{fmt}"
            path.write_bytes(r.content)
            loaded = load_timeline(path, pipe.schema)
            np.testing.assert_array_equal(
                rasterise(loaded, words, n, pipe.fps, pipe.schema), ref, err_msg=fmt
            )
            c.put("/api/timeline", json={"timeline": {"intervals": []}})
            state = c.post(
                "/api/timeline/import", files={"file": (path.name, r.content, "text/plain")}
            ).json()
            np.testing.assert_array_equal(
                table(state["timeline"], words, n, pipe), ref, err_msg=fmt
            )
        # an import replacing an edited timeline keeps the old one beside it
        c.put("/api/timeline", json={"timeline": TIMELINE})
        c.post(
            "/api/timeline/import", files={"file": ("t.json", b'{"intervals": []}', "text/plain")}
        )
        backup = json.loads((tmp_path / "p" / "timeline.bak.json").read_text("utf-8"))
        assert backup == TIMELINE
        assert "format" in error_of(c.get("/api/timeline/export?format=docx"))
        assert "notes.txt" in error_of(
            c.post("/api/timeline/import", files={"file": ("notes.txt", b"x", "text/plain")})
        )
        bad = c.post("/api/timeline/import", files={"file": ("t.yaml", b"a: [1,", "text/plain")})
        assert "t.yaml" in error_of(bad) and "YAML" in error_of(bad)
        error_of(c.post("/api/timeline/import", files={"file": ("t.eaf", b"<x", "text/xml")}))


# ----------------------------------------------------------------------------- generation


def test_generate_equals_pipeline_generate_and_reports_progress(pipe, saga, clip_id, tmp_path):
    speaker = pipe.speakers[2]
    with client(pipe, tmp_path / "p", saga) as c:
        c.post("/api/clip", json={"clip": clip_id})
        c.put("/api/timeline", json={"timeline": TIMELINE})
        c.put("/api/settings", json={"seed": 3, "temperature": 0.7, "speaker": speaker})
        r = c.post("/api/generate", json={"name": "first try"})
        assert r.status_code == 200, r.text
        job = finish(c, r.json()["job"])
        assert job["state"] == "done" and job["progress"] == 1.0 and job["version"] == "v1"
        state = c.get("/api/project").json()
        motion = c.get("/api/versions/v1/motion").json()
    (version,) = state["versions"]
    assert version["id"] == "v1" and version["name"] == "first try"
    assert (version["seed"], version["temperature"], version["speaker"]) == (3, 0.7, speaker)
    assert version["timeline"] == TIMELINE and version["frames"] == motion["frames"]
    audio, sr = sf.read(tmp_path / "p" / "audio.wav", dtype="float32")
    words = [WordTiming(*w) for w in state["words"]]
    timeline = parse_timeline(TIMELINE, "t", pipe.schema)
    expected = pipe.generate(GenerationRequest(audio, sr, words, timeline, speaker, 3, 0.7))
    assert motion["frames"] == len(expected.positions) and motion["fps"] == 15
    np.testing.assert_allclose(np.asarray(motion["positions"]), expected.positions, atol=1e-4)
    stored = load_motion_npz(tmp_path / "p" / "versions" / "v1.npz")
    np.testing.assert_allclose(stored.positions, expected.positions, atol=1e-5)
    np.testing.assert_array_equal(stored.labels, expected.labels)
    assert stored.extra["seed"] == 3 and stored.extra["speaker"] == speaker
    assert stored.extra["temperature"] == 0.7 and stored.words == words


def test_generate_refuses_without_audio_while_busy_and_on_bad_words(pipe, saga, clip_id, tmp_path):
    with client(pipe, tmp_path / "p", saga) as c:
        assert "no audio" in error_of(c.post("/api/generate", json={}))
        c.post("/api/clip", json={"clip": clip_id})
        release = threading.Event()
        c.app.state.jobs.start(lambda report: release.wait(60) and None)
        try:
            assert "running" in error_of(c.post("/api/generate", json={}), 409)
        finally:
            release.set()
            c.app.state.jobs.join(60)
        word_timeline = {"words": [{"word": "zebra", "labels": {"phase_right": "stroke"}}]}
        c.put("/api/timeline", json={"timeline": word_timeline})
        assert "zebra" in error_of(c.post("/api/generate", json={}))
        error_of(c.post("/api/generate", json={"name": ""}))
        error_of(c.post("/api/generate", json={"colour": 1}))
        error_of(c.get("/api/jobs/nope"), 404)
        assert c.get("/api/project").json()["versions"] == []
        c.put("/api/timeline", json={"timeline": TIMELINE})  # a refused start used up no id
        assert finish(c, c.post("/api/generate").json()["job"])["version"] == "v1"


def test_a_failing_job_ends_in_state_error_with_one_line():
    from gesturegen.studio.jobs import INTERNAL_ERROR, JobRunner

    def bad_input(report):
        report(0.3, "working")
        raise UserError("audio.wav: unreadable audio\n(details)")

    runner = JobRunner()
    job = runner.start(bad_input)
    runner.join(30)
    assert runner.get(job.id).to_json() == {
        "state": "error",
        "progress": 0.3,
        "message": "audio.wav: unreadable audio (details)",
        "version": None,
    }
    job = runner.start(lambda report: 1 / 0)
    runner.join(30)
    assert runner.get(job.id).to_json()["message"] == INTERNAL_ERROR and not runner.busy


def test_versions_motion_explain_rename_delete(pipe, saga, clip_id, tmp_path):
    with client(pipe, tmp_path / "p", saga) as c:
        c.post("/api/clip", json={"clip": clip_id})
        c.put("/api/timeline", json={"timeline": TIMELINE})
        finish(c, c.post("/api/generate").json()["job"])
        motion = c.get("/api/versions/v1/motion").json()
        pos = np.asarray(motion["positions"])
        assert pos.shape == (motion["frames"], 53, 3)
        assert np.allclose(pos, np.round(pos, 4))
        k = 15  # t = 1.0 s: stroke overridden by prep, practice shaping, phrase iconic default
        ex = c.get(f"/api/versions/v1/explain?frame={k}").json()
        assert ex["frame"] == k and ex["time"] == pytest.approx(1.0)
        words = c.get("/api/project").json()["words"]
        assert ex["word"] == next((w[2] for w in words if w[0] <= 1.0 < w[1]), "")
        labels = {x["group"]: (x["value"], x["gloss"]) for x in ex["labels"]}
        assert list(labels) == list(pipe.schema.names)
        assert labels["phase_right"] == ("prep", "preparation")
        assert labels["practice_right"] == ("shaping", "shaping")
        assert labels["phrase_right"] == ("iconic", "iconic")
        assert labels["extent_left"] == ("none", "")
        assert labels["phase_left"] == ("unannotated", "")
        assert float(labels["entity_occurrence"][0]) > 0  # derived from spoken_entity at 2.0 s
        gt = c.get(f"/api/versions/ground_truth/explain?frame={k}").json()
        assert gt["frame"] == k and len(gt["labels"]) == pipe.schema.n_groups
        error_of(c.get(f"/api/versions/v1/explain?frame={motion['frames']}"))
        error_of(c.get("/api/versions/v1/explain?frame=x"))
        error_of(c.get("/api/versions/v1/explain"))
        error_of(c.get("/api/versions/v9/motion"), 404)
        # rename, delete
        state = c.patch("/api/versions/v1", json={"name": "  my  take "}).json()
        assert state["versions"][0]["name"] == "my take"
        error_of(c.patch("/api/versions/v1", json={"name": ""}))
        error_of(c.patch("/api/versions/v1", json={}))
        error_of(c.patch("/api/versions/v7", json={"name": "x"}), 404)
        assert c.delete("/api/versions/v1").json()["versions"] == []
        assert not (tmp_path / "p" / "versions" / "v1.npz").exists()
        error_of(c.delete("/api/versions/v1"), 404)
        error_of(c.get("/api/versions/v1/motion"), 404)
        # ids are never reused
        finish(c, c.post("/api/generate").json()["job"])
        assert [v["id"] for v in c.get("/api/project").json()["versions"]] == ["v2"]


def test_version_exports_read_back(pipe, saga, clip_id, tmp_path):
    from gesturegen.render.video import probe_video

    with client(pipe, tmp_path / "p") as c:
        c.post("/api/audio", files={"audio": ("a.wav", short_wav(saga, clip_id, 2.0), "audio/wav")})
        finish(c, c.post("/api/generate", json={"name": "short"}).json()["job"])
        stored = load_motion_npz(tmp_path / "p" / "versions" / "v1.npz")
        files = {}
        for fmt in ("npz", "json", "bvh", "mp4"):
            r = c.get(f"/api/versions/v1/export?format={fmt}")
            assert r.status_code == 200, r.text
            assert r.headers["content-disposition"] == f'attachment; filename="p-short.{fmt}"'
            files[fmt] = tmp_path / f"out.{fmt}"
            files[fmt].write_bytes(r.content)
        error_of(c.get("/api/versions/v1/export?format=gif"))
        error_of(c.get("/api/versions/v5/export?format=npz"), 404)
    npz = load_motion_npz(files["npz"])
    np.testing.assert_array_equal(npz.positions, stored.positions)
    doc = json.loads(files["json"].read_text("utf-8"))
    assert doc["n_frames"] == stored.n_frames and len(doc["frames"][0]) == 53
    positions, fps, names, _ = read_bvh(files["bvh"])
    assert fps == pytest.approx(15, rel=1e-6) and sorted(names) == sorted(UPPER_BODY.names)
    order = [names.index(n) for n in UPPER_BODY.names]  # the BVH lists joints depth first
    assert positions.shape == stored.positions.shape
    np.testing.assert_allclose(positions[:, order], stored.positions, atol=1e-3)
    video = probe_video(files["mp4"])
    assert video["frames"] == stored.n_frames and video["audio"] is True


# ----------------------------------------------------------------------------- the project folder


def test_a_reopened_project_restores_everything(pipe, saga, clip_id, tmp_path):
    project = tmp_path / "p"
    with client(pipe, project, saga) as c:
        c.post("/api/clip", json={"clip": clip_id})
        c.put("/api/timeline", json={"timeline": TIMELINE})
        c.put("/api/settings", json={"seed": 5, "temperature": 0.2})
        finish(c, c.post("/api/generate", json={"name": "a"}).json()["job"])
        finish(c, c.post("/api/generate", json={"name": "b"}).json()["job"])
        c.delete("/api/versions/v2")
        before = c.get("/api/project").json()
        motion = c.get("/api/versions/v1/motion").json()
    with client(pipe, project, saga) as c:
        after = c.get("/api/project").json()
        assert after == before
        assert c.get("/api/versions/v1/motion").json() == motion
        assert c.get("/api/versions/ground_truth/motion").status_code == 200
        finish(c, c.post("/api/generate").json()["job"])
        assert [v["id"] for v in c.get("/api/project").json()["versions"]] == ["v1", "v3"]


def test_a_corrupt_or_foreign_project_folder_is_one_clear_line(pipe, tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "project.json").write_text("{broken", "utf-8")
    with pytest.raises(UserError, match="project.json: not valid JSON"):
        create_studio_app(pipe, bad)
    (bad / "project.json").write_text(json.dumps({"format": "gesturegen-studio-project"}), "utf-8")
    with pytest.raises(UserError, match="project"):
        create_studio_app(pipe, bad)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.pdf").write_bytes(b"%PDF")
    with pytest.raises(UserError, match="not a studio project"):
        create_studio_app(pipe, foreign)
    good = tmp_path / "good"
    with client(pipe, good):
        pass
    (good / "timeline.json").write_text(json.dumps({"defaults": {"phase_right": "strok"}}), "utf-8")
    with pytest.raises(UserError, match="strok"):
        create_studio_app(pipe, good)


# ----------------------------------------------------------------------------- the command


def test_studio_command_refuses_bad_input_with_exit_code_2(tiny_run, tmp_path, capsys, monkeypatch):
    corpus, _, run = tiny_run
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "project.json").write_text("[]", "utf-8")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x", "utf-8")
    cases = [
        (["--checkpoint", str(tmp_path / "none")], "checkpoint"),
        (["--checkpoint", str(run), "--port", "70000"], "--port"),
        (["--checkpoint", str(run), "--project", str(a_file)], "folder"),
        (["--checkpoint", str(run), "--corpus", str(tmp_path / "nope")], "--corpus"),
        (["--checkpoint", str(run), "--corpus", str(tmp_path)], "splits.json"),
        (["--checkpoint", str(run), "--project", str(bad)], "project.json"),
    ]
    for args, needle in cases:
        assert main(["studio", *args, "--no-browser"]) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("gesturegen studio: error:") and needle in err and "\n" not in err
    import gesturegen.commands.studio as studio_cmd

    monkeypatch.setattr(studio_cmd, "missing_packages", lambda: ["uvicorn"])
    assert main(["studio", "--checkpoint", str(run)]) == 2
    assert 'pip install "gesturegen[studio]"' in capsys.readouterr().err


def test_studio_command_builds_the_app_and_serves_it(tiny_run, tmp_path, monkeypatch):
    import gesturegen.studio.server as server

    corpus, _, run = tiny_run
    calls = []
    monkeypatch.setattr(
        server, "run_studio", lambda app, host, port, **kw: calls.append((app, host, port, kw))
    )
    monkeypatch.chdir(tmp_path)
    assert main(["studio", "--checkpoint", str(run), "--corpus", str(corpus / "saga")]) == 0
    app, host, port, kw = calls[-1]
    assert (host, port, kw["open_browser"]) == ("127.0.0.1", 8770, True)
    assert app.state.project.root == Path("gesturegen-studio")
    assert (tmp_path / "gesturegen-studio" / "project.json").is_file()
    argv = ["--project", "p2", "--port", "0", "--host", "0.0.0.0", "--no-browser"]
    assert main(["studio", "--checkpoint", str(run), *argv]) == 0
    app, host, port, kw = calls[-1]
    assert (host, port, kw["open_browser"]) == ("0.0.0.0", 0, False)
    assert app.state.corpus is None


def test_run_studio_serves_on_a_free_port_and_opens_the_browser(pipe, tmp_path, monkeypatch):
    import httpx

    import gesturegen.studio.server as server

    opened, ready = [], threading.Event()
    monkeypatch.setattr(server.webbrowser, "open", lambda url: opened.append(url) or True)
    box = {}

    def on_ready(url, srv):
        box["url"], box["server"] = url, srv
        ready.set()

    app = create_studio_app(pipe, tmp_path / "p")
    thread = threading.Thread(
        target=server.run_studio,
        args=(app, "127.0.0.1", 0),
        kwargs={"open_browser": True, "on_ready": on_ready, "log_level": "warning"},
        daemon=True,
    )
    thread.start()
    try:
        assert ready.wait(60), "the studio server did not start"
        assert opened == [box["url"]] and box["url"].startswith("http://127.0.0.1:")
        info = httpx.get(box["url"] + "api/info", timeout=30).json()
        assert info["model"] == pipe.cfg.name
        assert httpx.get(box["url"], timeout=30).status_code == 200
    finally:
        if "server" in box:
            box["server"].should_exit = True
        thread.join(30)
    assert not thread.is_alive()


# ----------------------------------------------------------------------------- timeline export


WORDS = [
    WordTiming(0.5, 0.9, "the"),
    WordTiming(1.0, 1.6, "Church"),
    WordTiming(2.0, 2.4, "church"),
]
RICH = {
    "intervals": [
        {
            "start": 0.2,
            "end": 2.0,
            "labels": {"phase_right": "stroke", "practice_right": "shaping"},
        },
        {"start": 1.0, "end": 1.5, "labels": {"phase_right": "prep"}},
        {"start": 3.0, "end": 4.0, "labels": {"spoken_entity": "church", "hand_shape_left": "5"}},
        {"start": 4.5, "end": 5.0, "labels": {"extent_right": "0", "gesture_position_left": "on"}},
    ],
    "words": [
        {"word": "church", "occurrence": 2, "pad_before": 0.1, "labels": {"extent_right": "LARGE"}}
    ],
    "defaults": {"phrase_right": "iconic", "wrist_distance_left": "none"},
}


@pytest.mark.parametrize("fmt", ["yaml", "json", "eaf"])
def test_timeline_export_round_trips_through_load_timeline(fmt, tmp_path):
    schema = load_schema()
    n, fps = 90, 15
    original = parse_timeline(RICH, "rich", schema)
    ref = rasterise(original, WORDS, n, fps, schema)
    for source in (RICH, original):  # the JSON object and the parsed record
        path = write_timeline(tmp_path / f"t.{fmt}", source, words=WORDS, duration=n / fps)
        back = load_timeline(path, schema)
        assert back.groups == original.groups
        np.testing.assert_array_equal(rasterise(back, WORDS, n, fps, schema), ref)
        if fmt != "eaf":  # the text formats keep the entries themselves
            assert [(s.group, s.value, s.start, s.end) for s in back.intervals] == [
                (s.group, s.value, s.start, s.end) for s in original.intervals
            ]
            assert back.defaults == original.defaults
            assert [(w.word, w.occurrence, w.labels) for w in back.words] == [
                (w.word, w.occurrence, w.labels) for w in original.words
            ]
    if fmt == "eaf":
        import pympi

        eaf = pympi.Elan.Eaf(str(tmp_path / "t.eaf"))
        names = set(eaf.get_tier_names())
        assert {"R.G.Right.Phase", "R.G.Left.HandShapeShape", "spoken_entity", "R.S.Form"} <= names
        with pytest.raises(UserError, match="duration"):
            write_timeline(tmp_path / "x.eaf", RICH, words=WORDS)
        with pytest.raises(UserError, match="church"):
            write_timeline(tmp_path / "x.eaf", RICH, duration=6.0)
    assert not list(tmp_path.glob("*.tmp"))


def test_timeline_to_json_keeps_annotated_empty_groups_and_clip_labels_round_trip(saga):
    schema = load_schema()
    from gesturegen.records import Timeline

    empty = Timeline("eaf", groups=("phase_left",))
    data = timeline_to_json(empty, schema)
    assert data == {"intervals": [], "words": [], "defaults": {"phase_left": "none"}}
    table_ = rasterise(parse_timeline(data, "t", schema), (), 10, 15, schema)
    assert (table_[schema.group("phase_left").index] == 0).all()
    for cid in list_clips(saga)[:3]:
        clip = read_clip(saga / cid)
        if clip.labels is None:
            continue
        data = label_intervals_to_json(clip.labels, schema, clip.annotated_groups)
        n = round(clip.duration * 15)
        ref = rasterise(clip.labels, clip.words, n, 15, schema, clip.annotated_groups)
        got = rasterise(parse_timeline(data, cid, schema), clip.words, n, 15, schema)
        np.testing.assert_array_equal(got, ref)


def test_waveform_peaks_are_the_min_and_max_of_each_bin():
    sr = 1000
    audio = np.zeros(2050, np.float32)
    audio[5] = 0.8
    audio[25] = -0.5
    audio[2049] = 0.3
    peaks = waveform_peaks(audio, sr, bins_per_second=50)  # 20 samples per bin
    assert peaks.shape == (103, 2)
    np.testing.assert_allclose(peaks[0], [0.0, 0.8])
    np.testing.assert_allclose(peaks[1], [-0.5, 0.0])
    np.testing.assert_allclose(peaks[-1], [0.0, 0.3])
    assert waveform_peaks(np.zeros(0), sr).shape == (0, 2)
