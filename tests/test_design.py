import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
from oracles import closed_loop_matrix

from lqrdob_casadi.errors import (
    DesignInfeasibleError,
    MatchingError,
    SampledLoopUnstableError,
    SolverMissingError,
)
from lqrdob_casadi.model import axis as ax
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.synthesis.pipeline import (
    DobDesign,
    LqrSource,
    ObserverMethod,
    certify_dob,
    certify_lqr,
    certify_sampled,
    cross_checks,
    design,
    lqr_lmi,
    match_reference,
    riccati_gain,
)

from conftest import PAPER_K, PAPER_L, PAPER_P1, PAPER_P2, PAPER_P3, PAPER_Q, TS, loop_matrix_via_casadi, paper_weights


def test_model_matching_reproduces_the_papers_K1_K2(paper_axis, paper_ref):
    K1, K2 = match_reference(paper_axis, paper_ref)
    # eq. (41) prints K1 = [5.542, 0.111], K2 = 0.0048; exactly (Ar - A1)[1]/207 and 1/207.
    np.testing.assert_allclose(K1, [[1147.2 / 207, 22.952 / 207]], rtol=1e-12)
    np.testing.assert_allclose(K1, [[5.542, 0.111]], atol=5e-4)
    assert K2[0, 0] == pytest.approx(1 / 207, rel=1e-12)


def test_unmatchable_reference_model_is_an_error(paper_axis):
    ref = ax.ReferenceModel([[-1.0, 1.0], [-4.0, -2.828]], [[0.0], [1.0]])  # position row differs
    with pytest.raises(MatchingError, match=r"Ar - A1 has a part outside the range of B1 in row\(s\) \[0\]"):
        match_reference(paper_axis, ref)


def test_reference_input_outside_range_of_B1_is_an_error(paper_axis):
    ref = ax.ReferenceModel([[0.0, 1.0], [-4.0, -2.828]], [[1.0], [1.0]])
    with pytest.raises(MatchingError, match="Br has a part outside the range of B1"):
        match_reference(paper_axis, ref)


def _rel(K, Kref):
    return np.abs(K - Kref).max() / np.abs(Kref).max()


AXES = [(207.0, 25.78, 1151.2), (50.0, -3.0, 400.0), (1000.0, 2.0, -100.0), (5.0, 0.5, 1.0)]


@pytest.mark.parametrize("K, a, b", AXES)
def test_continuous_lmi_gain_equals_care(K, a, b):
    axis = ax.from_transfer_function(K, a, b)
    Q, R = np.diag([10.0, 1.0]), np.array([[0.1]])
    P = sla.solve_continuous_are(axis.A1, axis.B1, Q, R)
    K_are = -np.linalg.solve(R, axis.B1.T @ P)
    assert _rel(lqr_lmi(axis, Q, R, exact=False).K, K_are) < 1e-3  # the solver's own answer
    exact = lqr_lmi(axis, Q, R)  # the optimum it approximates, computed exactly
    assert exact.source is LqrSource.RICCATI and _rel(exact.K, K_are) < 1e-9


@pytest.mark.parametrize("K, a, b", AXES)
def test_sampled_lmi_gain_equals_dare_on_the_zoh_plant(K, a, b):
    axis = ax.from_transfer_function(K, a, b)
    Q, R, Ts = np.diag([10.0, 1.0]), np.array([[0.1]]), 1e-3
    # Second method: the ZOH plant and the exactly sampled cost built here from one block
    # exponential each (Van Loan), solved by scipy's DARE with its cross term.
    n = 2
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2:] = axis.A1, axis.B1
    E = sla.expm(M * Ts)
    Ad, Bd = E[:2, :2], E[:2, 2:]
    H = np.zeros((6, 6))
    H[:3, :3], H[:3, 3:], H[3:, 3:] = -M.T, sla.block_diag(Q, R), M
    EH = sla.expm(H * Ts)
    W = EH[3:, 3:].T @ EH[:3, 3:]
    W = (W + W.T) / 2
    P = sla.solve_discrete_are(Ad, Bd, W[:n, :n], W[n:, n:], s=W[:n, n:])
    K_dare = -np.linalg.solve(W[n:, n:] + Bd.T @ P @ Bd, Bd.T @ P @ Ad + W[:n, n:].T)
    assert _rel(lqr_lmi(axis, Q, R, Ts=Ts, exact=False).K, K_dare) < 1e-3  # the solver's own answer
    exact = lqr_lmi(axis, Q, R, Ts=Ts)  # the optimum it approximates, computed exactly
    assert exact.source is LqrSource.RICCATI and _rel(exact.K, K_dare) < 1e-9


def test_paper_gains_pass_the_dob_certificate_with_the_papers_own_P(paper_axis, paper_ref):
    # eq. (44): the paper's P1, P2, P3 with its K (42) and L (43) satisfy Phi(F = +-1) < 0 and (37).
    dob = DobDesign(PAPER_L, PAPER_P1, PAPER_P2, PAPER_P3, mu=1.0, gamma=10.0, method=ObserverMethod.GIVEN)
    cert = certify_dob(paper_axis, paper_ref, PAPER_K, dob)
    assert cert.holds, cert.checks
    # eq. (45): the printed eigenvalues of P1 and P3
    np.testing.assert_allclose(np.linalg.eigvalsh(PAPER_P1), [0.0264, 30.2572], atol=2e-4)
    np.testing.assert_allclose(np.linalg.eigvalsh(PAPER_P3), [3.666, 17.4429], atol=2e-3)


def test_a_wrong_P_fails_the_dob_certificate(paper_axis, paper_ref):
    # The check can fail: flip the sign of P2 (not positive definite, and Phi loses its negativity).
    dob = DobDesign(PAPER_L, PAPER_P1, -PAPER_P2, PAPER_P3, mu=1.0, gamma=10.0, method=ObserverMethod.GIVEN)
    assert not certify_dob(paper_axis, paper_ref, PAPER_K, dob).holds


def test_paper_printed_preset_certifies_the_printed_gains(printed_design):
    d = printed_design
    np.testing.assert_array_equal(d.K, PAPER_K)
    np.testing.assert_array_equal(d.L, PAPER_L)
    # Observer pole L B1 = 0.2924 * 207 = 60.5 rad/s (docs/paper-notes.md)
    assert (d.L @ d.axis.B1)[0, 0] == pytest.approx(60.5268)


def test_paper_preset_matches_the_papers_feedforward_and_its_loop_is_stable_at_5kHz(paper_design):
    d = paper_design
    assert d.sampled.rho < 1
    np.testing.assert_allclose(d.K1, [[5.54203, 0.110879]], atol=1e-5)
    assert d.K2[0, 0] == pytest.approx(0.0048309, abs=1e-7)


def test_sampled_loop_radius_equals_an_independent_construction(paper_design):
    # Second method: one sample of the loop written out here in the plain (x, xr, sigma) form with
    # scipy's ZOH, applied to unit vectors to build its matrix column by column.
    d = paper_design
    c = d.controller
    E = sla.expm(np.block([[d.axis.A1, d.axis.B1], [np.zeros((1, 3))]]) * TS)
    Phi, Gam = E[:2, :2], E[:2, 2]
    Er = sla.expm(np.block([[d.ref.Ar, d.ref.Br], [np.zeros((1, 3))]]) * TS)
    Phir = Er[:2, :2]

    def sample(z):
        x, xr, sigma = z[:2], z[2:4], z[4]
        d_hat = sigma + (c.L @ x)[0]
        u = (c.K1 @ xr + c.K @ (x - xr))[0] - d_hat
        sigma_next = sigma + (c.L @ x)[0] - (c.L @ (Phi @ x + Gam * (u + d_hat)))[0]
        return np.r_[Phi @ x + Gam * u, Phir @ xr, sigma_next]

    M = np.column_stack([sample(e) for e in np.eye(5)])
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert rho == pytest.approx(certify_sampled(d.axis, c).spectral_radius[0.0], abs=1e-12)
    assert rho < 1


@pytest.mark.parametrize("F", [-1.0, 0.0, 1.0])
def test_closed_loop_matrix_equals_the_casadi_step_jacobian(paper_design, F):
    d = paper_design
    np.testing.assert_allclose(
        loop_matrix_via_casadi(d.axis, d.controller, F), closed_loop_matrix(d.axis, d.controller, F), atol=1e-12
    )


def test_continuous_riccati_gain_is_unstable_at_5kHz():
    cc = cross_checks(load_preset("paper-printed"))  # the paper's own Q and R
    # docs/paper-notes.md: a closed-loop pole near -65,000 rad/s maps to z ~ -12 at Ts = 200 us.
    assert cc.continuous_riccati_at_Ts.fastest_pole_rad_s == pytest.approx(-65000, rel=0.02)
    assert cc.continuous_riccati_at_Ts.spectral_radius == pytest.approx(12, rel=0.05)
    assert cc.continuous.relative_error < 1e-3
    assert cc.sampled.relative_error < 1e-3


def test_continuous_design_is_refused_at_5kHz():
    cfg = load_preset("paper")
    cfg = dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, method="continuous"))
    with pytest.raises(SampledLoopUnstableError, match=r"unstable: spectral radius 12\..*method = 'sampled'"):
        design(cfg)
    d = design(cfg, strict=False)
    assert not d.certified and d.sampled.rho > 1


def test_cost_bound_is_about_362_and_the_papers_gamma_is_not_met():
    cfg = paper_weights()  # the paper's Q with R = 0.1
    paper_q = dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, Q=PAPER_Q))
    c = design(paper_q).lqr_certificate
    # docs/paper-notes.md: x0'Px0 with the Riccati P ~ [[361.8, .], [., 0.153]] is about 362 for the identity.
    assert c.cost_bound == pytest.approx(362, rel=0.01)
    assert c.cost_nominal <= c.cost_bound * (1 + 1e-6)
    assert not c.gamma_met and c.gamma == 10


def test_observer_bound_does_not_depend_on_the_gamma_of_eq37():
    # (33) is homogeneous in (P~, betas, mu): gamma only rescales P~, so gamma*sqrt(mu) is invariant.
    cfg = load_preset("paper")
    bounds = []
    for g in (1.0, 10.0, 100.0):
        c = dataclasses.replace(cfg, observer=dataclasses.replace(cfg.observer, gamma=g))
        bounds.append(design(c).dob_certificate.l2linf_bound)
    assert bounds[0] == pytest.approx(bounds[1], rel=1e-3)
    assert bounds[2] == pytest.approx(bounds[1], rel=1e-3)


def test_an_unstable_observer_is_infeasible_and_says_what_to_check():
    cfg = load_preset("paper-printed")
    bad = dataclasses.replace(cfg.observer, L=-PAPER_L)  # L B1 = -60.5: the observer error grows
    with pytest.raises(DesignInfeasibleError, match=r"observer LMIs \(33\) and \(37\) has no solution.*sign of L B1"):
        design(dataclasses.replace(cfg, observer=bad))


def test_a_given_destabilising_K_is_rejected_by_the_lqr_analysis_lmi():
    cfg = load_preset("paper-printed")
    bad = dataclasses.replace(cfg.lqr, K=np.array([[10.0, 0.0]]))  # spring removed: 1151 - 2070 < 0
    with pytest.raises(DesignInfeasibleError, match="does not robustly stabilise"):
        design(dataclasses.replace(cfg, lqr=bad))


def test_missing_solver_is_named():
    cfg = dataclasses.replace(load_preset("paper"), solver="NO_SUCH_SOLVER")
    with pytest.raises(SolverMissingError, match=r"'NO_SUCH_SOLVER' is not installed.*clarabel"):
        design(cfg)


def test_sampled_design_is_robust_at_both_vertices(paper_design):
    # X certifies decrease for F = -1 and F = +1 with a common Lyapunov matrix (checked in numpy here).
    d = paper_design
    from lqrdob_casadi.model.sampling import zoh

    Xi = np.linalg.inv(d.lqr.X)
    for F in (-1.0, 1.0):
        Phi, Gam = zoh(d.axis.A(F), d.axis.B1, TS)
        Acl = Phi + Gam @ d.K
        assert np.linalg.eigvalsh(Acl.T @ Xi @ Acl - Xi).max() < 0


def test_an_observer_faster_than_the_loop_rate_supports_is_refused():
    # L Gamma = wo * Gamma2 / B12 ~ wo Ts: at 1e5 rad/s and Ts = 200 us the discrete pole would be 1 - 20.
    cfg = load_preset("paper")
    fast = dataclasses.replace(cfg, observer=dataclasses.replace(cfg.observer, bandwidth=1e5))
    from lqrdob_casadi.errors import ConfigError

    with pytest.raises(ConfigError, match=r"bandwidth = 100000 rad/s is too fast for Ts = 0.0002 s"):
        design(fast)


def test_an_uncertain_axis_keeps_the_nominal_gain_where_the_robust_lmi_certifies_it():
    # Second method: scipy's DARE on the nominal ZOH plant (riccati_gain's equations, no LMI).
    a = ax.from_transfer_function(207.0, 25.78, 1151.2, D2=[0, 2.0], E1=[2.0, 2.0])
    Q, R, Ts = np.diag([1e5, 1e4]), np.array([[0.1]]), 2e-4
    d = lqr_lmi(a, Q, R, Ts=Ts)
    K_nom = riccati_gain(a.A1, a.B1, Q, R, Ts=Ts)[0]
    assert d.source is LqrSource.NOMINAL_CERTIFIED
    assert _rel(d.K, K_nom) < 1e-11
    assert certify_lqr(a, Q, R, d, gamma=np.inf).holds


def test_where_the_nominal_gain_is_not_robust_the_lmi_synthesises_one_and_it_is_certified():
    # A large uncertainty on a lightly weighted axis: the nominal Riccati gain fails the robust LMI.
    a = ax.from_transfer_function(207.0, 25.78, 1151.2, D2=[0, 30.0], E1=[30.0, 30.0])
    Q, R, Ts = np.diag([10.0, 1e-2]), np.array([[0.1]]), 2e-4
    d = lqr_lmi(a, Q, R, Ts=Ts)
    assert d.source is LqrSource.LMI
    assert _rel(d.K, riccati_gain(a.A1, a.B1, Q, R, Ts=Ts)[0]) > 1e-2  # not the nominal gain
    assert certify_lqr(a, Q, R, d, gamma=np.inf).holds
    with pytest.raises(DesignInfeasibleError):  # and the nominal one is not certifiable: the reason for it
        lqr_lmi(a, Q, R, Ts=Ts, K=riccati_gain(a.A1, a.B1, Q, R, Ts=Ts)[0])
