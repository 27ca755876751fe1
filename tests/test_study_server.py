"""The rater-facing study app (``study serve``) through its HTTP API, on small made studies.

The studies are made once per module from a tiny generated corpus (3-s clips): condition
``groundtruth`` is the corpus folder, condition ``systemx`` a folder of ``<clip>.npz`` whose
``audio`` entry points at the corpus speech.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

from fastapi.testclient import TestClient  # noqa: E402

from gesturegen.io.corpus_folder import list_clips  # noqa: E402
from gesturegen.io.motion_file import save_motion_npz  # noqa: E402
from gesturegen.study.layout import open_db, read_design, read_responses  # noqa: E402
from gesturegen.study.make import make_study  # noqa: E402
from gesturegen.study.server import CONTROL_QUESTION, create_study_app  # noqa: E402
from helpers_corpus import make_corpus, smooth_motion  # noqa: E402

CONDITIONS = ("groundtruth", "systemx")
CODE = "C0MPL3TE"


def _conditions(root: Path) -> dict[str, Path]:
    corpus = make_corpus(root, "corpus", n_clips=2, seconds=3.0, seed=3)
    model = root / "generated"
    rng = np.random.default_rng(7)
    for clip in list_clips(corpus):
        save_motion_npz(
            model / f"{clip}.npz",
            smooth_motion(45, 15.0, rng, amp=0.05),
            15.0,
            extra={"audio": f"../corpus/{clip}/audio.wav"},
        )
    return {CONDITIONS[0]: corpus, CONDITIONS[1]: model}


@pytest.fixture(scope="module")
def studies(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("study_server")
    conds = _conditions(root)
    out = {}
    for kind in ("pairwise", "rating"):
        out[kind] = make_study(root / kind, kind, conds, seed=1, progress=False).path
    out["match"] = make_study(
        root / "match", "match", conds, seed=2, control=True, progress=False
    ).path
    return out


def _client(study_dir: Path) -> TestClient:
    return TestClient(create_study_app(study_dir, completion_code=CODE))


def _answer_all(client: TestClient, rater: str, value: float = 1) -> list[dict]:
    """Answer every remaining trial of ``rater`` with ``value``; returns the trials seen."""
    seen = []
    while True:
        trial = client.get(f"/api/rater/{rater}/trial").json()
        if trial["done"]:
            return seen
        seen.append(trial)
        r = client.post(
            f"/api/rater/{rater}/answer",
            json={"trial_id": trial["trial_id"], "value": value, "rt_ms": 1234},
        )
        assert r.status_code == 200, r.text


def test_raters_get_sequences_round_robin_and_trials_in_order(studies):
    study = studies["pairwise"]
    design = read_design(study)
    client = _client(study)
    n_seq = len(design.sequences)
    for r in range(n_seq + 1):
        created = client.post("/api/rater").json()
        seq = design.sequences[r % n_seq]
        assert created["trials"] == len(seq) and created["next"] == 0
        assert not created["finished"]
        seen = _answer_all(client, created["rater"])
        assert [t["trial_id"] for t in seen] == seq
        assert [t["index"] for t in seen] == list(range(len(seq)))
        assert all(t["total"] == len(seq) for t in seen)
        for t in seen:
            stimuli = design.trials[t["trial_id"]].stimuli
            assert t["videos"] == [f"stimuli/{s}.mp4" for s in stimuli]
            assert t["question"] == design.question
        done = client.get(f"/api/rater/{created['rater']}/trial").json()
        assert done == {"done": True, "index": len(seq), "total": len(seq), "completion_code": CODE}
    conn = open_db(study)
    rows = conn.execute("SELECT sequence, finished FROM raters ORDER BY started").fetchall()
    conn.close()
    assert [s for s, _ in rows][-(n_seq + 1) :] == [*range(n_seq), 0]
    assert all(f is not None for _, f in rows)


def test_a_rater_resumes_at_the_first_unanswered_trial(studies):
    study = studies["pairwise"]
    client = _client(study)
    rater = client.post("/api/rater").json()["rater"]
    for _ in range(2):
        trial = client.get(f"/api/rater/{rater}/trial").json()
        client.post(f"/api/rater/{rater}/answer", json={"trial_id": trial["trial_id"], "value": -1})
    again = _client(study)  # a new app on the same folder: a restarted server
    assert again.get(f"/api/rater/{rater}").json()["next"] == 2
    resumed = again.post("/api/rater", json={"rater": rater}).json()
    assert resumed["next"] == 2 and resumed["rater"] == rater
    assert again.get(f"/api/rater/{rater}/trial").json()["index"] == 2
    external = again.post("/api/rater", json={"rater": "prolific_5f3a"}).json()
    assert external["rater"] == "prolific_5f3a" and external["next"] == 0


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"trial_id": "T9999", "value": 1}, "not in this rater's sequence"),
        ({"value": 1}, "'trial_id' must be a string"),
        ({"trial_id": None, "value": 1}, "'trial_id' must be a string"),
        ({"trial_id": "CURRENT"}, "'value' is required"),
        ({"trial_id": "CURRENT", "value": 3}, "outside -2..2"),
        ({"trial_id": "CURRENT", "value": -2.5}, "outside -2..2"),
        ({"trial_id": "CURRENT", "value": 0.5}, "whole number"),
        ({"trial_id": "CURRENT", "value": True}, "must be a number"),
        ({"trial_id": "CURRENT", "value": "1"}, "must be a number"),
        ({"trial_id": "CURRENT", "value": 1, "rt_ms": -5}, "rt_ms"),
        ({"trial_id": "LATER", "value": 1}, "not the current one"),
    ],
)
def test_answers_are_validated(studies, body, message):
    study = studies["pairwise"]
    client = _client(study)
    rater = client.post("/api/rater").json()["rater"]
    current = client.get(f"/api/rater/{rater}/trial").json()["trial_id"]
    own = next(s for s in read_design(study).sequences if s[0] == current)
    names = {"CURRENT": current, "LATER": own[1]}
    body = {k: names.get(v, v) if k == "trial_id" else v for k, v in body.items()}
    r = client.post(f"/api/rater/{rater}/answer", json=body)
    assert r.status_code == 400
    assert message in r.json()["error"] and "\n" not in r.json()["error"]
    assert client.get(f"/api/rater/{rater}").json()["next"] == 0  # nothing stored


def test_repeated_and_changed_answers_unknown_raters_and_bad_bodies(studies):
    client = _client(studies["pairwise"])
    rater = client.post("/api/rater").json()["rater"]
    trial = client.get(f"/api/rater/{rater}/trial").json()["trial_id"]
    first = client.post(f"/api/rater/{rater}/answer", json={"trial_id": trial, "value": 2})
    assert first.status_code == 200 and first.json()["next"] == 1
    repeat = client.post(f"/api/rater/{rater}/answer", json={"trial_id": trial, "value": 2})
    assert repeat.status_code == 200 and repeat.json()["next"] == 1  # a resent request
    changed = client.post(f"/api/rater/{rater}/answer", json={"trial_id": trial, "value": -2})
    assert changed.status_code == 400 and "already answered" in changed.json()["error"]
    stored = [r for r in read_responses(studies["pairwise"]) if r.rater_id == rater]
    assert [(r.trial_id, r.value, r.position) for r in stored] == [(trial, 2.0, 0)]
    assert client.get("/api/rater/nobody/trial").status_code == 404
    assert "unknown" in client.post("/api/rater/nobody/answer", json={}).json()["error"]
    bad = client.post(f"/api/rater/{rater}/answer", content=b"{not json")
    assert bad.status_code == 400 and bad.json()["error"] == "request body is not JSON"
    assert client.post("/api/rater", json=[1, 2]).status_code == 400
    assert client.post("/api/rater", json={"rater": "../../etc"}).status_code == 400
    assert client.post("/api/rater", content=b"x" * 5000).status_code == 400


def test_rating_answers_use_the_0_to_100_scale(studies):
    client = _client(studies["rating"])
    assert client.get("/api/study").json()["scale"] == {"kind": "slider", "min": 0, "max": 100}
    rater = client.post("/api/rater").json()["rater"]
    trial = client.get(f"/api/rater/{rater}/trial").json()
    assert len(trial["videos"]) == 1
    for bad in (-1, 100.5):
        r = client.post(
            f"/api/rater/{rater}/answer", json={"trial_id": trial["trial_id"], "value": bad}
        )
        assert r.status_code == 400 and "outside 0..100" in r.json()["error"]
    ok = client.post(
        f"/api/rater/{rater}/answer", json={"trial_id": trial["trial_id"], "value": 62.5}
    )
    assert ok.status_code == 200
    assert [r.value for r in read_responses(studies["rating"]) if r.rater_id == rater] == [62.5]


def test_control_trials_show_one_video_and_two_descriptions(studies):
    client = _client(studies["match"])
    design = read_design(studies["match"])
    rater = client.post("/api/rater").json()["rater"]
    seen = _answer_all(client, rater, value=0)
    control = [t for t in seen if t["descriptions"]]
    pairs = [t for t in seen if not t["descriptions"]]
    assert control and pairs
    for t in control:
        assert len(t["videos"]) == 1 and len(t["descriptions"]) == 2
        assert t["question"] == CONTROL_QUESTION
        assert tuple(t["descriptions"]) == design.trials[t["trial_id"]].descriptions
    assert all(len(t["videos"]) == 2 and t["question"] == design.question for t in pairs)


PRIVATE_PATHS = [
    "/private/key.json",
    "/private/sources.json",
    "/stimuli/../private/key.json",
    "/stimuli/%2e%2e/private/key.json",
    "/stimuli/%2e%2e%2fprivate%2fkey.json",
    "/stimuli/..%2fprivate%2fkey.json",
    "/static/../private/key.json",
    "/static/%2e%2e%2f%2e%2e%2fprivate%2fkey.json",
    "/static/index.html/../../private/key.json",
    "/%2e%2e/private/key.json",
    "/study.json",
    "/responses.sqlite",
    "/stimuli/",
    "/stimuli/S0001.mp4.bak",
    "/stimuli/key.json",
    "/static/",
    "/docs",
    "/openapi.json",
]


@pytest.mark.parametrize("path", PRIVATE_PATHS)
def test_private_files_and_path_tricks_get_404(studies, path):
    client = _client(studies["pairwise"])
    r = client.get(path)
    assert r.status_code == 404, f"{path}: {r.status_code}"
    assert b"conditions" not in r.content and b"stimuli" not in r.content


def test_no_served_byte_names_a_condition_or_a_clip(studies):
    """The page, its files, every API answer of a whole session and every video."""
    for kind, study in studies.items():
        client = _client(study)
        clips = list_clips(study.parent / "corpus")
        bodies = [client.get(p).content for p in ("/", "/static/study.js", "/static/study.css")]
        bodies.append(client.get("/api/study").content)
        created = client.post("/api/rater")
        bodies.append(created.content)
        rater = created.json()["rater"]
        while True:
            trial = client.get(f"/api/rater/{rater}/trial")
            bodies.append(trial.content)
            if trial.json()["done"]:
                break
            for url in trial.json()["videos"]:
                video = client.get(f"/{url}")
                assert video.status_code == 200 and video.headers["content-type"] == "video/mp4"
                bodies.append(video.content)
            value = 50 if kind == "rating" else 1
            answer = client.post(
                f"/api/rater/{rater}/answer",
                json={"trial_id": trial.json()["trial_id"], "value": value},
            )
            bodies.append(answer.content)
        for name in (*CONDITIONS, *clips, "corpus", "generated"):
            hits = [i for i, b in enumerate(bodies) if name.encode() in b.lower()]
            assert not hits, f"{kind}: {name!r} in served bodies {hits}"


def test_videos_support_range_requests(studies):
    client = _client(studies["pairwise"])
    name = next(iter(read_design(studies["pairwise"]).stimuli.values()))
    r = client.get(f"/{name}", headers={"Range": "bytes=0-99"})
    assert r.status_code == 206 and len(r.content) == 100


def test_concurrent_raters_each_store_their_whole_sequence(studies):
    study = studies["rating"]
    design = read_design(study)
    app = create_study_app(study)
    before = {r.rater_id for r in read_responses(study)}
    results: dict[int, tuple[str, list[str]]] = {}
    errors: list[BaseException] = []

    def rater(i: int) -> None:
        try:
            client = TestClient(app)
            rid = client.post("/api/rater").json()["rater"]
            seen = _answer_all(client, rid, value=10 * i)
            results[i] = (rid, [t["trial_id"] for t in seen])
        except BaseException as exc:  # reported in the main thread
            errors.append(exc)

    threads = [threading.Thread(target=rater, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    assert len(results) == 6
    responses = [r for r in read_responses(study) if r.rater_id not in before]
    conn = open_db(study)
    seq_of = dict(conn.execute("SELECT rater_id, sequence FROM raters").fetchall())
    conn.close()
    for i, (rid, trials) in results.items():
        mine = [r for r in responses if r.rater_id == rid]
        assert [r.trial_id for r in mine] == trials == design.sequences[seq_of[rid]]
        assert [r.position for r in mine] == list(range(len(trials)))
        assert {r.value for r in mine} == {10.0 * i} and all(r.source == "human" for r in mine)
    assert len({seq_of[rid] for rid, _ in results.values()}) == min(6, len(design.sequences))
