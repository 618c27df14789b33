"""Every ``--json`` output of the presets, written to a directory, and two such directories compared.

A re-layout of the package must not change what a user sees. This runs each command of ``lqrdob``
with ``--json`` on each built-in preset (and on the examples that exercise the other paths), writes
one file per run, and with ``--compare`` says which outputs differ between two trees' runs on the
same machine. Timings (``elapsed_s`` and the like) are dropped before the comparison: they are the
machine's, not the code's.

Usage::

    python -m benchmarks.json_outputs OUT_DIR            # run everything into OUT_DIR
    python -m benchmarks.json_outputs --compare A B      # exit 1 if any output differs
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

PRESETS = ("paper", "paper-printed", "paper-jitter")
ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples"

# (file name, argv after `lqrdob`): the runs of one tree.
RUNS: list[tuple[str, list[str]]] = [
    *((f"design-{p}", ["design", "--preset", p]) for p in PRESETS),
    *((f"analyze-{p}", ["analyze", "--preset", p, "--compare"]) for p in PRESETS),
    *((f"simulate-{p}", ["simulate", "--preset", p]) for p in PRESETS),
    *((f"robust-{p}", ["robust", "--preset", p, "--samples", "40", "--workers", "1"]) for p in PRESETS),
    *(
        (f"{cmd}-{p}-{c}", [cmd, "--preset", p, "--controller", c])
        for cmd in ("analyze", "simulate")
        for p in ("paper-jitter",)
        for c in ("pid", "adrc", "lqg")
    ),
    ("robust-paper-pid", ["robust", "--preset", "paper", "--controller", "pid", "--samples", "20", "--workers", "1"]),
    ("jitter-paper-jitter", ["jitter", "--preset", "paper-jitter"]),
    ("jitter-gyro", ["jitter", str(EXAMPLES / "jitter-gyro.toml")]),
    ("jitter-delay1", ["jitter", str(EXAMPLES / "jitter-delay1.toml")]),
    ("fit-frf", ["fit", str(EXAMPLES / "fsm-frf.csv")]),
    ("fit-chirp", ["fit", str(EXAMPLES / "fsm-chirp.csv")]),
    ("codegen-paper-jitter", ["codegen", "--preset", "paper-jitter", "-o", "{tmp}"]),
    ("codegen-paper-jitter-pid", ["codegen", "--preset", "paper-jitter", "--controller", "pid", "-o", "{tmp}"]),
    # Both axes of a mirror (issue 24): every command with a two-axis path.
    *((f"{cmd}-tip-tilt", [cmd, "--preset", "tip-tilt"]) for cmd in ("design", "analyze", "simulate")),
    ("robust-tip-tilt", ["robust", "--preset", "tip-tilt", "--samples", "40"]),
    ("codegen-tip-tilt", ["codegen", "--preset", "tip-tilt", "-o", "{tmp}"]),
]

# A difference of a number by at most this (relative) is rounding: the summation order of a sum.
RTOL = 1e-12
# Keys whose values are the machine's (wall time) or a temporary path, not the code's.
VOLATILE = ("elapsed", "seconds", "time_s", "wall", "build_s", "compile_s", "per_sample", "path", "dir", "output")


def _scrub(obj):
    if isinstance(obj, dict):
        return {k: _scrub(v) for k, v in obj.items() if not any(tag in k.lower() for tag in VOLATILE)}
    if isinstance(obj, list):
        return [_scrub(v) for v in obj]
    return obj


def run_all(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    failed = 0
    for name, argv in RUNS:
        with tempfile.TemporaryDirectory() as tmp:
            args = [a.replace("{tmp}", tmp) for a in argv]
            proc = subprocess.run(
                [sys.executable, "-m", "lqrdob_casadi.cli", *args, "--json"],
                capture_output=True,
                text=True,
                env=env,
                check=False,
            )
        # The examples' paths are the tree's: the command line by the file's name, not where it lies.
        record = {"argv": argv, "returncode": proc.returncode}
        try:
            record["output"] = _scrub(json.loads(proc.stdout))
        except json.JSONDecodeError:
            record["stdout"] = proc.stdout
            record["stderr_tail"] = proc.stderr[-2000:]
            failed += 1
        (out / f"{name}.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        print(f"{name}: exit {proc.returncode}", flush=True)
    return failed


def _paths(x, y, at: str = "") -> list[str]:
    """Where two JSON values differ: a path per difference (``rows[3].residual_rms``, ``+key``, ``-key``)."""
    if isinstance(x, dict) and isinstance(y, dict):
        out = [f"{at}-{k}" for k in x.keys() - y.keys()] + [f"{at}+{k}" for k in y.keys() - x.keys()]
        for k in sorted(x.keys() & y.keys()):
            out += _paths(x[k], y[k], f"{at}.{k}" if at else k)
        return out
    if isinstance(x, list) and isinstance(y, list):
        if len(x) != len(y):
            return [f"{at}: {len(x)} -> {len(y)} entries"]
        return [p for i, (u, v) in enumerate(zip(x, y)) for p in _paths(u, v, f"{at}[{i}]")]
    if x == y:
        return []
    if isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool) and x and y:
        return [f"{at}: {x!r} -> {y!r} (relative {abs(x - y) / max(abs(x), abs(y)):.1e})"]
    return [f"{at}: {x!r} -> {y!r}"]


def _rounding_only(where: list[str], rtol: float) -> bool:
    """Whether every difference is a number that moved by at most ``rtol`` (relative)."""
    return all(w.endswith(")") and "(relative " in w and float(w.rsplit(" ", 1)[1][:-1]) <= rtol for w in where)


def _view(path: Path) -> dict:
    """A run's record as compared: the volatile keys dropped (also from a record written before they
    were), the examples by their file's name (the tree they lie in is not the code's)."""
    rec = json.loads(path.read_text())
    rec["argv"] = [Path(a).name if "/" in a else a for a in rec["argv"]]
    if "output" in rec:
        rec["output"] = _scrub(rec["output"])
    return rec


def compare(a: Path, b: Path) -> int:
    names = sorted({p.name for p in a.glob("*.json")} | {p.name for p in b.glob("*.json")})
    differ = 0
    for n in names:
        pa, pb = a / n, b / n
        if not (pa.exists() and pb.exists()):
            print(f"differs: {n} (only in {'the second' if pb.exists() else 'the first'})")
            differ += 1
            continue
        where = _paths(_view(pa), _view(pb))
        if where:
            differ += 1
            note = f" (numbers only, each within {RTOL:g} relative)" if _rounding_only(where, RTOL) else ""
            print(f"differs: {n}{note}")
            for w in where[:20]:
                print(f"  {w}"[:240])
            if len(where) > 20:
                print(f"  ... {len(where) - 20} more")
    print(f"{len(names) - differ} of {len(names)} outputs identical")
    return 1 if differ else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="OUT_DIR, or with --compare the two directories")
    ap.add_argument("--compare", action="store_true", help="compare two directories written by this script")
    ns = ap.parse_args(argv)
    if ns.compare:
        if len(ns.dirs) != 2:
            ap.error("--compare takes two directories")
        return compare(*ns.dirs)
    if len(ns.dirs) != 1:
        ap.error("give one output directory")
    return 1 if run_all(ns.dirs[0]) else 0


if __name__ == "__main__":
    raise SystemExit(main())
