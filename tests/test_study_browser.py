"""The study page in real headless Chromium: consent, two trials through the page's controls,
the answers in ``responses.sqlite``, and resuming after a reload.

The study (pairwise, 2-s clips) is served by uvicorn in a background thread on a free port.
"""

from __future__ import annotations

import socket
import threading
from pathlib import Path

import numpy as np
import pytest

from browser_support import chromium, save_screenshot, wait_for
from gesturegen.io.corpus_folder import list_clips
from gesturegen.io.motion_file import save_motion_npz
from gesturegen.study.layout import open_db, read_design
from gesturegen.study.make import make_study
from helpers_corpus import make_corpus, smooth_motion

pytest.importorskip("fastapi")
uvicorn = pytest.importorskip("uvicorn")
pytest.importorskip("selenium")

from selenium.webdriver.common.by import By  # noqa: E402

from gesturegen.study.server import create_study_app  # noqa: E402


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study_browser")
    corpus = make_corpus(root, "corpus", n_clips=2, seconds=2.0, seed=8)
    generated = root / "generated"
    rng = np.random.default_rng(4)
    for clip in list_clips(corpus):
        save_motion_npz(
            generated / f"{clip}.npz",
            smooth_motion(30, 15.0, rng, amp=0.05),
            15.0,
            extra={"audio": f"../corpus/{clip}/audio.wav"},
        )
    conds = {"capture": corpus, "generated": generated}
    return make_study(root / "study", "pairwise", conds, seed=1, progress=False).path


class _Served:
    """The study app under uvicorn on a free localhost port, in a background thread."""

    def __init__(self, study_dir: Path):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        app = create_study_app(study_dir, completion_code="DONE42")
        config = uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> str:
        self.thread.start()
        wait_for(lambda: self.server.started, 30, "uvicorn to start")
        return f"http://127.0.0.1:{self.port}/"

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(30)


def _state(driver) -> str:
    return driver.find_element(By.TAG_NAME, "body").get_attribute("data-state")


def _answer_on_the_page(driver, value: int) -> str:
    """Play both videos to the end, pick ``value``, press Next; returns the trial id."""
    section = driver.find_element(By.ID, "trial")
    trial_id = section.get_attribute("data-trial-id")
    next_button = driver.find_element(By.ID, "next")
    assert not next_button.is_enabled()  # nothing watched yet
    driver.find_element(By.CSS_SELECTOR, f"input[name=choice][value='{value}']").click()
    assert not next_button.is_enabled()  # answered, but the videos are not watched
    for play in driver.find_elements(By.CSS_SELECTOR, "button.play"):
        play.click()
        wait_for(
            lambda play=play: play.text == "Play again",
            30,
            f"video {play.get_attribute('data-video')} of {trial_id} to play to the end",
        )
    wait_for(next_button.is_enabled, 10, "the Next button to unlock")
    next_button.click()
    wait_for(lambda: section.get_attribute("data-trial-id") != trial_id, 30, "the next trial")
    return trial_id


def test_a_rater_answers_two_trials_in_the_browser_and_resumes(study, tmp_path):
    design = read_design(study)
    with _Served(study) as url, chromium() as driver:
        try:
            driver.get(url)
            wait_for(lambda: _state(driver) == "consent", 30, "the consent page")
            start = driver.find_element(By.ID, "start")
            assert not start.is_enabled()
            assert "pairs of short videos" in driver.find_element(By.ID, "instructions").text
            driver.find_element(By.ID, "agree").click()
            start.click()
            wait_for(lambda: _state(driver) == "trial", 30, "the first trial")
            total = len(design.sequences[0])
            assert driver.find_element(By.ID, "progress").text == f"Trial 1 of {total}"
            answered = [(_answer_on_the_page(driver, -2), -2.0)]
            assert driver.find_element(By.ID, "progress").text == f"Trial 2 of {total}"
            answered.append((_answer_on_the_page(driver, 1), 1.0))
            rater = driver.execute_script(
                "return new URLSearchParams(location.search).get('rater')"
            )
            assert rater

            conn = open_db(study)
            rows = conn.execute(
                "SELECT trial_id, value, position, rt_ms FROM responses WHERE rater_id = ? "
                "ORDER BY position",
                (rater,),
            ).fetchall()
            (sequence,) = conn.execute(
                "SELECT sequence FROM raters WHERE rater_id = ?", (rater,)
            ).fetchone()
            conn.close()
            assert [(t, v) for t, v, _, _ in rows] == answered
            assert [t for t, *_ in rows] == design.sequences[sequence][:2]
            assert [p for _, _, p, _ in rows] == [0, 1]
            assert all(rt > 1000 for *_, rt in rows)  # the videos were watched first

            driver.get(url)  # reopened without the id in the link: localStorage resumes
            wait_for(lambda: _state(driver) == "trial", 30, "the resumed trial")
            assert driver.find_element(By.ID, "progress").text == f"Trial 3 of {total}"
            trial = driver.find_element(By.ID, "trial").get_attribute("data-trial-id")
            assert trial == design.sequences[sequence][2]
        except BaseException:
            save_screenshot(driver, tmp_path / "study_page.png")
            raise


@pytest.fixture(scope="module")
def rating_study(study) -> Path:
    """A rating study of the same two conditions (one video per trial, a 0-100 slider)."""
    root = study.parent
    conds = {"capture": root / "corpus", "generated": root / "generated"}
    return make_study(root / "rating", "rating", conds, seed=2, progress=False).path


def test_a_rater_answers_a_rating_trial_with_the_slider(rating_study, tmp_path):
    """The slider starts unanswered, moves with the keyboard, and its value is what
    ``responses.sqlite`` holds for that trial."""
    from selenium.webdriver.common.keys import Keys

    with _Served(rating_study) as url, chromium() as driver:
        try:
            driver.get(url)
            wait_for(lambda: _state(driver) == "consent", 30, "the consent page")
            driver.find_element(By.ID, "agree").click()
            driver.find_element(By.ID, "start").click()
            wait_for(lambda: _state(driver) == "trial", 30, "the first trial")
            section = driver.find_element(By.ID, "trial")
            trial_id = section.get_attribute("data-trial-id")
            assert len(driver.find_elements(By.CSS_SELECTOR, "button.play")) == 1
            slider = driver.find_element(By.ID, "slider")
            assert slider.get_attribute("value") == "50"
            next_button = driver.find_element(By.ID, "next")
            for play in driver.find_elements(By.CSS_SELECTOR, "button.play"):
                play.click()
                wait_for(lambda play=play: play.text == "Play again", 30, "the video to end")
            assert not next_button.is_enabled()  # watched, but the slider was not moved
            slider.send_keys(*([Keys.ARROW_RIGHT] * 7))
            assert slider.get_attribute("value") == "57"
            wait_for(next_button.is_enabled, 10, "the Next button to unlock")
            next_button.click()
            wait_for(lambda: section.get_attribute("data-trial-id") != trial_id, 30, "trial 2")
            rater = driver.execute_script(
                "return new URLSearchParams(location.search).get('rater')"
            )
            conn = open_db(rating_study)
            rows = conn.execute(
                "SELECT trial_id, value FROM responses WHERE rater_id = ?", (rater,)
            ).fetchall()
            conn.close()
            assert rows == [(trial_id, 57.0)]
        except BaseException:
            save_screenshot(driver, tmp_path / "rating_page.png")
            raise
