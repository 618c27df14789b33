"""The Python API in one import: load, design, analyze, simulate, generate, and the competitors.

::

    import lqrdob_casadi as lq

    cfg = lq.load_preset("paper")          # or lq.load("axis.toml")
    d = lq.design(cfg)                     # DesignResult: K, L, R, certified, ...
    a = lq.analyze(d)                      # Analysis: margins, peak |S|, rejection at lines
    run = lq.simulate(d)                   # Run: step metrics, tracking and observer errors
    code = lq.generate(d, "out")           # Code: the C files written, vectors.csv among them
    pid = lq.competitor(cfg, "pid", knob=50.0)   # then lq.analyze(pid), lq.simulate(pid), ...

Every result is a frozen dataclass with a short ``repr`` (the numbers a person reads) and
``to_json()`` (the JSON the matching ``lqrdob ... --json`` prints, so a script and the command agree).
The objects underneath (the certified :class:`~lqrdob_casadi.design.pipeline.Design`, the
:class:`~lqrdob_casadi.loop.margins.LoopAnalysis`, the :class:`~lqrdob_casadi.analysis.result.SimResult`
with every signal, the :class:`~lqrdob_casadi.ccode.generate.GeneratedCode`) are attributes of each,
for whoever needs more than the summary. The modules behind are imported on first use.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "Analysis",
    "Code",
    "Controller",
    "DesignResult",
    "Run",
    "analyze",
    "competitor",
    "design",
    "generate",
    "load",
    "load_preset",
    "simulate",
]


def _floats(v) -> tuple[float, ...]:
    return tuple(float(x) for x in np.ravel(v))


def _short(v: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def _dumps(obj: dict) -> str:
    from ._json import to_jsonable

    return json.dumps(to_jsonable(obj), indent=2, allow_nan=False)


def load(path: str | Path):
    """The config in the TOML file ``path`` (``docs/config.md`` lists every key).

    Raises
    ------
    ConfigError, ModelError, ScenarioError
        With the offending key named.
    """
    from .model.config import load as _load

    return _load(path)


def load_preset(name: str = "paper"):
    """A built-in config: ``"paper"``, ``"paper-printed"`` or ``"paper-jitter"``."""
    from .model.config import load_preset as _load_preset

    return _load_preset(name)


def _fmt(v, spec: str) -> str:
    """``v`` formatted for a repr, ``None`` where a figure does not exist (an unstable loop's margins)."""
    return "None" if v is None else format(v, spec)


@dataclass(frozen=True, eq=False, repr=False)
class DesignResult:
    """A certified DOB-LQR design (``lqrdob design``).

    Attributes
    ----------
    name : str
        The config's name.
    K1 : tuple of float
        Model-matching gain on the reference state.
    K2 : float
        Model-matching gain on the reference.
    K : tuple of float
        LQR gain on the tracking error, one entry per state (``u = ... + K (x - xr)``).
    L : tuple of float
        Observer gain, ``d_hat = sigma + L x``.
    R : tuple of float
        The LQR control weight the design used (chosen by ``[lqr] targets`` when the config has them).
    certified : bool
        Always True: :func:`design` raises rather than return an uncertified controller.
    spectral_radius : float
        Of the sampled loop at ``Ts``.
    warnings : tuple of str
        Certified, but the loop may not do its job (as ``lqrdob design`` prints them).
    config : Config
    design : Design
        Everything else: certificates, the :class:`~lqrdob_casadi.controllers.discrete.DiscreteController`.
    """

    name: str
    K1: tuple[float, ...]
    K2: float
    K: tuple[float, ...]
    L: tuple[float, ...]
    R: tuple[float, ...]
    certified: bool
    spectral_radius: float
    warnings: tuple[str, ...]
    config: Any = field(repr=False)
    design: Any = field(repr=False)

    def __repr__(self) -> str:
        return (
            f"DesignResult(name={self.name!r}, K={_short(self.K)}, L={_short(self.L)}, R={_short(self.R)}, "
            f"certified={self.certified}, spectral_radius={self.spectral_radius:.8f}, "
            f"warnings={len(self.warnings)})"
        )

    def to_json(self) -> str:
        """The report of ``lqrdob design --json``."""
        from ._json import to_jsonable

        return json.dumps(to_jsonable(self.design.summary()), indent=2)


@dataclass(frozen=True, eq=False, repr=False)
class Controller:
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
    """

    name: str
    family: str
    knob: float | None
    knob_name: str
    tuned_by: str
    config: Any = field(repr=False)
    target: Any = field(repr=False)

    def __repr__(self) -> str:
        from .cli._common import target_knob_text

        return f"Controller(name={self.name!r}, family={self.family!r}, {target_knob_text(self.target, self.config)})"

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


def design(config, *, cross_check: bool = False) -> DesignResult:
    """Design and certify the DOB-LQR controller of ``config`` (``lqrdob design``).

    Parameters
    ----------
    config : Config
        From :func:`load` or :func:`load_preset`.
    cross_check : bool
        Also solve the Riccati cross-checks (``DesignResult.to_json()`` then holds them).

    Returns
    -------
    DesignResult

    Raises
    ------
    DesignInfeasibleError, CertificateError, SampledLoopUnstableError, SolverFailedError
        Rather than return an uncertified controller.
    """
    from .design.pipeline import design as _design

    d = _design(config, cross_check=cross_check)
    R = config.lqr.R if d.weighting is None else d.weighting.summary()["R"]
    return DesignResult(
        name=config.name,
        K1=_floats(d.controller.K1),
        K2=float(np.ravel(d.controller.K2)[0]),
        K=_floats(d.K),
        L=_floats(d.L),
        R=_floats(R),
        certified=bool(d.certified),
        spectral_radius=float(d.summary().sampled_spectral_radius),
        warnings=tuple(d.warnings),
        config=config,
        design=d,
    )


def competitor(config, family: str, *, knob: float | None = None, design: DesignResult | None = None) -> Controller:
    """A controller other than the config's DOB-LQR design, on the same axis and loop.

    Parameters
    ----------
    config : Config
    family : str
        ``"pid"``, ``"adrc"``, ``"lqg"`` or ``"dob-lqr"`` (as ``--controller`` takes it).
    knob : float, optional
        The family's knob. Without it: tuned by the jitter rule on the scenario's spectrum, or, when
        the scenario has none, the most aggressive knob with peak ``|S|`` <= 6 dB and a delay margin
        >= 1 sample (:mod:`lqrdob_casadi.tuning.knob_default`).
    design : DesignResult, optional
        ``design(config)``, if already made (LQG shares its ``K``, every family its reference model).

    Returns
    -------
    Controller
    """
    from .ccode.target import controller_target

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = controller_target(config, family, knob=knob, design=None if design is None else design.design)
    for w in caught:  # re-raised from here, so that the warning points at the caller's line
        warnings.warn(str(w.message), w.category, stacklevel=2)
    return Controller(config.name, t.family, t.knob, t.knob_name, t.tuned_by, config, t)


def _target(obj):
    """``(config, Target, Design or None)`` of a DesignResult, a Controller or a Config."""
    from .ccode.target import as_target

    if isinstance(obj, Controller):
        return obj.config, obj.target, None
    if isinstance(obj, DesignResult):
        return obj.config, as_target(obj.design), obj.design
    if hasattr(obj, "lqr") and hasattr(obj, "axis"):  # a Config: designed here
        d = design(obj)
        return obj, as_target(d.design), d.design
    raise TypeError(f"expected a DesignResult, a Controller or a Config; got {type(obj).__name__}")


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


def analyze(controller, *, lines_hz=(1.0, 10.0, 29.0, 100.0)) -> Analysis:
    """Margins, sensitivity and rejection of the sampled loop of ``controller``.

    Parameters
    ----------
    controller : DesignResult, Controller or Config
        A Config is designed first.
    lines_hz : sequence of float
        Vibration lines (Hz) for the rejection table; those above Nyquist are left out.

    Returns
    -------
    Analysis
    """
    from .cli.analyze import analysis_summary
    from .loop.margins import loop_margins

    lines = tuple(float(f) for f in lines_hz)
    if not lines or not all(0 < f < math.inf for f in lines):
        from .errors import ConfigError

        raise ConfigError(f"lines_hz must be positive frequencies in Hz; got {lines_hz!r}")
    config, target, _ = _target(controller)
    a = loop_margins(target.axis, target.controller)
    s = {"name": config.name, "controller": target.family, "knob": target.knob, **analysis_summary(a, lines)}
    return Analysis(
        name=config.name,
        controller=target.family,
        crossover_hz=s["crossover_hz"],
        phase_margin_deg=s["phase_margin_deg"],
        gain_margin_db=s["gain_margin_db"],
        delay_margin_samples=s["delay_margin_samples"],
        peak_sensitivity_db=s["peak_sensitivity_db"],
        disk_margin_alpha=s["disk_margin"]["alpha"],
        spectral_radius=float(a.spectral_radius),
        lines=tuple(s["lines"]),
        summary=s,
        loop=a,
    )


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


def simulate(controller, *, compiled: bool = True) -> Run:
    """Run the config's scenario with ``controller`` as the sampled loop (``lqrdob simulate``).

    Parameters
    ----------
    controller : DesignResult, Controller or Config
    compiled : bool
        Compile the loop to C (the default; False: CasADi's VM).

    Returns
    -------
    Run
    """
    from .analysis.performance import commanded_final_position, performance
    from .analysis.simulate import simulate as _simulate
    from .cli.simulate import simulation_summary

    config, target, d = _target(controller)
    if d is None:
        d = design(config).design  # the reference model's commanded position comes with the design
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "runs in the VM": Run.summary says where it ran
        res = _simulate(target.axis, target.controller, config.scenario, compiled=compiled)
    perf = performance(
        res, z_final=commanded_final_position(d.axis, d.ref, config.scenario), state_names=d.axis.state_names
    )
    s = simulation_summary(res, perf, name=config.name, step="casadi", target=target)
    pos = perf.position

    def finite(v):
        return None if v is None or not math.isfinite(v) else float(v)

    return Run(
        name=config.name,
        controller=target.family,
        settling_time=None if pos is None else finite(pos.settling_time),
        rise_time=None if pos is None else finite(pos.rise_time),
        overshoot=None if pos is None else finite(pos.overshoot),
        tracking_rms=float(perf.tracking_rms),
        dob_error_rms=s["dob_error_rms"],
        u_peak=float(perf.u_peak),
        diverged_at=perf.diverged_at,
        wall_s=float(res.wall_s),
        summary=s,
        result=res,
        performance=perf,
    )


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
    generated : GeneratedCode
        The sources in memory, the CasADi step they were generated from, the render context.
    """

    directory: Path
    files: tuple[str, ...]
    design_sha256: str
    controller: str
    warnings: tuple[str, ...]
    generated: Any = field(repr=False)

    def __repr__(self) -> str:
        return (
            f"Code(directory={str(self.directory)!r}, files={list(self.files)}, controller={self.controller!r}, "
            f"design_sha256={self.design_sha256[:16]!r}, warnings={len(self.warnings)})"
        )

    def to_json(self) -> str:
        return _dumps(
            {
                "directory": str(self.directory),
                "files": list(self.files),
                "design_sha256": self.design_sha256,
                "controller": self.controller,
                "warnings": list(self.warnings),
            }
        )


def generate(controller, directory: str | Path, *, vectors: bool = True, **options) -> Code:
    """Write the C controller of ``controller`` into ``directory`` (``lqrdob codegen -o DIR``).

    Parameters
    ----------
    controller : DesignResult, Controller or Config
    directory : path
        Created if needed; only the generated files are replaced.
    vectors : bool
        Also write ``vectors.csv``, the golden trajectory from the project's simulator.
    **options
        :class:`~lqrdob_casadi.ccode.options.CodegenOptions` fields: ``prefix``, ``real``, ``params``, ...

    Returns
    -------
    Code
    """
    from .ccode.generate import UnboundedOutputWarning
    from .ccode.generate import generate as _generate
    from .ccode.options import VECTORS, CodegenOptions

    _, target, d = _target(controller)
    opts = CodegenOptions(**options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnboundedOutputWarning)
        code = _generate(target, directory, options=opts, vectors=vectors)
    said = list(d.warnings) if d is not None else []
    for w in caught:
        if issubclass(w.category, UnboundedOutputWarning):
            said.append(" ".join(str(w.message).split()))
        warnings.warn(str(w.message), w.category, stacklevel=2)
    files = tuple(sorted(code.files)) + ((VECTORS,) if code.vectors else ())
    return Code(Path(code.directory or directory), files, code.design_hash, target.family, tuple(said), code)
