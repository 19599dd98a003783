"""Long jobs (create, refine, export) off the request thread, with progress events and cancel.

A job is a function ``work(report) -> dict`` run on a worker thread. ``report(stage, fraction,
message)`` (the pipeline's Reporter) appends a progress event; every event has a sequence number
so an event stream can resume where it stopped. Cancelling is cooperative: the next ``report``
call of a cancelled job raises :class:`JobCancelled`, which unwinds the pipeline before its next
step — the show folder is written last and atomically, so a cancelled job leaves nothing behind.

Events (dicts)::

    {"seq": 3, "type": "progress", "stage": "filter", "fraction": 0.4, "message": "step 8/20"}
    {"seq": 9, "type": "done", "result": {...}}
    {"seq": 9, "type": "failed", "message": "song.wav: ..."}
    {"seq": 9, "type": "cancelled", "message": "cancelled"}
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

from swarmgpt.errors import SwarmGPTError
from swarmgpt.web.library import ConflictError, NotFoundError

Reporter = Callable[[str, float, str], None]
Work = Callable[[Reporter], dict[str, Any]]
FINISHED = ("done", "failed", "cancelled")
log = logging.getLogger(__name__)


class JobCancelled(Exception):
    """Raised inside a job's work when someone cancelled it; not an error of the input."""


@dataclasses.dataclass(eq=False)
class Job:
    """One unit of work and what it has reported so far."""

    id: str
    kind: str  # "create", "refine", "export"
    show: str  # the show it writes; one job per show at a time
    created: float = dataclasses.field(default_factory=time.time)
    state: str = "queued"  # queued, running, then one of FINISHED
    events: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    result: dict[str, Any] | None = None
    error: str | None = None
    _cancel: threading.Event = dataclasses.field(default_factory=threading.Event, repr=False)
    _lock: threading.Lock = dataclasses.field(default_factory=threading.Lock, repr=False)
    _seq: Any = dataclasses.field(default_factory=lambda: itertools.count(1), repr=False)
    #: How a message is shown to the person (no server paths); the manager sets it.
    public: Callable[[str], str] = dataclasses.field(default=str, repr=False)

    def _emit(self, **event: Any) -> None:
        with self._lock:
            self.events.append({"seq": next(self._seq), **event})

    def report(self, stage: str, fraction: float, message: str) -> None:
        """The pipeline's reporter: records progress, or stops a cancelled job."""
        if self.cancel_requested:
            raise JobCancelled()
        self._emit(type="progress", stage=stage, fraction=float(fraction),
                   message=self.public(str(message)))

    def request_cancel(self) -> None:
        self._cancel.set()

    @property
    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def events_after(self, seq: int) -> list[dict[str, Any]]:
        with self._lock:
            return [e for e in self.events if e["seq"] > seq]

    @property
    def finished(self) -> bool:
        return self.state in FINISHED

    def summary(self) -> dict[str, Any]:
        return {"id": self.id, "kind": self.kind, "show": self.show, "state": self.state,
                "created": self.created, "result": self.result, "error": self.error,
                "last_event": self.events[-1] if self.events else None}

    def finish(self, state: str, **event: Any) -> None:
        self.state = state
        self._emit(type=state, **event)


class JobManager:
    """Runs jobs on a small thread pool; at most one unfinished job per show."""

    def __init__(self, workers: int = 2,
                 public: Callable[[str, dict[str, str] | None], str] = lambda text, aliases: text):
        """``public(text, aliases)`` rewrites every message a job shows (progress, errors) for
        the person: ``aliases`` maps server paths to the names the person gave."""
        self._public = public
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="swarmgpt-job")
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()

    def submit(self, kind: str, show: str, work: Work, aliases: dict[str, str] | None = None) -> Job:
        """Queue ``work`` for ``show``; refuses while another job for that show is unfinished.
        ``aliases``: server paths the job's messages may name, and what to call them instead."""
        with self._lock:
            busy = self._unfinished(show)
            if busy is not None:
                raise ConflictError(f"show {show!r}: busy with {busy.kind} job {busy.id}; "
                                    "wait for it or cancel it")
            job = Job(id=uuid.uuid4().hex[:12], kind=kind, show=show,
                      public=lambda text: self._public(text, aliases))
            self._jobs[job.id] = job
        self._pool.submit(self._run, job, work)
        return job

    def _run(self, job: Job, work: Work) -> None:
        if job.cancel_requested:
            job.finish("cancelled", message="cancelled before it started")
            return
        job.state = "running"
        try:
            result = work(job.report)
        except JobCancelled:
            job.finish("cancelled", message="cancelled")
        except SwarmGPTError as exc:
            job.error = job.public(str(exc))
            job.finish("failed", message=job.error)
        except Exception as exc:  # a bug in swarmgpt: say so in the page, keep serving
            log.exception("job %s (%s of %s) crashed", job.id, job.kind, job.show)
            job.error = job.public(f"{job.kind} {job.show!r}: internal error ({type(exc).__name__}: "
                                   f"{exc}); this is a bug in swarmgpt, the server's log has the "
                                   "details")
            job.finish("failed", message=job.error)
        else:
            job.result = result
            job.finish("done", result=result)

    def get(self, job_id: str) -> Job:
        job = self._jobs.get(job_id)
        if job is None:
            raise NotFoundError(f"job {job_id!r}: no such job")
        return job

    def _unfinished(self, show: str) -> Job | None:
        return next((j for j in self._jobs.values() if j.show == show and not j.finished), None)

    def busy_with(self, show: str) -> Job | None:
        """The unfinished job writing ``show``, if any."""
        with self._lock:
            return self._unfinished(show)

    def cancel(self, job_id: str) -> Job:
        """Ask a job to stop; a queued job never starts, a running one stops at its next report."""
        job = self.get(job_id)
        if not job.finished:
            job.request_cancel()
        return job

    def jobs(self) -> list[Job]:
        with self._lock:
            return sorted(self._jobs.values(), key=lambda j: j.created)

    def shutdown(self) -> None:
        for job in self.jobs():
            job.request_cancel()
        self._pool.shutdown(wait=True, cancel_futures=False)
