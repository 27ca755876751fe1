"""Background jobs of the studio: one at a time in a worker thread, with progress.

A job is a function ``work(report)`` run in a daemon thread; it calls ``report(progress,
message)`` as it goes and returns the id of what it made (a version id). ``GET
/api/jobs/{id}`` reads :meth:`Job.to_json`. A :class:`~gesturegen.errors.UserError` ends the
job in state ``error`` with its one line; any other exception too, with the traceback logged.
"""

from __future__ import annotations

import logging
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass

from gesturegen.errors import UserError, one_line
from gesturegen.studio.errors import BusyError, NotFoundError

log = logging.getLogger(__name__)

Report = Callable[[float, str], None]
"""``report(progress in [0, 1], message)``."""

RUNNING, DONE, ERROR = "running", "done", "error"
MAX_KEPT = 100  # finished jobs remembered (the oldest are forgotten)
INTERNAL_ERROR = "internal error (see the studio's log)"


@dataclass
class Job:
    """The state of one job."""

    id: str
    state: str = RUNNING
    progress: float = 0.0
    message: str = "starting"
    version: str | None = None

    def to_json(self) -> dict:
        return {
            "state": self.state,
            "progress": round(min(1.0, max(0.0, self.progress)), 4),
            "message": self.message,
            "version": self.version,
        }


class JobRunner:
    """Runs one job at a time in a worker thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._jobs: dict[str, Job] = {}
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        """Whether a job is running."""
        with self._lock:
            return any(j.state == RUNNING for j in self._jobs.values())

    def start(self, work: Callable[[Report], str | None]) -> Job:
        """Start ``work`` in the worker thread.

        Args:
            work: the job; returns the id of what it made.

        Raises:
            BusyError: another job is running.
        """
        with self._lock:
            running = [j for j in self._jobs.values() if j.state == RUNNING]
            if running:
                raise BusyError(
                    f"a generation is running (job {running[0].id}); wait for it to finish"
                )
            job = Job(uuid.uuid4().hex[:12])
            self._jobs[job.id] = job
            finished = [k for k, j in self._jobs.items() if j.state != RUNNING]
            for k in finished[: max(0, len(self._jobs) - MAX_KEPT)]:
                del self._jobs[k]
        thread = threading.Thread(
            target=self._run, args=(job, work), name=f"studio-job-{job.id}", daemon=True
        )
        self._thread = thread
        thread.start()
        return job

    def _run(self, job: Job, work: Callable[[Report], str | None]) -> None:
        def report(progress: float, message: str) -> None:
            with self._lock:
                job.progress, job.message = float(progress), message

        try:
            result = work(report)
        except UserError as exc:
            with self._lock:
                job.state, job.message = ERROR, one_line(exc)
            return
        except Exception:
            log.exception("studio job %s failed", job.id)
            with self._lock:
                job.state, job.message = ERROR, INTERNAL_ERROR
            return
        with self._lock:
            job.state, job.progress, job.version = DONE, 1.0, result

    def get(self, job_id: str) -> Job:
        """The job ``job_id`` (a copy).

        Raises:
            NotFoundError: unknown id.
        """
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None:
                raise NotFoundError(f"unknown job {job_id[:40]!r}")
            return Job(job.id, job.state, job.progress, job.message, job.version)

    def join(self, timeout: float | None = None) -> None:
        """Wait for the worker thread (tests, shutdown)."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout)
