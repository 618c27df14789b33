"""Property: any second-order axis either gets a design whose loop is stable at Ts, checked here by a
second method, or a documented error; never a silent bad gain."""

import casadi as ca
import numpy as np
import scipy.linalg as sla
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lqrdob_casadi.model.config import parse
from lqrdob_casadi.design import design
from lqrdob_casadi.errors import (
    CertificateError,
    ConfigError,
    DesignInfeasibleError,
    ModelError,
    SampledLoopUnstableError,
)
from lqrdob_casadi.symbolic import controller_step

DOCUMENTED = (CertificateError, ConfigError, DesignInfeasibleError, ModelError, SampledLoopUnstableError)


def sampled_radius_via_casadi(d, F):
    """Spectral radius from the CasADi step's Jacobian and scipy's ZOH: independent of certify.py."""
    nx, ns = d.axis.nx, d.controller.ns
    f = controller_step(d.controller)
    x, s = ca.SX.sym("x", nx), ca.SX.sym("s", ns)
    out = f(x=x, r=0, s=s)
    J = np.array(ca.Function("J", [x, s], [ca.jacobian(ca.vertcat(out["u"], out["s_next"]), ca.vertcat(x, s))])(np.zeros(nx), np.zeros(ns)))
    A = d.axis.A1 + F * d.axis.D2 @ d.axis.E1
    E = sla.expm(np.block([[A, d.axis.B1], [np.zeros((1, nx + 1))]]) * d.config.loop.Ts)
    Phi, Gam = E[:nx, :nx], E[:nx, nx:]
    M = np.vstack([np.hstack([Phi, np.zeros((nx, ns))]) + Gam @ J[:1], J[1:]])
    return np.max(np.abs(np.linalg.eigvals(M)))


axes = st.fixed_dictionaries(
    {
        "K": st.floats(1.0, 2000.0),
        "a": st.floats(-40.0, 60.0),
        "b": st.floats(-3000.0, 3000.0),
        "zeta": st.floats(0.3, 1.2),
        "wn": st.floats(0.5, 30.0),
        "q1": st.floats(0.1, 1e3),
        "q2": st.floats(1e-2, 1e4),
        "R": st.floats(1e-3, 10.0),
        "unc": st.floats(0.0, 0.05),
        "Ts": st.sampled_from([2e-4, 1e-3]),
    }
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(axes)
def test_random_axes_get_a_certified_design_or_a_documented_error(p):
    u = [p["unc"], p["unc"]]
    cfg = {
        "axis": {"model": "transfer_function", "K": p["K"], "a": p["a"], "b": p["b"], "D2": u, "E1": u, "Dw": u},
        "reference": {"Ar": [[0.0, 1.0], [-p["wn"] ** 2, -2 * p["zeta"] * p["wn"]]], "Br": [0.0, p["wn"] ** 2]},
        "loop": {"Ts": p["Ts"]},
        "lqr": {"Q": [[p["q1"], 0.0], [0.0, p["q2"]]], "R": p["R"]},
        "observer": {},
    }
    try:
        d = design(parse(cfg))
    except DOCUMENTED:
        return
    assert d.certified
    for F in (-1.0, 0.0, 1.0):
        assert sampled_radius_via_casadi(d, F) < 1
