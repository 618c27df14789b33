"""Monte Carlo over the plant's spread: the designed controller, unchanged, on many drawn plants.

:func:`run_robust` evaluates samples ``0 .. N-1`` of the config's ``[robustness]`` spread
(:mod:`lqrdob_casadi.model.scenario.spread`) in chunks, here, in a local process pool or on a Dask cluster,
and streams one CSV row per sample to ``out`` in sample order (chunks finish in any order; a row
waits until every row before it is written, so a file cut short is a prefix and ``resume``
continues it). Every sample's draw comes from its own seed (``spawn_key = (index,)``) and every
computation on it is its own, so the rows are byte-identical for any worker count, chunking and
scheduler on the same machine. The report (:func:`summarize`) is computed from the rows.

What ``stable`` and ``passes_spec`` mean is in ``docs/robustness.md``: ``stable`` is ``rho < 1``
for the sampled loop frozen at both extremes of the scenario's ``F(t)``; ``passes_spec`` is
``stable`` and every spec bound that was evaluated.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..._json import to_jsonable
from ..._validate import is_count
from ...errors import ConfigError
from ...model.scenario.spread import MARGIN_SPEC_KEYS, SPEC_KEYS
from . import engine, executor
from . import sim as robust_sim
from .engine import METRICS, Job
from .executor import RobustInterrupted
from .table import OrderedWriter, read_rows, truncate_partial_line

__all__ = [
    "MARGIN_COLUMNS",
    "Percentiles",
    "Worst",
    "RobustInterrupted",
    "RobustReport",
    "columns",
    "make_job",
    "margins_available",
    "read_rows",
    "run_robust",
    "summarize",
]

# The margins of the frequency analysis (issue 11) that the spec can bound.
MARGIN_COLUMNS: tuple[str, ...] = engine.MARGINS
CHUNK_SIMULATE = 8  # samples a task: ~0.5 s of work, so a pool of two stays balanced to the end
CHUNK_RHO = 2000


@dataclass(frozen=True)
class Percentiles:
    """A measure over the samples: median, 95th and 99th percentiles, the worst value (None where no
    sample has a finite value), and the count of samples where it is not finite. For a measure bounded
    from below (a margin) the percentiles are taken from the bottom: p95 is the value 95 % of the
    samples do at least as well as."""

    p50: float | None
    p95: float | None
    p99: float | None
    worst: float | None
    nan: int


@dataclass(frozen=True)
class Worst:
    """The sample with a measure's worst value, and that sample's drawn parameters."""

    sample: int
    value: float
    parameters: dict


@dataclass(frozen=True)
class RobustReport:
    """The yields of a study and the spread of every measure.

    Attributes
    ----------
    samples : int
    stable_fraction, spec_fraction : float
    certified_samples : int
        Samples inside the certified set ``A1 + D2 F E1``, ``|F| <= 1``, at the design's latency.
    certified_stable : bool or None
        Whether every one of those is stable (None when there are none).
    percentiles : dict
        ``{measure: Percentiles}``.
    worst : dict
        ``{measure: Worst}``, for the measures some sample has a finite value of.
    spec : dict
        The bounds, and which were evaluated (``checked``).
    wall_s : float
        Seconds of this run (samples resumed from the file cost nothing).
    evaluated : int
        Samples evaluated by this run.
    workers : int
    scheduler : str or None
    """

    samples: int
    stable_fraction: float
    spec_fraction: float
    certified_samples: int
    certified_stable: bool | None
    percentiles: dict[str, Percentiles]
    worst: dict[str, Worst]
    spec: dict
    wall_s: float = 0.0
    evaluated: int = 0
    workers: int = 1
    scheduler: str | None = None
    parameters: tuple[str, ...] = field(default=())

    def as_dict(self) -> dict:
        """JSON-able values, by :func:`lqrdob_casadi._json.to_jsonable`."""
        return to_jsonable(self)


def margins_available() -> bool:
    """Whether the frequency analysis (``analysis.frequency``, issue 11) is installed."""
    try:
        from . import margins  # noqa: F401  (imports loop.frequency)
    except ImportError:
        return False
    return True


def make_job(config, controller, *, simulate: bool = True, batched: bool = True) -> Job:
    """The study of ``config`` (its ``[robustness]``) for the designed ``controller``.

    ``batched = False`` measures every simulated plant alone: the reference path, the same rows.

    Raises
    ------
    ConfigError
        When the spec bounds a margin and the frequency analysis is not available.
    """
    wanted = [k for k in config.robustness.spec.keys if k in MARGIN_SPEC_KEYS]
    if wanted and not margins_available():
        raise ConfigError(
            f"[robustness] spec {', '.join(wanted)}: margins need the frequency analysis "
            "(lqrdob_casadi.loop.frequency, issue 11), which this installation does not have; "
            "remove the key(s) or install a version with it"
        )
    return Job(config, controller, config.robustness, simulate=simulate, margins=margins_available(), batched=batched)


def columns(job: Job) -> list[str]:
    """The CSV header: ``sample``, the drawn parameters by config key, ``rho``, ``stable``, measures,
    ``passes_spec``."""
    cols = ["sample", *job.spread.parameter_names(), "rho", "rho_feedback", "stable", "certified"]
    if job.simulate:
        cols += METRICS
    if job.margins:
        cols += MARGIN_COLUMNS
    return [*cols, "passes_spec"]


def _fingerprint(job: Job, cols: list[str]) -> str:
    """What the rows depend on: the spread, the seed, the design, the scenario, the columns."""
    ctrl = job.controller
    parts = [repr(job.spread), repr(job.config.scenario), repr(cols), ctrl.latency, ctrl.Ts]
    # The controller by its name and its whole state space (every gain of the step is in it).
    parts += [ctrl.name, *(np.asarray(m).tobytes().hex() for m in ctrl.state_space(reference=True))]
    parts += [np.asarray(getattr(job.config.axis, k)).tobytes().hex() for k in ("A1", "B1", "D2", "E1", "Dw")]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def _chunks(todo: list[int], size: int) -> list[list[int]]:
    return [todo[i : i + size] for i in range(0, len(todo), size)]


def run_robust(
    job: Job,
    *,
    samples: int | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    chunk: int | None = None,
    progress: bool = False,
) -> tuple[RobustReport, list[dict]]:
    """Evaluate samples ``0 .. samples-1`` of ``job.spread`` and summarize them.

    Parameters
    ----------
    job : Job
        The config (with its ``[robustness]``), the designed controller, whether to simulate.
    samples : int, optional
        Default ``[robustness] samples``.
    workers : int
        Local processes (1: in this process).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); then ``workers`` is ignored.
    out : path, optional
        CSV to stream the rows to; with ``resume`` the samples already in it are skipped.
    chunk : int, optional
        Samples a task (default 8 simulating, 2000 without).
    progress : bool or callable
        True: a tqdm bar on stderr; a callable ``(done, total)``: called after every finished chunk.

    Raises
    ------
    RobustInterrupted
        On Ctrl-C (SIGINT): the pending chunks are cancelled, the workers stopped and the CSV keeps
        every row before the first unfinished sample (``resume`` continues it).

    Returns
    -------
    (RobustReport, rows)
    """
    n = job.spread.samples if samples is None else samples
    if not is_count(workers, 1):
        raise ConfigError(f"workers must be an integer >= 1; got {workers!r}")
    if not is_count(n, 1):
        raise ConfigError(f"samples must be an integer >= 1; got {n!r}")
    if resume and out is None:
        raise ConfigError("resume needs out: the CSV whose samples to skip")
    cols = columns(job)
    done: dict[int, dict] = {}
    meta = Path(f"{out}.meta.json") if out is not None else None
    fp = _fingerprint(job, cols)
    append = False
    if resume and out is not None and meta is not None and Path(out).exists():
        old = json.loads(meta.read_text()) if meta.exists() else {}
        if old.get("fingerprint") != fp:
            raise ConfigError(
                f"cannot resume {out}: it was written for another spread, seed, design or columns "
                f"(fingerprint {old.get('fingerprint')!r}, now {fp!r}); remove it or choose another --out"
            )
        done = {r["sample"]: r for r in read_rows(out) if r["sample"] < n}
        truncate_partial_line(out)
        append = True
    if meta is not None:
        meta.write_text(json.dumps({"fingerprint": fp, "seed": job.spread.seed, "columns": cols}) + "\n")
    todo = [i for i in range(n) if i not in done]
    size = chunk or (CHUNK_SIMULATE if job.simulate else CHUNK_RHO)
    tasks = _chunks(todo, size)
    writer = OrderedWriter(out, cols, todo, append=append)
    rows = list(done.values())
    t0 = time.perf_counter()
    if tasks and job.simulate and scheduler is None:
        # Compiling the loop can take seconds: done before Ctrl-C is deferred to the end of a chunk,
        # so an interrupt here stops at once (nothing is written yet). Forked workers inherit it.
        robust_sim.precompile(job)
    report_progress = executor.progress(len(todo), progress)
    evaluated = 0
    try:
        with executor.StopOnInterrupt() as stop:
            for chunk_rows in executor.execute(job, tasks, workers=workers, scheduler=scheduler, stop=stop):
                writer.add(chunk_rows)
                rows += chunk_rows
                evaluated += len(chunk_rows)
                report_progress(evaluated)
            if stop.is_set():
                raise RobustInterrupted(written=len(done) + writer.pos, samples=n, out=out)
    finally:
        report_progress(None)
        writer.close()
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: r["sample"])
    report = summarize(
        job, rows, wall_s=wall, evaluated=len(todo), workers=1 if scheduler else workers, scheduler=scheduler
    )
    return report, rows


def _sense(key: str) -> str:
    return SPEC_KEYS.get(key, ("max",))[0]


def summarize(job: Job, rows: list[dict], **info) -> RobustReport:
    """The report of a study from its rows."""
    n = len(rows)
    params = job.spread.parameter_names()
    measures = ["rho", "rho_feedback"] + [c for c in columns(job) if c in METRICS or c in MARGIN_COLUMNS]
    pct: dict[str, Percentiles] = {}
    worst: dict[str, Worst] = {}
    for m in measures:
        v = np.array([r[m] for r in rows], dtype=float)
        ok = np.isfinite(v)
        nan = int((~ok).sum())
        if not ok.any():
            pct[m] = Percentiles(None, None, None, None, nan)
            continue
        lo = _sense(m) == "min"
        q = np.percentile(v[ok], [50, 5, 1] if lo else [50, 95, 99])
        i = int(np.flatnonzero(ok)[np.argmin(v[ok]) if lo else np.argmax(v[ok])])
        pct[m] = Percentiles(float(q[0]), float(q[1]), float(q[2]), float(v[i]), nan)
        worst[m] = Worst(rows[i]["sample"], float(v[i]), {p: rows[i][p] for p in params})
    cert = [r for r in rows if r["certified"]]
    spec = {k: b for k, b in job.spread.spec.bounds}
    return RobustReport(
        samples=n,
        stable_fraction=sum(r["stable"] for r in rows) / n if n else math.nan,
        spec_fraction=sum(r["passes_spec"] for r in rows) / n if n else math.nan,
        certified_samples=len(cert),
        certified_stable=all(r["stable"] for r in cert) if cert else None,
        percentiles=pct,
        worst=worst,
        spec={"bounds": spec, "checked": list(executor.checked_keys(job))},
        parameters=tuple(params),
        **info,
    )


def workers_default() -> int:
    """The processes a local run uses when ``--workers`` is not given: the cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
