"""Independent runs on local worker processes, each logged as a sequential run would be.

A job is one run (an experiment, a feature set, a log path). Jobs go to ``workers``
processes (``spawn``ed: each opens its own physics and OpenGL contexts) and come back in
the order given; a run depends on nothing but its job, so its log is byte-identical to a
sequential run's whatever the worker count (tests/test_parallel.py). The workers ignore
SIGINT and SIGTERM: the parent receives them (``replicate.cli.Interrupts``) and sets a
shared event that every running job polls each step, so each ends with status
interrupted, its log closed, and no worker is left behind.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from replicate.experiments import Experiment
from replicate.runner import run
from replicate.servo import RunSummary

POLL_S = 0.1
"""How often the parent looks for a signal while it waits for the workers."""


@dataclass(frozen=True)
class Job:
    exp: Experiment
    features: str
    log: Path


_STOP: Any = None  # the worker's shared stop event


def _init_worker(stop: Any, threads: int) -> None:
    """A worker: its stop event, no signals of its own, and llvmpipe's rasteriser threads
    (OpenGL on the CPU) shared out among the workers instead of one per core each."""
    global _STOP
    _STOP = stop
    os.environ.setdefault("LP_NUM_THREADS", str(threads))
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _run_job(job: Job) -> RunSummary | None:
    """The job's run; None, running nothing, for a job taken from the queue after the stop
    (the pool queues a few jobs ahead of its workers, where cancelling cannot reach them)."""
    if _STOP.is_set():
        return None
    return run(
        job.exp,
        job.features,
        job.log,
        False,
        lambda: "stopped by the parent" if _STOP.is_set() else None,
    )


def run_jobs(
    jobs: list[Job],
    workers: int,
    interrupted: Callable[[], str | None],
    progress: bool = False,
    done: Callable[[Job], None] | None = None,
) -> Iterator[tuple[Job, RunSummary]]:
    """Each job's summary, in the jobs' order; one worker runs them in this process (with
    its progress bar). ``interrupted()`` is polled while waiting: once it gives a reason,
    the running jobs end as interrupted and the ones not started are not run. ``done(job)``
    is called as each run ends, in the order they end (from another thread with workers)."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield job, run(job.exp, job.features, job.log, progress, interrupted)
            if done is not None:
                done(job)
            if interrupted():
                return
        return
    context = multiprocessing.get_context("spawn")
    count = min(workers, len(jobs))
    stop = context.Event()
    with ProcessPoolExecutor(
        count,
        mp_context=context,
        initializer=_init_worker,
        initargs=(stop, max(1, (os.cpu_count() or 1) // count)),
    ) as pool:
        futures = [pool.submit(_run_job, job) for job in jobs]
        if done is not None:
            for job, future in zip(jobs, futures, strict=True):
                future.add_done_callback(partial(_report_done, done, job))
        for job, future in zip(jobs, futures, strict=True):
            _wait(future, futures, stop, interrupted)
            if future.cancelled() or future.result() is None:
                return
            yield job, future.result()


def _report_done(done: Callable[[Job], None], job: Job, future: Future) -> None:
    if not future.cancelled() and future.exception() is None and future.result() is not None:
        done(job)


def _wait(future: Future, futures: list[Future], stop: Any, interrupted: Callable) -> None:
    """Wait for ``future``; on an interrupt, stop the running jobs and cancel the rest."""
    while not future.done():
        wait([future], timeout=POLL_S, return_when=FIRST_COMPLETED)
        if interrupted() and not stop.is_set():
            stop.set()
            for f in futures:
                f.cancel()
