"""Tables 1-2 of the paper, measured: every method of :mod:`baselines` run on one scenario.

Each method with a stable sampled loop is simulated (:func:`lqrdob_casadi.analysis.simulate.simulate`, one
compiled loop shared by all of them) and measured (:mod:`lqrdob_casadi.analysis.performance`); a method
whose loop is unstable at ``Ts`` is reported with its spectral radius instead of a simulation, and a
row that could not be built, or whose simulation raised one of the package's errors, is reported as
"not compared" with its reason: a baseline never fails the comparison (only the proposed design can).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._json import FLAT, SKIP, to_jsonable
from ..errors import ConfigError, LqrdobError
from ..model.config import Config
from ..synthesis.pipeline import Design
from .baselines import MethodKind, methods, reason_of
from .performance import Performance, StepMeasures, commanded_final_position, performance
from .simulate import SimResult, simulate

__all__ = ["Row", "Comparison", "compare", "format_table"]


@dataclass(frozen=True, eq=False)
class Row:
    """One method's line of the table; ``performance`` is None when the loop is unstable or not compared.

    Attributes
    ----------
    kind : MethodKind
        What the row is (not in the JSON, whose rows are told apart by ``name``).
    name, description : str
    K, L : (1, nx) arrays or None
        The row's LQR and observer gains (None when the row could not be built).
    spectral_radius : float
        Of its loop at ``Ts`` (the worst over the uncertainty's vertices); nan when not built.
    stable : bool
    performance : Performance or None
    compared : bool
        False when the row could not be built or simulated; ``reason`` then says why.
    reason : str or None
        ``"ErrorClass: message"`` of the failure, None for a compared row.
    R : float or None
        The control weight the row's ``K`` was designed at (:attr:`.baselines.Method.R`).
    """

    kind: MethodKind = field(metadata=SKIP)
    name: str
    description: str
    K: np.ndarray | None = field(metadata=FLAT)
    L: np.ndarray | None = field(metadata=FLAT)
    spectral_radius: float
    stable: bool
    performance: Performance | None = field(metadata=SKIP)
    compared: bool = True
    reason: str | None = None
    R: float | None = None

    def as_dict(self) -> dict:
        """JSON-able values: the row's fields (``compared``, ``reason``), ``simulated`` and, when simulated,
        its measures inline."""
        p = self.performance
        out = to_jsonable(self) | {"simulated": p is not None}
        return out | p.as_dict() if p is not None else out


@dataclass(frozen=True, eq=False)
class Comparison:
    """The rows, the reference model's own measures and the simulated runs by row name."""

    rows: tuple[Row, ...]
    reference_position: StepMeasures | None
    reference_speed: StepMeasures | None
    results: dict[str, SimResult] = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON-able values: the reference model's measures once, then the rows."""
        ref = {"position": self.reference_position, "speed": self.reference_speed}
        return {"reference_model": to_jsonable(ref), "rows": [r.as_dict() for r in self.rows]}

    def row(self, kind: MethodKind) -> Row:
        """The first row of that kind (there is one of each, except ``OTHER``)."""
        for r in self.rows:
            if r.kind is kind:
                return r
        raise KeyError(f"no {kind.value!r} row in this comparison")

    def ratios(self, metric: str) -> dict[str, float]:
        """Each simulated row's ``metric`` divided by the proposed design's (rows not compared are left out)."""
        base = getattr(self.row(MethodKind.PROPOSED).performance, metric)
        return {
            r.name: getattr(r.performance, metric) / base
            for r in self.rows
            if r.kind is not MethodKind.PROPOSED and r.performance is not None
        }


def compare(
    config: Config,
    *,
    others: dict[str, Config] | None = None,
    compiled: bool = True,
    step=None,
    main: Design | None = None,
    cache_dir=None,
) -> Comparison:
    """Design, simulate and measure every method on the config's scenario.

    Parameters
    ----------
    config : Config
        The proposed design's config; its scenario is the one every method runs.
    others : dict of str to Config, optional
        Further proposed designs of the same axis to include (e.g. the paper's printed gains).
    compiled : bool
        Passed to :func:`~lqrdob_casadi.analysis.simulate.simulate`.
    step : casadi.Function, optional
        A step to run the first row (the proposed design) with, e.g. compiled C.
    main : Design, optional
        ``design(config)``, when the caller has it already.
    cache_dir : path, optional
        Passed to :func:`~lqrdob_casadi.analysis.simulate.simulate`.

    See Also
    --------
    lqrdob_casadi.analysis.baselines.methods : the rows and how each controller is built.
    format_table : the table as text.
    """
    scenario = config.scenario
    if scenario is None:
        raise ConfigError(f"config {config.name!r} has no [scenario]: the comparison runs every method on one")
    z_final = commanded_final_position(config.axis, config.ref, scenario)
    rows, results = [], {}
    ref_pos = ref_speed = None
    for m in methods(config, others=others, main=main):
        if m.controller is None or m.sampled is None:
            rows.append(Row(m.kind, m.name, m.description, None, None, math.nan, False, None, False, m.reason))
            continue
        perf = None
        if m.stable:
            own = step if m.kind is MethodKind.PROPOSED else None
            try:
                res = simulate(config.axis, m.controller, scenario, compiled=compiled, step=own, cache_dir=cache_dir)
            except LqrdobError as exc:
                if m.kind is MethodKind.PROPOSED:  # the config's own design: its failure is the command's
                    raise
                K, L, rho = m.controller.K, m.controller.L, m.sampled.rho
                rows.append(Row(m.kind, m.name, m.description, K, L, rho, m.stable, None, False, reason_of(exc), R=m.R))
                continue
            perf = performance(res, z_final=z_final, state_names=config.axis.state_names)
            results[m.name] = res
            if perf.reference_position is not None:
                ref_pos, ref_speed = perf.reference_position, perf.reference_speed
        rows.append(
            Row(m.kind, m.name, m.description, m.controller.K, m.controller.L, m.sampled.rho, m.stable, perf, R=m.R)
        )
    return Comparison(tuple(rows), ref_pos, ref_speed, results)


def _f(v, fmt) -> str:
    """``v`` formatted, or a dash of the same width for a value that does not exist (nan)."""
    if v is None or not math.isfinite(v):
        return "-".rjust(int(fmt.split(".")[0]))
    return format(v, fmt)


def format_table(c: Comparison) -> str:
    """The table as text: position and speed settling/rise/overshoot, then the error norms.

    See Also
    --------
    Comparison.as_dict : the same table as JSON-able values.
    """
    head = (
        f"{'method':26s} {'position Ts':>11s} {'Tr':>6s} {'OS %':>6s}  {'speed Ts':>8s} {'Tr':>6s} {'OS %':>6s}  "
        f"{'tracking_rms':>12s} {'dob_err_rms':>11s} {'|u|max':>6s}"
    )
    lines = [head, "-" * len(head)]

    def steps(s):
        return f"{_f(s.settling_time, '11.3f')} {_f(s.rise_time, '6.3f')} {_f(s.overshoot, '6.2f')}" if s else " " * 25

    if c.reference_position is not None:
        lines.append(f"{'reference model':26s} {steps(c.reference_position)}  {steps(c.reference_speed)[3:]}")
    for r in c.rows:
        p = r.performance
        if not r.compared:
            lines.append(f"{r.name:26s} not compared: {r.reason}")
            continue
        if p is None:
            at = "" if r.R is None else f" (K at R = {r.R:.4g})"  # the rows' R differ: say which this K had
            lines.append(
                f"{r.name:26s} UNSTABLE at Ts{at}: spectral radius {r.spectral_radius:.4g} >= 1, not simulated"
            )
            continue
        if p.diverged_at is not None:
            lines.append(f"{r.name:26s} DIVERGED at t = {p.diverged_at:.3g} s (the scenario leaves the certified loop)")
            continue
        lines.append(
            f"{r.name:26s} {steps(p.position)}  {steps(p.speed)[3:]}  "
            f"{_f(p.tracking_rms, '12.3e')} {_f(p.dob_error_rms, '11.3e')} {_f(p.u_peak, '6.2f')}"
        )
    return "\n".join(lines)
