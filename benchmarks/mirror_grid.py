"""The realistic mirror family (issue 19, item 5): how many fast steering mirrors design and certify.

Every point of :data:`GRID` is a :class:`~lqrdob_casadi.model.mirror.Mirror` weighted by the rule of
docs/design.md ("How to weight a mirror") and designed with ``lqrdob_casadi.synthesis.pipeline.design`` as
``lqrdob design`` runs it (strict: an uncertified design raises). A point passes when the design
returns and ``d.certified``; a failure is classed by its exception and the first clause of its
message with the numbers blanked, so the margins of one failure mode do not split it into classes.

The grid, 5 x 3 x 2 x 3 x 4 x 2 = 720 axes: resonance 20, 50, 150, 400, 1000 Hz; damping 0.02,
0.1, 0.5; DC gain 1e-3, 1e-2 rad/V; driver lag none, 0.1, 0.5 ms; loop rate 2, 5, 10, 20 kHz;
delay 0, 1 sample; ``u_max`` 10 V throughout.

``python -m benchmarks.mirror_grid [--smoke] [--workers 2] [--json] [--out PATH] [--failures DIR]``
runs it in a process pool (2 workers by default, for a 2-core machine) and prints the pass rate by
each parameter, the failure classes, the median design time and the wall time; ``--failures DIR``
writes one config per failure class there (``lqrdob design DIR/<class>.toml`` reproduces it).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import re
import sys
import time
from pathlib import Path

from .stats import log, median

# Each parameter's values (SI; f0 and fs in Hz). Log-spaced where the family spans decades.
GRID = {
    "f0": (20.0, 50.0, 150.0, 400.0, 1000.0),
    "zeta": (0.02, 0.1, 0.5),
    "dc_gain": (1e-3, 1e-2),
    "T": (0.0, 1e-4, 5e-4),
    "fs": (2e3, 5e3, 10e3, 20e3),
    "delay": (0, 1),
}
U_MAX = 10.0  # V
# The smoke run: two points that design on the tree this was written on and one of each kind that did not.
SMOKE = (
    {"f0": 100.0, "zeta": 0.05, "dc_gain": 5e-3, "T": 0.0, "fs": 5e3, "delay": 0},
    {"f0": 20.0, "zeta": 0.02, "dc_gain": 1e-3, "T": 0.0, "fs": 2e3, "delay": 1},
    {"f0": 100.0, "zeta": 0.05, "dc_gain": 5e-3, "T": 1e-4, "fs": 5e3, "delay": 0},
)
# The table's groupings, in this order: the four the issue asks for first.
BY = ("f0", "T", "fs", "delay", "zeta", "dc_gain")
UNITS = {"f0": "Hz", "T": "s", "fs": "Hz", "delay": "samples", "zeta": "", "dc_gain": "rad/V"}
WORKERS = 2
_NUMBER = re.compile(r"[-+]?(\d+\.\d*|\.\d+)([eE][-+]?\d+)?|[-+]?\d+[eE][-+]?\d+")


def points(grid: dict | None = None) -> list[dict]:
    """Every combination of the grid's values, as keyword dicts of :class:`Mirror`."""
    g = GRID if grid is None else grid
    return [dict(zip(g, values)) for values in itertools.product(*g.values())]


def mirror(p: dict):
    from lqrdob_casadi.model.mirror import Mirror

    return Mirror(p["f0"], p["zeta"], p["dc_gain"], p["fs"], T=p["T"], delay=p["delay"], u_max=U_MAX)


def failure_class(exc: BaseException) -> str:
    """``"ClassName: first clause of the message"`` with every measured number as ``#``.

    See :func:`classify`; an exception that is not one of the package's is marked as a bug.
    """
    from lqrdob_casadi.errors import LqrdobError

    name = type(exc).__name__ if isinstance(exc, LqrdobError) else f"{type(exc).__name__} (not an LqrdobError: a bug)"
    return classify(name, str(exc))


def classify(name: str, message: str) -> str:
    """``"name: first clause of message"``, its measured numbers blanked.

    The first clause (up to ``;``) says what failed; what follows is advice. Numbers with a decimal
    point or an exponent (margins, statuses' figures) are blanked and ``(margin #)`` dropped, so
    two points failing the same check by different margins fall in one class; integers (``(33)``,
    ``F=-1``, ``P1``) name the check and stay.
    """
    msg = message.split(";")[0].strip()
    msg = _NUMBER.sub("#", msg)
    msg = re.sub(r"\s*\(margin #\)", "", msg)
    msg = re.sub(r"\s+", " ", msg).strip()
    return f"{name}: {msg[:200]}" if msg else f"{name}: (no message)"


def _init() -> None:
    """Import and warm the design once per worker, so that the timings are of the design alone."""
    from lqrdob_casadi.model.mirror import mirror_config
    from lqrdob_casadi.synthesis.pipeline import design

    try:
        design(mirror_config(mirror(SMOKE[0])))
    except Exception:  # a failing warm-up still warmed the imports and the solver
        pass


def design_point(p: dict) -> dict:
    """Design one point: passed or the failure's class and message, the time, the chosen ``R``."""
    from lqrdob_casadi.model.mirror import mirror_config
    from lqrdob_casadi.synthesis.pipeline import design

    cfg = mirror_config(mirror(p))
    out = {**p, "name": cfg.name}
    t0 = time.perf_counter()
    try:
        d = design(cfg)
    except Exception as exc:  # every failure is data here: classed, never raised
        out.update(seconds=time.perf_counter() - t0, passed=False, failure=failure_class(exc), message=str(exc))
        out["exit_code"] = getattr(exc, "exit_code", 1)
        return out
    out.update(seconds=time.perf_counter() - t0, passed=bool(d.certified), warnings=list(d.warnings))
    if not d.certified:  # strict design raises instead; kept in case that changes
        out.update(failure="uncertified: design returned with failing checks", message=str(d.failed_checks()))
    if d.weighting is not None:
        out.update(rho=d.weighting.rho, R_at_bound=bool(d.weighting.at_bound))
    return out


def run(*, smoke: bool = False, workers: int = WORKERS, grid: list[dict] | None = None) -> dict:
    """Design every point in a pool of ``workers`` processes; the rows, the summary and the timings."""
    import multiprocessing as mp

    pts = list(SMOKE) if smoke else (points() if grid is None else grid)
    # One BLAS thread per worker: the pool is the parallelism, and two workers each running two
    # BLAS threads would fight over two cores. An explicit setting (to test a kernel) is kept, and
    # the parent's environment is restored after, for the benchmarks that run after this one.
    saved = dict(os.environ)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    log(f"mirror grid: {len(pts)} points on {workers} workers")
    t0 = time.perf_counter()
    try:
        # spawn: each worker starts clean and reads the BLAS settings above (a fork would inherit
        # the parent's BLAS as it was loaded).
        with mp.get_context("spawn").Pool(workers, initializer=_init) as pool:
            rows = []
            for i, row in enumerate(pool.imap(design_point, pts, chunksize=1), 1):
                rows.append(row)
                if i % 50 == 0:
                    log(f"mirror grid: {i}/{len(pts)}")
    finally:
        os.environ.clear()
        os.environ.update(saved)
    wall = time.perf_counter() - t0
    return {
        "grid": {k: list(v) for k, v in GRID.items()} if not smoke and grid is None else None,
        "u_max": U_MAX,
        **summarize(rows),
        "wall_s": wall,
        "workers": workers,
        "rows": rows,
    }


def summarize(rows: list[dict]) -> dict:
    """Pass rates overall and by each parameter, the failure classes (count, example), median time."""
    by = {}
    for key in BY:
        groups: dict = {}
        for r in rows:
            groups.setdefault(r[key], []).append(r["passed"])
        by[key] = {repr(k): {"passed": sum(v), "total": len(v)} for k, v in sorted(groups.items())}
    classes: dict = {}
    for r in rows:
        if not r["passed"]:
            c = classes.setdefault(r["failure"], {"count": 0, "example": r["name"], "example_message": r["message"]})
            c["count"] += 1
    passed = sum(r["passed"] for r in rows)
    return {
        "points": len(rows),
        "passed": passed,
        "pass_rate": passed / len(rows) if rows else None,
        "by": by,
        "failure_classes": dict(sorted(classes.items(), key=lambda kv: -kv[1]["count"])),
        "median_design_s": median([r["seconds"] for r in rows]) if rows else None,
        "median_design_s_passed": median([r["seconds"] for r in rows if r["passed"]]) if passed else None,
    }


def table(res: dict) -> str:
    """The summary as plain text: pass rate by parameter, the failure classes, the times."""
    lines = [
        f"mirror grid: {res['passed']} of {res['points']} design and certify ({100 * res['pass_rate']:.1f} %)",
        f"median design time {res['median_design_s']:.3f} s; wall {res['wall_s']:.1f} s on {res['workers']} workers",
        "",
    ]
    for key in BY:
        unit = f" ({UNITS[key]})" if UNITS[key] else ""
        lines.append(f"by {key}{unit}:")
        for value, c in res["by"][key].items():
            lines.append(f"  {value:>8}  {c['passed']:4d} / {c['total']:<4d} {100 * c['passed'] / c['total']:5.1f} %")
        lines.append("")
    lines.append("failure classes:")
    for name, c in res["failure_classes"].items():
        lines.append(f"  {c['count']:4d}  {name}")
        lines.append(f"        e.g. {c['example']}")
    if not res["failure_classes"]:
        lines.append("  none")
    return "\n".join(lines) + "\n"


def markdown(res: dict) -> list[str]:
    """The grid's section of docs/benchmarks.md: pass rate by resonance, lag, rate and delay, the classes."""
    from .report import _f, _row

    what = "smoke points" if res.get("grid") is None else "grid points"
    lines = [
        f"**Mirror family** (`python -m benchmarks.mirror_grid`; docs/design.md, How to weight a mirror): "
        f"{res['passed']} of {res['points']} {what} design and certify; median design {_f(res['median_design_s'])} s, "
        f"wall {_f(res['wall_s'])} s on {res['workers']} workers",
        "",
        _row("parameter", "value", "passed", "of"),
        _row("---", "---", "---", "---"),
    ]
    for key in BY[:4]:
        for value, c in res["by"][key].items():
            lines.append(_row(f"{key} ({UNITS[key]})", value, c["passed"], c["total"]))
    lines += ["", _row("failures", "class"), _row("---", "---")]
    lines += [_row(c["count"], name.replace("|", "/")) for name, c in res["failure_classes"].items()]
    return [*lines, ""]


def targets(res: dict) -> list[dict]:
    """Issue 19's target in report.py's format: 98 % of the grid designs and certifies (a smoke run measures none)."""
    from .report import _get, _target

    g = res.get("mirror_grid") or {}
    return [
        _target(
            "mirror_grid_pass_rate",
            "mirror family: fraction of the grid that designs and certifies",
            _get(g, "pass_rate") if g.get("grid") is not None else None,
            ">=",
            0.98,
        )
    ]


def write_failures(res: dict, folder: Path) -> list[Path]:
    """One config per failure class in ``folder`` (the class's first example), and ``classes.txt``."""
    from lqrdob_casadi.model.mirror import config_text

    folder.mkdir(parents=True, exist_ok=True)
    rows = {r["name"]: r for r in res["rows"]}
    written, index = [], []
    for i, (name, c) in enumerate(res["failure_classes"].items(), 1):
        row = rows[c["example"]]
        path = folder / f"class{i}-{row['name']}.toml"
        head = (
            f"# failure class {i} ({c['count']} of {res['points']} grid points): {name}\n# message: {row['message']}\n"
        )
        path.write_text(head + config_text(mirror(row)), encoding="utf-8")
        written.append(path)
        index.append(f"{path.name}\n  {c['count']} points: {name}\n  {row['message']}\n")
    (folder / "classes.txt").write_text("\n".join(index), encoding="utf-8")
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.mirror_grid", description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help=f"{len(SMOKE)} points instead of the grid: checks that it runs")
    p.add_argument("--workers", type=int, default=WORKERS, help=f"processes (default {WORKERS})")
    p.add_argument("--json", action="store_true", help="print the results JSON on stdout instead of the table")
    p.add_argument("--out", type=Path, help="also write the results JSON there")
    p.add_argument("--failures", type=Path, help="write one config per failure class into this folder")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    res = run(smoke=args.smoke, workers=args.workers)
    text = json.dumps(res, indent=1, allow_nan=False) + "\n"
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
    if args.failures is not None:
        for path in write_failures(res, args.failures):
            log(f"mirror grid: wrote {path}")
    sys.stdout.write(text if args.json else table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
