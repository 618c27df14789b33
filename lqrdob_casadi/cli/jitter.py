"""``lqrdob jitter``: residual jitter of DOB-LQR against PID, ADRC and LQG, each tuned by one rule.

``lqrdob jitter [CONFIG | --preset NAME] [--duration S] [--seed S] [--two-knobs] [--drift] [--plot DIR] [--json]``

The config's ``[scenario]`` must give ``d`` and/or ``w`` of kind ``psd`` and/or sensor noise (the
``paper-jitter`` preset does). Every family's knob is chosen for the least predicted residual with
peak |S| <= 6 dB, delay margin >= 1 sample and 4 u_rms <= u_max (docs/jitter.md). The limit, the
least residual any stabilising linear controller leaves within the same targets (a convex program,
bracketed by ``achieved`` and ``lower_bound``), is reported with each row's ratio to ``achieved``.
"""

from __future__ import annotations

import json
import math

from .._json import to_jsonable
from ..modes import Family
from ..tuning.knobs import knob_text
from ._common import (
    add_config_arguments,
    add_progress_argument,
    check_memory,
    load_config,
    progress_reporter,
)

__all__ = ["DEFAULT_PRESET", "add_arguments", "run"]

DEFAULT_PRESET = "paper-jitter"


def add_arguments(p) -> None:
    add_config_arguments(p, default_preset=DEFAULT_PRESET)
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=int, metavar="S", help="reseed the spectra and the sensor noise")
    p.add_argument(
        "--plot", metavar="DIR", help="write the residual PSD, cumulative rms and |S| figures (PNG) into DIR"
    )
    p.add_argument(
        "--two-knobs",
        action="store_true",
        help="also tune every family over its two natural knobs (rows '<family> (2 knobs)'; docs/jitter.md)",
    )
    p.add_argument(
        "--drift",
        action="store_true",
        help="also predict each controller's residual with the vibration lines moved by -5 %% .. +5 %% "
        "(the controllers unchanged; docs/jitter.md)",
    )
    add_progress_argument(p)


def _fmt(v, spec: str, scale: float = 1.0) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v * scale, spec)


_ROW_FAMILY = {"printed": Family.DOB_LQR.label, "lqg-augmented": Family.LQG.label}  # rows that are no family's


def _table(cmp, config) -> str:
    head = (
        f"{'controller':<26} {'knob':>18} {'residual':>10} {'predicted':>10} {'u rms':>8} {'peak |u|':>8} "
        f"{'peak |S|':>8} {'delay m.':>8}  {'/ limit':>8}  targets"
    )
    units = f"{'':<26} {'':>18} {'(urad)':>10} {'(urad)':>10} {'(V)':>8} {'(V)':>8} {'(dB)':>8} {'(samp.)':>8}"
    rows = [head, units]
    for d in cmp.rows():
        # The JSON's family is the command-line name ("pid"); the printed gains are DOB-LQR's.
        family = _ROW_FAMILY.get(d.family) or Family(d.family).label
        knob = knob_text(family, d.knob, d.knob_name, config, compact=True)
        rows.append(
            f"{d.name:<26} {knob:>18} {_fmt(d.residual_rms, '.3f', 1e6):>10} "
            f"{_fmt(d.predicted_residual_rms, '.3f', 1e6):>10} "
            f"{_fmt(d.u_rms, '.4f'):>8} {_fmt(d.u_peak, '.3f'):>8} {_fmt(d.peak_sensitivity_db, '.2f'):>8} "
            f"{_fmt(d.delay_margin_samples, '.2f'):>8}  {_fmt(d.ratio_to_limit, '.2f'):>8}  "
            f"{'met' if d.meets_targets else '; '.join(d.violations)}"
        )
    return "\n".join(rows)


def run(args) -> int:
    from ..model import config as cfg
    from ..selection.jitter import compare_jitter, jitter_scenario

    if args.config and args.preset:
        raise cfg.ConfigError("give either a CONFIG file or --preset, not both")
    config = load_config(args, tip_tilt="jitter") if (args.config or args.preset) else cfg.load_preset(DEFAULT_PRESET)
    # Before the 10-30 s of tuning: the run the tuned controllers are simulated over must fit in memory.
    check_memory(config, scenario=jitter_scenario(config, duration=args.duration, seed=args.seed))
    report = progress_reporter(args, "jitter", "steps")
    if report is True:  # a terminal: the in-place status line, as every other command
        from ._common import Progress

        with Progress("jitter") as status:
            status.phase("tuning and simulating PID, ADRC, LQG and DOB-LQR")
            cmp = compare_jitter(config, duration=args.duration, seed=args.seed, two_knobs=args.two_knobs)
    else:
        cmp = compare_jitter(
            config, duration=args.duration, seed=args.seed, two_knobs=args.two_knobs, progress=report or None
        )
    figures = []
    if args.plot:
        from ..analysis.plots.jitter import plot_jitter

        figures = [str(p) for p in plot_jitter(cmp, args.plot)]
    best = cmp.best_tuned()
    dob = next((r for r in cmp.runs if r.family is Family.DOB_LQR), None)
    drift = _drift(config, cmp) if args.drift else None
    if args.json:
        out = {
            "name": config.name,
            "duration": cmp.scenario.duration,
            "settle": cmp.settle,
            "targets": {
                "peak_sensitivity_db": cmp.targets.peak_sensitivity_db,
                "delay_margin_samples": cmp.targets.delay_margin_samples,
                "u_peak_sigmas": cmp.targets.u_peak_sigmas,
            },
            "limit": None if cmp.limit is None else cmp.limit.summary(),
            **({} if cmp.limit is not None else {"limit_note": cmp.limit_note}),
            "controllers": cmp.rows(),
            # The spectrum DOB-LQR's weights, certificate and how far its cancellation is from the LQR's Kd.
            "spectrum_design": None if cmp.spectrum is None else cmp.spectrum.summary(),
            **({"spectrum_note": cmp.spectrum_note} if cmp.spectrum_note else {}),
            "best": best.name,
            **({} if drift is None else {"drift": drift}),
            "wall_s": cmp.wall_s,
            "figures": figures,
        }
        print(json.dumps(to_jsonable(out), indent=2))
        return 0
    print(f"lqrdob jitter: {config.name}, {cmp.scenario.duration:g} s simulated, rms after {cmp.settle:g} s")
    print(
        f"tuning rule: least predicted residual with peak |S| <= {cmp.targets.peak_sensitivity_db:g} dB, "
        "delay margin >= "
        f"{cmp.targets.delay_margin_samples:g} sample, {cmp.targets.u_peak_sigmas:g} u_rms <= u_max"
    )
    print(_table(cmp, config))
    for d in cmp.rows():
        if d.knob2_name is not None:
            value = "as designed" if d.knob2 is None else format(d.knob2, ".4g")
            print(f"  {d.name}: {d.knob2_name} = {value}")
    if cmp.limit is not None:
        lim = cmp.limit.summary()
        moving = f", lines drifting +-{lim.drift * 100:g} %" if lim.drift else ""
        print(
            f"limit{moving}: {lim.achieved * 1e6:.3f} urad achieved, >= {lim.lower_bound * 1e6:.3f} urad lower bound "
            f"({_fmt(lim.simulated_residual_rms, '.3f', 1e6)} simulated), u rms {lim.u_rms:.3f} V, "
            f"peak |S| {lim.peak_sensitivity_db:.2f} dB, delay margin {lim.delay_margin_samples:.2f} samples "
            f"(any stabilising controller, a convex program on {lim.basis} coefficients; --json: method); "
            f"binds: {', '.join(lim.binds) or 'no target (the noise and the lines set it)'}"
        )
    else:
        print(f"limit: not computed ({cmp.limit_note})")
    if cmp.augmented_note:
        print(f"augmented LQG: no row ({cmp.augmented_note})")
    if dob is not None:
        ratio = dob.residual_rms / best.residual_rms
        verdict = (
            "is the best"
            if best is dob
            else f"is {ratio:.2f}x the best tuned ({best.name}, {best.residual_rms * 1e6:.3f} urad)"
        )
        print(f"DOB-LQR (tuned), {dob.residual_rms * 1e6:.3f} urad, {verdict}")
    if drift is not None:
        print(_drift_table(drift))
    for f in figures:
        print(f"wrote {f}")
    print(f"({cmp.wall_s:.1f} s)")
    return 0


def _drift(config, cmp) -> dict:
    """The line-drift study of every row (and the limit's controller), and the drift limit if asked for."""
    from ..spectral.drift import DEFAULT_DRIFTS, drift_study

    controllers = {r.name: r.tuned.controller for r in cmp.runs}
    if cmp.limit is not None:
        controllers["limit (its controller)"] = cmp.limit.controller
    tracking, note = _tracking(config, cmp, max(abs(d) for d in DEFAULT_DRIFTS))
    if tracking is not None:
        controllers[tracking.controller.name] = tracking.controller
    study = drift_study(config.axis, controllers, cmp.scenario)
    out = {
        "drifts": list(study.drifts),
        "residual_rms": {k: list(v) for k, v in study.residuals.items()},
        "degradation": {k: study.degradation(k) for k in study.residuals},
        # The tracking DOB-LQR: its nominal design, its schedule's certificate and worst margins.
        "tracking": None if tracking is None else tracking.summary(),
        **({"tracking_note": note} if note else {}),
    }
    if cmp.limit is not None and cmp.limit.drift:
        # The drift limit: the least worst residual over the lines moved within +-line_drift.
        out["limit"] = {"drift": cmp.limit.drift, "achieved": cmp.limit.achieved, "lower_bound": cmp.limit.lower_bound}
    return out


def _tracking(config, cmp, drift: float):
    """The tracking DOB-LQR over ``+-drift`` (its line models at :data:`TRACKING_SETTLING`), or why not."""
    from numpy.linalg import LinAlgError

    from ..errors import ConfigError, ScenarioError
    from ..spectral.tracking import TRACKING_SETTLING, design_tracking_dob

    try:
        drift = max(drift, cmp.scenario.line_drift)
        design = design_tracking_dob(
            config, cmp.scenario, cmp.targets, drift=drift, settling=TRACKING_SETTLING, settle=cmp.settle
        )
    except (ScenarioError, ConfigError, LinAlgError) as e:  # a scenario it does not model: the rest stands
        return None, str(e)
    return design, None


def _drift_table(drift: dict) -> str:
    head = f"{'lines drifted by':<26} " + " ".join(f"{d * 100:+7.0f}%" for d in drift["drifts"]) + "   worst/nominal"
    rows = ["predicted residual (urad) with the lines moved, the controllers unchanged:", head]
    for name, res in drift["residual_rms"].items():
        rows.append(f"{name:<26} " + " ".join(f"{v * 1e6:8.3f}" for v in res) + f"   {drift['degradation'][name]:.2f}")
    if "limit" in drift:
        lim = drift["limit"]
        rows.append(
            f"drift limit over +-{lim['drift'] * 100:g} %: {lim['achieved'] * 1e6:.3f} urad achieved, "
            f">= {lim['lower_bound'] * 1e6:.3f} lower bound ([scenario] line_drift)"
        )
    g = drift.get("tracking")
    if g is not None:
        how = "any rate (a common Lyapunov matrix)" if g.schedule_bound < 1 else f"{g.max_rate_pct_per_s:.3g} %/s"
        rows.append(
            f"DOB-LQR (spectrum, tracking): predicted frozen at each drift (its estimate converged there); line "
            f"models {g.line_settling:g} s, certified over +-{100 * g.line_drift:g} % for {how}, "
            f"targets {'met' if g.meets_targets else 'MISSED'} at every grid point"
        )
    elif drift.get("tracking_note"):
        rows.append(f"DOB-LQR (spectrum, tracking): no row ({drift['tracking_note']})")
    return "\n".join(rows)
