"""Where the samples of a robustness study are evaluated: here, a local process pool or a Dask cluster.

Each task is a chunk of sample indices (:func:`evaluate_chunk`, the same function everywhere); the
executors yield the chunks' rows as they finish. Ctrl-C is a flag the executors poll
(:class:`StopOnInterrupt`), so a study stops between chunks with every finished row kept.
"""

from __future__ import annotations

import signal
import threading
import time

from ...errors import ConfigError
from ...model.scenario.spread import MARGIN_SPEC_KEYS, SIMULATION_SPEC_KEYS
from . import engine
from .engine import Job

__all__ = ["POLL_S", "RobustInterrupted", "StopOnInterrupt", "checked_keys", "evaluate_chunk", "execute", "progress"]


def checked_keys(job: Job) -> tuple[str, ...]:
    keys = (
        ["rho"] + (list(SIMULATION_SPEC_KEYS) if job.simulate else []) + (list(MARGIN_SPEC_KEYS) if job.margins else [])
    )
    return tuple(k for k in job.spread.spec.keys if k in keys)


_WORKER_JOB: Job | None = None


def _init_worker(job: Job) -> None:
    global _WORKER_JOB
    _WORKER_JOB = job


def _work(indices) -> list[dict]:
    job = _WORKER_JOB
    if job is None:  # _init_worker runs first in every worker the pool starts
        raise RuntimeError("robustness worker used before _init_worker")
    return _finish(job, engine.evaluate(job, indices))


def _finish(job: Job, rows: list[dict]) -> list[dict]:
    checked = checked_keys(job)
    for r in rows:
        r["passes_spec"] = bool(r["stable"]) and job.spread.spec.passes(r, checked=checked)
    return rows


def evaluate_chunk(job: Job, indices) -> list[dict]:
    """Rows of ``indices`` with ``passes_spec``: the task a pool or a Dask worker runs."""
    return _finish(job, engine.evaluate(job, indices))


class RobustInterrupted(KeyboardInterrupt):
    """A study stopped by Ctrl-C (SIGINT): the workers are stopped, the CSV holds a resumable prefix.

    Attributes
    ----------
    written : int
        Samples in the CSV (resumed ones included): every sample before the first unfinished one.
    samples : int
        Samples the study was to evaluate.
    out : path or None
        The CSV (None when the study streamed to no file).
    """

    def __init__(self, *, written: int, samples: int, out):
        super().__init__(f"interrupted: {written} of {samples} samples written")
        self.written, self.samples, self.out = written, samples, out


class StopOnInterrupt:
    """SIGINT sets a flag that the executors poll, instead of raising wherever the main thread is.

    A KeyboardInterrupt raised inside ``wait`` or a CSV write would leave the pool's workers
    computing (the executor's exit waits for them) and could cut a row in half; polling the flag
    between finished chunks lets the executor cancel what is pending, terminate its workers and
    keep every complete row. A second Ctrl-C raises at once (the previous handler's behaviour).
    Outside the main thread (a library call from a thread) signals cannot be caught: a no-op.
    """

    def __init__(self):
        self._event = threading.Event()
        self._previous = None

    def is_set(self) -> bool:
        return self._event.is_set()

    def _handler(self, signum, frame):
        if self._event.is_set():
            raise KeyboardInterrupt
        self._event.set()

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def progress(total: int, progress):
    """``report(done)`` for the study's progress; ``report(None)`` closes it.

    ``progress`` is False (silent), True (a tqdm bar, for a terminal) or a callable
    ``(done, total)`` (the command's line-per-10 % reporter when stderr is a file or a pipe).
    """
    if callable(progress):
        return lambda done: None if done is None else progress(done, total)
    from tqdm import tqdm

    bar = tqdm(total=total, disable=not progress, unit="sample", desc="lqrdob robust", leave=False)

    def report(done):
        if done is None:
            bar.close()
        else:
            bar.n = done
            bar.refresh()

    return report


POLL_S = 0.1  # how often a waiting executor looks at the Ctrl-C flag: well inside the 2 s a user waits


def _ignore_sigint() -> None:
    # A Ctrl-C at a terminal reaches the whole process group: the workers leave it to the parent,
    # which stops them (otherwise each prints its own KeyboardInterrupt traceback).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _init_pool_worker(job: Job) -> None:
    _ignore_sigint()
    _init_worker(job)


def execute(job: Job, tasks, *, workers: int, scheduler: str | None, stop: StopOnInterrupt):
    """Yield each task's rows as it finishes: in process, a local pool, or a Dask cluster.

    Returns early (after stopping the workers) once ``stop`` is set.
    """
    if not tasks:
        return
    if scheduler is not None:  # each Dask worker compiles (or loads) the loop itself
        yield from _execute_dask(job, tasks, scheduler, stop)
        return
    if workers == 1:
        for t in tasks:
            if stop.is_set():
                return
            yield evaluate_chunk(job, t)
        return
    import multiprocessing as mp

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    # multiprocessing.Pool, not ProcessPoolExecutor: its terminate() stops running workers, where the
    # executor's shutdown can only cancel tasks not yet started and then waits for the running ones.
    pool = ctx.Pool(workers, initializer=_init_pool_worker, initargs=(job,))
    try:
        results = pool.imap_unordered(_work, tasks)
        left = len(tasks)
        while left:
            if stop.is_set():
                return
            try:
                rows = results.next(timeout=POLL_S)
            except mp.TimeoutError:
                continue
            left -= 1
            yield rows
        pool.close()
    finally:
        pool.terminate()
        pool.join()


def _execute_dask(job: Job, tasks, address: str, stop: StopOnInterrupt):
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ConfigError(
            "--scheduler needs Dask's distributed scheduler: pip install 'lqrdob-casadi[distributed]'"
        ) from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    with client:
        job_f = client.scatter(job, broadcast=True)
        futures = [client.submit(evaluate_chunk, job_f, t, pure=False) for t in tasks]
        done = as_completed(futures)
        try:
            while not done.is_empty():
                if stop.is_set():
                    return
                batch = done.next_batch(block=False)
                if not batch:
                    time.sleep(POLL_S)
                    continue
                for f in batch:
                    yield f.result()
        finally:
            # Pending and queued chunks are dropped on the scheduler; a chunk already running on a
            # worker finishes there (Dask cannot stop a running task) and its result is discarded.
            client.cancel([f for f in futures if not f.done()])
