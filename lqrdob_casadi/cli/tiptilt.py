"""The two-axis paths of ``lqrdob design``, ``analyze``, ``simulate`` and ``robust``: a tip-tilt config.

Each command calls :func:`run` when its config is a
:class:`~lqrdob_casadi.model.tiptilt_config.TipTiltConfig`; the human output is short, ``--json``
the whole result.
"""

from __future__ import annotations

import json

import numpy as np

from .._json import to_jsonable
from ..errors import ConfigError

__all__ = ["refuse_other_families", "run"]


def _fmt(M) -> str:
    M = np.atleast_2d(M)
    return "[" + "; ".join(", ".join(f"{v:.6g}" for v in row) for row in M) + "]"


def spectrum_text(g) -> str:
    """The lines of a :class:`~lqrdob_casadi.spectral.tiptilt.TipTiltSpectrumSummary`."""
    r, u, dm = g.predicted_residual_rms, g.predicted_u_rms, g.delay_margin_samples
    return "\n".join(
        [
            "spectrum DOB-LQR, two-axis (what runs with [observer] method = 'spectrum'; the paper's observer is the "
            "reference):",
            f"  K  = {_fmt(g.K)} on the observer's filtered state; rho = {g.rho:.4g}, noise scale {g.noise_scale:.4g} "
            f"for both axes ({g.evaluations} controllers searched, {g.speed_sensor} speed sensor)",
            f"  predicted residual tip {r[0] * 1e6:.4g}, tilt {r[1] * 1e6:.4g}, line of sight "
            f"{g.predicted_line_of_sight_rms * 1e6:.4g} urad rms; u {u[0]:.4g}, {u[1]:.4g} V rms",
            f"  peak sigma_max(S) {g.peak_sigma_sensitivity_db:.2f} dB, delay margins "
            f"{', '.join(f'{v:.2f}' for v in dm)} samples ("
            + ("targets met" if g.meets_targets else "targets MISSED: " + "; ".join(g.violations))
            + ")",
            f"  Lyapunov certificate of the sampled loop at {g.certificate_corners} plants: "
            + ("holds" if g.certificate_holds else "FAILS"),
        ]
    )


def design_text(s) -> str:
    """The human report of a :class:`~lqrdob_casadi.synthesis.summary.TipTiltSummary`."""
    limit = f", |u_i| <= {s.u_max:g}" if np.isfinite(s.u_max) else ""
    lc, ly = s.lqr_certificate, s.lyapunov_certificate
    return "\n".join(
        [
            f"{s.name}: two-axis DOB-LQR, Ts = {s.Ts:g} s ({1 / s.Ts:g} Hz){limit}, delay {s.delay}",
            f"  coupling M = {_fmt(s.coupling)} +- {s.coupling_uncertainty:g} on m12, m21 ({s.corners} corners)",
            f"  K1 = {_fmt(s.K1)}",
            f"  K2 = {_fmt(s.K2)}",
            f"  K  = {_fmt(s.K)}   (R scale {s.R_scale[0]:.4g}, {s.R_scale[1]:.4g}; {s.lqr_source})",
            f"  L  = {_fmt(s.L)}   (L B = diag({', '.join(f'{v:.4g}' for v in s.observer_bandwidth_rad_s)}) rad/s)",
            "certificates (numpy eigenvalues; margin > 0 holds):",
            f"  LQR       {'holds' if lc.holds else 'FAILS'}: {lc.checks} checks, smallest relative margin "
            f"{lc.smallest_margin:.3g} ({lc.smallest_at})",
            f"  Lyapunov  {'holds' if ly.holds else 'FAILS'}: {ly.checks} checks, smallest relative margin "
            f"{ly.smallest_margin:.3g} ({ly.smallest_at})",
            f"  sampled loop at Ts: spectral radius {s.sampled_spectral_radius:.9f} at the worst corner",
            f"certified: {'yes' if s.certified else 'NO'}",
        ]
    )


def analysis_text(a) -> list[str]:
    """A :class:`~lqrdob_casadi.analysis.tiptilt.CoupledLoopAnalysis` in a few lines."""
    m = a.multiloop_disk_margin
    lines = [f"{a.controller}: {'stable' if a.stable else 'UNSTABLE'} (spectral radius {a.spectral_radius:.9f})"]
    for lm in a.loop_at_a_time:
        gm = "none" if lm.gain_margin_db is None else f"{lm.gain_margin_db:.2f} dB"
        lines.append(
            f"  input {lm.input} (other loop closed): gain margin {gm}, phase margin {lm.phase_margin_deg:.1f} deg, "
            f"delay margin {lm.delay_margin_samples:.3f} samples, disk alpha {lm.disk_alpha:.3f}"
        )
    lines.append(f"  both inputs delayed together: delay margin {a.common_delay_margin_samples:.3f} samples")
    lines.append(
        f"  multiloop disk margin: alpha {m.alpha:.3f} (+-{m.gain_margin_db[1]:.2f} dB, +-{m.phase_margin_deg:.1f} deg "
        f"at both inputs at once; worst at {m.frequency_hz:.4g} Hz); peak sigma_max(S) "
        f"{a.peak_sigma_sensitivity_db:.2f} dB"
    )
    lines.append(
        "  cross-axis (axis-2 disturbance on axis 1 / on axis 2; and 1 on 2): "
        + ", ".join(f"{c.frequency_hz:g} Hz {c.db_12:.1f}/{c.db_21:.1f} dB" for c in a.cross_axis)
    )
    if a.jitter is not None:
        j = a.jitter
        lines.append(
            f"  jitter: tip {j.per_axis_rad[0] * 1e6:.4g}, tilt {j.per_axis_rad[1] * 1e6:.4g}, "
            f"line of sight {j.vector_sum_rad * 1e6:.4g} urad rms"
        )
    return lines


def _analyze(args, cfg, d) -> int:
    from ..analysis.documents import analysis_document
    from ..analysis.tiptilt import analyze_tip_tilt, contract
    from ._common import lines_of

    lines_hz = lines_of(args)
    a = analyze_tip_tilt(cfg.plant, d.controller, scenario=cfg.scenario, lines_hz=lines_hz)
    out = analysis_document(cfg, a)
    text = analysis_text(a)
    if getattr(args, "compare", False) or getattr(args, "plot", None):
        from ..analysis.tiptilt_compare import compare_tip_tilt

        compared = _compared(cfg, d)
        c = compare_tip_tilt(cfg, lines_hz=lines_hz, sweep=SWEEP if args.plot else None, **compared)
        out["comparison"] = {
            "targets": c.targets,
            "critical_coupling": c.critical_coupling,
            "rows": [
                {"name": r.name, "meets_targets": r.meets_targets, "step_cross_talk": r.step_cross_talk,
                 **contract(r.analysis)}
                for r in c.rows
            ],
        }  # fmt: skip
        text += ["", "against two one-axis DOB-LQRs on the coupled mirror:", *analysis_text(c.rows[1].analysis)]
        text.append(
            "  the pair misses the targets from m = "
            + ", ".join(
                f"{v:.4g} ({k})" if v is not None else f"none below 0.9 ({k})" for k, v in c.critical_coupling.items()
            )
        )
        if args.plot:
            from ..analysis.plots.tiptilt import plot_coupling_sweep, plot_input_loops, plot_jitter
            from ..analysis.tiptilt import jitter_spectrum, loops_at_a_time

            loops = {ctrl.name: loops_at_a_time(cfg.plant, ctrl) for ctrl in compared.values()}
            spectra = {ctrl.name: jitter_spectrum(cfg.plant, ctrl, cfg.scenario) for ctrl in compared.values()}
            figures = plot_coupling_sweep(c, args.plot) + plot_input_loops(loops, args.plot, lines_hz=lines_hz)
            figures += plot_jitter(spectra, args.plot)  # none without a d spectrum
            out["figures"] = [str(p) for p in figures]
            text.append("figures: " + ", ".join(out["figures"]))
    print(json.dumps(out, indent=2) if args.json else "\n".join(text))
    return 0


SWEEP = tuple(np.round(np.linspace(0.0, 0.5, 11), 3))  # the couplings of the figure


def _compared(cfg, d) -> dict:
    """The controllers ``--compare`` sets side by side: the two-axis one that runs (``d``) and the pair of
    the one-axis controllers each axis's config runs alone (with ``[observer] method = "spectrum"`` the
    one-axis spectrum DOB-LQRs, each co-designed on its axis: like against like)."""
    from ..controllers.pair import AxisPair
    from ..selection.select import choose

    tip, tilt = choose(cfg.tip), choose(cfg.tilt)
    name = "two one-axis DOB-LQRs" + (" (spectrum)" if tip.tuned_by == "spectrum" else "")
    return {"two_axis": d.controller, "pair": AxisPair.of(tip.controller, tilt.controller, name=name)}


def _simulate(args, cfg, d) -> int:
    from ..analysis.tiptilt import cross_talk_of, step_runs

    # Beside the pair that --compare sets it against (the spectrum pair for a spectrum config): like against like.
    runs = {c.name: step_runs(cfg.plant, c) for c in _compared(cfg, d).values()}
    rows = {name: cross_talk_of(r) for name, r in runs.items()}
    figures = []
    if args.plot:
        from ..analysis.plots.tiptilt import plot_steps

        figures = [str(p) for p in plot_steps(runs, args.plot)]
    if args.json:
        print(json.dumps({"name": cfg.name, "step_cross_talk": rows, "figures": figures}, indent=2))
        return 0
    print(f"{cfg.name}: a unit step on one axis's reference, 2 s; the other axis's largest excursion")
    for name, r in rows.items():
        print(
            f"  {name}: "
            + "; ".join(f"r{x['driven']}: final {x['final']:.4g}, other axis {x['cross_talk']:.3g} of it" for x in r)
        )
    for f in figures:
        print(f"wrote {f}")
    return 0


def _robust(args, cfg, d) -> int:
    from ..analysis.robust.tiptilt import coupling_study

    # The coupling study writes no per-sample rows and draws no figure: accepting these options
    # ended with exit 0 and nothing written where the user asked for it.
    given = [o for o, v in (("--plot", args.plot), ("--out", args.out), ("--resume", args.resume)) if v]
    if given:
        raise ConfigError(
            f"{', '.join(given)}: a tip-tilt config's robust study (the mirrors' coupling spread) writes no "
            "sample CSV and no figure; drop the option (--json has the study's numbers)"
        )
    n = args.samples if args.samples is not None else cfg.robustness.samples
    seed = args.seed if args.seed is not None else cfg.robustness.seed
    rep = coupling_study(cfg, d, samples=n, seed=seed)
    if args.json:
        print(json.dumps(to_jsonable(rep), indent=2))
        return 0
    print(f"{cfg.name}: {rep.samples} mirrors, m12 and m21 each +-{rep.spread:g} about the model's (seed {rep.seed})")
    if rep.axes_drawn:
        for c, name in zip(cfg.axes, ("tip", "tilt")):
            print(f"  {name} axis drawn from its [robustness]: {c.robustness.text(plant_only=True)}")
    else:
        print("  the axes kept nominal (no [robustness] of their own)")
    for r in rep.rows:
        print(
            f"  {r.name}: stable {r.stable_fraction:.1%}, targets met {r.targets_met_fraction:.1%}, "
            f"multiloop alpha min {r.alpha_min:.3f}, median {r.alpha_median:.3f}"
        )
    return 0


def refuse_other_families(args) -> None:
    """A tip-tilt config runs the two-axis DOB-LQR: ``--controller`` of another family, or ``--knob``, is refused."""
    if getattr(args, "controller", "dob-lqr") != "dob-lqr" or getattr(args, "knob", None) is not None:
        what = f"--controller {args.controller}" if args.controller != "dob-lqr" else "--knob"
        raise ConfigError(
            f"{what}: a tip-tilt config runs the two-axis DOB-LQR (one step for both axes; and, for comparison, "
            "two one-axis DOB-LQRs); the other families are one-axis: drop the option, or use a one-axis config"
        )


def run(command: str, args, cfg) -> int:
    """``lqrdob COMMAND`` on the tip-tilt config ``cfg``."""
    from ..selection.runs import designed
    from ..synthesis.tiptilt import summary

    refuse_other_families(args)
    # What [observer] method names: the two-axis DOB-LQR or the two-axis spectrum one (and, for `design`,
    # the paper's beside it).
    x = designed(cfg, paper=command == "design")
    if command == "design":
        text = design_text(summary(x.design)) + (
            "" if x.spectrum is None else "\n" + spectrum_text(x.spectrum.summary())
        )
        print(json.dumps(x.document(), indent=2) if args.json else text)
        return 0
    return {"analyze": _analyze, "simulate": _simulate, "robust": _robust}[command](args, cfg, x.runs)
