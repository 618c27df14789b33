"""``lqrdob robust``: the designed controller, unchanged, on many plants drawn from the config's spread.

``lqrdob robust [CONFIG | --preset NAME] [--samples N] [--seed S] [--workers W | --scheduler ADDRESS]
[--out FILE] [--resume] [--plot DIR] [--json] [--no-simulate]``
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from functools import partial

from ..analysis.documents import ESTIMATORS
from ..tuning.knobs import target_knob_text
from . import tiptilt
from ._common import (
    add_config_arguments,
    add_controller_arguments,
    add_progress_argument,
    check_memory,
    check_output_dir,
    load_config,
    on_track,
    progress_reporter,
)

__all__ = ["add_arguments", "format_report", "run"]


def _positive_int(text: str) -> int:
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1; got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1; got {v}")
    return v


def _seed(text: str) -> int:
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0; got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0; got {v}")
    return v


def add_arguments(p) -> None:
    add_config_arguments(p)
    add_controller_arguments(p)
    p.add_argument("--samples", type=_positive_int, help="plants to draw (default: [robustness] samples, 1000)")
    p.add_argument("--seed", type=_seed, help="seed of the draws (default: [robustness] seed, 0)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, help="local worker processes (default: the cores available)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--out", metavar="FILE", help="CSV, one row per sample, written as the samples finish")
    p.add_argument("--resume", action="store_true", help="skip the samples already in --out")
    p.add_argument("--plot", metavar="DIR", help="write the histograms and the stability/spec regions as PNG into DIR")
    p.add_argument(
        "--no-simulate",
        action="store_true",
        help="spectral radius (and margins) only, no run of the config's [scenario] a sample",
    )
    p.add_argument("--chunk", type=_positive_int, help="samples a task (default 8 simulating, 2000 without)")
    add_progress_argument(p)


def _fmt(v, key: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if key in ("rho", "rho_feedback"):
        return f"{v:.6f}"
    return f"{v:.4g}"


_CONSTANT_WHY = {
    "rho": " (the slowest pole is the reference model's, which no plant moves; rho_feedback is the loop's own)",
    "rho_feedback": " (the feedback loop without the reference model; the margins show the spread)",
}


def format_report(name: str, spread, rep, *, controller: str = "DOB-LQR") -> str:
    where = (
        f"Dask scheduler {rep.scheduler}" if rep.scheduler else f"{rep.workers} worker{'s' if rep.workers > 1 else ''}"
    )
    lines = [
        f"{name}: {rep.samples} plants drawn (seed {spread.seed}): {spread.text()}",
        f"  {rep.evaluated} evaluated in {rep.wall_s:.1f} s on {where}",
        f"  stable (rho < 1): {rep.stable_fraction * 100:.2f} %   passes spec: {rep.spec_fraction * 100:.2f} %"
        + ("" if rep.spec["bounds"] else "   (no [robustness] spec: passes = stable)"),
    ]
    unchecked = [k for k in rep.spec["bounds"] if k not in rep.spec["checked"]]
    if unchecked:
        lines.append(f"  spec keys not evaluated in this run (need the simulation): {', '.join(unchecked)}")
    if rep.certified_samples:
        verdict = (
            "all stable, as the paper claims" if rep.certified_stable else "NOT all stable: the paper's claim fails"
        )
        lines.append(f"  inside the certified set A1 + D2 F E1 (|F| <= 1): {rep.certified_samples} samples, {verdict}")
    elif controller != "DOB-LQR":
        lines.append(f"  {controller} carries no certificate: no sample is counted as certified")
    else:
        lines.append("  no sample inside the certified set A1 + D2 F E1 (the spread moves K, a, b, T or the delay)")
    lines.append(f"  {'measure':<20} {'p50':>11} {'p95':>11} {'p99':>11} {'worst':>11}  worst sample")
    for key, e in rep.percentiles.items():
        if key == "dob_error_rms" and controller not in ESTIMATORS:
            continue  # a PID has no observer: the column is d itself, not an estimate's error
        w = rep.worst.get(key)
        where = "" if w is None else f"#{w.sample} " + ", ".join(f"{p}={v:.4g}" for p, v in w.parameters.items())
        nan = f" ({e.nan} nan)" if e.nan and key != "diverged_at" else ""
        if key == "diverged_at":
            lines.append(f"  {'diverged':<20} {rep.samples - e.nan} of {rep.samples} runs diverged")
            continue
        shown = {_fmt(getattr(e, q), key) for q in ("p50", "p95", "p99", "worst")}
        if e.nan == 0 and len(shown) == 1:
            # Four copies of one number say nothing: the measure does not move over this spread (to
            # the digits shown). rho sits on the reference model's pole, which no plant moves.
            why = _CONSTANT_WHY.get(key, "")
            lines.append(f"  {key:<20} {shown.pop():>11} at every sample{why}")
            continue
        lines.append(
            f"  {key:<20} "
            + " ".join(f"{_fmt(getattr(e, q), key):>11}" for q in ("p50", "p95", "p99", "worst"))
            + f"  {where}{nan}"
        )
    return "\n".join(lines)


def run(args) -> int:
    if args.plot:
        check_output_dir(args.plot, "--plot")  # before the study: a bad path fails now, not after it
    return on_track(args, load_config(args), _run_axis, partial(tiptilt.run, "robust"))


def _run_axis(args, cfg) -> int:
    from ..analysis.robust.study import RobustInterrupted, make_job, run_robust, workers_default
    from ..errors import ConfigError
    from ..selection.select import choose
    from ..synthesis.pipeline import design

    if args.resume and not args.out:
        raise ConfigError("--resume needs --out FILE: the CSV whose samples to skip")
    spread = cfg.robustness
    if args.seed is not None:
        spread = replace(spread, seed=args.seed)
    if args.samples is not None:
        spread = replace(spread, samples=args.samples)
    cfg = replace(cfg, robustness=spread)
    check_memory(cfg)  # before the design: every sample's run (and --no-simulate's peak of F) spans the scenario
    d = design(cfg)
    target = choose(cfg, args.controller, knob=args.knob, design=d)
    job = make_job(cfg, target.controller, simulate=not args.no_simulate)
    workers = args.workers or (1 if args.scheduler else workers_default())
    try:
        rep, rows = run_robust(
            job,
            workers=workers,
            scheduler=args.scheduler,
            out=args.out,
            resume=args.resume,
            chunk=args.chunk,
            progress=progress_reporter(args, "robust", "samples"),
        )
    except RobustInterrupted as stop:
        kept = (
            f"{args.out} keeps samples 0-{stop.written - 1}; `--resume` continues from there"
            if args.out and stop.written
            else (f"no sample finished; {args.out} has its header only" if args.out else "no --out: nothing kept")
        )
        print(f"\nlqrdob robust: interrupted: {stop.written} of {stop.samples} samples done; {kept}", file=sys.stderr)
        return 130
    figures = []
    if args.plot:
        from ..analysis.plots.robust import plot_study

        figures = [str(p) for p in plot_study(job, rows, args.plot)]
    if args.json:
        out = {
            "name": cfg.name,
            "controller": target.family,
            "knob": target.knob,
            "seed": spread.seed,
            "out": args.out,
            "figures": figures,
        } | rep.as_dict()
        print(json.dumps(out, indent=2, allow_nan=False, default=str))
        return 0
    print(
        format_report(
            cfg.name if target.knob is None else f"{cfg.name} ({target.family}, {target_knob_text(target, cfg)})",
            spread,
            rep,
            controller=target.family,
        )
    )
    if args.out:
        print(f"wrote {args.out}")
    for f in figures:
        print(f"wrote {f}")
    return 0
