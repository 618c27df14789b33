"""The two-axis paths of ``lqrdob design``, ``analyze``, ``simulate`` and ``robust``: a tip-tilt config.

Each command calls :func:`run` when its config is a
:class:`~lqrdob_casadi.model.tiptilt_config.TipTiltConfig`; the human output is short, ``--json``
the whole result.
"""

from __future__ import annotations

import json

import numpy as np

from .._json import to_jsonable

__all__ = ["run"]


def _fmt(M) -> str:
    M = np.atleast_2d(M)
    return "[" + "; ".join(", ".join(f"{v:.6g}" for v in row) for row in M) + "]"


def _design(cfg):
    from ..design.tiptilt import design_tip_tilt

    return design_tip_tilt(cfg)


def design_text(s) -> str:
    """The human report of a :class:`~lqrdob_casadi.design.tiptilt.TipTiltSummary`."""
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


def run(command: str, args, cfg) -> int:
    """``lqrdob COMMAND`` on the tip-tilt config ``cfg``."""
    from ..design.tiptilt import summary

    d = _design(cfg)
    if command == "design":
        s = summary(d)
        print(json.dumps(to_jsonable(s), indent=2) if args.json else design_text(s))
        return 0
    raise NotImplementedError(command)
