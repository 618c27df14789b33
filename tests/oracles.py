"""Independent transcriptions that the package's code is tested against; not a test module.

:func:`closed_loop_matrix` writes the DOB-LQR loop out by hand from the law of
:mod:`lqrdob_casadi.controllers.doblqr` (its module docstring): a second method for
:func:`lqrdob_casadi.loop.closed.closed_loop`, which builds every loop from the step's Jacobian.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lqrdob_casadi.model.sampling import zoh


def closed_loop_matrix(axis: Any, ctrl: Any, F: Any = 0.0) -> np.ndarray:
    """The sampled loop ``z+ = M z``, ``z = (x, e_r, sigma, r_prev[, u_prev])``, no saturation, ``r = d = w = 0``.

    The plant is the ZOH of ``axis.A(F), axis.B(F)`` (``A1 + D2 F E1`` and ``B1`` for one axis; a
    :class:`~lqrdob_casadi.model.tiptilt.TipTilt` at a vertex of its uncertainty for two). The
    controller, a full-state :class:`~lqrdob_casadi.controllers.doblqr.DobLqr` with ``nu`` inputs,
    uses the nominal model, as it will. With ``delay = 1`` the plant is driven by ``u_prev``, the
    control computed a sample earlier.
    """
    assert ctrl.ny == ctrl.nx, "the hand transcription is of the full-state DOB-LQR"
    nx, nu, nz = ctrl.nx, ctrl.nu, ctrl.nx + ctrl.ns
    Phi, Gam = zoh(axis.A(F), axis.B(F), ctrl.Ts)
    K1, K, L, M_r = ctrl.K1, ctrl.K, ctrl.L, ctrl.M_r
    Phin = np.eye(nx) + ctrl.Phi_minus_I

    def pick(i, n=1):  # the rows of z that hold entries i .. i+n-1
        return np.eye(nz)[i : i + n]

    X, Er, S, Rp = pick(0, nx), pick(nx, nx), pick(2 * nx, nu), pick(2 * nx + nu, nu)
    Xr = Er + M_r @ Rp
    D = L @ X + S
    Er_next = Er + ctrl.Phi_r_minus_I @ Er + ctrl.Phi_r_M_r @ Rp  # r = 0
    if ctrl.delay:
        Up = pick(2 * nx + 2 * nu, nu)
        U_in = Up  # the control applied over this sample
        X_pred = Phin @ X + ctrl.Gamma @ (Up + D)
        U = (K1 - K) @ Er_next + K @ X_pred - D  # xr_next = e_r' + M_r r, r = 0
    else:
        U = (K1 - K) @ Xr + K @ X - D
        U_in = U
    S_next = S - L @ ctrl.Phi_minus_I @ X - L @ ctrl.Gamma @ (U_in + D)
    rows = [Phi @ X + Gam @ U_in, Er_next, S_next, np.zeros((nu, nz))]
    if ctrl.delay:
        rows.append(U)
    return np.vstack(rows)
