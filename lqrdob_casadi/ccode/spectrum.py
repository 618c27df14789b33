"""The spectrum DOB-LQR's generated C at parity with the paper's: a ``--params`` layout and a bumpless re-arm.

:class:`~lqrdob_casadi.controllers.spectrum.SpectrumDobLqr` folds its numbers into its step. For the C
generator this module gives it what the paper's step has (issue 32, item 3), without touching its law:

- :func:`layout` / :func:`values`: the numbers a running loop may retune, ``K1, K2, K, M, Dplus,
  u_max`` (matrices column-major, as ``symbolic.parameter_layout``); the augmented ZOH model, the
  measured channels and the reference model belong to ``Ts`` and the plant and stay compiled in;
- :func:`parametric_step`: the controller's own step (``SpectrumDobLqr._step``, the one law of the
  simulator and of both C builds) with those numbers fed as its input ``p``;
- :func:`rearm_map`: the bumpless start ``s = R x + Q u_applied`` (see :func:`rearm_map`), and
  :func:`tracking_rearm_map` the same for the step that tracks its lines.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._digits import controller_digits, exact_affine, nearest_float, rational, rational_gram, rational_solve

__all__ = [
    "layout",
    "values",
    "parametric_step",
    "rearm_map",
    "tracking_rearm_map",
    "REARM_DOC",
    "TRACKING_REARM_DOC",
    "REARM_HORIZON_S",
]

# The horizon over which the re-armed filter state keeps pushing the plant as the held d does: on
# jitter-spectrum.toml, 50 ms left the output within 1.2e-6 V of u_applied for the 50 ms after a
# re-arm at rest under 0.5 V, against 1.4e-2 V with 10 ms and 2.9e-3 V with 500 ms.
REARM_HORIZON_S = 0.05


def layout(c) -> tuple[tuple[str, int, int, str], ...]:
    """``(name, rows, cols, doc)`` of each retunable number of the spectrum step, in ``p`` order."""
    nx, nu, na = c.nx, c.nu, c.na
    return (
        ("K1", nu, nx, "model-matching gain on the reference state xr"),
        ("K2", nu, nu, "model-matching gain on r"),
        ("K", nu, nx, "LQR gain on the filtered tracking error xf[0..NX-1] - xr"),
        ("M", na, c.Cm.shape[0], "the current estimator's gain, xf = xp + M (S x - Cm xp)"),
        ("Dplus", nu, na - nx, "Gamma^+ G: the filter states' input-equivalent over one sample (the G projection)"),
        ("u_max", 1, 1, "actuator limit, |u| <= u_max (units of u); REAL_MAX for none"),
    )


def values(c) -> np.ndarray:
    """The designed numbers, flattened in :func:`layout` order (column-major)."""
    parts = []
    for name, rows, cols, _ in layout(c):
        v = np.full((1, 1), float(c.u_max)) if name == "u_max" else np.asarray(getattr(c, name), float)
        parts.append(v.reshape(rows, cols).ravel(order="F"))
    return np.concatenate(parts)


def parametric_step(c, *, name: str | None = None) -> ca.Function:
    """``(x, r, s, p) -> (u, s_next, d_hat, u_raw)``: the controller's own step, :func:`layout`'s numbers as ``p``.

    Always saturated, at ``p``'s ``u_max`` (``REAL_MAX`` in C when the design has none)."""
    x, r, s = ca.SX.sym("x", c.nx), ca.SX.sym("r", c.nu), ca.SX.sym("s", c.ns)
    p = ca.SX.sym("p", int(values(c).size))
    numbers, k = {}, 0
    for key, rows, cols, _ in layout(c):
        numbers[key] = ca.reshape(p[k : k + rows * cols], rows, cols)
        k += rows * cols
    numbers["u_max"] = numbers["u_max"][0, 0]
    u, s_next, d_hat, u_raw = c._step(x, r, s, sat=True, numbers=numbers)
    return ca.Function(
        name or "spectrum_step",
        [x, r, s, p],
        [u, s_next, d_hat, u_raw],
        ["x", "r", "s", "p"],
        ["u", "s_next", "d_hat", "u_raw"],
    )


REARM_DOC = (
    "The reference model starts at the measured state (xr = x) and the estimate at xp = (x, eta): d =",
    "-Gamma^+ (Phi - I) x - u_applied is the disturbance that holds the plant at x under u_applied (the true d",
    "at rest), and eta = H d, among the filter states with G eta = Gamma d (the model predicts the plant",
    "staying at x), the one whose push G Ad^k eta stays Gamma d best over the next 50 ms (least squares){}.",
    "The first step(x, r) after rearm then outputs u_applied exactly (to rounding) when the mirror is at rest",
    "at the position r asks for (xr = M_r r = x); otherwise u_applied plus the reference model's own pull",
    "from x towards r (with delay 0: + K1 x + K2 r + Gamma^+ (Phi - I) x).",
)


def rearm_map(c) -> dict:
    """The bumpless start of a spectrum step as linear maps: ``s = R x + Q ua`` and ``d = -g x - ua``.

    ``ua`` is the applied output (clamped to the limit in force). With ``g = Gamma^+ (Phi - I)`` (the
    plant's block of the augmented model) ``d = -g x - ua`` is the disturbance that holds the plant at
    ``x`` under ``ua`` in the least-squares sense (the true ``d`` at rest). The filter states start at
    ``eta = H d``: among those that make the model predict the plant staying at ``x`` (``G eta = Gamma d``;
    with a delay also ``Dplus Ad eta = d``, so the predicted estimate reads ``d``), the one whose
    predicted push ``G Ad^k eta`` stays ``Gamma d`` best over the next :data:`REARM_HORIZON_S` (least
    squares): a constant ``d`` is held by the slow floor filter rather than by a line's resonator,
    which would ring after the start (the minimum-norm ``eta`` did: 0.027 V within 50 ms).
    ``(x, eta)`` is then what the measurement update returns (its innovation is zero where ``Cm``
    measures only plant channels), so ``d_hat = Dplus eta = d`` at the first sample.

    Returns ``{"R": (ns, nx), "Q": (ns, nu), "g": (nu, nx), "H": (nf, nu)}``.
    """
    nx, na, nu, ns = c.nx, c.na, c.nu, c.ns
    nf = na - nx
    Phi, Gam = np.asarray(c.Phi, float), np.asarray(c.Gamma, float)
    P, B = Phi[:nx, :nx], Gam[:nx]
    # Given the digits of every other number (lqrdob_casadi._digits), so the C is the same on every machine.
    g = controller_digits(np.linalg.lstsq(B, P - np.eye(nx), rcond=None)[0])
    H = np.zeros((nf, nu))
    if nf:
        G, Ad = Phi[:nx, nx:], Phi[nx:, nx:]
        D = np.asarray(c.Dplus, float).reshape(nu, nf)
        A_eq, b_eq = G, B
        if c.delay:
            A_eq, b_eq = np.vstack([G, exact_affine(np.zeros((nu, nf)), D, Ad)]), np.vstack([B, np.eye(nu)])
        # Least sum over the horizon of ||G Ad^k eta - Gamma d||^2 (k = 1..N): the filter state whose
        # predicted push on the plant stays Gamma d longest. Its normal equations have a condition
        # number of 1e13 on jitter-spectrum.toml (the slow modes' pushes are nearly collinear), so a
        # floating-point solve was right to 3 digits and followed the BLAS kernel; the rows are formed
        # in exactly rounded sums and the KKT system solved in exact rational arithmetic
        # (lqrdob_casadi._digits): the exact solution of this problem, the same on every machine.
        n = max(1, round(REARM_HORIZON_S / c.Ts))
        rows, push = [], G
        for _ in range(n):
            push = exact_affine(np.zeros(push.shape), push, Ad)  # G Ad^k
            rows.append(push)
        A, b = np.vstack(rows), np.vstack([B] * n)
        E, m = rational(A_eq), A_eq.shape[0]
        kkt = np.block([[2 * rational_gram(A, A), E.T], [E, rational(np.zeros((m, m)))]])
        rhs = np.vstack([2 * rational_gram(A, b), rational(b_eq)])
        try:
            H = controller_digits(nearest_float(rational_solve(kkt, rhs)[:nf]))
        except np.linalg.LinAlgError:  # more constraints than the filter states can meet: least squares
            K = nearest_float(kkt)
            H = controller_digits(np.linalg.lstsq(K, nearest_float(rhs), rcond=None)[0][:nf])
    R, Q = np.zeros((ns, nx)), np.zeros((ns, nu))
    R[:nx] = np.eye(nx)  # xp's plant block: the measured state
    R[nx:na] = exact_affine(np.zeros((nf, nx)), -H, g)  # eta = H d, in exactly rounded sums as every number here
    Q[nx:na] = -H
    R[na : na + nx] = np.eye(nx)  # xr = x
    if c.delay:
        Q[na + nx :] = np.eye(nu)  # u_prev = ua
    return {"R": R, "Q": Q, "g": g, "H": H}


TRACKING_REARM_DOC = (
    "The frequency estimate restarts at the nominal lines (x_hat = 0, where the step is the spectrum",
    "DOB-LQR at its nominal lines: xp, xr as above), the lag-one products and the last phasor at 0 and",
    "each line phasor's average at the phasor of the started filter state, so the high-pass starts at 0;",
    "the schedule finds the lines again as it does from rest (within about line_tracking_time).",
)


def tracking_rearm_map(c) -> dict:
    """The bumpless start of a line-tracking step (:class:`~lqrdob_casadi.controllers.tracking.TrackingDobLqr`).

    At the schedule's nominal point (``x_hat = 0``) the step is its nominal spectrum DOB-LQR, so the
    observer and the reference model start as :func:`rearm_map` starts that one; the estimator starts
    at rest: ``z_prev``, the lag-one products ``C1, D1, C2, D2`` and ``x_hat`` at 0, and each line's
    phasor average ``m`` at the phasor ``c (eta', w eta)`` of the started filter state (at the nominal
    frequency, as the step forms it at ``x_hat = 0``), so that what the high-pass passes starts at 0
    rather than at the started deflection. Returns ``{"R", "Q", "g", "H"}`` as :func:`rearm_map`.
    """
    m = rearm_map(c.nominal)
    nx, na, nu, L = c.nx, c.na, c.nu, c.n_lines
    o = na + nx  # (xp, xr), then z_prev (2 L), C1, D1, C2, D2 (L each), x_hat, m (2 L)[, u_prev]
    R, Q = np.zeros((c.ns, nx)), np.zeros((c.ns, nu))
    R[:o], Q[:o] = m["R"][:o], m["Q"][:o]
    at = o + 6 * L + 1
    for k, (i0, f, gain) in enumerate(c.lines):
        i, w = int(i0), 2 * np.pi * float(f)
        for row, scale, state in ((at + 2 * k, float(gain), i + 1), (at + 2 * k + 1, float(gain) * w, i)):
            R[row], Q[row] = scale * m["R"][state], scale * m["Q"][state]
    if c.delay:
        R[-nu:], Q[-nu:] = m["R"][o:], m["Q"][o:]  # u_prev = ua
    return {"R": R, "Q": Q, "g": m["g"], "H": m["H"]}
