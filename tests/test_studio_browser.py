"""The studio page in a real headless Chromium (issue 14): score a stroke, generate, look.

The studio app runs under uvicorn on the tiny run; the page picks a test clip of the corpus,
imports a starting timeline, generates version A, draws a ``phase_right`` interval with real
mouse actions, sets it to ``stroke`` in the value chooser and generates version B. Then: the 3D
canvas shows the figure, the right wrist moves more inside the interval in B than in A, the
explain table shows ``stroke`` there, and a reload restores the interval (autosave).

The starting timeline (found with the Python API on the tiny run, see ``docs/studio.md``): the
phase, practice and phrase groups of both hands annotated as "nothing", the other groups left
out, the clip's own speaker. The tiny model then keeps the right hand at rest (about 0.0006 per
frame) and a lone ``phase_right: stroke`` over 2-4 s raises its speed 13-22 times (every span
with start 1.8-2.2 s and end 3.8-4.2 s). The clip's own labels would not do: next to them a
lone phase label hardly changes the motion (mostly about 1 time, at most 2), since in the
training data a stroke always comes with its practice and phrase.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")
pytest.importorskip("selenium")

import httpx  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

from browser_support import chromium, save_screenshot, wait_for  # noqa: E402
from gesturegen.evaluation.steering import wrist_speed  # noqa: E402
from gesturegen.io.corpus_folder import read_meta, read_splits  # noqa: E402
from gesturegen.pipeline import GesturePipeline  # noqa: E402
from gesturegen.serving import ServeLimits  # noqa: E402
from gesturegen.serving.server import uvicorn_config  # noqa: E402
from gesturegen.studio.app import create_studio_app  # noqa: E402

pytestmark = pytest.mark.xdist_group("tiny_run")

ROOT = Path(__file__).resolve().parents[1]
STROKE = (2.0, 4.0)  # seconds: where the test draws the phase_right stroke
START_TIMELINE = {
    "defaults": {
        f"{g}_{h}": "none" for g in ("phase", "practice", "phrase") for h in ("right", "left")
    }
}
MIN_SPEEDUP = 3.0  # B's right-wrist speed over A's inside the interval (13-22 measured)


class LiveStudio:
    """The studio app under uvicorn on a free localhost port, in a background thread."""

    def __init__(self, app):
        import uvicorn

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        config = uvicorn_config(app, "127.0.0.1", self.port, ServeLimits(), "warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> LiveStudio:
        self.thread.start()
        wait_for(lambda: self.server.started, 30, "uvicorn to start")
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(15)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def get(self, path: str) -> dict:
        """A JSON answer of the API (raises on an error status)."""
        r = httpx.get(self.url + path, timeout=60)
        r.raise_for_status()
        return r.json()


# ----------------------------------------------------------------------------- page helpers

JS_READY = "return !!(window.studio && (window.studio.ready || window.studio.error))"

# pixels of the 3D canvas (drawn into a 2D canvas): distinct colours, blue (A) and orange (B)
JS_PIXELS = """
const src = document.getElementById('viewer');
window.studio.viewer.renderNow();
const c = document.createElement('canvas');
c.width = src.width; c.height = src.height;
const g = c.getContext('2d');
g.drawImage(src, 0, 0);
const d = g.getImageData(0, 0, c.width, c.height).data;
const colours = new Set();
let blue = 0, orange = 0;
for (let i = 0; i < d.length; i += 4) {
  const [r, gr, b] = [d[i], d[i + 1], d[i + 2]];
  colours.add((r << 16) | (gr << 8) | b);
  if (b - r > 60 && b > 120) blue++;
  if (r - b > 60 && r > 120) orange++;
}
return {colours: colours.size, blue, orange, width: c.width, height: c.height};
"""


def open_page(driver, studio: LiveStudio) -> None:
    """Open the page and wait until it shows the project."""
    driver.get(studio.url + "/")
    wait_for(lambda: driver.execute_script(JS_READY), 30, "the page to load")
    error = driver.execute_script("return window.studio.error || null")
    assert error is None, error


def page_message(driver) -> str:
    """The line in the page's message bar ('' when hidden)."""
    return driver.execute_script(
        "const m = document.getElementById('message');"
        "return m.hidden ? '' : document.getElementById('message-text').textContent"
    )


def n_versions(driver) -> int:
    """Versions the page lists (-1 while a generation runs)."""
    return driver.execute_script(
        "const s = window.studio; return s.job ? -1 : s.project.versions.length"
    )


def generate(driver, before: int) -> str:
    """Press Generate and wait for the new version; returns its id."""
    driver.find_element(By.ID, "generate").click()
    wait_for(
        lambda: n_versions(driver) == before + 1,
        60,
        f"version {before + 1} ({page_message(driver)})",
    )
    return driver.execute_script("return window.studio.project.versions.at(-1).id")


def stroke_intervals(timeline: dict) -> list[tuple[float, float]]:
    """``(start, end)`` of the ``phase_right: stroke`` intervals of a timeline JSON object."""
    return [
        (iv["start"], iv["end"])
        for iv in timeline["intervals"]
        if iv["labels"].get("phase_right") == "stroke"
    ]


def drag_on_lane(driver, lane, t0: float, t1: float) -> None:
    """A real mouse drag on ``lane`` from time ``t0`` to ``t1`` (seconds)."""
    x0, x1 = (
        driver.execute_script("return window.studio.editor.clientX(arguments[0])", t)
        for t in (t0, t1)
    )
    rect = driver.execute_script("return arguments[0].getBoundingClientRect().toJSON()", lane)
    centre = rect["left"] + rect["width"] / 2
    chain = ActionChains(driver)
    chain.move_to_element_with_offset(lane, int(round(x0 - centre)), 0).click_and_hold()
    step = (x1 - x0) / 3
    for _ in range(3):
        chain.move_by_offset(int(round(step)), 0)
    chain.release().perform()


def click_ruler_at(driver, t: float) -> None:
    """A real mouse click on the time axis at ``t`` seconds (seeks there)."""
    ruler = driver.find_element(By.ID, "ruler")
    x = driver.execute_script("return window.studio.editor.clientX(arguments[0])", t)
    rect = driver.execute_script("return arguments[0].getBoundingClientRect().toJSON()", ruler)
    dx = int(round(x - (rect["left"] + rect["width"] / 2)))
    ActionChains(driver).move_to_element_with_offset(ruler, dx, 0).click().perform()


def right_wrist_speed(motion: dict, joint: int, span: tuple[float, float]) -> float:
    """Mean frame-to-frame speed of ``joint`` over the frames inside ``span`` (seconds)."""
    positions = np.asarray(motion["positions"], np.float64)  # (T, J, 3)
    fps = float(motion["fps"])
    frames = slice(int(np.ceil(span[0] * fps)), int(np.floor(span[1] * fps)) + 1)
    return wrist_speed(positions, joint, frames)


# ----------------------------------------------------------------------------- the test


@pytest.fixture(scope="module")
def studio(tiny_run, tmp_path_factory):
    """``(LiveStudio, saga corpus dir)``: the app on a new project folder of the tiny run."""
    corpus, _, run = tiny_run
    project = tmp_path_factory.mktemp("studio-project")
    app = create_studio_app(GesturePipeline.from_checkpoint(run), project, corpus / "saga")
    with LiveStudio(app) as server:
        yield server, corpus / "saga"


def test_score_a_stroke_generate_and_look(studio, tmp_path):
    server, saga = studio
    clip = sorted(c for c, s in read_splits(saga).items() if s == "test")[0]
    speaker = read_meta(saga / clip / "meta.json")["speaker"]
    start_file = tmp_path / "start.json"
    start_file.write_text(json.dumps(START_TIMELINE), "utf-8")
    info = server.get("/api/info")
    right_wrist = info["hands"]["right_wrist"]
    with chromium() as d:
        open_page(d, server)
        # load: a test clip of the corpus; its labels become the score
        d.find_element(By.ID, "load-clip").click()
        row = wait_for(
            lambda: d.find_elements(By.CSS_SELECTOR, f'[data-clip="{clip}"]'), 20, "clips"
        )
        row[0].click()
        wait_for(
            lambda: d.find_elements(By.CSS_SELECTOR, '[data-lane="phase_right"] [data-interval]'),
            30,
            "the clip's labels on the phase_right lane",
        )
        # the starting timeline (import) and the clip's speaker (settings)
        d.find_element(By.ID, "timeline-file").send_keys(str(start_file))
        wait_for(
            lambda: (
                d.execute_script("return window.studio.store.text()")
                == json.dumps(
                    {"intervals": [], "words": [], **START_TIMELINE}, separators=(",", ":")
                )
            ),
            20,
            "the imported timeline",
        )
        assert not d.find_elements(By.CSS_SELECTOR, "[data-interval]")
        Select(d.find_element(By.ID, "set-speaker")).select_by_value(speaker)
        wait_for(
            lambda: server.get("/api/project")["settings"]["speaker"] == speaker, 20, "speaker"
        )

        version_a = generate(d, 0)

        # draw a phase_right interval with the mouse, set it to stroke in the value chooser
        lane = d.find_element(By.CSS_SELECTOR, '[data-lane="phase_right"]')
        drag_on_lane(d, lane, *STROKE)
        drawn = wait_for(
            lambda: d.find_elements(By.CSS_SELECTOR, '[data-lane="phase_right"] [data-interval]'),
            10,
            "the drawn interval",
        )
        assert len(drawn) == 1 and drawn[0].get_attribute("data-interval") == "phase_right:0"
        d.find_element(By.CSS_SELECTOR, '[data-testid="value-choice"][data-value="stroke"]').click()
        wait_for(
            lambda: d.find_elements(
                By.CSS_SELECTOR, '[data-lane="phase_right"] [data-value="stroke"]'
            ),
            10,
            "the stroke value on the lane",
        )
        version_b = generate(d, 1)

        # the server got the interval (autosave) and B was generated from it
        project = server.get("/api/project")
        spans = stroke_intervals(project["timeline"])
        assert len(spans) == 1, project["timeline"]
        span = spans[0]
        assert abs(span[0] - STROKE[0]) < 0.1 and abs(span[1] - STROKE[1]) < 0.1, span
        by_id = {v["id"]: v for v in project["versions"]}
        assert stroke_intervals(by_id[version_b]["timeline"]) == [span]
        assert stroke_intervals(by_id[version_a]["timeline"]) == []

        # (2) the right wrist moves more inside the interval in B than in A
        speed_a = right_wrist_speed(
            server.get(f"/api/versions/{version_a}/motion"), right_wrist, span
        )
        speed_b = right_wrist_speed(
            server.get(f"/api/versions/{version_b}/motion"), right_wrist, span
        )
        assert speed_b > MIN_SPEEDUP * speed_a, (speed_a, speed_b)

        # the explain table at a frame inside the interval (a click on the time axis)
        mid = (span[0] + span[1]) / 2
        click_ruler_at(d, mid)
        wait_for(
            lambda: (
                d.execute_script(
                    "const r = document.querySelector('#explain tr[data-group=\"phase_right\"]');"
                    "return r && r.dataset.value"
                )
                == "stroke"
            ),
            20,
            "stroke in the explain table",
        )
        frame = d.execute_script("return window.studio.explain.last.frame")
        assert span[0] * info["fps"] <= frame <= span[1] * info["fps"]

        # (1) the 3D view is not blank: A (blue) and B (orange) side by side
        Select(d.find_element(By.ID, "view-mode")).select_by_value("side")
        d.find_element(By.CSS_SELECTOR, '[data-lane="phase_right"] [data-value="stroke"]').click()
        time.sleep(0.5)  # let the figures load and the page settle for the screenshot
        pixels = d.execute_script(JS_PIXELS)
        area = pixels["width"] * pixels["height"]
        assert pixels["colours"] > 20, pixels
        assert pixels["blue"] > area * 1e-4 and pixels["orange"] > area * 1e-4, pixels
        errors = d.execute_script(
            "return window.studio.messages.history.filter((m) => m.kind === 'error')"
            ".map((m) => m.text)"
        )
        assert errors == []
        save_screenshot(d, tmp_path / "studio.png")
        if os.environ.get("GESTUREGEN_SAVE_SCREENSHOTS") == "1":
            save_screenshot(d, ROOT / "docs" / "images" / "studio.png")

        # reopening the page restores the interval (autosave) and the versions
        d.refresh()
        wait_for(lambda: d.execute_script(JS_READY), 30, "the page to reload")
        restored = d.execute_script("return window.studio.store.json()")
        assert stroke_intervals(restored) == [span]
        assert d.find_elements(By.CSS_SELECTOR, '[data-lane="phase_right"] [data-value="stroke"]')
        items = d.find_elements(By.CSS_SELECTOR, '[data-testid="version-item"]')
        assert {i.get_attribute("data-version") for i in items} >= {version_a, version_b}


def test_plan_from_the_words_fills_the_score_and_undo_restores_it(tiny_run, tmp_path):
    """Timeline ▸ Plan from the words: the score becomes the planned gestures (the lanes show
    strokes on both hands), the server saved it, and Ctrl+Z brings the clip's score back."""
    from selenium.webdriver.common.keys import Keys

    from gesturegen.corpora.speech_plan import planned_timeline_json

    corpus, _, run = tiny_run
    saga = corpus / "saga"
    clip = sorted(c for c, s in read_splits(saga).items() if s == "test")[0]
    app = create_studio_app(
        GesturePipeline.from_checkpoint(run), tmp_path / "p", saga, planner=planned_timeline_json
    )
    with LiveStudio(app) as server, chromium() as d:
        open_page(d, server)
        d.find_element(By.ID, "load-clip").click()
        wait_for(lambda: d.find_elements(By.CSS_SELECTOR, f'[data-clip="{clip}"]'), 20, "clips")[
            0
        ].click()
        wait_for(lambda: server.get("/api/project")["audio"], 30, "the clip's audio")
        before = wait_for(
            lambda: d.execute_script("return window.studio.store.text()"), 20, "the clip's score"
        )
        d.find_element(By.ID, "timeline-menu-button").click()
        d.find_element(By.ID, "plan-timeline").click()
        wait_for(lambda: "planned from the words" in page_message(d), 30, "the planned score")
        for hand in ("right", "left"):
            wait_for(
                lambda hand=hand: d.find_elements(
                    By.CSS_SELECTOR, f'[data-lane="phase_{hand}"] [data-value="stroke"]'
                ),
                10,
                f"planned strokes on phase_{hand}",
            )
        saved = stroke_intervals(server.get("/api/project")["timeline"])
        shown = stroke_intervals(d.execute_script("return window.studio.store.json()"))
        assert saved and [(round(a, 3), round(b, 3)) for a, b in saved] == shown
        d.find_element(By.TAG_NAME, "body").send_keys(Keys.CONTROL, "z")
        wait_for(
            lambda: d.execute_script("return window.studio.store.text()") == before,
            10,
            "Ctrl+Z back to the clip's score",
        )
