"""The loop's targets: one value and one rule for every loop, one input or several.

A target bounds one figure of the sampled loop as it runs (:data:`~lqrdob_casadi.model.targets_table.
TARGET_KEYS` says what each means): the peak sensitivity at the plant input (``|S|``; with several
inputs ``sigma_max(S)``, every input direction), the delay and disk margins (each input broken with
the others closed: on one input, the loop's own), the delay margin with every input delayed together
(one interrupt runs them all: on one input the delay margin again), the highest crossover, the
rejection bandwidth and ``|S|`` at the lines. Whoever analyses a loop hands its figures to
:meth:`Targets.misses`, keyed by the target names; the rule that compares them, its slack and its
words are here alone: the ``[lqr] targets`` design (:mod:`lqrdob_casadi.synthesis.targets`), the
two-axis design (:mod:`lqrdob_casadi.synthesis.tiptilt_targets`) and the jitter rule
(:mod:`lqrdob_casadi.tuning.rule`) all ask it.

A figure within :data:`SLACK` of its bound meets it: the peaks and crossings are refined off the
grid to about ``1e-12``, and a controller the search put on a constraint's boundary must not fail the
same constraint when it is judged again on a finer grid.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..model.targets_table import TARGET_KEYS
from .margins import REJECTION_DB, LoopAnalysis

__all__ = ["SLACK", "UNSTABLE", "UPPER", "Targets", "bound", "loop_figures"]

SLACK = 1e-9  # a figure this close to its bound meets it (the module's docstring)
UPPER = ("peak_sensitivity_db", "crossover_hz_max", "sensitivity_at")  # upper bounds; the rest are lower
# How a missed target names its figure (its unit is the table's: TARGET_KEYS).
TEXT = {
    "peak_sensitivity_db": "peak |S|",
    "delay_margin_samples": "delay margin",
    "common_delay_margin_samples": "delay margin with every input delayed together",
    "disk_alpha": "disk margin alpha",
    "crossover_hz_max": "highest crossover",
    "rejection_bandwidth_hz": "rejection bandwidth (|S| <= -3 dB)",
    "sensitivity_at": "largest |S| at the lines",
}
assert set(TEXT) == set(TARGET_KEYS)
# The figures of a loop that is unstable, or of no loop at all: they meet no target.
UNSTABLE = {
    "peak_sensitivity_db": math.inf,
    "delay_margin_samples": 0.0,
    "common_delay_margin_samples": 0.0,
    "disk_alpha": 0.0,
    "crossover_hz_max": math.inf,
    "rejection_bandwidth_hz": 0.0,
    "sensitivity_at": math.inf,
}


def bound(key: str, value) -> float:
    """The number a target bounds its figure by: the value, or ``sensitivity_at``'s level ``db``."""
    return float(value["db"]) if key == "sensitivity_at" else float(value)


@dataclass(frozen=True, eq=False)
class Targets:
    """The bounds a loop must meet (None: not a target), and the control's budget.

    The defaults are the jitter rule's (issue 15): peak sensitivity 6 dB, one sample of delay margin.
    A config's ``[lqr] targets`` table is :meth:`of` it.

    Attributes
    ----------
    peak_sensitivity_db, delay_margin_samples, common_delay_margin_samples, disk_alpha,
    crossover_hz_max, rejection_bandwidth_hz : float or None
        The bounds, in the units of :data:`~lqrdob_casadi.model.targets_table.TARGET_KEYS`.
    sensitivity_at : mapping or None
        ``{"hz": lines, "db": level}``: ``|S|`` at most ``level`` at each line.
    u_peak_sigmas : float
        The control's peak is taken as this many predicted rms; it must stay within ``u_max``
        (:meth:`u_misses`: the rules that predict a control rms).
    """

    peak_sensitivity_db: float | None = 6.0
    delay_margin_samples: float | None = 1.0
    common_delay_margin_samples: float | None = None
    disk_alpha: float | None = None
    crossover_hz_max: float | None = None
    rejection_bandwidth_hz: float | None = None
    sensitivity_at: Mapping | None = None
    u_peak_sigmas: float = 4.0

    @classmethod
    def of(cls, table: Mapping | None, **kw) -> Targets:
        """The targets of a ``[lqr] targets`` table (its keys alone: the others are not targets)."""
        if isinstance(table, Targets):
            return dataclasses.replace(table, **kw)
        unknown = set(table or {}) - set(TARGET_KEYS)
        if unknown:
            raise ValueError(f"targets: unknown key(s) {sorted(unknown)}; expected some of {sorted(TARGET_KEYS)}")
        return cls(**{**dict.fromkeys(TARGET_KEYS), **dict(table or {})}, **kw)

    def table(self) -> dict:
        """The targets set, as a ``[lqr] targets`` table (in :data:`TARGET_KEYS`' order)."""
        return {k: getattr(self, k) for k in TARGET_KEYS if getattr(self, k) is not None}

    def only(self, *keys: str) -> Targets:
        """These targets alone (those of ``keys`` that are set), the budget kept."""
        return Targets.of({k: v for k, v in self.table().items() if k in keys}, u_peak_sigmas=self.u_peak_sigmas)

    def without(self, *keys: str) -> Targets:
        """Every target set but those of ``keys``, the budget kept."""
        return self.only(*(k for k in self.table() if k not in keys))

    def __bool__(self) -> bool:
        return bool(self.table())

    def meets(self, figures: Mapping) -> bool:
        """Whether ``figures`` (by target name) meet every target set."""
        return not self.misses(figures)

    def misses(self, figures: Mapping, where: Mapping[str, str] | None = None) -> list[str]:
        """Each target ``figures`` miss, as ``"peak |S| 9.86 dB > 6 dB"``; empty when all are met.

        ``where`` names where a figure was found (``"input 2"``): it follows the words.
        """
        out = []
        for k, t in self.table().items():
            v, x = bound(k, t), float(figures[k])
            if x <= v + SLACK if k in UPPER else x >= v - SLACK:
                continue
            name, unit = TEXT[k], TARGET_KEYS[k][1]
            unit = f" {unit}" if unit else ""
            at = f" ({where[k]})" if where and k in where else ""
            out.append(f"{name} {x:.4g}{unit} {'>' if k in UPPER else '<'} {v:g}{unit}{at}")
        return out

    def unstable(self, spectral_radius: float) -> list[str]:
        """What an unstable loop misses: its stability, and with it every target set."""
        return [f"unstable (spectral radius {spectral_radius:.6g})", *self.misses(UNSTABLE)]

    def u_misses(self, u_rms: Sequence[float], u_max: float) -> list[str]:
        """Each input whose peak, :attr:`u_peak_sigmas` times its predicted rms, exceeds ``u_max``."""
        s = self.u_peak_sigmas
        return [
            f"{'' if len(u_rms) == 1 else f'input {i + 1}: '}{s:g} u_rms = {s * u:.3g} V > u_max = {u_max:g} V"
            for i, u in enumerate(u_rms)
            if s * u > u_max
        ]


def loop_figures(a: LoopAnalysis, lines: tuple[float, ...] = ()) -> dict:
    """The target figures of one analysed loop (the highest crossover, for ``crossover_hz_max``).

    ``rejection_bandwidth_hz`` is the frequency up to which ``|S| <= -3 dB`` from the grid's lowest
    (0 when ``|S|`` is above -3 dB there, Nyquist when it never rises through); ``sensitivity_at`` the
    largest ``|S|`` (dB) at the ``lines`` (Hz), ``-inf`` without lines.
    """
    bw = a.rejection_bandwidth_hz
    if bw is None:  # |S| never rises through -3 dB: rejects nothing at the grid's start, or everything to Nyquist
        s0 = abs(a.response.S[0]) if a.response is not None and len(a.response.S) else 1.0
        bw = 0.5 / a.Ts if 20 * math.log10(max(s0, 1e-300)) < REJECTION_DB else 0.0
    at_lines = -math.inf
    if lines:
        S = 1.0 / (1.0 + a.loop.loop_gain(np.asarray(lines, float)))
        at_lines = float(np.max(20 * np.log10(np.abs(S))))
    return {
        "peak_sensitivity_db": a.peak_sensitivity_db,
        "delay_margin_samples": a.delay_margin_samples,
        "common_delay_margin_samples": a.delay_margin_samples,  # one input: delayed together is delayed alone
        "disk_alpha": a.disk.alpha,
        "crossover_hz_max": max((c.frequency_hz for c in a.crossovers), default=0.0),
        "rejection_bandwidth_hz": float(bw),
        "sensitivity_at": at_lines,
    }
