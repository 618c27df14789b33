"""Measured data of the two-axis (tip-tilt) mirror, read from CSV: a 2x2 frequency response or a two-input record.

Three more layouts beside the single-axis ones of :mod:`.measured` (same rules: a header row, one
sample a line, ``#`` lines and blank lines skipped, columns in any order):

=================================================  ================================================
header                                             meaning
=================================================  ================================================
``frequency_hz,input,output,magnitude,phase_deg``  ``G_output,input(j 2 pi f)``, one line per
                                                   frequency and pair; input, output in {1, 2}
``frequency_hz,input,output,real,imag``            the same as real and imaginary parts
``t,u1,u2,y1,y2``                                  a time record: uniform ``t``, both inputs held
                                                   over each period (ZOH), both positions
=================================================  ================================================

All four (input, output) pairs must be present at one set of frequencies, in any row order.
:func:`read_any` reads any of the five layouts and returns the record the header implies.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import DataError
from .measured import LAYOUTS, MeasuredResponse, TimeRecord, from_table, read_table, response_of, uniform_period

__all__ = ["LAYOUTS2", "MeasuredResponse2", "TimeRecord2", "read_any"]

LAYOUTS2 = {
    "pairs_magnitude_phase": ("frequency_hz", "input", "output", "magnitude", "phase_deg"),
    "pairs_real_imag": ("frequency_hz", "input", "output", "real", "imag"),
    "time2": ("t", "u1", "u2", "y1", "y2"),
}
AXES = ("tip", "tilt")  # axis 1, axis 2
FREQ_RTOL = 1e-9  # two pairs' frequencies are the same if they agree to this (the same analyser grid)


@dataclass(frozen=True, eq=False)
class MeasuredResponse2:
    """A measured 2x2 frequency response.

    Attributes
    ----------
    frequency_hz : (n,) array
        Strictly increasing, > 0, shared by the four pairs.
    H : (n, 2, 2) complex array
        ``H[k, i, j]`` is output ``i + 1``'s response to input ``j + 1`` at ``frequency_hz[k]``, rad per V.
    source : str
    """

    frequency_hz: np.ndarray
    H: np.ndarray
    source: str = "data"

    @property
    def n_points(self) -> int:
        return self.frequency_hz.size

    @property
    def omega(self) -> np.ndarray:
        return 2 * np.pi * self.frequency_hz

    def pair(self, output: int, input: int) -> MeasuredResponse:
        """One entry (1-based ``output``, ``input``) as a single-axis response."""
        return MeasuredResponse(
            self.frequency_hz, self.H[:, output - 1, input - 1], f"{self.source} (input {input}, output {output})"
        )


@dataclass(frozen=True, eq=False)
class TimeRecord2:
    """A uniformly sampled record of both inputs ``u`` (n, 2) and both positions ``y`` (n, 2)."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    Ts: float
    source: str = "data"

    @property
    def n_points(self) -> int:
        return self.t.size

    def axis(self, i: int, u: np.ndarray | None = None) -> TimeRecord:
        """Output ``i`` (1-based) as a single-axis record, with input ``u`` (default: input ``i``)."""
        return TimeRecord(
            self.t, self.u[:, i - 1] if u is None else u, self.y[:, i - 1], self.Ts, f"{self.source} (y{i})"
        )


def read_any(
    path: str | Path,
) -> MeasuredResponse | TimeRecord | MeasuredResponse2 | TimeRecord2:
    """Read any of the five layouts; the header decides which record comes back.

    Raises
    ------
    DataError
        Everything :func:`.measured.read_csv` refuses, and for the 2x2 layouts, naming the line and
        column: an input or output other than 1 or 2, a frequency repeated within one pair, a pair
        missing, pairs measured at different frequencies.
    """
    path = Path(path)
    kind, cols, order, data, lines = read_table(path, {**LAYOUTS, **LAYOUTS2})
    if kind in LAYOUTS:
        return from_table(path, kind, cols, order, data, lines)
    if kind == "time2":
        Ts = uniform_period(path, lines, f"column {order[0] + 1} ('t')", data[:, 0])
        return TimeRecord2(data[:, 0], data[:, 1:3], data[:, 3:5], Ts, str(path))
    return _pairs(path, kind, cols, order, data, np.array(lines))


def _pairs(path: Path, kind: str, cols, order, data: np.ndarray, lines: np.ndarray) -> MeasuredResponse2:
    f = data[:, 0]
    for k in (1, 2):  # input, output
        bad = np.flatnonzero((data[:, k] != 1) & (data[:, k] != 2))
        if bad.size:
            i = bad[0]
            raise DataError(
                f"{path}, line {lines[i]}, column {order[k] + 1} ({cols[k]!r}): {float(data[i, k])!r}; "
                f"{cols[k]} must be 1 or 2 (tip or tilt of the two-axis mirror)"
            )
    bad = np.flatnonzero(f <= 0)
    if bad.size:
        i = bad[0]
        raise DataError(
            f"{path}, line {lines[i]}, column {order[0] + 1} ('frequency_hz'): frequency {float(f[i])!r} Hz; "
            "frequencies must be > 0"
        )
    rows = {}
    for out in (1, 2):
        for inp in (1, 2):
            idx = np.flatnonzero((data[:, 1] == inp) & (data[:, 2] == out))
            if not idx.size:
                raise DataError(
                    f"{path}: no line for input {inp}, output {out}; a two-axis response needs all four "
                    "(input, output) pairs, 1,1 1,2 2,1 2,2, at the same frequencies"
                )
            idx = idx[np.argsort(f[idx], kind="stable")]
            rep = np.flatnonzero(np.diff(f[idx]) == 0)
            if rep.size:
                a, b = idx[rep[0]], idx[rep[0] + 1]
                raise DataError(
                    f"{path}, line {lines[b]}, column {order[0] + 1} ('frequency_hz'): frequency {float(f[b])!r} Hz of "
                    f"input {inp}, output {out} repeats line {lines[a]}; each pair has one line per frequency"
                )
            rows[out, inp] = idx
    ref = rows[1, 1]
    for (out, inp), idx in rows.items():
        if idx.size == ref.size and np.allclose(f[idx], f[ref], rtol=FREQ_RTOL, atol=0):
            continue
        for a, b, (oa, ia), (ob, ib) in ((idx, ref, (out, inp), (1, 1)), (ref, idx, (1, 1), (out, inp))):
            extra = [i for i in a if not np.any(np.isclose(f[b], f[i], rtol=FREQ_RTOL, atol=0))]
            if extra:
                i = extra[0]
                raise DataError(
                    f"{path}, line {lines[i]}, column {order[0] + 1} ('frequency_hz'): frequency {float(f[i])!r} Hz of "
                    f"input {ia}, output {oa} is not measured for input {ib}, output {ob}; all four pairs must "
                    "share one set of frequencies"
                )
    H = np.empty((ref.size, 2, 2), dtype=complex)
    sub = [order[0], order[3], order[4]]
    for (out, inp), idx in rows.items():
        H[:, out - 1, inp - 1] = response_of(path, kind, sub, data[idx, 3], data[idx, 4], list(lines[idx]))
    return MeasuredResponse2(f[ref], H, str(path))
