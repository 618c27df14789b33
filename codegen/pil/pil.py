#!/usr/bin/env python3
"""Processor-in-the-loop helpers (standard library only): the input table, and the comparison.

    python3 codegen/pil/pil.py table GEN/vectors.csv GEN/lqrdob.h OUT/pil_table.c --rows 20000
    python3 codegen/pil/pil.py compare GEN/vectors.csv --rows 20000 host=host.txt m4-fast=fast.txt ...

``table`` writes the first ``rows`` rows of ``vectors.csv`` (``r, x1..xN``) as a C array of the
controller's real type, each value rounded once to that type here, so that the target and the host
builds read the same bits. ``compare`` reads the ``u <hex> <flags>`` lines the harness printed (see
``pil_main.c``) and reports, for every run, the largest |u - u_host| and |u - u_py| relative to
max |u_py|, where ``u_py`` is the Python model's double ``u`` column of ``vectors.csv`` and
``u_host`` the first run named (the host build in the same precision, ``host=`` by convention).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import struct
import sys
from pathlib import Path

__all__ = ["compare", "main", "read_run", "real_type", "write_table"]


class PilError(Exception):
    """A file the PIL run needs is missing or not what it should be."""


def real_type(header: Path, prefix: str = "lqrdob") -> str:
    """``float`` or ``double``: the ``<prefix>_real`` typedef of the generated header."""
    text = Path(header).read_text(encoding="utf-8")
    m = re.search(rf"typedef\s+(float|double)\s+{re.escape(prefix)}_real\s*;", text)
    if m is None:
        raise PilError(f"{header}: no 'typedef float|double {prefix}_real;' (is --prefix {prefix} right?)")
    return m.group(1)


def inputs(head) -> int:
    """How many inputs a vectors header has: 1 (``r,x1..xN,u``) or ``nu`` (``r1..r_nu,x1..xN,u1..u_nu``)."""
    if head and head[0] == "r" and head[-1] == "u" and len(head) >= 3:
        return 1
    nu = sum(1 for h in head or () if re.fullmatch(r"r\d+", h))
    if nu > 1 and head[:nu] == [f"r{i + 1}" for i in range(nu)] and head[-nu:] == [f"u{i + 1}" for i in range(nu)]:
        return nu
    return 0


def _read_vectors(path: Path, rows: int | None):
    with open(path, newline="", encoding="ascii") as fh:
        reader = csv.reader(fh)
        head = next(reader, None)
        if not inputs(head):
            raise PilError(f"{path}: expected the header r,x1,...,xN,u (or r1,r2,x1,...,xN,u1,u2); got {head!r}")
        out = []
        for row in reader:
            if rows is not None and len(out) >= rows:
                break
            out.append([float(v) for v in row])
    if rows is not None and len(out) < rows:
        raise PilError(f"{path}: {rows} rows asked for, the file has {len(out)}")
    return head, out


def _literal(v: float, real: str) -> str:
    if not math.isfinite(v):
        raise PilError(f"vectors value {v!r} is not finite: the table holds the golden (finite) run")
    if real == "float":
        v = struct.unpack("<f", struct.pack("<f", v))[0]  # the one rounding to float
        s = f"{v:.9g}"  # 9 digits give every float back exactly
    else:
        s = f"{v:.17g}"
    if not any(c in s for c in ".e"):
        s += ".0"
    return s + ("f" if real == "float" else "")


def write_table(vectors: Path, header: Path, out: Path, *, rows: int, prefix: str = "lqrdob") -> Path:
    """Write ``out``: ``pil_rows`` and ``pil_table[rows][NU + NX]`` (r, x) from ``vectors``."""
    real = real_type(header, prefix)
    head, data = _read_vectors(Path(vectors), rows)
    ncol = len(head) - inputs(head)  # r (one per input), x1..xN; not u
    lines = [
        f"/* written by codegen/pil/pil.py from {Path(vectors).name}: {rows} rows of r, x; real = {real} */",
        f'#include "{prefix}.h"',
        "",
        f"const long pil_rows = {rows}L;",
        f"const {prefix}_real pil_table[{rows}][{ncol}] = {{",
    ]
    lines += ["    {" + ", ".join(_literal(v, real) for v in row[:ncol]) + "}," for row in data]
    lines += ["};", ""]
    out = Path(out)
    out.write_text("\n".join(lines), encoding="ascii")
    return out


def read_run(path: Path) -> tuple[list[float], list[int]]:
    """The ``u`` values and flags a harness printed (``u <hex> [<hex> ...] <flags>`` lines, one ``<hex>`` per
    input, the inputs of a sample one after another in the list; other lines ignored)."""
    us, flags, done = [], [], False
    for line in Path(path).read_text(encoding="utf-8", errors="replace").splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0] == "u":
            for h in parts[1:-1]:
                bits = bytes.fromhex(h)
                us.append(struct.unpack(">f" if len(bits) == 4 else ">d", bits)[0])
            flags.append(int(parts[-1]))
        elif line.startswith("pil: rows"):
            done = int(parts[2]) == len(flags)
    if not done:
        raise PilError(f"{path}: the run did not finish (no 'pil: rows {len(flags)}' line after the samples)")
    return us, flags


def compare(vectors: Path, runs: dict[str, Path], *, rows: int) -> dict:
    """Errors of every run against the first one (the host build) and against the Python model."""
    head, data = _read_vectors(Path(vectors), rows)
    nu = inputs(head)
    u_py = [v for row in data for v in row[-nu:]]
    scale = max(abs(v) for v in u_py) or 1.0
    loaded = {k: read_run(p) for k, p in runs.items()}
    for k, (u, _) in loaded.items():
        if len(u) != rows * nu:
            raise PilError(f"run {k!r}: {len(u) // nu} samples, expected {rows}")
    ref_name = next(iter(loaded))
    u_ref, f_ref = loaded[ref_name]
    out = {"rows": rows, "max_abs_u_py": scale, "reference_run": ref_name, "runs": {}}
    for k, (u, f) in loaded.items():
        d_ref = [abs(a - b) for a, b in zip(u, u_ref)]
        d_py = [abs(a - b) for a, b in zip(u, u_py)]
        out["runs"][k] = {
            f"max_rel_err_vs_{ref_name}": max(d_ref) / scale,
            "max_rel_err_vs_python": max(d_py) / scale,
            "worst_row_vs_python": d_py.index(max(d_py)) // nu + 1,
            f"bit_identical_to_{ref_name}": sum(
                all(a == b for a, b in zip(u[i * nu : (i + 1) * nu], u_ref[i * nu : (i + 1) * nu])) for i in range(rows)
            ),
            f"flags_equal_to_{ref_name}": sum(a == b for a, b in zip(f, f_ref)),
            "saturated": sum(1 for v in f if v & 1),
            "rejected": sum(1 for v in f if v & 6),
        }
    return out


def _format(res: dict) -> str:
    ref = res["reference_run"]
    lines = [
        (
            f"pil: {res['rows']} rows; errors relative to max|u_py| = {res['max_abs_u_py']:.6g} "
            "(u_py: the Python model, double, vectors.csv)"
        ),
        f"  {'run':<14} {'vs ' + ref:>12} {'vs python':>12} {'bit-equal':>10} {'flags equal':>12} {'saturated':>10}",
    ]
    for k, e in res["runs"].items():
        lines.append(
            f"  {k:<14} {e[f'max_rel_err_vs_{ref}']:>12.3e} {e['max_rel_err_vs_python']:>12.3e} "
            f"{e[f'bit_identical_to_{ref}']:>10d} {e[f'flags_equal_to_{ref}']:>12d} {e['saturated']:>10d}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="pil.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("table", help="vectors.csv -> pil_table.c")
    t.add_argument("vectors", type=Path)
    t.add_argument("header", type=Path, help="the generated <prefix>.h (for the real type)")
    t.add_argument("out", type=Path)
    t.add_argument("--rows", type=int, default=20000)
    t.add_argument("--prefix", default="lqrdob")
    c = sub.add_parser("compare", help="errors of the runs against the host run and the Python model")
    c.add_argument("vectors", type=Path)
    c.add_argument("runs", nargs="+", help="NAME=FILE, the host build first")
    c.add_argument("--rows", type=int, default=20000)
    c.add_argument("--json", type=Path, help="also write the figures as JSON here")
    c.add_argument("--max-vs-host", type=float, help="exit 1 if a run is further than this from the host run")
    args = p.parse_args(argv)
    try:
        if args.rows <= 0:
            raise PilError(f"--rows must be a positive number of samples; got {args.rows}")
        if args.cmd == "table":
            write_table(args.vectors, args.header, args.out, rows=args.rows, prefix=args.prefix)
            return 0
        runs = {}
        for spec in args.runs:
            name, sep, path = spec.partition("=")
            if not sep or not name or not path:
                raise PilError(f"a run is NAME=FILE; got {spec!r}")
            runs[name] = Path(path)
        res = compare(args.vectors, runs, rows=args.rows)
    except (PilError, OSError, ValueError) as e:
        print(f"pil.py: {e}", file=sys.stderr)
        return 2
    print(_format(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    ref = res["reference_run"]
    if args.max_vs_host is not None:
        bad = [k for k, e in res["runs"].items() if not e[f"max_rel_err_vs_{ref}"] <= args.max_vs_host]
        if bad:
            print(f"pil: FAIL: {', '.join(bad)} further than {args.max_vs_host:g} from {ref}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
