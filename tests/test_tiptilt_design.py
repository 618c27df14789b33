"""The two-axis model and design, checked against second methods: the one-axis designs of a decoupled
mirror, the Riccati gain of the two-input plant, the step's Jacobian, and exact matching."""

from __future__ import annotations

import tomllib

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from oracles import closed_loop_matrix

from lqrdob_casadi.errors import ConfigError, DesignInfeasibleError, ModelError
from lqrdob_casadi.loop.closed import closed_loop
from lqrdob_casadi.model.tiptilt_config import load_preset_any, parse_any, tip_tilt_preset_text
from lqrdob_casadi.synthesis.lqr import riccati_gain
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

PRESET = tip_tilt_preset_text("tip-tilt")
_TILT_END = "b = 1151.2\nD2 = [0.01, 0.01]\nE1 = [0.01, 0.01]\nDw = [0.01, 0.01]\n\n[reference]"


def _config(coupling="[[1.0, 0.05], [0.05, 1.0]]", uncertainty=0.05, extra=""):
    text = PRESET.replace("coupling = [[1.0, 0.05], [0.05, 1.0]]", f"coupling = {coupling}")
    text = text.replace("coupling_uncertainty = 0.05", f"coupling_uncertainty = {uncertainty}")
    return parse_any(tomllib.loads(text + extra))


@pytest.fixture(scope="module")
def coupled():
    return design_tip_tilt(load_preset_any("tip-tilt"))


@pytest.fixture(scope="module")
def decoupled():
    cfg = _config("[[1.0, 0.0], [0.0, 1.0]]", 0.0)
    return cfg, design_tip_tilt(cfg)


def test_decoupled_mirror_gets_its_two_one_axis_designs(decoupled):
    # Second method: the one-axis pipeline on each axis alone (its own targets choose its R).
    cfg, d = decoupled
    one = [design(c) for c in cfg.axes]
    K = sla.block_diag(*(o.K for o in one))
    L = sla.block_diag(*(o.L for o in one))
    K1 = sla.block_diag(*(o.K1 for o in one))
    assert np.allclose(d.K, K, rtol=1e-9, atol=1e-9 * np.abs(K).max())
    assert np.allclose(d.L, L, rtol=1e-12, atol=0)
    assert np.allclose(d.K1, K1, rtol=1e-12, atol=1e-12)


def test_matching_is_exact_and_undoes_the_coupling(coupled):
    p, ref = coupled.plant, coupled.config.ref
    # to the digits the gains are given (lqrdob_casadi._digits), relative to |A| = 1151
    assert np.allclose(p.A1 + p.B1 @ coupled.K1, ref.Ar, atol=1e-12 * np.abs(p.A1).max())
    assert np.allclose(p.B1 @ coupled.K2, ref.Br, atol=1e-12)
    assert np.allclose(coupled.L @ p.B1, np.diag([628.3185307179587] * 2), rtol=1e-12)


def test_lqr_gain_is_the_two_input_riccati_gain(coupled):
    # The design certifies the nominal Riccati gain (its source); compare with scipy's DARE written here.
    p = coupled.plant
    cfg = coupled.config
    Q = sla.block_diag(cfg.tip.lqr.Q, cfg.tilt.lqr.Q)
    R = sla.block_diag(*(cfg.axes[i].lqr.R * coupled.R_scale[i] for i in range(2)))
    K, _ = riccati_gain(p.A1, p.B1, Q, R, Ts=cfg.loop.Ts)
    assert np.allclose(coupled.K, K, rtol=1e-8, atol=1e-8 * np.abs(K).max())


def test_the_robust_lmi_certifies_the_riccati_gain_and_refuses_a_bad_one(coupled):
    # The LMI with a given gain (the design's path): it finds a cost bound for the design's K at all
    # 16 corners, and none for a gain that destabilises a corner (the loop with K halved and negated).
    from lqrdob_casadi.errors import DesignInfeasibleError
    from lqrdob_casadi.synthesis.lqr import lqr_lmi

    cfg, p = coupled.config, coupled.plant
    Q = sla.block_diag(cfg.tip.lqr.Q, cfg.tilt.lqr.Q)
    R = sla.block_diag(*(cfg.axes[i].lqr.R * coupled.R_scale[i] for i in range(2)))
    ok = lqr_lmi(p, Q, R, Ts=cfg.loop.Ts, K=coupled.K)
    assert np.all(np.linalg.eigvalsh(ok.X) > 0)
    with pytest.raises(DesignInfeasibleError):
        lqr_lmi(p, Q, R, Ts=cfg.loop.Ts, K=-0.5 * coupled.K)


def test_certificates_hold_at_every_corner(coupled):
    assert coupled.certified
    assert len(coupled.plant.vertices()) == 16
    assert len(coupled.lyapunov.checks) == 1 + 17  # P > 0, the nominal plant and 16 corners
    assert coupled.sampled.rho < 1


def test_the_certified_loop_is_the_steps_jacobian(coupled):
    # Second method for the certificate's loop: the CasADi step composed with the ZOH plant.
    from lqrdob_casadi.model.sampling import zoh

    ctrl, p = coupled.controller, coupled.plant
    Phi, Gam = zoh(p.A1, p.B1, ctrl.Ts)
    step = ctrl.step_function(saturated=False)
    z = ca.SX.sym("z", p.nx + ctrl.ns)
    u, s_next, _, _ = step(z[: p.nx], ca.DM.zeros(2), z[p.nx :])
    nxt = ca.vertcat(ca.mtimes(ca.DM(Phi), z[: p.nx]) + ca.mtimes(ca.DM(Gam), u), s_next)
    J = np.array(ca.Function("j", [z], [ca.jacobian(nxt, z)])(np.zeros(z.numel())))
    assert np.allclose(closed_loop(p, ctrl, p.nominal), J, atol=1e-12)  # the certified loop
    assert np.allclose(closed_loop_matrix(p, ctrl, p.nominal), J, atol=1e-12)  # and the tests' oracle


def test_delay_reaches_the_two_axis_step_and_its_certificate():
    cfg = _config(extra="")
    text = PRESET.replace("u_max = 5.0 ", "delay = 1\nu_max = 5.0 ")
    d = design_tip_tilt(parse_any(tomllib.loads(text)))
    assert d.controller.delay == 1 and d.controller.ns == 4 + 3 * 2
    _, _, Cc, Dc = d.controller.state_space()
    assert np.array_equal(Cc[:, -2:], np.eye(2)) and not Dc.any()
    assert d.certified and cfg.loop.delay == 0


@pytest.mark.parametrize("targets", [True, False])
def test_an_observer_too_fast_for_the_sample_rate_is_refused(targets):
    text = PRESET.replace('method = "bandwidth"', 'method = "bandwidth"\nbandwidth = 20000.0')
    if not targets:
        text = text.replace("targets = { peak_sensitivity_db = 6.0, delay_margin_samples = 1.0 }\n", "")
    with pytest.raises(ConfigError, match=r"\[observer\] bandwidth = 20000"):
        design_tip_tilt(parse_any(tomllib.loads(text)))


def test_the_loop_certificates_fail_for_an_unstable_loop(coupled):
    # L twenty times the design's: the sampled observer pole 1 - L Gamma leaves the unit circle.
    from lqrdob_casadi.synthesis.certify import certify_sampled
    from lqrdob_casadi.synthesis.tiptilt import lyapunov_certificate

    bad = coupled.controller.with_gains(L=20 * coupled.L)
    assert not certify_sampled(coupled.plant, bad).holds
    with pytest.raises(DesignInfeasibleError, match="common Lyapunov"):
        lyapunov_certificate(coupled.plant, bad)
    assert lyapunov_certificate(coupled.plant, coupled.controller).holds


@pytest.mark.parametrize(
    "change, error, words",
    [
        (("coupling = [[1.0, 0.05], [0.05, 1.0]]", "coupling = [[1.0, 1.0], [1.0, 1.0]]"), ModelError, "invertible"),
        (("coupling = [[1.0, 0.05], [0.05, 1.0]]", "coupling = [1.0, 0.05]"), ModelError, "coupling"),
        (("coupling_uncertainty = 0.05", "coupling_uncertainty = -1"), ModelError, "coupling_uncertainty"),
        (("[axis.tilt]", "[axis.tolt]"), ConfigError, "tolt"),
        ((_TILT_END, _TILT_END.replace("\n\n[reference]", "\nQ = 1\n\n[reference]")), ConfigError, "tilt axis"),
        (("coupling = 0.05   ", "coupling = -0.05   "), ConfigError, "[robustness] coupling"),
    ],
)
def test_bad_tip_tilt_configs_name_the_key(change, error, words):
    assert change[0] in PRESET
    with pytest.raises(error, match=None) as exc:
        parse_any(tomllib.loads(PRESET.replace(*change)))
    assert words in str(exc.value)
