"""DOB-LQR tuned over more than one knob: a study OUTSIDE the jitter comparison's one-knob rule.

``lqrdob jitter`` gives every family one knob (docs/jitter.md); DOB-LQR's is the R scale, with the
observer ``L = wo B1^+`` as designed. This script asks what the other knobs would buy, under the
same targets (peak ``|S|`` <= 6 dB, delay margin >= 1 sample, ``4 u_rms <= u_max``) and the same
prediction (``tuning.rule.evaluate``):

- ``R``:            the R scale alone, as the rule has it (the reference row);
- ``R, wo``:        also the observer bandwidth ``wo`` (``L`` scaled to ``L B1 = wo``);
- ``R, qv``:        also a scale ``qv`` <= 1 on the speed weight ``Q[1, 1]``, ``wo`` as designed;
- ``R, wo at qv``: then ``wo`` at the best ``qv`` of the previous (a coordinate search, not the product).

Each variant is searched on one coarse product grid, then refined between the best feasible point's
neighbours; the best point is re-analysed on the full frequency grid (as ``lqrdob jitter`` reports
margins) and simulated once on the jitter scenario. PID and LQG tuned by the rule are listed for
reference (predicted only), and LQG tuned by the rule on the best point's ``K``: whether a gain
belongs to the observer or to ``K``. Usage::

    python docs/examples/dob_knobs.py [CONFIG] [--json] [--no-simulate] [--r-range LO HI] [--wo-range LO HI]

Without CONFIG it runs the ``paper-jitter`` preset.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
import time

import numpy as np

from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.errors import LqrdobError
from lqrdob_casadi.loop.frequency import default_frequencies
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.config import load, load_preset
from lqrdob_casadi.selection.jitter import DEFAULT_SETTLE, jitter_scenario
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.tuning.registry import FAMILIES, dob_lqr
from lqrdob_casadi.tuning.rule import evaluate, tune

R_POINTS = 12  # log grid over FAMILIES["DOB-LQR"]'s range, 1e-3 .. 1e6
WO_POINTS, WO_RANGE = 10, (10.0, 5000.0)  # rad/s, log grid; the designed wo is added to it
# On Q's speed weight: decades down to none at all (the Riccati equation still has a solution: the
# position alone is detectable). qv is a grid choice and is not refined.
QV_SCALES = (1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 0.0)
REFINE, ROUNDS = 2, 3  # points between a best point and each neighbour, per refined knob (R, wo); zoom rounds


class Search:
    """Evaluates DOB-LQR at ``(R scale, wo, qv)``, each point once, on the config's scenario and targets."""

    def __init__(self, config, scenario, targets, L_design):
        self.config, self.scenario, self.targets = config, scenario, targets
        self.L_design = np.asarray(L_design, dtype=float)
        self.wo_design = float((self.L_design @ config.axis.B1)[0, 0])
        self.points: dict[tuple, object] = {}

    def controller(self, rho: float, wo: float, qv: float):
        lqr = self.config.lqr
        Q = np.array(lqr.Q, dtype=float)
        Q[1, 1] *= qv
        cfg = dataclasses.replace(self.config, lqr=dataclasses.replace(lqr, Q=Q))
        return dob_lqr(cfg, rho, self.L_design * (wo / self.wo_design), name="DOB-LQR")

    def at(self, rho: float, wo: float, qv: float):
        key = (float(rho), float(wo), float(qv))
        if key not in self.points:
            self.points[key] = evaluate(self.config.axis, self.controller(*key), self.scenario, self.targets)
        return self.points[key]

    def best(self, axes: dict) -> tuple | None:
        """The feasible point of least predicted residual among those evaluated in the subspace of ``axes``.

        A knob with one value in ``axes`` is fixed there; the others are free, so points evaluated
        for another variant in the same subspace count too.
        """
        fixed = {i: vals[0] for i, vals in enumerate(axes.values()) if len(vals) == 1}
        ok = [
            (k, t)
            for k, t in self.points.items()
            if t.feasible and all(math.isclose(k[i], v, rel_tol=1e-12) for i, v in fixed.items())
        ]
        return min(ok, key=lambda kv: kv[1].prediction.residual_rms)[0] if ok else None


def search_variant(search: Search, axes: dict) -> tuple | None:
    """Evaluate the product grid of ``axes`` (``R``, ``wo``, ``qv``), then zoom in on R and wo around the best point.

    Each round puts ``REFINE`` points between the best point and where its neighbours were (log
    spacing, within the grid's range) and shrinks that step by ``REFINE + 1``; the optimum usually
    sits on the delay-margin boundary, which a coarse grid alone misses by a fraction of a step.
    """
    for key in itertools.product(*axes.values()):
        search.at(*key)
    key = search.best(axes)
    if key is None:
        return None
    refined = [n for n, g in axes.items() if len(g) > 1 and n != "qv"]
    steps = {n: math.log10(max(axes[n]) / min(axes[n])) / (len(axes[n]) - 1) for n in refined}
    for _ in range(ROUNDS):
        fine = []
        for (name, grid), v in zip(axes.items(), key):
            if name not in refined:
                fine.append([v])
                continue
            offsets = np.linspace(-steps[name], steps[name], 2 * REFINE + 3)
            fine.append(sorted({float(np.clip(v * 10**o, min(grid), max(grid))) for o in offsets}))
            steps[name] /= REFINE + 1
        for k in itertools.product(*fine):
            search.at(*k)
        key = search.best(axes)
    return key


def noise_split(loop, scenario) -> dict:
    """The noise part (rad) from each sensor alone: the position's and the speed's noise are independent."""
    out = {}
    for i, label in enumerate(("position", "speed")):
        std = [s if j == i else 0.0 for j, s in enumerate(scenario.noise_std)]
        out[label] = predict_jitter(loop, dataclasses.replace(scenario, noise_std=tuple(std))).residual_parts["noise"]
    return out


def report(search: Search, key, config, scenario, targets, grids, simulate_it: bool) -> dict:
    rho, wo, qv = key
    ctrl = search.controller(*key)
    full = evaluate(config.axis, ctrl, scenario, targets, frequencies=default_frequencies(ctrl.Ts))
    an, pred = full.analysis, full.prediction
    loop = shared_input_loop(config.axis, ctrl)
    slow = max(an.poles, key=lambda p: p.tau_s)
    row = {
        "R_scale": rho,
        "wo": wo,
        "qv": qv,
        "K": np.asarray(ctrl.controller.K, dtype=float).ravel().tolist(),
        "predicted_residual_rms": pred.residual_rms,
        "predicted_parts": dict(pred.residual_parts),
        "noise_by_sensor": noise_split(loop, scenario),
        "u_rms": pred.u_rms,
        "peak_sensitivity_db": an.peak_sensitivity_db,
        "delay_margin_samples": an.delay_margin_samples,
        "crossover_hz": an.crossover_hz,
        "slowest_tau_s": slow.tau_s,
        "meets_targets": full.feasible,
        "violations": list(full.violations),
        "at_range_end": [n for n, v in (("R", rho), ("wo", wo)) if v in (min(grids[n]), max(grids[n]))],
        "residual_rms": None,
    }
    if simulate_it:
        res = simulate(config.axis, ctrl.controller, scenario, compiled=False)
        keep = res.t >= DEFAULT_SETTLE
        row["residual_rms"] = float(np.sqrt(np.mean(res.z[keep] ** 2)))
    return row


def run(
    config,
    *,
    r_range: tuple[float, float] | None = None,
    wo_range: tuple[float, float] = WO_RANGE,
    simulate_it: bool = True,
) -> dict:
    t0 = time.perf_counter()
    targets = Targets()
    scenario = jitter_scenario(config)
    d = design(config)
    search = Search(config, scenario, targets, d.L)
    fam = FAMILIES["DOB-LQR"]
    r_lo, r_hi = (fam.lo, fam.hi) if r_range is None else r_range
    grids = {
        "R": [float(v) for v in np.geomspace(r_lo, r_hi, R_POINTS)],
        "wo": sorted({*(float(v) for v in np.geomspace(*wo_range, WO_POINTS)), search.wo_design}),
        "qv": list(QV_SCALES),
    }
    wo0, R, wo, qv = [search.wo_design], grids["R"], grids["wo"], grids["qv"]
    variants = {}
    for name, axes in (("R", (R, wo0, [1.0])), ("R, wo", (R, wo, [1.0])), ("R, qv", (R, wo0, qv))):
        variants[name] = search_variant(search, dict(zip(("R", "wo", "qv"), axes)))
    # wo on top of the best speed weight: a coordinate search, not the full three-knob product (4x the points).
    qv_best = variants["R, qv"][2] if variants["R, qv"] else 1.0
    variants[f"R, wo at qv = {qv_best:g}"] = search_variant(search, {"R": R, "wo": wo, "qv": [qv_best]})
    variants = {
        name: None if key is None else report(search, key, config, scenario, targets, grids, simulate_it)
        for name, key in variants.items()
    }
    refs = {}
    for fam_name in ("PID", "LQG"):
        t = tune(fam_name, config, K=d.K, L=d.L, scenario=scenario, targets=targets)
        refs[fam_name] = {"knob": t.controller.knob, "predicted_residual_rms": t.prediction.residual_rms}
    # Is the gain from the second knob the observer's or Q's? LQG tuned by the rule on the best point's K.
    rows = [r for r in variants.values() if r is not None]
    if rows:
        top = min(rows, key=lambda r: r["predicted_residual_rms"])
        t = tune("LQG", config, K=np.array([top["K"]]), L=d.L, scenario=scenario, targets=targets)
        refs["LQG on the best K"] = {"knob": t.controller.knob, "predicted_residual_rms": t.prediction.residual_rms}
    return {
        "config": config.name,
        "wo_design": search.wo_design,
        "noise_std": list(scenario.noise_std),
        "r_range": [r_lo, r_hi],
        "wo_range": list(wo_range),
        "evaluated_points": len(search.points),
        "variants": variants,
        "rule_references": refs,
        "wall_s": time.perf_counter() - t0,
    }


def print_table(out: dict) -> None:
    urad = 1e6
    print(f"{out['config']}: DOB-LQR over more than one knob (outside the one-knob rule); noise std {out['noise_std']}")
    print(
        f"designed wo = {out['wo_design']:.1f} rad/s; R scale over {out['r_range'][0]:g}..{out['r_range'][1]:g},"
        f" wo over {out['wo_range'][0]:g}..{out['wo_range'][1]:g} rad/s; {out['evaluated_points']} points;"
        f" {out['wall_s']:.1f} s"
    )
    head = (
        "| knobs | R scale | wo (rad/s) | qv | predicted (urad) | d | noise | noise: pos / speed | "
        "simulated (urad) | peak |S| (dB) | delay margin (samples) | crossover (Hz) | u rms (V) | slowest tau (s) |"
    )
    print(head)
    print("|" + "---|" * head.count(" | ") + "---|")
    for name, r in out["variants"].items():
        if r is None:
            print(f"| {name} | no feasible point |")
            continue
        p, ns = r["predicted_parts"], r["noise_by_sensor"]
        sim = "-" if r["residual_rms"] is None else f"{r['residual_rms'] * urad:.3f}"
        print(
            f"| {name} | {r['R_scale']:.3g} | {r['wo']:.4g} | {r['qv']:.3g} | {r['predicted_residual_rms'] * urad:.3f}"
            f" | {p['d'] * urad:.3f} | {p['noise'] * urad:.3f} | {ns['position'] * urad:.3f} / {ns['speed'] * urad:.3f}"
            f" | {sim} | {r['peak_sensitivity_db']:.2f} | {r['delay_margin_samples']:.2f} | {r['crossover_hz']:.0f}"
            f" | {r['u_rms']:.4f}"
            f" | {r['slowest_tau_s']:.3g} |"
            + (f" {', '.join(r['at_range_end'])} at the end of its range" if r["at_range_end"] else "")
            + ("" if r["meets_targets"] else f" MISSES: {'; '.join(r['violations'])}")
        )
    refs = ", ".join(f"{k} {v['predicted_residual_rms'] * urad:.3f} urad" for k, v in out["rule_references"].items())
    print(f"the rule's tuned competitors (predicted): {refs}")


def _finite(v):
    """``v`` with numpy scalars as floats and non-finite numbers as None (JSON has no inf)."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (bool, str)) or v is None:
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    return float(v) if math.isfinite(v) else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", help="a TOML config with a spectral [scenario] (default: paper-jitter)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    ap.add_argument("--no-simulate", action="store_true", help="skip the confirming simulations")
    ap.add_argument(
        "--r-range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="the R scale's search range (default the rule's, FAMILIES['DOB-LQR'])",
    )
    ap.add_argument(
        "--wo-range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        default=WO_RANGE,
        help=f"the observer bandwidth's search range, rad/s (default {WO_RANGE[0]:g} {WO_RANGE[1]:g})",
    )
    args = ap.parse_args(argv)
    for opt, rng in (("--r-range", args.r_range), ("--wo-range", args.wo_range)):
        if rng is not None and not (0 < rng[0] < rng[1] < math.inf):
            ap.error(f"{opt} must be 0 < LO < HI, finite; got {list(rng)}")
    try:
        config = load(args.config) if args.config else load_preset("paper-jitter")
        if config.axis.nx != 2:
            # qv scales Q[1, 1] and the noise is split into position and speed: a (position, speed) axis.
            print(f"error: the axis must have the states (position, speed); got nx = {config.axis.nx}", file=sys.stderr)
            return 2
        out = run(config, r_range=args.r_range, wo_range=tuple(args.wo_range), simulate_it=not args.no_simulate)
    except LqrdobError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    if args.json:
        print(json.dumps(_finite(out), indent=2))
    else:
        print_table(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
