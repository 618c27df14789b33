"""Measured data of an axis, read from CSV: a frequency response or a time record.

Three layouts, each a header row and one sample per line (blank lines and lines starting with
``#`` are skipped, so an analyser's metadata may stay in the file):

=================================  ===================================================================
header                             meaning
=================================  ===================================================================
``frequency_hz,magnitude,phase_deg``  ``|G(j 2 pi f)|`` linear (rad per V), phase in degrees, wrapped
                                   or unwrapped (it is unwrapped here)
``frequency_hz,real,imag``         ``G(j 2 pi f)`` as real and imaginary parts
``t,u,y``                          a time record: uniform ``t`` (s), the plant input ``u`` (V, held
                                   over each period) and the position ``y`` (rad)
=================================  ===================================================================

Columns may come in any order. Every refusal names the file, the line and the column.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..._validate import describe
from ...errors import DataError

__all__ = [
    "LAYOUTS",
    "MeasuredResponse",
    "TimeRecord",
    "from_table",
    "read_csv",
    "read_table",
    "require_points",
    "response_of",
    "uniform_period",
]

LAYOUTS = {
    "magnitude_phase": ("frequency_hz", "magnitude", "phase_deg"),
    "real_imag": ("frequency_hz", "real", "imag"),
    "time": ("t", "u", "y"),
}
# A time record's steps may deviate from the mean period by this fraction: CSV writers round t.
UNIFORM_TOL = 0.01


@dataclass(frozen=True, eq=False)
class MeasuredResponse:
    """A measured frequency response.

    Attributes
    ----------
    frequency_hz : (n,) array
        Strictly increasing, > 0.
    H : (n,) complex array
        ``G(j 2 pi f)`` in rad per V.
    source : str
        Where it came from (a file name), for messages.
    """

    frequency_hz: np.ndarray
    H: np.ndarray
    source: str = "data"

    @property
    def n_points(self) -> int:
        return self.frequency_hz.size

    @property
    def omega(self) -> np.ndarray:
        """Angular frequency, rad/s."""
        return 2 * np.pi * self.frequency_hz

    @property
    def phase_deg(self) -> np.ndarray:
        """The phase, unwrapped from the lowest frequency, in degrees."""
        return np.degrees(np.unwrap(np.angle(self.H)))


@dataclass(frozen=True, eq=False)
class TimeRecord:
    """A uniformly sampled record of the plant input ``u`` and the position ``y``.

    Attributes
    ----------
    t, u, y : (n,) arrays
    Ts : float
        The record's sample period, s: ``(t[-1] - t[0]) / (n - 1)``.
    source : str
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    Ts: float
    source: str = "data"

    @property
    def n_points(self) -> int:
        return self.t.size


def _rows(path: Path):
    """(line number, cells) of every non-blank, non-comment line."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise DataError(f"cannot read data file {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text (UTF-8) CSV file") from None
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        yield lineno, [c.strip() for c in next(csv.reader([line]))]


def _layout(path: Path, lineno: int, header: list[str], layouts: dict) -> tuple[str, list[int]]:
    names = [h.lower() for h in header]
    for kind, cols in layouts.items():
        if sorted(names) == sorted(cols):
            return kind, [names.index(c) for c in cols]
    known = "; ".join(",".join(c) for c in layouts.values())
    raise DataError(f"{path}, line {lineno}: unknown header {','.join(header)!r}; expected one of: {known}")


def read_table(path: str | Path, layouts: dict = LAYOUTS) -> tuple[str, tuple, list[int], np.ndarray, list[int]]:
    """The numbers of a CSV file whose header is one of ``layouts``: ``(kind, columns, order, data, lines)``.

    ``data[:, k]`` is the column named ``columns[k]``, found at position ``order[k]`` of the header;
    ``lines[i]`` is the file's line number of ``data[i]``. Refuses (naming line and column) an unknown
    header, a wrong number of cells, an empty, non-numeric or non-finite cell, fewer than 3 data lines.
    """
    path = Path(path)
    rows = _rows(path)
    first = next(rows, None)
    if first is None:
        raise DataError(f"{path}: no header row; the file is empty")
    kind, order = _layout(path, first[0], first[1], layouts)
    cols = layouts[kind]
    header = first[1]
    values, lines = [], []
    for lineno, cells in rows:
        if len(cells) != len(header):
            raise DataError(
                f"{path}, line {lineno}: {len(cells)} cells; the header has {len(header)} ({','.join(header)})"
            )
        row = []
        for name, j in zip(cols, order):
            cell = cells[j]
            where = f"{path}, line {lineno}, column {j + 1} ({name!r})"
            if cell == "":
                raise DataError(f"{where}: empty cell; every cell must be a number")
            try:
                v = float(cell)
            except ValueError:
                raise DataError(f"{where}: {cell!r} is not a number") from None
            if not math.isfinite(v):
                raise DataError(f"{where}: {cell!r}; every cell must be a finite number")
            row.append(v)
        values.append(row)
        lines.append(lineno)
    if len(values) < 3:
        raise DataError(f"{path}: {len(values)} data line(s); a fit needs many more (3 per model parameter)")
    return kind, cols, order, np.array(values), lines


def read_csv(path: str | Path) -> MeasuredResponse | TimeRecord:
    """Read a measured frequency response or time record from a CSV file with a header row.

    Returns
    -------
    MeasuredResponse or TimeRecord
        By the header: frequency layouts give a :class:`MeasuredResponse`, ``t,u,y`` a :class:`TimeRecord`.

    Raises
    ------
    DataError
        Naming the line and column: an unknown header, a wrong number of cells, an empty or
        non-numeric cell, NaN or infinity, a frequency that is not positive or not strictly
        increasing, a negative magnitude, a non-uniform ``t``; or fewer than 3 data lines.
    """
    return from_table(Path(path), *read_table(path))


def from_table(path: Path, kind: str, cols, order, data: np.ndarray, lines: list[int]) -> MeasuredResponse | TimeRecord:
    """The record of one of :data:`LAYOUTS` from :func:`read_table`'s numbers."""
    x = data[:, 0]
    col0 = f"column {order[0] + 1} ({cols[0]!r})"
    if kind == "time":
        t, u, y = data.T
        return TimeRecord(t, u, y, uniform_period(path, lines, col0, t), str(path))
    if x[0] <= 0:
        raise DataError(f"{path}, line {lines[0]}, {col0}: frequency {describe(x[0])} Hz; frequencies must be > 0")
    bad = np.flatnonzero(np.diff(x) <= 0)
    if bad.size:
        i = bad[0] + 1
        what = "repeats" if x[i] == x[i - 1] else "is below"
        raise DataError(
            f"{path}, line {lines[i]}, {col0}: frequency {describe(x[i])} Hz {what} the previous line's "
            f"{describe(x[i - 1])} Hz; "
            "frequencies must be strictly increasing"
        )
    return MeasuredResponse(x, response_of(path, kind, order, data[:, 1], data[:, 2], lines), str(path))


def response_of(path: Path, kind: str, order, c1: np.ndarray, c2: np.ndarray, lines: list[int]) -> np.ndarray:
    """The complex response from its two columns (``magnitude, phase_deg`` or ``real, imag``), in frequency order.

    A magnitude <= 0 or ``real = imag = 0`` is refused naming the line (and column ``order[1] + 1``).
    """
    if kind.endswith("magnitude_phase"):
        mag, phase = c1, np.radians(np.unwrap(c2, period=360.0))
        bad = np.flatnonzero(mag <= 0)
        if bad.size:
            i = bad[0]
            raise DataError(
                f"{path}, line {lines[i]}, column {order[1] + 1} ('magnitude'): {mag[i]!r}; a magnitude must be "
                "> 0 (linear, rad per V, not dB)"
            )
        return mag * np.exp(1j * phase)
    H = c1 + 1j * c2
    bad = np.flatnonzero(H == 0)
    if bad.size:
        raise DataError(f"{path}, line {lines[bad[0]]}: real = imag = 0; the response must be nonzero")
    return H


def uniform_period(path: Path, lines: list[int], col0: str, t: np.ndarray) -> float:
    """The period ``Ts`` of a uniform ``t``, refusing (naming the line) a ``t`` off the grid ``t0 + k Ts``."""
    n = t.size
    Ts = (t[-1] - t[0]) / (n - 1)
    if not Ts > 0:
        raise DataError(
            f"{path}, line {lines[-1]}, {col0}: t must increase; the last t {t[-1]!r} <= the first {t[0]!r}"
        )
    dev = np.abs(t - (t[0] + Ts * np.arange(n)))
    bad = np.flatnonzero((dev > UNIFORM_TOL * Ts) | np.r_[False, np.diff(t) <= 0])
    if bad.size:
        i = bad[0]
        raise DataError(
            f"{path}, line {lines[i]}, {col0}: t = {t[i]!r} s is off the uniform grid t0 + k Ts "
            f"(Ts = {Ts:.6g} s, expected {t[0] + Ts * i:.6g} s); t must be uniformly sampled"
        )
    return float(Ts)


def require_points(data: MeasuredResponse | TimeRecord, n_params: int, model: str) -> None:
    """Refuse data with fewer than 3 points per parameter of ``model``."""
    need = 3 * n_params
    if data.n_points < need:
        raise DataError(
            f"{data.source}: {data.n_points} data points; model {str(model)!r} has {n_params} parameters and needs at "
            f"least {need} (3 per parameter)"
        )
