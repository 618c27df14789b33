"""Fits of time records generated here: chirps through the ZOH-sampled axis (scipy's cont2discrete,
not the package's sampling), stable, lightly damped, lagged and unstable, open and closed loop."""

import numpy as np
import pytest
from scipy import signal

from lqrdob_casadi.errors import DataError
from lqrdob_casadi.model.fit.core import fit
from lqrdob_casadi.model.fit.measured import TimeRecord
from lqrdob_casadi.model.fit.models import state_space
from lqrdob_casadi.model.fit.time import svf_start, zoh_modal
from lqrdob_casadi.model.sampling import zoh

TS = 2e-4  # s, the 5 kHz loop's ADC
K, A, B = 207.0, 25.78, 1151.2  # the paper's axis, eq. (38)
AXES = {
    "paper": ((K, A, B, None), 20_000),
    "lag": ((K, A, B, 1e-3), 20_000),
    "zeta_0.01": ((K, 2 * 0.01 * np.sqrt(B), B, None), 20_000),
    # Open loop, unstable pole +3.4 rad/s: a 0.6 s record (two of its time constants) before it runs away.
    "unstable": ((K, A, -100.0, None), 3_000),
}


def chirp_record(K, a, b, T, n, sigma, seed, f1=100.0):
    """A logarithmic chirp 0.5 Hz .. f1 through the exact ZOH of eq. (3)/(4), from rest, with white
    output noise of sigma times the rms of y."""
    t = np.arange(n) * TS
    u = signal.chirp(t, 0.5, t[-1], f1, method="logarithmic")
    den = [1.0, a, b] if T is None else np.polymul([1.0, a, b], [T, 1.0])
    num, dd, _ = signal.cont2discrete(([K], den), TS, method="zoh")
    y = signal.lfilter(num.ravel(), dd, u)
    y = y + sigma * np.sqrt(np.mean(y**2)) * np.random.default_rng(seed).standard_normal(n)
    return TimeRecord(t, u, y, TS, "generated")


@pytest.mark.parametrize("sigma", [0.0, 0.01])
@pytest.mark.parametrize("name", list(AXES))
def test_chirp_record_recovers_the_axis(name, sigma):
    axis, n = AXES[name]
    r = fit(chirp_record(*axis, n, sigma, seed=11))
    assert r.best.model == ("tf2" if axis[3] is None else "tf3"), r.summary()
    true = np.array([v for v in axis if v is not None])
    # Over 3 seeds the worst relative error per unit of relative noise was 0.6 (T of the lag): 2 sigma.
    np.testing.assert_allclose(r.best.theta, true, rtol=2 * sigma + 1e-7)
    assert r.best.fit_rms["relative"] == pytest.approx(sigma, rel=0.05, abs=1e-9)
    if sigma:
        for k, v in zip(("K", "a", "b", "T"), true):
            lo, hi = r.best.ci95[k]
            assert lo - 2 * (hi - lo) <= v <= hi + 2 * (hi - lo)


def test_closed_loop_record_of_an_unstable_axis():
    # u is the plant input the controller actually applied (u = 5 (r - y) - 0.1 dy/dt), y the noisy
    # position it read: a 1 s record, about three time constants of the unstable pole.
    Kp, a, b = K, A, -100.0
    Ad, Bd, *_ = signal.cont2discrete(
        (np.array([[0, 1], [-b, -a]]), np.array([[0], [Kp]]), np.eye(2), np.zeros((2, 1))), TS, method="zoh"
    )
    n = 5000
    t = np.arange(n) * TS
    r = 0.1 * signal.chirp(t, 0.2, t[-1], 30, method="logarithmic")
    rng = np.random.default_rng(0)
    x, u, y = np.zeros(2), np.zeros(n), np.zeros(n)
    for k in range(n):
        y[k] = x[0] + 1e-4 * rng.standard_normal()
        u[k] = 5.0 * (r[k] - y[k]) - 0.1 * ((y[k] - y[k - 1]) / TS if k else 0.0)
        x = Ad @ x + Bd[:, 0] * u[k]
    res = fit(TimeRecord(t, u, y, TS, "closed-loop"), model="tf2")
    np.testing.assert_allclose(res.best.theta, [Kp, a, b], rtol=2e-3)
    lo, hi = res.best.ci95["b"]
    assert lo < b < hi


def test_a_record_without_excitation_is_refused():
    t = np.arange(100) * TS
    with pytest.raises(DataError, match="u is constant over the record"):
        fit(TimeRecord(t, np.ones(100), np.linspace(0, 1, 100), TS, "flat"))


def test_a_record_the_model_cannot_follow_is_refused():
    # White noise for y: no axis explains it, and the fit says so instead of writing nonsense.
    rng = np.random.default_rng(1)
    t = np.arange(4000) * TS
    with pytest.raises(DataError, match="explains almost none of y"):
        fit(TimeRecord(t, rng.standard_normal(4000), rng.standard_normal(4000), TS, "noise"), model="tf2")


@pytest.mark.parametrize(
    "model, theta",
    [("tf2", (K, A, B)), ("tf2", (K, A, -100.0)), ("tf3", (K, A, B, 1e-3)), ("tf2", (K, 2 * np.sqrt(B), B))],
)
def test_modal_zoh_matches_the_packages_zoh(model, theta):
    # The last one is critically damped (a double pole): the modal form must hand over to expm.
    Am, Bm, _ = state_space(model, np.array(theta))
    for got, want in zip(zoh_modal(Am, Bm, TS), zoh(Am, Bm, TS)):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-13)


def test_svf_start_is_close_enough_where_discrete_arx_is_not():
    # The continuous-time equation error lands within a few percent on a 1 % noise record.
    d = chirp_record(K, A, B, None, 20_000, 0.01, seed=2)
    np.testing.assert_allclose(svf_start("tf2", d), [K, A, B], rtol=0.05)


def test_95_percent_intervals_of_output_error_cover_the_truth_in_90_to_99_percent_of_noise_draws():
    # 200 draws of a cheap record: 2 s at 1 kHz, a 0.5-50 Hz chirp, 5 % white output noise.
    Ts, n = 1e-3, 2000
    t = np.arange(n) * Ts
    u = signal.chirp(t, 0.5, t[-1], 50.0, method="logarithmic")
    num, den, _ = signal.cont2discrete(([K], [1.0, A, B]), Ts, method="zoh")
    y0 = signal.lfilter(num.ravel(), den, u)
    hits = np.zeros(3)
    for seed in range(200):
        y = y0 + 0.05 * np.std(y0) * np.random.default_rng(seed).standard_normal(n)
        r = fit(TimeRecord(t, u, y, Ts, "draw"), model="tf2")
        hits += [lo <= v <= hi for v, (lo, hi) in zip((K, A, B), r.best.ci95.values())]
    coverage = hits / 200
    assert np.all((0.90 <= coverage) & (coverage <= 0.99)), coverage
