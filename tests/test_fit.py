"""Fits of frequency responses generated here from known axes: recovery, model choice, 95 % coverage,
the bootstrap against the Jacobian intervals, and the uncertainty D2 F E1 the config gets."""

import tomllib

import numpy as np
import pytest

from lqrdob_casadi._json import to_jsonable
from lqrdob_casadi.errors import DataError
from lqrdob_casadi.model.axis import from_transfer_function
from lqrdob_casadi.model.config import preset_text
from lqrdob_casadi.model.fit.core import fit, uncertainty
from lqrdob_casadi.model.fit.measured import MeasuredResponse

PAPER = {k: tomllib.loads(preset_text("paper"))["axis"][k] for k in ("K", "a", "b")}
WN = np.sqrt(PAPER["b"])
AXES = {
    "paper": (PAPER["K"], PAPER["a"], PAPER["b"], None),
    "unstable": (PAPER["K"], PAPER["a"], -100.0, None),  # real poles at +3.4 and -29.2 rad/s
    "zeta_0.01": (PAPER["K"], 2 * 0.01 * WN, PAPER["b"], None),  # resonance 0.68 rad/s wide at 5.4 Hz
    "lag": (PAPER["K"], PAPER["a"], PAPER["b"], 2e-3),  # driver lag at 80 Hz
}
RANGES = {"wide": (0.3, 300.0), "narrow": (2.0, 30.0)}


def truth(K, a, b, T, f):
    """G(j 2 pi f) of eq. (3)/(4), written out here independently of the package's model code."""
    s = 2j * np.pi * f
    G = K / (s**2 + a * s + b)
    return G if T is None else G / (T * s + 1)


def measured(axis, f, sigma, seed):
    """A response with multiplicative noise: log-magnitude and phase (rad) each N(0, sigma^2)."""
    rng = np.random.default_rng(seed)
    e = sigma * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    return MeasuredResponse(f, truth(*axis, f) * np.exp(e), "generated")


@pytest.mark.parametrize("sigma", [0.0, 0.003, 0.03])
@pytest.mark.parametrize("band", list(RANGES))
@pytest.mark.parametrize("name", list(AXES))
def test_recovers_the_axis_within_a_tolerance_that_scales_with_the_noise(name, band, sigma):
    axis = AXES[name]
    f = np.logspace(*np.log10(RANGES[band]), 100)
    r = fit(measured(axis, f, sigma, seed=7))
    want = "tf2" if axis[3] is None else "tf3"
    assert r.best.model == want, r.summary()
    true = np.array([v for v in axis if v is not None])
    # Over 5 seeds the worst relative error per unit noise was 2.2 (a of zeta = 0.01): 4 sigma is safe.
    tol = 4 * sigma + 1e-7
    np.testing.assert_allclose(r.best.theta, true, rtol=tol)
    for name_, v in zip(("K", "a", "b", "T"), true):
        lo, hi = r.best.ci95[name_]
        assert lo <= hi
        if sigma > 0:  # the interval is as wide as the noise makes it, and the truth is near it
            assert hi - lo > 0 and abs(v - r.best.params[name_]) <= 3 * (hi - lo)


def test_auto_picks_by_bic_and_reports_both():
    f = np.logspace(np.log10(0.3), np.log10(300), 100)
    r = fit(measured(AXES["lag"], f, 0.01, seed=1))
    s = to_jsonable(r.summary())
    # One mode with and without the lag, and two and three modes (frequency data: every structure).
    assert set(s["candidates"]) == {"tf2", "tf3", "modes2", "modes2-lag", "modes3", "modes3-lag"}
    assert s["criterion"] == "BIC"
    assert s["candidates"]["tf3"]["bic"] < s["candidates"]["tf2"]["bic"]
    # A lag of 0.1 ms (1.6 kHz) is invisible below 300 Hz at this noise: tf2 is kept.
    r2 = fit(measured((*AXES["paper"][:3], 1e-4), np.logspace(-0.5, 1.5, 100), 0.03, seed=2))
    assert r2.best.model == "tf2"


def test_forcing_tf3_on_data_without_a_lag_is_refused():
    f = np.logspace(-0.5, 2.5, 100)
    with pytest.raises(DataError, match="lag T is not identifiable"):
        fit(measured(AXES["paper"], f, 0.0, seed=0), model="tf3")


def test_95_percent_intervals_cover_the_truth_in_90_to_99_percent_of_noise_draws():
    # 200 draws of a cheap case: 30 points, tf2, 5 % noise. The binomial spread of the coverage of a
    # true 95 % interval over 200 draws is 1.5 %: 90 % and 99 % are three of it away.
    f = np.logspace(0, 2, 30)
    axis = AXES["paper"]
    hits = np.zeros(3)
    for seed in range(200):
        r = fit(measured(axis, f, 0.05, seed=1000 + seed), model="tf2")
        hits += [lo <= v <= hi for v, (lo, hi) in zip(axis[:3], r.best.ci95.values())]
    coverage = hits / 200
    assert np.all((0.90 <= coverage) & (coverage <= 0.99)), coverage


def test_bootstrap_intervals_agree_with_the_jacobian_ones():
    f = np.logspace(-0.5, 2.5, 60)
    d = measured(AXES["unstable"], f, 0.02, seed=3)
    r = fit(d, model="tf2", bootstrap=200, seed=5)
    assert r.best.ci_method == "bootstrap"
    for k in ("K", "a", "b"):
        w_boot = np.diff(r.best.ci95[k])[0]
        w_jac = np.diff(r.best.ci95_jacobian[k])[0]
        assert 0.7 < w_boot / w_jac < 1.4, (k, w_boot, w_jac)
    again = fit(d, model="tf2", bootstrap=200, seed=5)
    assert again.best.ci95 == r.best.ci95  # seeded


@pytest.mark.parametrize("name", ["paper", "lag"])
def test_uncertainty_sweeps_the_intervals_of_a_and_b(name):
    f = np.logspace(-0.5, 2.5, 80)
    r = fit(measured(AXES[name], f, 0.02, seed=4))
    p, ci = r.best.params, r.best.ci95
    D2, E1 = uncertainty(r.best)
    ax = from_transfer_function(p["K"], p["a"], p["b"], T=p["T"], D2=D2, E1=E1)
    rho = r.best.cov[1, 2] / np.sqrt(r.best.cov[1, 1] * r.best.cov[2, 2])
    ends = {}
    for F in (-1.0, 1.0):
        # A1 + D2 F E1 is the axis of eq. (4) with b and a moved: read them off row 2 of A(F).
        ends[F] = (-ax.A(F)[1, 0], -ax.A(F)[1, 1])
        assert np.allclose(np.delete(ax.A(F), 1, axis=0), np.delete(ax.A1, 1, axis=0))  # other rows untouched
    b_span = sorted(e[0] for e in ends.values())
    a_span = sorted(e[1] for e in ends.values())
    np.testing.assert_allclose(b_span, ci["b"], rtol=1e-12)
    np.testing.assert_allclose(a_span, ci["a"], rtol=1e-12)
    # The segment runs the way the estimates err together: b and a at their upper ends at the same F
    # when they are positively correlated.
    same_end = np.sign(ends[1.0][0] - p["b"]) == np.sign(ends[1.0][1] - p["a"])
    assert same_end == (rho > 0)
