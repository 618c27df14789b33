"""``lqrdob simulate``: run the config's scenario, measure it, and compare with the baselines.

``lqrdob simulate [CONFIG | --preset NAME] [--controller NAME [--knob V]] [--step casadi|c] [--plot DIR] [--json]``
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from functools import partial

import numpy as np

from ..analysis.documents import ESTIMATORS, simulation_summary
from ..tuning.knobs import target_knob_text
from . import tiptilt
from ._common import (
    EXIT_INPUT,
    Progress,
    add_config_arguments,
    add_controller_arguments,
    check_memory,
    check_output_dir,
    load_config,
    on_track,
)
from .design import format_warnings

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    add_config_arguments(p)
    add_controller_arguments(p)
    p.add_argument(
        "--plot",
        metavar="DIR",
        help="write the figures (position, speed, disturbance, control) as PNG into DIR; a tip-tilt config: "
        "tiptilt_steps.png (both axes' positions and controls)",
    )
    p.add_argument(
        "--step",
        choices=("casadi", "c"),
        default="casadi",
        help="the step in the loop: the CasADi Function (default) or the generated C (software in the loop)",
    )
    p.add_argument("--no-compile", action="store_true", help="evaluate in CasADi's VM instead of compiled C")
    p.add_argument(
        "--no-compare",
        action="store_true",
        help="simulate the config's design only, without the table (always so for another --controller)",
    )


def _signal(sig) -> str:
    import dataclasses

    # The signal's own parameters: its dataclass fields as given, not what it derives (a spectrum's
    # synthesized phases) or caches.
    given = {f.name for f in dataclasses.fields(sig) if f.init and f.repr} if dataclasses.is_dataclass(sig) else None
    fields = {k: v for k, v in vars(sig).items() if given is None or k in given}
    if "frequency" in fields and hasattr(sig, "frequency_hz"):  # a sine: in Hz, as the config writes it
        fields = {
            ("frequency_hz" if k == "frequency" else k): (sig.frequency_hz if k == "frequency" else v)
            for k, v in fields.items()
        }
    inner = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in fields.items())
    return f"{sig.kind}({inner})" if inner else sig.kind


def _companions(config) -> dict:
    """The other paper preset, when ``config`` is one of them: the printed gains vs our design."""
    from ..model.config import ONE_AXIS_PRESETS as PRESETS
    from ..model.config import load_preset

    if config.name not in PRESETS:
        return {}
    out = {}
    for name in PRESETS:
        if name == config.name:
            continue
        other = load_preset(name)
        same_axis = all(
            np.array_equal(getattr(other.axis, m), getattr(config.axis, m)) for m in ("A1", "B1", "D2", "E1", "Dw")
        )
        if same_axis and other.scenario == config.scenario:
            out[f"LQR-DOB ({name})"] = other
    return out


def _c_step(d):
    """The generated C step, or None (after saying why) when the C generator is not installed."""
    try:
        from ..ccode.sil import compiled_step
    except ImportError as exc:
        print(
            "lqrdob simulate: --step c needs the C generator (lqrdob_casadi.ccode.sil), which this "
            f"installation does not have ({exc}); use --step casadi",
            file=sys.stderr,
        )
        return None
    return compiled_step(d)


def _measures(s) -> str:
    if s is None:
        return "-"

    def f(v, unit):
        return "never" if v is None or not math.isfinite(v) else f"{v:.3f} {unit}"

    return f"settling {f(s.settling_time, 's')}, rise {f(s.rise_time, 's')}, overshoot {f(s.overshoot, '%')}"


def _where(step: str, compiled: bool) -> str:
    if step == "c":
        return "generated C step (ccode.sil) in a CasADi VM loop"
    return "CasADi step, loop compiled to C" if compiled else "CasADi step, loop in the CasADi VM"


def format_summary(cfg, res, perf, *, step: str, target=None) -> str:
    sc = cfg.scenario
    who = ""
    if target is not None and (target.family != "DOB-LQR" or target.knob is not None):
        knob = target_knob_text(target, cfg)
        who = f" ({target.family}" + (f", {knob})" if target.knob is not None else ")")
    lines = [
        f"{cfg.name}{who}: {sc.duration:g} s at Ts = {res.Ts:g} s ({res.t.size} samples); r = {_signal(sc.r)}, "
        f"d = {_signal(sc.d)}, w = {', '.join(_signal(w) for w in sc.w)}, F = {_signal(sc.F)}"
        + (f", noise std {list(sc.noise_std)}" if sc.has_noise else "")
        + (f", {sc.delay:g} sample of delay" if sc.delay else ""),
        f"  {_where(step, res.compiled)}, RK4 with {res.substeps} sub-steps a sample: "
        f"simulation {res.wall_s:.3f} s (compile {res.compile_s:.2f} s, build {res.build_s:.2f} s)",
    ]
    if perf.diverged_at is not None:
        lines.append(
            f"  DIVERGED at t = {perf.diverged_at:.4g} s: the scenario (delay, saturation) leaves the certified loop"
        )
        return "\n".join(lines)
    if perf.position is not None:
        lines += [
            f"  position: {_measures(perf.position)}   (reference model: {_measures(perf.reference_position)})",
            f"  speed:    {_measures(perf.speed)}   (reference model: {_measures(perf.reference_speed)})",
        ]
    family = "DOB-LQR" if target is None else target.family
    estimate = (
        (
            f"dob_error_rms {perf.dob_error_rms:.3e} V (t >= 0.1 s; the {ESTIMATORS[family]}'s d_hat), "
            if math.isfinite(perf.dob_error_rms)
            else "dob_error_rms undefined (the run ends before t = 0.1 s, where it is measured from), "
        )
        if family in ESTIMATORS
        else ""  # a PID estimates no disturbance: its integral is not an observer's d_hat
    )
    lines.append(
        f"  tracking_rms {perf.tracking_rms:.3e} rad (t >= {perf.tracking_t_start:.3g} s), "
        f"{estimate}|u| <= {perf.u_peak:.3g} V"
    )
    return "\n".join(lines)


def run(args) -> int:
    if args.plot:
        check_output_dir(args.plot, "--plot")  # before any work: a bad path fails in a second, not after the run
    return on_track(args, load_config(args), _run_axis, partial(tiptilt.run, "simulate"))


def _run_axis(args, cfg) -> int:
    from ..analysis.compare import compare, format_table
    from ..analysis.performance import commanded_final_position, performance
    from ..analysis.simulate import simulate
    from ..selection.select import choose
    from ..synthesis.pipeline import design

    # The comparison is of the paper's family: another controller runs on its own.
    alone = args.no_compare or args.controller != "dob-lqr" or args.knob is not None
    others = {} if alone else _companions(cfg)
    # The comparison keeps every method's run: the proposed design, the companions and four baselines.
    runs = 1 if alone else 5 + len(others)
    check_memory(cfg, runs=runs)
    with Progress("simulate", quiet=args.json) as progress:
        progress.phase("designing")
        d = design(cfg)
        target = choose(cfg, args.controller, knob=args.knob, design=d)
        step = None
        if args.step == "c":
            progress.phase("building the C step")
            step = _c_step(target)
            if step is None:
                return EXIT_INPUT
        compiled = not args.no_compile
        comparison = None
        with warnings.catch_warnings():
            # "runs in the VM" (a C step, or no compiler): the summary line says where the loop ran.
            warnings.simplefilter("ignore", RuntimeWarning)
            if alone:
                progress.phase("simulating (the first run of an axis compiles its loop)")
                res = simulate(target.axis, target.controller, cfg.scenario, step=step, compiled=compiled)
            else:
                progress.phase(f"simulating {runs} methods (the first run of an axis compiles its loop)")
                comparison = compare(cfg, others=others, compiled=compiled, step=step, main=d)
                res = comparison.results[comparison.rows[0].name]
        progress.phase("measuring")
        perf = performance(
            res, z_final=commanded_final_position(d.axis, d.ref, cfg.scenario), state_names=d.axis.state_names
        )
        figures = []
        if args.plot:
            from ..analysis.plots.time import plot_runs

            progress.phase("writing the figures")
            runs_ = comparison.results if comparison is not None else {f"{target.family} ({cfg.name})": res}
            figures = [
                str(p)
                for p in plot_runs(
                    runs_, args.plot, state_names=d.axis.state_names, paper=not args.config, u_max=cfg.loop.u_max
                )
            ]
    if args.json:
        summary = simulation_summary(
            res, perf, comparison, name=cfg.name, step=args.step, target=target, warnings=d.warnings, figures=figures
        )
        print(json.dumps(summary, indent=2))
        return 0
    print(format_summary(cfg, res, perf, step=args.step, target=target))
    for line in format_warnings(d.warnings):
        print(line)
    if comparison is not None:
        print("\ncomparison on the same scenario (Tables 1-2; Ts settling time, Tr rise time, OS overshoot):")
        print(format_table(comparison))
        sim = [r for r in comparison.rows[1:] if r.performance is not None and r.performance.diverged_at is None]
        ours = comparison.rows[0].performance  # the proposed design; None when its sampled loop is unstable
        if sim and ours is not None and ours.diverged_at is None:
            ratios = comparison.ratios("tracking_rms")
            text = ", ".join(f"{r.name} {ratios[r.name]:.3g}x" for r in sim)
            print(f"tracking_rms relative to {comparison.rows[0].name}: {text}")
    for f in figures:
        print(f"wrote {f}")
    return 0
