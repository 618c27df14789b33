"""The comparison of Tables 1-2: baselines as documented, measures against closed forms."""

import json
import math

import numpy as np
import pytest
import scipy.optimize

from lqrdob_casadi.analysis.baselines import MethodKind, methods
from lqrdob_casadi.analysis.compare import compare, format_table
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.synthesis.hinf import hinf_dob

from conftest import loop_matrix_via_casadi, with_loop

PRINTED = "LQR-DOB (paper-printed)"


@pytest.fixture(scope="module")
def table():
    """The paper's 40 s scenario for every method (CasADi VM: no compiler needed)."""
    return compare(load_preset("paper"), others={PRINTED: load_preset("paper-printed")}, compiled=False)


def rows(c):
    return {r.name: r for r in c.rows}


def test_hinf_observer_sits_on_its_cap_and_nulls_L_Dw():
    ax = load_preset("paper").axis
    cap = 628.0
    h = hinf_dob(ax, bandwidth=cap)
    assert h.holds
    assert float((h.L @ ax.B1)[0, 0]) == pytest.approx(cap, rel=1e-5)
    assert abs(float((h.L @ ax.Dw)[0, 0])) < 1e-6 * np.abs(h.L).max()
    # The gain |[-L Dw, 1]| / (L B1) is least at L Dw = 0: 1 / cap.
    assert h.hinf_norm == pytest.approx(1 / cap, rel=1e-5)
    assert h.hinf_norm <= h.gamma <= 1.001 * h.hinf_norm


def test_hinf_gain_halves_when_the_cap_doubles():
    # Without a cap the L2 gain has no minimum: the observer would be made infinitely fast.
    ax = load_preset("paper").axis
    g1, g2 = (hinf_dob(ax, bandwidth=w).hinf_norm for w in (300.0, 600.0))
    assert g2 == pytest.approx(g1 / 2, rel=1e-5)


def test_reference_model_row_has_the_second_order_closed_form_measures(table):
    ref = load_preset("paper").ref
    wn = math.sqrt(-ref.Ar[1, 0])
    zeta = -ref.Ar[1, 1] / (2 * wn)  # 2.828 / 4 = 0.707, wn = 2 rad/s
    y_final = ref.Br[1, 0] / wn**2  # 0.25
    wd, phi = wn * math.sqrt(1 - zeta**2), math.acos(zeta)

    def y(t):  # the step response in closed form
        return y_final * (1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / math.sqrt(1 - zeta**2))

    def crossing(f, t):  # first (or, reversed, last) root of f on the grid t, refined by brentq
        k = np.flatnonzero(np.diff(np.sign(f(t))) != 0)
        return [scipy.optimize.brentq(f, t[i], t[i + 1], xtol=1e-12) for i in k]

    grid = np.linspace(0, 10, 100_001)
    p = table.reference_position
    assert p.overshoot == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-3)
    rise = crossing(lambda t: y(t) - 0.9 * y_final, grid)[0] - crossing(lambda t: y(t) - 0.1 * y_final, grid)[0]
    assert p.rise_time == pytest.approx(rise, abs=1e-4)
    band = 0.02 * y_final
    settle = max(crossing(lambda t: y(t) - y_final - band, grid) + crossing(lambda t: y(t) - y_final + band, grid))
    assert p.settling_time == pytest.approx(settle, abs=1e-4)
    assert p.settling_time == pytest.approx(2.98, abs=0.005)  # the paper's 2.97 s (docs/paper-notes.md)


@pytest.mark.parametrize("name", ["LQR-DOB (paper)", PRINTED, "DOB L2-Linf, K = 0"])
def test_dob_error_rms_matches_the_discrete_observers_closed_form(table, name):
    # The ZOH observer sees d averaged over a sample, d(t_k - Ts/2) to second order, so
    # d_hat_k = p d_hat_k-1 + L Gamma d(t_k - Ts/2) with p = 1 - L Gamma; for d = sin t that gives
    # e_d / d = 1 - L Gamma e^{j Ts / 2} / (e^{j Ts} - p) at 1 rad/s.
    c = rows(table)[name]
    res = table.results[name]
    Ts = res.Ts
    LG = float(np.ravel(c.L) @ _gamma(Ts))
    H = 1 - LG * np.exp(0.5j * Ts) / (np.exp(1j * Ts) - (1 - LG))
    t = res.t[res.t >= 0.1]
    expected = abs(H) * np.sqrt(np.mean(np.sin(t + np.angle(H)) ** 2))
    assert c.performance.dob_error_rms == pytest.approx(expected, rel=0.01)


def _gamma(Ts):
    from lqrdob_casadi.model.sampling import zoh

    ax = load_preset("paper").axis
    return zoh(ax.A1, ax.B1, Ts)[1][:, 0]


def test_without_observer_the_estimate_error_is_the_disturbance_itself(table):
    r = rows(table)["no observer, L = 0"]
    res = table.results[r.name]
    assert np.all(res.d_hat == 0.0)
    t = res.t[res.t >= 0.1]
    assert r.performance.dob_error_rms == pytest.approx(np.sqrt(np.mean(np.sin(t) ** 2)), rel=1e-12)
    assert math.isnan(r.performance.position.settling_time)  # sin t is never rejected: it never settles


def test_continuous_lmi_design_is_reported_unstable_and_not_simulated(table, paper_weights_design):
    r = rows(table)["continuous LMI K"]
    # Its gain is the Riccati gain (up to the LMI's 1e-7), whose sampled radius the design report shows.
    # The row is designed at the config's R = 0.1 (the paper's weights): so is this report.
    report = paper_weights_design.cross_checks.continuous_riccati_at_Ts
    assert not r.stable and r.performance is None and r.name not in table.results
    assert r.spectral_radius == pytest.approx(report.spectral_radius, rel=0.01)
    assert "continuous LMI K           UNSTABLE at Ts (K at R = 0.1): spectral radius 12.06" in format_table(table)
    assert r.R == 0.1  # the config's R, as written in the preset


def test_proposed_design_beats_the_printed_gains_on_both_error_norms(table):
    ours, printed = rows(table)["LQR-DOB (paper)"].performance, rows(table)[PRINTED].performance
    assert ours.tracking_rms < printed.tracking_rms
    # The observer error scales as 1 / (L B1): 628 rad/s against the printed 60.5 rad/s.
    assert printed.dob_error_rms / ours.dob_error_rms == pytest.approx(628.3 / 60.53, rel=0.1)


def test_proposed_design_settles_no_later_than_the_reference_model(table):
    # With the paper's Q11 = 10 it settled at 3.20 s (docs/reproduction.md); the preset's Q11 = 1e5
    # moves the slow error mode to the reference model's own.
    ours = rows(table)["LQR-DOB (paper)"].performance
    assert ours.position.settling_time <= table.reference_position.settling_time


def test_comparison_serialises_to_json_with_nulls_for_the_unsimulated(table):
    data = json.loads(json.dumps(table.as_dict()))
    by_name = {r["name"]: r for r in data["rows"]}
    assert by_name["continuous LMI K"]["simulated"] is False and "tracking_rms" not in by_name["continuous LMI K"]
    assert by_name["no observer, L = 0"]["position"]["settling_time"] is None
    assert set(by_name["LQR-DOB (paper)"]["speed"]) == {"settling_time", "rise_time", "overshoot"}


@pytest.fixture(scope="module")
def delayed_table(delayed_design):
    """Every method on 4 s of the paper's scenario with [loop] delay = 1 (so the scenario's delay too)."""
    cfg = with_loop(delayed_design.config, duration=4.0)
    return cfg, compare(cfg, compiled=False, main=delayed_design)


def test_with_a_sample_of_delay_every_row_is_certified_for_the_delayed_loop(delayed_table):
    # Before the rows shared one constructor, the H-inf and L = 0 rows were certified undelayed and
    # then DIVERGED in the delayed scenario. Second method: the radius of each row's loop from the
    # CasADi step's Jacobian (the plant fed u_prev), not from certify.py.
    cfg, _ = delayed_table
    for m in methods(cfg):
        assert m.controller.delay == 1 and m.controller.u_max == cfg.loop.u_max, m.name
        M = loop_matrix_via_casadi(cfg.axis, m.controller, 0.0)
        if m.kind is MethodKind.NO_OBSERVER:  # sigma stays 0 with L = 0: its eigenvalue 1 is not part of the loop
            i = 2 * cfg.axis.nx
            M = np.delete(np.delete(M, i, axis=0), i, axis=1)
        assert np.max(np.abs(np.linalg.eigvals(M))) == pytest.approx(m.sampled.spectral_radius[0.0], abs=1e-9), m.name


def test_with_a_sample_of_delay_every_stable_row_runs_without_diverging(delayed_table):
    _, table = delayed_table
    for r in table.rows:
        if not r.stable:
            # Only the continuous-time gain may be unstable at Ts (it is at the paper's weights), and an
            # unstable row is reported, not simulated.
            assert r.kind is MethodKind.CONTINUOUS and r.performance is None, r.name
            continue
        assert r.performance.diverged_at is None, r.name
    assert "DIVERGED" not in format_table(table)


def test_the_configs_actuator_limit_reaches_every_row(paper_design):
    cfg = with_loop(paper_design.config, u_max=2.0)
    rows_ = methods(cfg)
    assert {m.kind for m in rows_} >= {MethodKind.PROPOSED, MethodKind.HINF, MethodKind.NO_LQR, MethodKind.NO_OBSERVER}
    assert all(m.controller.u_max == 2.0 and m.controller.delay == 0 for m in rows_)
