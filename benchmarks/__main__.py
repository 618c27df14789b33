"""``python -m benchmarks [--smoke] [--out PATH] [--json]``: every benchmark, results.json, docs table.

A full run writes ``benchmarks/results.json`` and the results section of ``docs/benchmarks.md``; a
smoke run (tiny horizons, few repetitions: it checks that the code runs) writes neither unless
``--out``/``--docs`` say where.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from .report import markdown, update_docs
from .run import DEFAULT_BUILD, REPO, run_all

HERE = Path(__file__).resolve().parent


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="seconds, not minutes: tiny horizons, few repetitions")
    p.add_argument("--out", type=Path, help="results JSON (default: benchmarks/results.json; a smoke run writes none)")
    p.add_argument(
        "--docs",
        type=Path,
        help="markdown file whose results section to rewrite (default: docs/benchmarks.md; a smoke run writes none)",
    )
    p.add_argument("--no-docs", action="store_true", help="leave docs/benchmarks.md alone")
    p.add_argument(
        "--build",
        type=Path,
        default=DEFAULT_BUILD,
        help="scratch folder for builds and caches (default: benchmarks/_build)",
    )
    p.add_argument("--json", action="store_true", help="print the results JSON on stdout (progress goes to stderr)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = parser().parse_args(argv)
    command = " ".join(["python -m benchmarks", *map(shlex.quote, argv)])
    res = run_all(smoke=args.smoke, build=args.build, command=command)
    out = args.out if args.out is not None else (None if args.smoke else HERE / "results.json")
    text = json.dumps(res, indent=1, sort_keys=False, allow_nan=False) + "\n"
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
    docs = (
        args.docs
        if args.docs is not None
        else (None if args.smoke or args.no_docs else REPO / "docs" / "benchmarks.md")
    )
    table = markdown(res)
    if docs is not None and not args.no_docs:
        update_docs(docs, table)
    if args.json:
        sys.stdout.write(text)
    else:
        sys.stdout.write(table)
        if out is not None:
            print(f"\nresults: {out}")
        if docs is not None and not args.no_docs:
            print(f"docs: {docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
