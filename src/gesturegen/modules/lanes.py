"""Two lanes for independent pieces of the generator's eval-mode work (CPU).

At batch 1 the generator's operators are too small for torch's intra-op threads: on two cores
a chunk of the paper-size generator took 70 ms with two OpenMP threads against 48 ms with one
(``docs/performance.md``), because the threads meet at every operator. Its graph, however,
has independent branches: the audio codec beside the other conditions, the transformer stacks
beside the first GRU. :func:`run_pair` runs two such branches at once, the second on a worker
thread, each with the caller's single intra-op thread; PyTorch releases the GIL inside its
operators, so the two lanes compute on two cores and meet once per branch, not per operator.

A branch runs the operators it runs alone, in the same order. Where a lane splits work that
one lane batches (the two directions of a GRU layer, the two halves of the codec windows) the
kernels differ, so one lane and two agree up to float rounding (<= 1e-5 on the generator,
``tests/test_lanes.py``). The worker enters the caller's ``inference_mode`` / grad mode, which
are thread-local in PyTorch.

When: :func:`active` is true when the calling thread has one torch intra-op thread (the rule of
:func:`gesturegen.runtime.cpu_threads` on machines with 2 or fewer cores), this process may
use at least two CPUs, ``GESTUREGEN_LANES`` is not ``1``, and the caller has not switched lanes
off with :func:`allowed`. With more intra-op threads the operators themselves are parallel and
a second lane would only compete with them. A handoff costs about as much as a small branch
computes: the generator uses lanes from a width of :data:`MIN_WIDTH` only.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import TypeVar

import torch

LANES_ENV = "GESTUREGEN_LANES"  # "1": never a second lane; "2": the default rule
# Width (backbone hidden, GRU hidden) from which two lanes pay: tiny-config generators with
# hidden 64 / 128 / 256 / 384 took 7.5 / 7.6 / 8.3 / 10.7 ms per chunk on two lanes against
# 4.9 / 5.3 / 8.3 / 11.9 on one (2-core development machine, batch 1; benchmarks/lanes.py --widths).
MIN_WIDTH = 320

A = TypeVar("A")
B = TypeVar("B")

_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()
_local = threading.local()  # .inside: the thread is already running a lane's branch


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def available(threads: int) -> bool:
    """Whether work run with ``threads`` torch intra-op threads gets a second lane (the rule of
    :func:`active` before the caller's own switches; for reports such as the benchmarks')."""
    if os.environ.get(LANES_ENV, "").strip() == "1":
        return False
    return threads == 1 and available_cpus() >= 2


def active() -> bool:
    """Whether :func:`run_pair` runs its two branches at once in the calling thread."""
    if getattr(_local, "inside", False):  # a branch does not split again
        return False
    if not getattr(_local, "allowed", True):
        return False
    return available(torch.get_num_threads())


@contextmanager
def allowed(flag: bool) -> Iterator[None]:
    """Within the block, lanes are used on this thread only if ``flag`` (and :func:`active`)."""
    before = getattr(_local, "allowed", True)
    _local.allowed = bool(flag) and before
    try:
        yield
    finally:
        _local.allowed = before


def _worker() -> ThreadPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gesturegen-lane")
        return _pool


def _forget_worker() -> None:
    """In a forked child: the parent's worker thread does not exist there; start anew."""
    global _pool, _pool_lock
    _pool, _pool_lock = None, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_worker)


def _in_modes(fn: Callable[[], B], inference: bool, grad: bool, threads: int) -> B:
    """Run ``fn`` on the worker in the caller's autograd modes and intra-op thread count."""
    _local.inside = True
    torch.set_num_threads(threads)  # also MKL's count, which another thread may have changed
    try:
        if inference:
            with torch.inference_mode():
                return fn()
        with torch.set_grad_enabled(grad):
            return fn()
    finally:
        _local.inside = False


def run_pair(first: Callable[[], A], second: Callable[[], B]) -> tuple[A, B]:
    """``(first(), second())``: at once on two lanes when :func:`active`, else in turn.

    Args:
        first: runs on the calling thread.
        second: runs on the lane worker (in the caller's inference/grad mode); it must not
            depend on ``first``'s effects.

    Returns:
        Both results. An exception of either branch is raised after both have ended.
    """
    if not active():
        return first(), second()
    future = _worker().submit(
        _in_modes,
        second,
        torch.is_inference_mode_enabled(),
        torch.is_grad_enabled(),
        torch.get_num_threads(),
    )
    _local.inside = True
    try:
        a = first()
    except BaseException:
        future.exception()  # wait: the worker must not outlive the caller's tensors
        raise
    finally:
        _local.inside = False
    return a, future.result()
