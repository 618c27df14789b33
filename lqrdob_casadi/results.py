"""The results of the Python API (:mod:`lqrdob_casadi.api`): frozen, with a short ``repr`` and ``to_json()``.

Each holds the numbers a person reads, the JSON the matching ``lqrdob ... --json`` prints, and the
object underneath for whoever needs more.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .analysis.result import TipTiltRun  # the mirror's run is measured where its SimResult is made

__all__ = ["Analysis", "Code", "Competitor", "DesignResult", "Run", "TipTiltAnalysis", "TipTiltRun"]


def _floats(v) -> tuple[float, ...]:
    return tuple(float(x) for x in np.ravel(v))


def _short(v: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def _dumps(obj: Any) -> str:
    from ._json import to_jsonable

    return json.dumps(to_jsonable(obj), indent=2, allow_nan=False)


def _fmt(v, spec: str) -> str:
    """``v`` formatted for a repr, ``None`` where a figure does not exist (an unstable loop's margins)."""
    return "None" if v is None else format(v, spec)


@dataclass(frozen=True, eq=False, repr=False)
class DesignResult:
    """A certified DOB-LQR design (``lqrdob design``): one axis, or both axes of a tip-tilt mirror in one
    controller.

    With one input each gain is a tuple, one entry a state (``K2`` a number); with several (a tip-tilt
    mirror: tip, tilt) each is a tuple of rows, one row an input.

    Attributes
    ----------
    name : str
        The config's name.
    K1 : tuple
        Model-matching gain on the reference state.
    K2 : float or tuple of rows
        Model-matching gain on the reference.
    K : tuple
        LQR gain on the tracking error (``u = ... + K (x - xr)``).
    L : tuple
        Observer gain, ``d_hat = sigma + L x``.
    R : tuple of float
        Each input's LQR control weight, as the design used it (chosen by ``[lqr] targets`` when the
        config has them; for a mirror each axis's own choice, then the coupled loop's).
    R_scale : tuple of float
        Each input's factor on the config's ``[lqr] R`` (1 where no target moved it).
    certified : bool
        Always True: :func:`~lqrdob_casadi.api.design` raises rather than return an uncertified controller.
    spectral_radius : float
        Of the sampled loop at ``Ts`` (a mirror: at its worst corner).
    warnings : tuple of str
        Certified, but the loop may not do its job (as ``lqrdob design`` prints them).
    config : Config or TipTiltConfig
    design : Design or lqrdob_casadi.synthesis.tiptilt.TipTiltDesign
        Everything else: certificates, the :class:`~lqrdob_casadi.controllers.doblqr.DobLqr`.
    spectrum : SpectrumDesign, TipTiltSpectrumDesign or None
        With ``[observer] method = "spectrum"``, the spectrum DOB-LQR co-designed on the scenario
        (what runs; ``lqrdob design`` reports it beside the paper's design); else None.
    """

    name: str
    K1: tuple
    K2: Any
    K: tuple
    L: tuple
    R: tuple[float, ...]
    R_scale: tuple[float, ...]
    certified: bool
    spectral_radius: float
    warnings: tuple[str, ...]
    config: Any = field(repr=False)
    design: Any = field(repr=False)
    spectrum: Any = field(default=None, repr=False)

    @classmethod
    def of(cls, d, spectrum=None) -> DesignResult:
        """The result of a design ``d`` (one axis or a mirror) and its spectrum controller, if any."""
        c = d.controller
        if c.nu > 1:  # a row an input; each axis's R as its targets and the coupled loop chose it
            gains = _rows(d.K1), _rows(d.K2), _rows(d.K), _rows(d.L)
            scale = tuple(float(x) for x in d.R_scale)
            R = tuple(float(a.lqr.R[0, 0]) * f for a, f in zip(d.config.axes, scale, strict=True))
            return cls(
                d.config.name, *gains, R, scale, bool(d.certified), float(d.sampled.rho), (), d.config, d, spectrum
            )
        R = d.config.lqr.R if d.weighting is None else d.weighting.summary().R
        return cls(
            d.config.name, _floats(c.K1), float(np.ravel(c.K2)[0]), _floats(d.K), _floats(d.L), _floats(R),
            (1.0 if d.weighting is None else float(d.weighting.rho),), bool(d.certified),
            float(d.sampled.rho), tuple(d.warnings), d.config, d, spectrum,
        )  # fmt: skip

    def __repr__(self) -> str:
        def gain(v: tuple) -> str:  # a row an input where there are several
            return "[" + "; ".join(_short(r)[1:-1] for r in v) + "]" if v and isinstance(v[0], tuple) else _short(v)

        return (
            f"DesignResult(name={self.name!r}, K={gain(self.K)}, L={gain(self.L)}, R={_short(self.R)}, "
            f"certified={self.certified}, spectral_radius={self.spectral_radius:.8f}, warnings={len(self.warnings)})"
        )

    def to_json(self) -> str:
        """The report of ``lqrdob design --json`` (``--no-cross-check`` unless designed with ``cross_check=True``)."""
        from .selection.runs import designed

        return _dumps(designed(self.config, design=self.design, spectrum=self.spectrum).document())


@dataclass(frozen=True, eq=False, repr=False)
class Competitor:
    """A controller of the jitter comparison on the config's axis: PID, ADRC, LQG or DOB-LQR at a knob.

    Attributes
    ----------
    name : str
        The config's name.
    family : str
        ``"PID"``, ``"ADRC"``, ``"LQG"`` or ``"DOB-LQR"``.
    knob : float
        The family's one knob (``knob_name``: PID crossover in Hz, ADRC ``wc`` in rad/s, LQG ``q``,
        DOB-LQR's scale of ``[lqr] R``).
    knob_name : str
    tuned_by : str
        ``""`` (``knob`` was given), ``"jitter"`` (tuned on the scenario's spectrum) or ``"margins"``
        (no spectrum: the most aggressive knob with peak ``|S|`` <= 6 dB and delay margin >= 1 sample).
    config : Config
    target : Target
        The controller and what the C generator needs of it.
    design : Design
        The config's DOB-LQR design it was chosen beside (``"dob-lqr"`` without a knob is its controller).
    """

    name: str
    family: str
    knob: float | None
    knob_name: str
    tuned_by: str
    config: Any = field(repr=False)
    target: Any = field(repr=False)
    design: Any = field(default=None, repr=False)

    def __repr__(self) -> str:
        from .tuning.knobs import target_knob_text

        return f"Competitor(name={self.name!r}, family={self.family!r}, {target_knob_text(self.target, self.config)})"

    def to_json(self) -> str:
        return _dumps(
            {
                "name": self.name,
                "family": self.family,
                "knob": self.knob,
                "knob_name": self.knob_name,
                "tuned_by": self.tuned_by or None,
            }
        )


@dataclass(frozen=True, eq=False, repr=False)
class Analysis:
    """The sampled loop in the frequency domain (``lqrdob analyze``), broken at the plant input.

    Attributes
    ----------
    name, controller : str
    crossover_hz : float or None
        Gain crossover (None: ``|L|`` never crosses 1).
    phase_margin_deg, gain_margin_db : float or None
    delay_margin_samples : float or None
        Added delay, in samples, that destabilises the loop (None: unbounded).
    peak_sensitivity_db : float
        Peak ``|S|``.
    disk_margin_alpha : float
    spectral_radius : float
    lines : tuple of dict
        ``{frequency_hz, sensitivity_db, w_to_error_db}`` at each vibration line (Hz).
    loop : LoopAnalysis
        The full analysis: responses on the grid, poles, every margin.
    """

    name: str
    controller: str
    crossover_hz: float | None
    phase_margin_deg: float | None
    gain_margin_db: float | None
    delay_margin_samples: float | None
    peak_sensitivity_db: float
    disk_margin_alpha: float
    spectral_radius: float
    lines: tuple[dict, ...]
    summary: dict = field(repr=False)
    loop: Any = field(repr=False)

    def __repr__(self) -> str:
        f = _fmt
        return (
            f"Analysis(name={self.name!r}, controller={self.controller!r}, crossover_hz={f(self.crossover_hz, '.4g')}, "
            f"phase_margin_deg={f(self.phase_margin_deg, '.3g')}, "
            f"delay_margin_samples={f(self.delay_margin_samples, '.3g')}, "
            f"peak_sensitivity_db={self.peak_sensitivity_db:.3g}, disk_margin_alpha={self.disk_margin_alpha:.3g})"
        )

    def to_json(self) -> str:
        """The JSON of ``lqrdob analyze --json`` (without ``--compare`` and ``--plot``)."""
        return _dumps(self.summary)


@dataclass(frozen=True, eq=False, repr=False)
class Run:
    """A simulated scenario (``lqrdob simulate``, one controller, no comparison).

    Attributes
    ----------
    name, controller : str
    settling_time, rise_time, overshoot : float or None
        Of the position's step response (s, s, %); None when the reference is not a step or never settles.
    tracking_rms : float
        RMS of ``z - z_r`` after the reference model settles (rad).
    dob_error_rms : float or None
        RMS of ``d - d_hat`` (V); None for a controller that estimates no disturbance (PID).
    u_peak : float
        Largest ``|u|`` (V).
    diverged_at : float or None
    wall_s : float
        Seconds of simulation.
    result : SimResult
        Every signal: ``t``, ``x``, ``z``, ``u``, ``d``, ``d_hat``, ...
    performance : Performance
    """

    name: str
    controller: str
    settling_time: float | None
    rise_time: float | None
    overshoot: float | None
    tracking_rms: float
    dob_error_rms: float | None
    u_peak: float
    diverged_at: float | None
    wall_s: float
    summary: dict = field(repr=False)
    result: Any = field(repr=False)
    performance: Any = field(repr=False)

    def __repr__(self) -> str:
        f = _fmt
        return (
            f"Run(name={self.name!r}, controller={self.controller!r}, settling_time={f(self.settling_time, '.4g')}, "
            f"rise_time={f(self.rise_time, '.4g')}, overshoot={f(self.overshoot, '.3g')}, "
            f"tracking_rms={self.tracking_rms:.4g}, dob_error_rms={f(self.dob_error_rms, '.4g')}, "
            f"u_peak={self.u_peak:.4g}, samples={self.result.t.size})"
        )

    def to_json(self) -> str:
        """The JSON of ``lqrdob simulate --no-compare --json`` (or ``--controller NAME``)."""
        return _dumps(self.summary)


@dataclass(frozen=True, eq=False, repr=False)
class Code:
    """The generated C controller (``lqrdob codegen``).

    Attributes
    ----------
    directory : Path
    files : tuple of str
        Every file written, ``vectors.csv`` (the golden trajectory) among them when it was.
    design_sha256 : str
        Hash of every number and switch that changes the generated step.
    controller : str
    warnings : tuple of str
        What ``lqrdob codegen`` warns of (the design's warnings, an unbounded output).
    summary : dict
        The JSON document of ``lqrdob codegen --json`` (options, margins, ...), built by the command's code.
    generated : GeneratedCode
        The sources in memory, the CasADi step they were generated from, the render context.
    """

    directory: Path
    files: tuple[str, ...]
    design_sha256: str
    controller: str
    warnings: tuple[str, ...]
    summary: dict = field(repr=False)
    generated: Any = field(repr=False)

    def __repr__(self) -> str:
        return (
            f"Code(directory={str(self.directory)!r}, files={list(self.files)}, controller={self.controller!r}, "
            f"design_sha256={self.design_sha256[:16]!r}, warnings={len(self.warnings)})"
        )

    def to_json(self) -> str:
        """The JSON of ``lqrdob codegen --json`` with the same controller and options."""
        return _dumps(self.summary)


def _rows(M) -> tuple[tuple[float, ...], ...]:
    return tuple(_floats(r) for r in np.atleast_2d(M))


@dataclass(frozen=True, eq=False, repr=False)
class TipTiltAnalysis:
    """The two-input loop analysed (``lqrdob analyze`` on a tip-tilt config).

    Attributes
    ----------
    name, controller : str
    multiloop_disk_alpha : float
        Both inputs perturbed at once.
    loop_at_a_time_alpha : tuple of float
        Each input broken, the other loop closed.
    peak_sigma_sensitivity_db : float
    line_of_sight_jitter_rad : float or None
        The two axes' rms, as a vector sum (None without a spectrum).
    summary : dict
        The JSON contract of ``lqrdob analyze --json``.
    analysis : lqrdob_casadi.analysis.tiptilt.CoupledLoopAnalysis
    """

    name: str
    controller: str
    multiloop_disk_alpha: float
    loop_at_a_time_alpha: tuple[float, ...]
    peak_sigma_sensitivity_db: float
    line_of_sight_jitter_rad: float | None
    summary: dict = field(repr=False)
    analysis: Any = field(repr=False)

    def __repr__(self) -> str:
        j = _fmt(None if self.line_of_sight_jitter_rad is None else self.line_of_sight_jitter_rad * 1e6, ".4g")
        return (
            f"TipTiltAnalysis(name={self.name!r}, controller={self.controller!r}, "
            f"multiloop_disk_alpha={self.multiloop_disk_alpha:.3g}, "
            f"loop_at_a_time_alpha={_short(self.loop_at_a_time_alpha)}, "
            f"peak_sigma_sensitivity_db={self.peak_sigma_sensitivity_db:.3g}, line_of_sight_jitter_urad={j})"
        )

    def to_json(self) -> str:
        """The JSON of ``lqrdob analyze --json`` on the tip-tilt config (without ``--compare``)."""
        return _dumps(self.summary)
