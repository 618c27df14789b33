"""``lqrdob design``: the design report, short for people and complete as JSON for scripts."""

from __future__ import annotations

import json

import numpy as np

from ._common import add_config_arguments, load_config

__all__ = ["design_summary", "add_arguments", "run"]


def add_arguments(p) -> None:
    add_config_arguments(p)
    p.add_argument("--no-cross-check", action="store_true", help="skip the Riccati cross-checks")


def _row(M) -> list[float]:
    return [float(v) for v in np.asarray(M, dtype=float).ravel()]


def design_summary(d) -> dict:
    """Everything the report shows, as plain JSON-able values."""
    c = d.config
    lc, dc, sc = d.lqr_certificate, d.dob_certificate, d.sampled

    def checks(group):
        return [{"name": k.name, "margin": k.margin, "holds": k.holds} for k in group.checks]

    return {
        "name": c.name,
        "Ts": c.loop.Ts,
        "u_max": None if not np.isfinite(c.loop.u_max) else c.loop.u_max,
        "lqr_method": c.lqr.method,
        "observer_method": c.observer.method,
        "K1": _row(d.K1),
        "K2": float(d.K2[0, 0]),
        "K": _row(d.K),
        "L": _row(d.L),
        "observer_bandwidth": float((d.L @ d.axis.B1)[0, 0]),
        "certified": bool(d.certified),
        "sampled_spectral_radius": sc.rho,
        "sampled_spectral_radius_by_F": {f"{F:+g}": v for F, v in sc.spectral_radius.items()},
        "lqr_certificate": {
            "holds": lc.holds,
            "checks": checks(lc),
            "cost_bound": lc.cost_bound,
            "cost_nominal": lc.cost_nominal,
            "gamma": lc.gamma,
            "gamma_met": lc.gamma_met,
            "bound_scale": lc.scale,
        },
        "dob_certificate": {
            "holds": dc.holds,
            "checks": checks(dc),
            "mu": dc.mu,
            "l2linf_bound": dc.l2linf_bound,
            "gamma": dc.gamma,
            "gamma_met": dc.gamma_met,
            "P1": np.asarray(d.dob.P1).tolist(),
            "P2": float(d.dob.P2[0, 0]),
            "P3": np.asarray(d.dob.P3).tolist(),
        },
        "cross_checks": d.cross_checks,
        # [lqr] targets: the weighting the design chose for them (design/targets.py), else None
        "weighting": d.weighting.summary() if getattr(d, "weighting", None) is not None else None,
    }


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def format_report(s: dict) -> str:
    """The human report: gains, certificates with their margins, the sampled loop, the cross-checks."""
    lc, dc = s["lqr_certificate"], s["dob_certificate"]
    lines = [
        f"{s['name']}: LQR {s['lqr_method']}, observer {s['observer_method']}, Ts = {s['Ts']:g} s "
        f"({1 / s['Ts']:g} Hz)" + (f", |u| <= {s['u_max']:g}" if s["u_max"] else ""),
        f"  K1 = {_fmt(s['K1'])}   K2 = {s['K2']:.6g}",
        f"  K  = {_fmt(s['K'])}",
        f"  L  = {_fmt(s['L'])}   (observer bandwidth L B1 = {s['observer_bandwidth']:.4g} rad/s)",
        "certificates (numpy eigenvalues; margin > 0 holds):",
    ]
    for title, group in (("LQR", lc), ("observer", dc)):
        worst = min(group["checks"], key=lambda c: c["margin"])
        lines.append(
            f"  {title:9s} {'holds' if group['holds'] else 'FAILS'}: {len(group['checks'])} checks, "
            f"smallest relative margin {worst['margin']:.3g} ({worst['name']})"
        )
    met = "met" if lc["gamma_met"] else "not met"
    lines.append(
        f"  LQR cost bound {lc['cost_bound']:.4g} vs gamma {lc['gamma']:g}: {met} "
        f"(ratio {lc['cost_bound'] / lc['gamma']:.3g}; nominal cost {lc['cost_nominal']:.4g}); not part of 'certified'"
    )
    met = "met" if dc["gamma_met"] else "not met"
    lines.append(f"  observer L2-Linf bound gamma*sqrt(mu) = {dc['l2linf_bound']:.4g} vs gamma {dc['gamma']:g}: {met}")
    rho = ", ".join(f"F={k}: {v:.9f}" for k, v in s["sampled_spectral_radius_by_F"].items())
    lines.append(f"  sampled loop at Ts: spectral radius {s['sampled_spectral_radius']:.9f} ({rho})")
    if s.get("weighting"):
        lines.append(f"weighting for [lqr] targets: {s['weighting']['text']}")
    lines.append(f"certified: {'yes' if s['certified'] else 'NO'}")
    cc = s["cross_checks"]
    if cc:
        lines.append("cross-checks (no uncertainty, identity initial error):")
        for key, solver in (("continuous", "solve_continuous_are"), ("sampled", "solve_discrete_are")):
            lines.append(
                f"  {key} LMI vs {solver}: relative gain error {cc[key]['relative_error']:.2g} "
                f"(K_riccati = {_fmt(cc[key]['K_riccati'])})"
            )
        r = cc["continuous_riccati_at_Ts"]
        verdict = "UNSTABLE" if r["spectral_radius"] >= 1 else "stable"
        lines.append(
            f"  continuous Riccati gain run at Ts: spectral radius {r['spectral_radius']:.4g} ({verdict}; "
            f"its fastest pole {r['fastest_pole_rad_s']:.4g} rad/s)"
        )
    return "\n".join(lines)


def run(args) -> int:
    from ..design import design

    d = design(load_config(args), cross_check=not args.no_cross_check)
    s = design_summary(d)
    print(json.dumps(s, indent=2) if args.json else format_report(s))
    return 0
