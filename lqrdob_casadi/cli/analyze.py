"""``lqrdob analyze``: the sampled loop in the frequency domain: margins, sensitivity, rejection, poles.

``lqrdob analyze [CONFIG | --preset NAME] [--controller NAME [--knob V]] [--lines HZ,HZ,...] [--plot DIR]
[--csv DIR] [--json] [--compare]``
"""

from __future__ import annotations

import json

from ..analysis.documents import analysis_report, analysis_summary, weighting_of, write_loop_csv
from ..errors import ConfigError
from ..tuning.knobs import target_knob_text
from ._common import (
    DEFAULT_LINES_HZ,
    add_config_arguments,
    add_controller_arguments,
    check_lines,
    check_output_dir,
    lines_of,
    load_config,
    on_track,
)

__all__ = ["DEFAULT_LINES_HZ", "add_arguments", "run"]


def add_arguments(p) -> None:
    add_config_arguments(p)
    add_controller_arguments(p)
    p.add_argument("--lines", metavar="HZ,HZ,...", help="vibration lines for the rejection table (default 1,10,29,100)")
    p.add_argument(
        "--plot",
        metavar="DIR",
        help="write Bode, |S|/|T| and Nyquist figures (PNG) into DIR; a tip-tilt config: those of each input "
        "(tip_*, tilt_*: the loop broken there, the other closed), tiptilt_coupling.png and, under a d spectrum, "
        "tiptilt_jitter.png (each axis's residual PSD and cumulative rms)",
    )
    p.add_argument(
        "--csv",
        metavar="DIR",
        help="write loop.csv (L), sensitivity.csv (S), complementary.csv (T) and controller.csv (the controller as "
        "the position sees it) into DIR: frequency_hz,magnitude_db,phase_deg",
    )
    p.add_argument("--compare", action="store_true", help="also analyse the paper's baselines, side by side")


def _f(v, spec: str) -> str:
    """``v`` formatted, or a dash of the same width for None (no crossover, unbounded)."""
    width = int(spec.split(".")[0] or 0)
    return format(v, spec) if v is not None else "-".rjust(width)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _samples(v) -> str:
    text = _f(v, ".3g")
    return f"{text} sample" + ("" if text == "1" else "s")


def _crossovers(s) -> str:
    """Each gain crossover with the phase and delay margins that belong to it."""
    stable = s["spectral_radius"] < 1.0

    def one(c) -> str:
        pm = c["phase_margin_deg"]
        # A stable loop crossing 0 dB with the phase past -180 deg goes round -1 on its far side.
        note = ", phase-stabilised" if stable and pm is not None and pm < 0 else ""
        return f"{c['frequency_hz']:.4g} Hz (phase margin {_f(pm, '.1f')} deg, delay margin " + (
            f"{_samples(c['delay_margin_samples'])}{note})"
        )

    xs = s["crossovers"]
    if not xs:
        return "no gain crossover"
    return ("crossover " if len(xs) == 1 else f"{len(xs)} gain crossovers: ") + ", ".join(one(c) for c in xs)


def _report(name, s, lines_hz) -> list[str]:
    dm = s["disk_margin"]
    gm = (
        "none (L never crosses the negative real axis)"
        if s["gain_margin_db"] is None
        else (f"{s['gain_margin_db']:.2f} dB at {s['phase_crossover_hz']:.4g} Hz")
    )
    lo, hi = (
        f"{g:+.2f}" if g is not None else ("-inf" if i == 0 else "+inf") for i, g in enumerate(dm["gain_margin_db"])
    )
    bw = s["rejection_bandwidth_hz"]
    at = "" if s["delay_margin_hz"] is None else f", set at {s['delay_margin_hz']:.4g} Hz"
    out = [
        f"{name}: sampled loop at Ts = {s['Ts']:g} s, delay {s['delay']}, loop gain taken at the plant input",
        # The delay and disk margins lead: each covers every crossover at once, where a phase margin is one
        # crossover's, and a negative one at a resonance of a stable loop only says it is phase-stabilised.
        f"  delay margin {_samples(s['delay_margin_samples'])} ("
        + (f"{s['delay_margin_s'] * 1e6:.4g} us{at})" if s["delay_margin_s"] is not None else "unbounded)")
        + f"; stable with up to {_count(s['delay_margin_whole_samples'], 'whole sample')} added"
        + (
            ""
            if s["delay_margin_phase_samples"] == s["delay_margin_samples"]
            else f" (the phase alone suggests {s['delay_margin_phase_samples']:.3g}: |L| > 1 near Nyquist)"
        ),
        f"  disk margin alpha {dm['alpha']:.3g}: gain [{lo}, {hi}] dB, phase +-{dm['phase_margin_deg']:.1f} deg",
        f"  {_crossovers(s)}; gain margin {gm}",
        f"  peak |S| {s['peak_sensitivity_db']:.2f} dB at {s['peak_sensitivity_hz']:.4g} Hz, peak |T| "
        f"{s['peak_complementary_db']:.2f} dB; |S| rises through -3 dB at "
        + (f"{bw:.4g} Hz (rejection bandwidth)" if bw else "no frequency"),
        "  rejection at the lines:   "
        + "   ".join(
            f"{r['frequency_hz']:g} Hz: |S| {_f(r['sensitivity_db'], '.1f')} dB"
            # A config without Dw has no w input: there is no w->e to report (its gain is zero).
            + ("" if r["w_to_error_db"] is None else f", w->e {r['w_to_error_db']:.1f} dB")
            for r in s["lines"]
        ),
        "  poles (slowest first): "
        + ", ".join(
            f"|z| {p['z_abs']:.6f} ({p['freq_hz']:.4g} Hz, zeta {p['zeta']:.2f}, tau {p['tau_s']:.3g} s)"
            if p["freq_hz"] is not None and p["tau_s"] is not None
            else f"|z| {p['z_abs']:.6f}"
            for p in s["poles"]
        ),
    ]
    return out


def _compare_rows(config, d, lines_hz):
    from ..analysis.baselines import methods
    from ..loop.margins import loop_margins
    from .simulate import _companions

    rows = []
    for m in methods(config, others=_companions(config), main=d):
        a = loop_margins(config.axis, m.controller) if m.stable and m.controller is not None else None
        rows.append((m, a, analysis_summary(a, lines_hz) if a else None))
    return rows


def _crossing(s) -> str:
    """The worst crossover in 10 columns, with ``(n)`` when the loop crosses 0 dB ``n > 1`` times."""
    n = len(s["crossovers_hz"])
    return _f(s["crossover_hz"], "10.4g") if n < 2 else f"{s['crossover_hz']:.4g} ({n})".rjust(10)


def _table(rows, lines_hz) -> list[str]:
    head = f"  {'method':28s} {'crossover':>10s} {'PM':>6s} {'DM':>7s} {'peak|S|':>8s} {'alpha':>6s} " + " ".join(
        f"{'|S|@' + format(f, 'g'):>9s}" for f in lines_hz
    )
    out = ["baselines (Hz, deg, samples, dB; crossover (n): the worst of n crossovers):", head]
    for m, _, s in rows:
        if m.sampled is None:  # the row could not be built: a baseline's failure is not the design's
            out.append(f"  {m.name:28s} not compared: {m.reason}")
            continue
        if s is None:
            at = "" if m.R is None else f"K at R = {m.R:.4g}, "  # the rows' R differ: say which this K had
            out.append(f"  {m.name:28s} unstable at Ts ({at}spectral radius {m.sampled.rho:.4g}): no margins")
            continue
        out.append(
            f"  {m.name:28s} {_crossing(s)} {_f(s['phase_margin_deg'], '6.1f')} "
            f"{_f(s['delay_margin_samples'], '7.3g')} {_f(s['peak_sensitivity_db'], '8.2f')} "
            f"{_f(s['disk_margin']['alpha'], '6.3g')} " + " ".join(_f(r["sensitivity_db"], "9.1f") for r in s["lines"])
        )
    return out


def run(args) -> int:
    if args.csv:
        check_output_dir(args.csv, "--csv")
    config = load_config(args)
    check_lines(lines_of(args), config.loop.Ts)
    return on_track(args, config, _run_axis, _run_mirror)


def _run_mirror(args, config) -> int:
    from . import tiptilt

    if args.csv:
        raise ConfigError(
            f"--csv writes the transfer functions of one loop; {config.name!r} is a tip-tilt config with one "
            "loop per input: use --plot DIR for its figures or --json for its numbers"
        )
    return tiptilt.run("analyze", args, config)


def _run_axis(args, config) -> int:
    from ..selection.select import choose
    from ..synthesis.pipeline import design

    lines_hz = lines_of(args)
    d = design(config)
    target = choose(config, args.controller, knob=args.knob, design=d)
    a, s = analysis_report(config, d, target, lines_hz)
    missed = s.get("targets_missed")
    weighting = weighting_of(d) if target.controller is d.controller else None
    rows = _compare_rows(config, d, lines_hz) if args.compare else []
    if rows:
        s["baselines"] = [
            {
                "name": m.name,
                "description": m.description,
                "stable": m.stable,
                "compared": m.compared,
                "reason": m.reason,
                "R": m.R,
                **(r or {}),
            }
            for m, _, r in rows
        ]
    if args.plot:
        from ..analysis.plots.loop import plot_loops

        loops = {f"{target.family} ({config.name})": a}
        loops.update({m.name: an for m, an, _ in rows[1:] if an is not None})
        s["figures"] = [str(p) for p in plot_loops(loops, args.plot, lines_hz=lines_hz)]
    if args.csv:
        s["csv"] = [str(p) for p in write_loop_csv(a, args.csv)]
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    knob = f", {target_knob_text(target, config)}" if target.knob is not None else ""
    out = _report(
        config.name if target.family == "DOB-LQR" and not knob else f"{config.name} ({target.family}{knob})",
        s,
        lines_hz,
    )
    if weighting:
        out.insert(1, f"  weighting chosen for the targets: {weighting.text}")
    if missed:
        out.insert(1, f"  targets missed ([lqr] targets, nominal plant): {'; '.join(missed)}")
    if rows:
        out += _table(rows, lines_hz)
    if args.plot:
        out.append("figures: " + ", ".join(s["figures"]))
    if args.csv:
        out.append("csv: " + ", ".join(s["csv"]))
    print("\n".join(out))
    return 0
