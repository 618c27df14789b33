"""``lqrdob design``: the design report, short for people and complete as JSON for scripts."""

from __future__ import annotations

import json
from functools import partial

import numpy as np

from . import tiptilt
from ._common import add_config_arguments, load_config, on_track

__all__ = ["format_report", "format_warnings", "add_arguments", "run"]


def add_arguments(p) -> None:
    add_config_arguments(p)
    p.add_argument("--no-cross-check", action="store_true", help="skip the Riccati cross-checks")


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.ravel(v)) + "]"


def format_report(s) -> str:
    """The human report of a :class:`~lqrdob_casadi.synthesis.pipeline.DesignSummary`: gains, certificates with their
    margins, the sampled loop, the cross-checks."""
    lc, dc, fb = s.lqr_certificate, s.dob_certificate, s.feedback_loop
    limit = f", |u| <= {s.u_max:g}" if np.isfinite(s.u_max) else ""
    lines = [
        f"{s.name}: LQR {s.lqr_method}, observer {s.observer_method}, Ts = {s.Ts:g} s ({1 / s.Ts:g} Hz){limit}",
        f"  K1 = {_fmt(s.K1)}   K2 = {s.K2:.6g}",
        f"  K  = {_fmt(s.K)}",
        f"  L  = {_fmt(s.L)}   (observer bandwidth L B1 = {s.observer_bandwidth:.4g} rad/s)",
        "certificates (numpy eigenvalues; margin > 0 holds):",
    ]
    for title, group in (("LQR", lc), ("observer", dc)):
        worst = min(group.checks, key=lambda c: c.margin)
        lines.append(
            f"  {title:9s} {'holds' if group.holds else 'FAILS'}: {len(group.checks)} checks, "
            f"smallest relative margin {worst.margin:.3g} ({worst.name})"
        )
    # The cost level gamma is a performance bound, not a stability certificate: say so on the same line,
    # or "not met" next to "certified: yes" reads as a contradiction.
    level = (
        "within it"
        if lc.gamma_met
        else f"{lc.cost_bound / lc.gamma:.3g} times gamma, a cost level (stability is certified apart)"
    )
    lines.append(
        f"  LQR cost bound {lc.cost_bound:.4g} vs gamma {lc.gamma:g}: {level}; nominal cost {lc.cost_nominal:.4g}"
    )
    if dc.gamma_met:  # unmet, it is one of the warnings: the certificate above is of stability alone
        lines.append(f"  observer L2-Linf bound gamma*sqrt(mu) = {dc.l2linf_bound:.4g} vs gamma {dc.gamma:g}: met")
    elif not dc.gamma_asked:  # the default level, not asked for: a fact, not a warning
        lines.append(
            f"  observer L2-Linf bound gamma*sqrt(mu) = {dc.l2linf_bound:.4g} (no [observer] gamma asked; "
            f"above the default {dc.gamma:g})"
        )
    rho = ", ".join(f"F={k}: {v:.9f}" for k, v in s.sampled_spectral_radius_by_F.items())
    lines.append(f"  sampled loop at Ts: spectral radius {s.sampled_spectral_radius:.9f} ({rho})")
    lines.append(
        f"  feedback loop alone (reference model's states removed): spectral radius {fb.spectral_radius:.9f}, "
        f"slowest time constant {fb.slowest_time_constant_s:.4g} s "
        f"(reference model's own radius {fb.reference_model_spectral_radius:.9f})"
    )
    if s.weighting:
        lines.append(f"weighting for [lqr] targets: {s.weighting.text}")
    lines.append(f"certified: {'yes' if s.certified else 'NO'}")
    lines += format_warnings(s.warnings)
    cc = s.cross_checks
    if cc is not None:
        lines.append(f"cross-checks (no uncertainty, identity initial error, the design's R = {cc.R:.4g}):")
        for key, check, solver in (
            ("continuous", cc.continuous, "solve_continuous_are"),
            ("sampled", cc.sampled, "solve_discrete_are"),
        ):
            if check.failed:
                lines.append(f"  {key} LMI vs {solver}: not compared, the nominal LMI failed ({check.failed})")
                continue
            lines.append(
                f"  {key} LMI vs {solver}: relative gain error {check.relative_error:.2g} "
                f"(K_riccati = {_fmt(check.K_riccati)})"
            )
        r = cc.continuous_riccati_at_Ts
        verdict = "UNSTABLE" if r.spectral_radius >= 1 else "stable"
        lines.append(
            f"  continuous Riccati gain (R = {cc.R:.4g}) run at Ts: spectral radius {r.spectral_radius:.4g} "
            f"({verdict}; its fastest pole {r.fastest_pole_rad_s:.4g} rad/s)"
        )
    return "\n".join(lines)


def format_warnings(warnings) -> list[str]:
    """The ``warnings:`` block of a report (empty without warnings); ``codegen`` prints it too."""
    if not warnings:
        return []
    return [f"warnings ({len(warnings)}: certified, but the loop may not do its job):"] + [f"  - {w}" for w in warnings]


def run(args) -> int:
    return on_track(args, load_config(args), _run_axis, partial(tiptilt.run, "design"))


def _run_axis(args, cfg) -> int:
    from ..selection.runs import designed
    from ._common import Progress

    with Progress("design", quiet=args.json) as progress:
        progress.phase("solving the LMIs" + ("" if args.no_cross_check else " and the Riccati cross-checks"))
        # The paper's design, and with [observer] method = "spectrum" the spectrum DOB-LQR that runs.
        x = designed(cfg, cross_check=not args.no_cross_check, phase=progress.phase)
    if args.json:
        print(json.dumps(x.document(), indent=2))
    else:
        print(format_report(x.design.summary()) + ("" if x.spectrum is None else "\n" + format_spectrum(x.spectrum)))
    return 0


def format_spectrum(spectrum) -> str:
    """The spectrum DOB-LQR's lines of the report: what runs with ``[observer] method = "spectrum"``."""
    c, t, g = spectrum.controller, spectrum.tuned, spectrum.summary()
    return "\n".join(
        [
            "spectrum DOB-LQR (what runs with [observer] method = 'spectrum'; the paper's observer is the reference):",
            f"  K = {_fmt(c.K)} on the observer's filtered state; rho = {c.rho:.4g}, noise scale {c.scale:.4g} "
            f"({spectrum.evaluations} controllers searched, {spectrum.model.sensor} speed sensor)",
            f"  predicted residual {g.predicted_residual_rms * 1e6:.4g} urad rms, "
            f"u {g.predicted_u_rms:.4g} V rms; "
            f"peak |S| {g.peak_sensitivity_db:.2f} dB, delay margin {g.delay_margin_samples:.2f} samples "
            f"({'targets met' if t.feasible else 'targets MISSED: ' + '; '.join(t.violations)})",
            f"  Lyapunov certificate of the sampled loop: {'holds' if spectrum.certificate.holds else 'FAILS'}",
            *_tracking_lines(g),
        ]
    )


def _tracking_lines(g) -> list[str]:
    """With ``[observer] line_tracking``: the schedule's range, its certificate and its worst margins."""
    if not hasattr(g, "schedule_bound"):
        return []
    return [
        f"  line tracking over +-{100 * g.line_drift:g} % ({len(g.grid)} grid points, estimate averaged over "
        f"{g.tracking_time:g} s): "
        + (
            f"a common Lyapunov matrix, sup ||A(x)||_P <= {g.schedule_bound:.6f}, any rate; "
            if g.schedule_bound < 1
            else f"slow-variation certificate, the schedule slews at most {g.max_rate_pct_per_s:.3g} %/s; "
        )
        + f"worst peak |S| {g.worst_peak_sensitivity_db:.2f} dB, "
        f"worst delay margin {g.worst_delay_margin_samples:.2f} samples"
    ]
