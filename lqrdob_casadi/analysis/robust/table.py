"""The robustness study's CSV: one row per sample, exact doubles, written in sample order.

Rows reach the writer in any order (the pool's and Dask's chunks finish when they finish); it
buffers them until every earlier sample is written, so the file is the same for any worker count,
chunking or scheduler, and a study stopped half way leaves a prefix that ``--resume`` continues.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = ["OrderedWriter", "format_value", "read_rows", "truncate_partial_line"]


def format_value(v) -> str:
    if type(v) is float:  # most values: tested first, 100,000 rows of them are written by one process
        return repr(v)
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    return repr(float(v))  # round-trips: the file holds the exact doubles


def _parse(key: str, v: str):
    if key == "sample":
        return int(v)
    if key == "delay":  # a whole latency is written as an int, a fractional one as its double
        return int(v) if v.lstrip("-").isdigit() else float(v)
    if key in ("stable", "certified", "passes_spec"):
        return v == "true"
    return float(v)


def read_rows(path: str | Path) -> list[dict]:
    """The complete rows of a study's CSV, by sample (a last line cut short is ignored)."""
    with open(path, newline="") as f:
        text = f.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(text.splitlines()))
    return sorted(({k: _parse(k, v) for k, v in r.items()} for r in rows), key=lambda r: r["sample"])


class OrderedWriter:
    """Writes rows to the CSV in sample order as chunks arrive in any order."""

    def __init__(self, path, cols, todo, *, append: bool):
        self.cols, self.todo, self.pos = cols, todo, 0
        self.pending: dict[int, dict] = {}
        self.f = None
        if path is not None:
            self.f = open(path, "a" if append else "w", newline="")
            if not append:
                self.f.write(",".join(cols) + "\n")

    def add(self, rows) -> None:
        for r in rows:
            self.pending[r["sample"]] = r
        while self.pos < len(self.todo) and self.todo[self.pos] in self.pending:
            r = self.pending.pop(self.todo[self.pos])
            if self.f is not None:
                self.f.write(",".join(format_value(r[c]) for c in self.cols) + "\n")
            self.pos += 1
        if self.f is not None:
            self.f.flush()

    def close(self) -> None:
        if self.f is not None:
            self.f.close()


def truncate_partial_line(path) -> None:
    with open(path, "rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)
