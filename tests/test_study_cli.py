"""The ``gesturegen study`` command flow: make -> simulate -> analyze, power, and bad input.

The study is made once per module from a tiny generated corpus (3-s clips, 2 clips): condition
``capture`` is the corpus folder, ``generated`` a folder of ``<clip>.npz`` files.
"""

from __future__ import annotations

import importlib.util
import json
import socket
from pathlib import Path

import numpy as np
import pytest

from gesturegen.cli import main
from gesturegen.io.corpus_folder import list_clips
from gesturegen.io.motion_file import save_motion_npz
from gesturegen.study.layout import read_key, read_responses
from helpers_corpus import make_corpus, smooth_motion


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """A pairwise study made through the command line."""
    root = tmp_path_factory.mktemp("study_cli")
    corpus = make_corpus(root, "corpus", n_clips=2, seconds=3.0, seed=5)
    generated = root / "generated"
    rng = np.random.default_rng(11)
    for clip in list_clips(corpus):
        save_motion_npz(
            generated / f"{clip}.npz",
            smooth_motion(45, 15.0, rng, amp=0.05),
            15.0,
            extra={"audio": f"../corpus/{clip}/audio.wav"},
        )
    study = root / "study"
    argv = ["study", "make", str(study), "--type", "pairwise", "--seed", "2"]
    argv += ["--condition", f"capture={corpus}", "--condition", f"generated={generated}"]
    assert main(argv) == 0
    return study


def _error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("gesturegen study: error: "), err
    return err


def test_make_simulate_analyze(made, tmp_path, capsys):
    capsys.readouterr()
    argv = ["study", "simulate", str(made), "--raters", "12", "--seed", "3"]
    assert main([*argv, "--strength", "capture=1.5,generated=0"]) == 0
    out = capsys.readouterr().out
    assert "simulated 12 raters" in out
    responses = read_responses(made)
    assert len({r.rater_id for r in responses}) == 12
    assert {r.source for r in responses} == {"simulated"}

    report_dir = tmp_path / "report"
    argv = ["study", "analyze", str(made), "--out", str(report_dir), "--boot", "50", "--seed", "1"]
    assert main(argv) == 0
    printed = capsys.readouterr().out.splitlines()
    report = json.loads((report_dir / "report.json").read_text())
    ranked = [row["condition"] for row in report["ranking"]]
    assert sorted(ranked) == sorted(read_key(made).conditions)
    assert ranked[0] == "capture"  # the stronger simulated condition comes first
    assert (report_dir / "report.md").stat().st_size > 0
    assert (report_dir / "ranking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert printed[0].startswith("ranking (")
    assert printed[1].strip().startswith("1. capture") and printed[2].strip().startswith("2. ")
    assert printed[-1].startswith("wrote ") and "report.json" in printed[-1]


def test_power_prints_power_per_rater_count_and_the_raters_needed(capsys):
    argv = ["study", "power", "--difference", "1.5", "--raters", "4,8", "--repeats", "8"]
    assert main(argv) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines[:2]] == ["4", "8"]
    powers = [float(line.split("power ")[1].split()[0]) for line in lines[:2]]
    assert all(0.0 <= p <= 1.0 for p in powers)
    assert len(lines) == 3 and "raters" in lines[2]


def test_bad_input_is_one_line_and_exit_2(made, tmp_path, capsys):
    assert "give a subcommand" in _error(capsys, ["study"])
    sim = ["study", "simulate", str(made), "--raters", "2"]
    assert "capture" in _error(capsys, [*sim, "--strength", "capture=1"])  # generated missing
    assert "--raters" in _error(capsys, [*sim[:4], "0", "--strength", "capture=1,generated=0"])
    if importlib.util.find_spec("fastapi") and importlib.util.find_spec("uvicorn"):
        assert "not found" in _error(capsys, ["study", "serve", str(tmp_path), "--no-browser"])
        assert "--port" in _error(capsys, ["study", "serve", str(made), "--port", "70000"])
    assert "--raters" in _error(capsys, ["study", "power", "--difference", "1", "--raters", "4,x"])
    assert "--power" in _error(capsys, ["study", "power", "--difference", "1", "--power", "1.5"])
    one = ["study", "power", "--difference", "1", "--type", "rating", "--conditions", "1"]
    assert "--conditions must be >= 2" in _error(capsys, one)
    empty = tmp_path / "empty"
    make = ["study", "make", str(empty), "--type", "rating", "--condition", f"a={made}"]
    assert "no motions in it" in _error(capsys, make)
    ana = ["study", "analyze", str(tmp_path / "nothing"), "--out", str(tmp_path / "r")]
    assert "not found" in _error(capsys, ana)


def test_serve_refuses_a_busy_port_and_a_missing_extra(made, capsys, monkeypatch):
    pytest.importorskip("fastapi")
    pytest.importorskip("uvicorn")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        argv = ["study", "serve", str(made), "--port", str(port), "--no-browser"]
        assert "cannot listen" in _error(capsys, argv)
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "uvicorn" else real(name, *a)
    )
    err = _error(capsys, ["study", "serve", str(made), "--no-browser"])
    assert "studio extra" in err and "uvicorn" in err
