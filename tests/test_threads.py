"""The CPU thread rules (``runtime.cpu_threads``, ``runtime.training_threads``) and their use."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gesturegen import runtime
from gesturegen.runtime import THREADS_ENV, cpu_threads, torch_threads, training_threads


def test_torch_threads_sets_and_restores():
    before = torch.get_num_threads()
    other = 2 if before == 1 else 1
    with torch_threads(other):
        assert torch.get_num_threads() == other
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before
    with pytest.raises(RuntimeError), torch_threads(other):
        raise RuntimeError("restored on errors too")
    assert torch.get_num_threads() == before


@pytest.mark.parametrize(
    ("rule", "env", "cores", "processes", "expected"),
    [
        (cpu_threads, "3", 2, 1, 3),  # GESTUREGEN_THREADS wins
        (cpu_threads, None, 2, 1, 1),  # inference on 2 cores: one thread
        (cpu_threads, None, 1, 1, 1),
        (cpu_threads, None, 8, 1, 8),
        (cpu_threads, None, 8, 4, 1),  # 2 cores per process
        (cpu_threads, None, 16, 2, 8),
        (training_threads, "1", 2, 1, 1),  # GESTUREGEN_THREADS wins
        (training_threads, None, 2, 1, 2),  # training takes the process's share of the cores
        (training_threads, None, 1, 1, 1),
        (training_threads, None, 8, 4, 2),
        (training_threads, None, 2, 4, 1),  # at least one
    ],
)
def test_thread_rules(monkeypatch, rule, env, cores, processes, expected):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    if env is not None:
        monkeypatch.setenv(THREADS_ENV, env)
    monkeypatch.setattr(runtime.os, "cpu_count", lambda: cores)
    assert rule(processes) == expected


def test_training_sets_its_thread_count(monkeypatch):
    from gesturegen.config import TrainConfig
    from gesturegen.training.fabric_setup import make_fabric

    before = torch.get_num_threads()
    monkeypatch.setenv(THREADS_ENV, "3")
    try:
        make_fabric(TrainConfig())
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)


def test_an_explicit_omp_num_threads_is_respected(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setattr(runtime.os, "cpu_count", lambda: 16)
    assert cpu_threads() == torch.get_num_threads()
    assert training_threads() == torch.get_num_threads()


@pytest.mark.xdist_group("tiny_run")
def test_every_generator_call_runs_with_the_pipelines_threads(tiny_run, monkeypatch):
    """``generator_threads`` holds during each generator call and only then; the motion does
    not depend on it."""
    from gesturegen.io.corpus_folder import read_clip, read_splits
    from gesturegen.pipeline import GenerationRequest, GesturePipeline

    corpus, _, run = tiny_run
    saga = corpus / "saga"
    clip = read_clip(saga / sorted(c for c, s in read_splits(saga).items() if s == "test")[0])
    pipe = GesturePipeline.from_checkpoint(run)
    request = GenerationRequest(clip.audio[: 4 * clip.sample_rate], clip.sample_rate, clip.words)
    outside = torch.get_num_threads()
    inside = 2 if outside == 1 else 1
    seen: list[int] = []
    infer = pipe.generator.infer

    def recording(inputs):
        seen.append(torch.get_num_threads())
        return infer(inputs)

    monkeypatch.setattr(pipe.generator, "infer", recording)
    pipe.generator_threads = None
    plain = pipe.generate(request).positions
    assert seen and set(seen) == {outside}
    seen.clear()
    pipe.generator_threads = inside
    threaded = pipe.generate(request).positions
    assert seen and set(seen) == {inside}
    assert torch.get_num_threads() == outside
    np.testing.assert_allclose(threaded, plain, atol=1e-5)
