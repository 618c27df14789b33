"""The comparison of Tables 1-2: baselines as documented, measures against closed forms."""

import json
import math

import numpy as np
import pytest
from conftest import paper_weights
import scipy.optimize

from lqrdob_casadi.analysis.baselines import hinf_dob
from lqrdob_casadi.analysis.compare import compare, format_table
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.design import design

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
    assert p.settling_time == pytest.approx(2.98, abs=0.005)  # the paper's 2.97 s (ERRATA.md)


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


def test_continuous_lmi_design_is_reported_unstable_and_not_simulated(table):
    r = rows(table)["continuous LMI K"]
    # Its gain is the Riccati gain (up to the LMI's 1e-7), whose sampled radius the design report shows.
    # The row is designed at the config's R = 0.1 (the paper's weights): so is this report.
    report = design(paper_weights(), cross_check=True).cross_checks["continuous_riccati_at_Ts"]
    assert not r.stable and r.performance is None and r.name not in table.results
    assert r.spectral_radius == pytest.approx(report["spectral_radius"], rel=0.01)
    assert "continuous LMI K           UNSTABLE at Ts: spectral radius 12.06" in format_table(table)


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
