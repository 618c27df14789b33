"""The Python API in one import: load, design, analyze, simulate, generate, and the competitors.

::

    import lqrdob_casadi as lq

    cfg = lq.load_preset("paper")          # or lq.load("axis.toml")
    d = lq.design(cfg)                     # DesignResult: K, L, R, certified, ...  (lq.design("paper") too)
    a = lq.analyze(d)                      # Analysis: margins, peak |S|, rejection at lines
    run = lq.simulate(d)                   # Run: step metrics, tracking and observer errors
    code = lq.generate(d, "out")           # Code: the C files written, vectors.csv among them
    pid = lq.competitor(cfg, "pid", knob=50.0)   # then lq.analyze(pid), lq.simulate(pid), ...

Every result is a frozen dataclass with a short ``repr`` and ``to_json()`` (the JSON of the matching
``lqrdob ... --json``). The objects underneath (the certified ``Design``, the ``LoopAnalysis``, the
``SimResult`` with every signal, the ``GeneratedCode``) are attributes of each. A config is taken as the
command takes it: a Config, a preset's name or a TOML file's path. The modules behind load on first use.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

from .errors import ConfigError
from .results import (
    Analysis,
    Code,
    Competitor,
    DesignResult,
    Run,
    TipTiltAnalysis,
    TipTiltRun,
)

__all__ = [
    "Analysis",
    "Code",
    "Competitor",
    "DesignResult",
    "Run",
    "TipTiltAnalysis",
    "analyze",
    "competitor",
    "design",
    "generate",
    "load",
    "load_preset",
    "simulate",
]


def load(path: str | Path):
    """The config in the TOML file ``path`` (``docs/config.md`` lists every key): one axis, or a tip-tilt
    mirror's two (``[axis] model = "tip_tilt"``, docs/tip-tilt.md).

    Raises
    ------
    ConfigError, ModelError, ScenarioError
        With the offending key named.
    """
    from .model.tiptilt_config import load_any

    return load_any(path)


def load_preset(name: str = "paper"):
    """A built-in config: ``"paper"``, ``"paper-printed"``, ``"paper-jitter"`` or ``"tip-tilt"`` (both axes)."""
    from .model.tiptilt_config import load_preset_any

    return load_preset_any(name)


def _runnable(obj):
    """A design or a competitor as it is; a config (a Config, a preset's name, a TOML path) designed."""
    if isinstance(obj, (DesignResult, Competitor)):
        return obj
    from .model.tiptilt_config import as_config  # lq.design("paper") is lq.design(lq.load_preset("paper"))

    return design(as_config(obj, "controller", others="a DesignResult, a Competitor, "))


def _is_tip_tilt(obj) -> bool:
    from .model.tiptilt_config import TipTiltConfig

    return isinstance(obj.config if isinstance(obj, DesignResult) else obj, TipTiltConfig)


def design(config, *, cross_check: bool = False) -> DesignResult:
    """Design and certify the DOB-LQR controller of ``config`` (``lqrdob design``).

    Parameters
    ----------
    config : Config, str or path
        From :func:`load` or :func:`load_preset`, or a preset's name (``"paper"``) or a TOML file's path.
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
    from .model.tiptilt_config import as_config
    from .selection.runs import designed

    config = as_config(config, "config")
    # The paper's design, and with [observer] method = "spectrum" the spectrum DOB-LQR that runs (as
    # `lqrdob design` reports both); for a mirror, one two-input controller for both axes.
    x = designed(config, cross_check=cross_check)
    return DesignResult.of(x.design, x.spectrum)


def competitor(config, family: str, *, knob: float | None = None, design: DesignResult | None = None) -> Competitor:
    """A controller other than the config's DOB-LQR design, on the same axis and loop.

    Parameters
    ----------
    config : Config, str or path
        As :func:`design` takes it.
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
    Competitor
    """
    from .ccode.target import as_target
    from .model.tiptilt_config import as_config
    from .selection.select import choose
    from .synthesis.pipeline import design as _design

    # Kept: "dob-lqr" without a knob is the design as designed; LQG shares its K, all its reference model.
    config = as_config(config, "config")
    d = _design(config) if design is None else design.design
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = as_target(choose(config, family, knob=knob, design=d))
    for w in caught:  # re-raised from here, so that the warning points at the caller's line
        warnings.warn(str(w.message), w.category, stacklevel=2)
    return Competitor(config.name, t.family, t.knob, t.knob_name, t.tuned_by, config, t, d)


def _target(obj):
    """``(config, Target, design)``: the controller the command runs, and the one-axis ``Design`` (None for a
    Competitor made without one) or for a mirror its :class:`DesignResult` (its design and spectrum controller)."""
    from .ccode.target import as_target, target_of_tip_tilt
    from .selection.runs import designed
    from .selection.select import Choice

    if isinstance(obj, Competitor):
        return obj.config, obj.target, obj.design
    if isinstance(obj, DesignResult):
        # What the config's [observer] method names, from the parts designed already, as every command runs it.
        x = designed(obj.config, design=obj.design, spectrum=obj.spectrum)
        if _is_tip_tilt(obj):
            return obj.config, target_of_tip_tilt(obj.config, x.controller), obj
        if x.spectrum is None:
            return obj.config, as_target(obj.design), obj.design  # as designed: its warnings, its certificate
        return obj.config, as_target(Choice(obj.config, x.controller, x.tuned_by)), obj.design
    return _target(_runnable(obj))  # a config: designed here, and run as its design runs


def analyze(controller, *, lines_hz=(1.0, 10.0, 29.0, 100.0)) -> Analysis:
    """Margins, sensitivity and rejection of the sampled loop of ``controller``.

    Parameters
    ----------
    controller : DesignResult, Competitor, Config, str or path
        A config (or a preset's name, or a TOML file's path) is designed, and runs what its design names.
    lines_hz : sequence of float
        Vibration lines (Hz) for the rejection table; those above Nyquist are left out.

    Returns
    -------
    Analysis
    """
    from .analysis.documents import analysis_report

    lines = tuple(float(f) for f in lines_hz)
    if not lines or not all(0 < f < math.inf for f in lines):
        raise ConfigError(f"lines_hz must be positive frequencies in Hz; got {lines_hz!r}")
    controller = _runnable(controller)
    if _is_tip_tilt(controller):
        return _analyze_tip_tilt(controller, lines)  # type: ignore[return-value]
    config, target, d = _target(controller)
    if d is None:
        d = design(config).design  # the weighting and the targets a DOB-LQR loop misses are the design's
    a, s = analysis_report(config, d, target, lines)  # the command's document: to_json() is its --json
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


def _analyze_tip_tilt(controller, lines) -> TipTiltAnalysis:
    from .analysis.documents import analysis_document
    from .analysis.tiptilt import analyze_tip_tilt

    cfg, target, _ = _target(controller)  # the two-axis step that runs (the spectrum one, if asked for)
    a = analyze_tip_tilt(cfg.plant, target.controller, scenario=cfg.scenario, lines_hz=lines)
    return TipTiltAnalysis(
        name=cfg.name,
        controller=a.controller,
        multiloop_disk_alpha=float(a.multiloop_disk_margin.alpha),
        loop_at_a_time_alpha=tuple(float(m.disk_alpha) for m in a.loop_at_a_time),
        peak_sigma_sensitivity_db=float(a.peak_sigma_sensitivity_db),
        line_of_sight_jitter_rad=None if a.jitter is None else float(a.jitter.vector_sum_rad),
        summary=analysis_document(cfg, a),
        analysis=a,
    )


def simulate(controller, *, compiled: bool = True) -> Run:
    """Run the config's scenario with ``controller`` as the sampled loop (``lqrdob simulate``).

    Parameters
    ----------
    controller : DesignResult, Competitor, Config, str or path
        A config (or a preset's name, or a TOML file's path) is designed, and runs what its design names.
        Or a tip-tilt config or design: both axes in the one simulator, each measured as one axis is.
    compiled : bool
        Compile the loop to C (the default; False: CasADi's VM).

    Returns
    -------
    Run, or TipTiltRun for a tip-tilt mirror
    """
    from .analysis.documents import simulation_summary
    from .analysis.performance import commanded_final_position, performance
    from .analysis.simulate import simulate as _simulate

    controller = _runnable(controller)
    if _is_tip_tilt(controller):
        return _simulate_tip_tilt(controller, compiled)  # type: ignore[return-value]
    config, target, d = _target(controller)
    if d is None:
        d = design(config).design  # the reference model's commanded position comes with the design
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "runs in the VM": Run.summary says where it ran
        res = _simulate(target.axis, target.controller, config.scenario, compiled=compiled)
    perf = performance(
        res, z_final=commanded_final_position(d.axis, d.ref, config.scenario), state_names=d.axis.state_names
    )
    # The command's document, with what `lqrdob simulate --no-compare --json` adds (the design's warnings,
    # no figures), so to_json() is its --json key for key.
    s = simulation_summary(res, perf, name=config.name, step="casadi", target=target, warnings=d.warnings)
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


def _simulate_tip_tilt(controller, compiled: bool) -> TipTiltRun:
    """Both axes through the config's scenario, by the one simulator; each axis measured as one axis is."""
    from ._json import to_jsonable
    from .analysis.performance import commanded_final_position, performance
    from .analysis.simulate import simulate as _simulate
    from .model.tiptilt import AXES

    config, target, _ = _target(controller)  # the two-axis step that runs (the spectrum one, if asked for)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "runs in the VM": summary["compiled"] says where
        res = _simulate(target.axis, target.controller, config.scenario, compiled=compiled)
    perf = tuple(
        performance(
            res.axis(i, states),
            z_final=commanded_final_position(c.axis, c.ref, config.scenario),
            state_names=c.axis.state_names,
        )
        for i, (c, states) in enumerate(zip(config.axes, config.plant.slices))
    )
    rms = tuple(float(p.tracking_rms) for p in perf)
    los = float(math.hypot(*rms))
    summary = {
        "name": config.name,
        "controller": target.family,
        "axes": [{"axis": a, "performance": to_jsonable(p)} for a, p in zip(AXES, perf)],
        "line_of_sight_rms": los,
        "diverged_at": res.diverged_at,
        "wall_s": float(res.wall_s),
        "compiled": bool(res.compiled),
    }
    return TipTiltRun(
        name=config.name,
        controller=target.family,
        tracking_rms=rms,
        u_peak=tuple(float(p.u_peak) for p in perf),
        line_of_sight_rms=los,
        summary=summary,
        result=res,
        performance=perf,
    )


def generate(controller, directory: str | Path, *, vectors: bool = True, **options) -> Code:
    """Write the C controller of ``controller`` into ``directory`` (``lqrdob codegen -o DIR``).

    Parameters
    ----------
    controller : DesignResult, Competitor, Config, str or path
        A config (or a preset's name, or a TOML file's path) is designed, and runs what its design names.
    directory : path
        Created if needed; only the generated files are replaced.
    vectors : bool
        Also write ``vectors.csv``, the golden trajectory from the project's simulator.
    **options
        :class:`~lqrdob_casadi.ccode.options.CodegenOptions` fields: ``prefix``, ``real``, ``params``, ...
        Without ``prefix``, the command's default: ``lqrdob``, or a competitor's family (``pid``, ...).

    Returns
    -------
    Code
        Its ``to_json()`` is the document of ``lqrdob codegen --json`` with the same options.
    """
    from .ccode.options import CodegenOptions
    from .ccode.report import default_prefix, generate_report
    from .selection.runs import designed

    controller = _runnable(controller)
    _, target, _ = _target(controller)
    # The command's default prefix, so the same controller gets the same files and design hash either way.
    options.setdefault("prefix", default_prefix(target.family))
    opts = CodegenOptions(**options)
    # What a design runs, with its certificate; a competitor has none.
    x = None
    if isinstance(controller, DesignResult):
        x = designed(controller.config, design=controller.design, spectrum=controller.spectrum)
    code, doc, caught = generate_report(target, directory, opts, vectors=vectors, designed=x)
    for w in caught:  # re-raised from here, so that the warning points at the caller's line
        warnings.warn(str(w.message), w.category, stacklevel=2)
    return Code(
        directory=Path(doc["directory"]),
        files=tuple(doc["files"]),
        design_sha256=code.design_hash,
        controller=target.family,
        warnings=tuple(doc["warnings"]),
        summary=doc,
        generated=code,
    )
