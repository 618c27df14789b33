"""``lqrdob bench``: the step-cost and simulator-speed benchmarks of a source checkout.

The benchmarks are not part of the installed package: they live in ``benchmarks/`` next to
``lqrdob_casadi/`` in the repository (an editable install), with their C harnesses and the
hand-written references. This runs ``python -m benchmarks`` there.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

__all__ = ["add_arguments", "run", "benchmarks_dir"]

EXIT_NO_CHECKOUT = 2

# ``python -m benchmarks`` in a child whose Python warnings read as the command's other output: one
# ``lqrdob bench: note:`` line each, once, without the file path and source line Python prints (the
# benchmarks generate C for the paper's design, which has no u_max: the generator warns each time).
_CHILD = """
import runpy, sys, warnings
seen = set()
def note(message, category, filename, lineno, file=None, line=None):
    text = " ".join(str(message).split())
    if text not in seen:
        seen.add(text)
        print("lqrdob bench: note: " + text, file=sys.stderr, flush=True)
warnings.showwarning = note
runpy.run_module("benchmarks", run_name="__main__", alter_sys=True)
"""


def benchmarks_dir() -> Path:
    """Where a source checkout keeps the benchmarks: ``<repo>/benchmarks`` beside the package."""
    return Path(__file__).resolve().parents[2] / "benchmarks"


def add_arguments(p) -> None:
    p.add_argument(
        "--smoke", action="store_true", help="a quick run (about a minute) that checks every benchmark works"
    )
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.add_argument("--out", help="where to write the results JSON (default: benchmarks/results.json for a full run)")
    p.add_argument("--build", metavar="DIR", help="scratch folder for builds and caches (default: benchmarks/_build)")


def run(args) -> int:
    bench = benchmarks_dir()
    if not (bench / "__main__.py").is_file():
        print(
            f"lqrdob bench: the benchmarks run from a source checkout (an editable install, pip install -e .); "
            f"this lqrdob_casadi is installed without them (no {bench}/__main__.py)",
            file=sys.stderr,
        )
        return EXIT_NO_CHECKOUT
    from ._common import Progress, check_output_dir

    if args.out:
        out = Path(args.out)
        if out.is_dir():
            print(f"lqrdob bench: OutputPathError: --out {args.out!r} is a folder; give a file name", file=sys.stderr)
            return EXIT_NO_CHECKOUT
        check_output_dir(out.resolve().parent, "--out")  # before a minute of benchmarks, not after
    root = bench.parent
    cmd = [sys.executable, "-c", _CHILD]
    if args.smoke:
        cmd.append("--smoke")
    if args.json:
        cmd.append("--json")
    if args.out:
        cmd += ["--out", str(Path(args.out).resolve())]
    if args.build:
        cmd += ["--build", str(Path(args.build).resolve())]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    with Progress("bench", quiet=args.json) as progress:
        progress.phase("running the benchmarks" + (" (smoke: about a minute)" if args.smoke else " (several minutes)"))
        return subprocess.call(cmd, cwd=root, env=env)
