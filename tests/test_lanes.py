"""Two lanes for the generator's eval-mode work (``gesturegen.modules.lanes``).

When a second lane is used, in which modes the worker runs, errors, nesting, and that the
generator, the GRU fast path and the activation give the same result with one lane or two.
No timing here: ``benchmarks/generator_speed.py`` prints the speed.
"""

from __future__ import annotations

import threading

import pytest
import torch

from gesturegen.modules import lanes
from gesturegen.modules.activations import mish
from gesturegen.modules.recurrent import FastGRU


@pytest.fixture
def two_lanes(monkeypatch):
    """Lanes on, whatever the machine and however small the model: two CPUs, one torch
    thread, no override, no width threshold."""
    monkeypatch.setattr(lanes, "available_cpus", lambda: 2)
    monkeypatch.setattr(lanes, "MIN_WIDTH", 0)
    monkeypatch.delenv(lanes.LANES_ENV, raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _thread() -> int:
    return threading.get_ident()


def test_second_branch_runs_on_another_thread(two_lanes) -> None:
    assert lanes.active()
    here, there = lanes.run_pair(_thread, _thread)
    assert here == threading.get_ident() and there != here


def test_one_lane_when_switched_off_or_threaded(two_lanes, monkeypatch) -> None:
    monkeypatch.setenv(lanes.LANES_ENV, "1")
    assert not lanes.active()
    assert lanes.run_pair(_thread, _thread) == (threading.get_ident(),) * 2
    monkeypatch.delenv(lanes.LANES_ENV)
    torch.set_num_threads(2)  # intra-op threads: the operators are parallel already
    assert not lanes.active()
    torch.set_num_threads(1)
    monkeypatch.setattr(lanes, "available_cpus", lambda: 1)
    assert not lanes.active()


def test_worker_takes_the_callers_modes(two_lanes) -> None:
    def modes() -> tuple[bool, bool, int]:
        return torch.is_inference_mode_enabled(), torch.is_grad_enabled(), torch.get_num_threads()

    with torch.inference_mode():
        assert lanes.run_pair(modes, modes)[1] == (True, False, 1)
    with torch.no_grad():
        assert lanes.run_pair(modes, modes)[1] == (False, False, 1)
    assert lanes.run_pair(modes, modes)[1] == (False, True, 1)


def test_errors_reach_the_caller_after_both_ended(two_lanes) -> None:
    ended = threading.Event()

    def slow_second() -> None:
        torch.randn(200, 200) @ torch.randn(200, 200)
        ended.set()

    def fail() -> None:
        raise ValueError("first")

    with pytest.raises(ValueError, match="first"):
        lanes.run_pair(fail, slow_second)
    assert ended.is_set()

    def fail_second() -> None:
        raise KeyError("second")

    with pytest.raises(KeyError):
        lanes.run_pair(lambda: 1, fail_second)


def test_a_branch_does_not_split_again(two_lanes) -> None:
    def inner() -> tuple[int, int]:
        return lanes.run_pair(_thread, _thread)  # in turn: the worker is this branch's

    (a, b), (c, d) = lanes.run_pair(inner, inner)
    assert a == b and c == d and a != c


def _count_worker_calls(monkeypatch) -> list[int]:
    """A list that grows by one for every branch the lane worker runs."""
    calls: list[int] = []
    in_modes = lanes._in_modes

    def counted(*args):
        calls.append(1)
        return in_modes(*args)

    monkeypatch.setattr(lanes, "_in_modes", counted)
    return calls


@pytest.mark.parametrize("b", [1, 3])
def test_fast_gru_two_lanes_equal_one_lane_and_nn_gru(two_lanes, monkeypatch, b) -> None:
    torch.manual_seed(0)
    gru = torch.nn.GRU(7, 6, 3, batch_first=True, bidirectional=True).eval()
    x = torch.randn(b, 11, 7)
    fast = FastGRU(gru)
    calls = _count_worker_calls(monkeypatch)
    with torch.inference_mode():
        two = fast(x)
        assert len(calls) == 3  # one reverse direction per layer on the worker
        monkeypatch.setenv(lanes.LANES_ENV, "1")
        one = fast(x)
        ref = gru(x)
    for a, b, c in zip(two, one, ref):
        assert a.shape == c.shape
        assert (a - b).abs().max() <= 1e-6 and (a - c).abs().max() <= 1e-6


def test_generator_same_with_one_lane_or_two(two_lanes, monkeypatch) -> None:
    from test_generator_speed import _build, _inputs

    gen, cfg, dims = _build("tiny")
    inputs = _inputs(cfg, dims, 1)
    calls = _count_worker_calls(monkeypatch)
    two = gen.infer(inputs)
    assert calls  # the worker ran branches
    monkeypatch.setenv(lanes.LANES_ENV, "1")
    n = len(calls)
    one = gen.infer(inputs)
    assert len(calls) == n  # and none with the lanes switched off
    with torch.no_grad():
        forward = gen(inputs).motion
    assert (two - one).abs().max() <= 1e-5
    assert (two - forward).abs().max() <= 1e-4


def test_mish_closed_form_matches_fused() -> None:
    x = torch.cat([torch.linspace(-60, 60, 20001), torch.tensor([0.0, -0.0, 1e30, -1e30])])
    special = torch.tensor([float("inf"), float("nan")])
    with torch.inference_mode():
        closed, ref = mish(x), torch.nn.functional.mish(x)
        closed_special = mish(special)
    assert (closed - ref).abs().max() <= 2e-6
    assert closed_special[0] == float("inf") and torch.isnan(closed_special[1])
    # outside inference mode it is the fused op itself (autograd records it)
    y = torch.randn(50, requires_grad=True)
    assert torch.equal(mish(y), torch.nn.functional.mish(y))
    mish(y).sum().backward()
    assert y.grad is not None
