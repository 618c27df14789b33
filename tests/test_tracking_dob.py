"""The tracking DOB-LQR (``[observer] line_tracking``): its step, its frequency estimate, its certificates.

Second methods: the step frozen at a grid point against the fixed spectrum DOB-LQR built directly on
the lines moved there (its own augmented model and Kalman gain); the frequency estimate against the
configured offset and ramp of the scenario; the schedule's certificate against the spectral radii of
the frozen loops, and failing on a schedule made unstable on purpose.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

import lqrdob_casadi as lq
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.loop.frequency import sampled_loop
from lqrdob_casadi.model.augmented import augmented_model, filter_gain
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.model.scenario.motion import LineMotion
from lqrdob_casadi.model.scenario.signals import Constant, Signal
from lqrdob_casadi.spectral.design import spectrum_dob_lqr
from lqrdob_casadi.spectral.drift import drifted
from lqrdob_casadi.spectral.schedule import _interval_bound, certify_schedule
from lqrdob_casadi.spectral.tracking import design_tracking_dob
from lqrdob_casadi.tuning.protocol import jitter_scenario

SETTLING = 0.5


@pytest.fixture(scope="module")
def cfg():
    return lq.load_preset("paper-jitter")


@pytest.fixture(scope="module")
def tracked(cfg):
    return design_tracking_dob(cfg, jitter_scenario(cfg), drift=0.05, settling=SETTLING)


def _state_at(c, x: float) -> np.ndarray:
    """A step state whose lag-one products say the lines sit at offset ``x``: ``C/D = tan(w (1 + x) Ts)``."""
    s = np.zeros(c.ns)
    o, L = c.na + c.nx, c.n_lines
    for first in (2, 4):  # both averages (C1, D1) and (C2, D2) there, so their combination is too
        s[o + first * L : o + (first + 1) * L] = np.tan(2 * np.pi * c.lines[:, 1] * (1 + x) * c.Ts)
        s[o + (first + 1) * L : o + (first + 2) * L] = 1.0
    s[o + 6 * L] = x  # the schedule already there
    return s


@pytest.mark.parametrize("i", [0, 3, 10])
def test_step_frozen_at_a_grid_point_is_the_fixed_design_on_those_lines(cfg, tracked, i):
    c = tracked.controller
    x = float(c.grid[i])
    model = augmented_model(cfg.axis, drifted(jitter_scenario(cfg), x), cfg.loop.Ts, settling=SETTLING)
    nom = c.nominal
    fixed = spectrum_dob_lqr(cfg, model, nom.rho, nom.scale, M=filter_gain(model, nom.scale))
    rng = np.random.default_rng(4)
    s = _state_at(c, x)
    s[: c.na + c.nx] = rng.normal(size=c.na + c.nx) * 1e-3
    xm, r = rng.normal(size=2) * 1e-5, np.array([0.0])
    u, s_next, d_hat, _ = c.step_function()(xm, r, s)
    uf, sf, df, _ = fixed.step_function()(xm, r, s[: c.na + c.nx])
    assert float(u) == pytest.approx(float(uf), rel=1e-9, abs=1e-15)
    assert float(d_hat) == pytest.approx(float(df), rel=1e-9, abs=1e-15)
    np.testing.assert_allclose(np.array(s_next)[: c.na + c.nx, 0], np.array(sf)[:, 0], rtol=1e-9, atol=1e-15)
    assert c.raw_estimate(s)[0] == pytest.approx(x, abs=1e-12)
    # The schedule does not move while the estimate agrees with it.
    assert float(np.array(s_next)[c.na + c.nx + 6 * c.n_lines, 0]) == pytest.approx(x, abs=1e-12)


def test_estimate_without_power_is_the_nominal_schedule(tracked):
    c = tracked.controller
    assert c.raw_estimate(np.zeros(c.ns))[0] == 0.0
    s = _state_at(c, 0.2)  # far outside the range: clipped to its edge
    assert c.raw_estimate(s)[0] == pytest.approx(0.05)


def test_a_line_below_its_power_floor_does_not_count(tracked):
    c = tracked.controller
    o, L = c.na + c.nx, c.n_lines
    for factor, expected in ((0.99, 0.0), (1.01, 0.03)):  # every line's power just below its floor, then above
        s = _state_at(c, 0.03)  # the angles of +3 %, each D = 1: scaled to the floor, the angles kept
        s[o + 2 * L : o + 6 * L] *= factor * np.tile(c.power_floor, 4)
        assert c.raw_estimate(s)[0] == pytest.approx(expected, abs=1e-9)
        # The step, too (its slew limit lifted by the common Lyapunov matrix: the schedule takes the estimate).
        assert math.isinf(c.max_rate)
        _, s_next, *_ = c.step_function()(np.zeros(c.nx), np.zeros(1), s)
        assert float(np.array(s_next)[o + 6 * L, 0]) == pytest.approx(expected, abs=1e-9)


DRIVE = 0.2  # V: a drive's constant offset, as in tests/test_c_fault_paths.py


@dataclasses.dataclass(frozen=True)
class _Offset(Signal):
    """``base(t) + value``: the scenario's disturbance with a drive's constant offset on top."""

    base: Signal
    value: float
    kind: ClassVar[str] = "offset"

    def __call__(self, t):
        return self.base(t) + self.value


def test_a_constant_drive_offset_leaves_the_schedule_at_rest_without_lines(cfg, tracked):
    """Only the offset and no sensor noise (the C fault paths' case): the resonators hold a static
    deflection, which does not turn, and once the high-pass has removed it (0.2 s averages) no line is
    above its floor, so the estimate is 0, the nominal schedule, and stays there. (With the sensor noise
    the resonators' noise-driven power is above the floor: the estimate then follows the noise.)"""
    sc = dataclasses.replace(jitter_scenario(cfg), d=Constant(DRIVE), duration=3.0, noise_std=(0.0, 0.0))
    c = tracked.controller
    res = simulate(cfg.axis, c, sc, compiled=False)
    late = res.t >= 1.0
    # Exactly the nominal schedule, the estimate and the scheduled offset both: no line counts.
    assert np.max(np.abs(c.raw_estimate(res.s)[late])) == 0.0
    assert np.max(np.abs(c.offset_estimate(res.s)[late])) == 0.0


def test_under_a_constant_drive_offset_the_estimate_finds_lines_moved_by_2_percent(cfg, tracked):
    """The scenario (its lines, its floor, its sensor noise) with every line at +2 % and DRIVE on top:
    the estimate converges to +0.02 within 3 s of the start (the offset's deflection decays out of
    the high-pass first; without the offset, 1.5 s), as unbiased and as scattered as without it."""
    sc = jitter_scenario(cfg)
    sc = dataclasses.replace(sc, d=_Offset(drifted(sc, 0.02).d, DRIVE), duration=5.0)
    t, x_hat, _ = _estimate_record(cfg, tracked.controller, sc)
    late = t >= 3.0
    assert abs(np.mean(x_hat[late]) - 0.02) < 1e-3
    assert np.sqrt(np.mean((x_hat[late] - 0.02) ** 2)) < 2e-3


def _estimate_record(cfg, c, scenario):
    res = simulate(cfg.axis, c, scenario, compiled=False)
    # The schedule follows the estimate within its slew limit, never faster.
    assert np.max(np.abs(np.diff(c.offset_estimate(res.s)))) <= c.max_rate * (1 + 1e-9)
    return res.t, c.raw_estimate(res.s), res.z


@pytest.mark.parametrize("offset", [0.03, -0.045])
def test_frequency_estimate_converges_to_a_constant_offset(cfg, tracked, offset):
    sc = dataclasses.replace(drifted(jitter_scenario(cfg), offset), duration=3.0)
    t, x_hat, _ = _estimate_record(cfg, tracked.controller, sc)
    late = t >= 1.5
    # Unbiased to 0.1 % (0.05 Hz at 52 Hz); its scatter (0.2 s, doubly smoothed) within 0.2 %, a
    # sixth of the line models' half-power width (1 / (pi 0.5 s) = 0.64 Hz, 1.2 % at 52 Hz).
    assert abs(np.mean(x_hat[late]) - offset) < 1e-3
    assert np.sqrt(np.mean((x_hat[late] - offset) ** 2)) < 2e-3


def test_frequency_estimate_follows_a_ramp_with_the_averaging_lag(cfg, tracked):
    sc = jitter_scenario(cfg, duration=6.0)
    sc = dataclasses.replace(sc, d=dataclasses.replace(sc.d, motion=LineMotion("ramp", offset=-0.04, rate=0.01)))
    t, x_hat, _ = _estimate_record(cfg, tracked.controller, sc)
    late = t >= 2.0
    law = -0.04 + 0.01 * t[late]  # double smoothing: no lag (one average would lag by 0.2 s x 1 %/s)
    assert abs(np.mean(x_hat[late] - law)) < 1e-3
    assert np.sqrt(np.mean((x_hat[late] - law) ** 2)) < 2e-3


def test_certificate_holds_over_the_range_and_the_targets_at_every_grid_point(cfg, tracked):
    cert = tracked.certificate
    assert cert.holds
    for F, bound in cert.bound.items():
        assert bound < 1
        # ||A||_P bounds the spectral radius of every frozen loop: the bound cannot be below it.
        radius = max(
            np.max(np.abs(np.linalg.eigvals(sampled_loop(cfg.axis, tracked.controller.frozen(x), F=F).A_cl)))
            for x in tracked.controller.grid
        )
        assert radius <= bound
    assert tracked.meets_targets and len(tracked.grid_points) == tracked.controller.grid.size
    # Each grid point judged on its own lines: the frozen loop's prediction there.
    assert all(t.prediction.residual_rms < 0.6e-6 for t in tracked.grid_points)


def test_certificate_fails_on_a_schedule_made_unstable_on_purpose(cfg, tracked):
    c = tracked.controller
    M = c.M_table.copy()
    M[7] = -M[7]  # the Kalman gain with the wrong sign at one point: that frozen loop is unstable
    bad = dataclasses.replace(c, M_table=M)
    radius = np.max(np.abs(np.linalg.eigvals(sampled_loop(cfg.axis, bad.frozen(float(c.grid[7]))).A_cl)))
    assert radius > 1
    cert = certify_schedule(cfg.axis, bad)
    assert not cert.holds
    assert all(not ch.holds for ch in cert.checks)


@pytest.mark.parametrize("degree", [2, 3])
def test_interval_bound_covers_every_point_between_the_nodes(degree):
    """The bound on ``sup ||A(t)||_P`` is never below ``||A(t)||_P`` on a fine grid of ``t`` (brute force)."""
    rng = np.random.default_rng(degree)
    coef = [rng.normal(size=(4, 4)) * s for s in (0.3, 0.8, 0.6, 0.4)[: degree + 1]]

    def At(t):
        return sum(c * t**k for k, c in enumerate(coef))

    R = np.linalg.cholesky(np.eye(4) + 0.3 * np.ones((4, 4))).T
    Ri = np.linalg.inv(R)
    bound = _interval_bound(At, R, Ri, degree)
    brute = max(np.linalg.norm(R @ At(t) @ Ri, 2) for t in np.linspace(0, 1, 2001))
    assert brute <= bound < brute * 1.5
    # A family that is not the assumed polynomial gets no bound at all.
    assert _interval_bound(lambda t: At(t) + np.eye(4) * t ** (degree + 1), R, Ri, degree) == np.inf


def test_step_is_one_casadi_function_without_transcendental_calls(tracked):
    f = tracked.controller.step_function()
    assert isinstance(f, ca.Function) and f.n_in() == 3 and f.n_out() == 4
    src = ca.CodeGenerator("trk", {"with_header": False})
    src.add(f)
    text = src.dump()
    for name in ("atan", "sin(", "cos(", "exp(", "log(", "sqrt("):
        assert name not in text
    # Beyond products and sums: fabs, fmin and fmax (CasADi's helpers call libm; the core generator writes
    # them as selections) and guarded divisions (bounded from rest by ccode/bound.py's intervals).
    names = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}
    ops = {names[f.instruction_id(k)] for k in range(f.n_instructions())}
    plain = {"OP_INPUT", "OP_OUTPUT", "OP_CONST", "OP_ADD", "OP_SUB", "OP_MUL", "OP_TWICE", "OP_SQ"}
    plain |= {"OP_LT", "OP_NOT", "OP_IF_ELSE_ZERO"}
    assert ops - plain == {"OP_DIV", "OP_FABS", "OP_FMAX", "OP_FMIN"}


def test_config_keys_reach_the_design(tmp_path):
    text = preset_text("paper-jitter").replace(
        'method = "bandwidth"          # L = wo B1^+, default wo = 2 pi / (50 Ts) = 628 rad/s',
        'method = "spectrum"\nline_tracking = true\nline_drift = 0.03',
    )
    cfg = parse(tomllib.loads(text), name="trk")
    assert cfg.observer.line_tracking and cfg.observer.line_drift == 0.03
    from lqrdob_casadi.selection.runs import designed

    x = designed(cfg)
    assert x.controller.grid[-1] == pytest.approx(0.03)
    assert x.certified
    assert math.isclose(x.spectrum.summary().line_drift, 0.03)


@pytest.mark.parametrize(
    ("observer", "words"),
    [
        ('method = "bandwidth"\nline_tracking = true', "line_tracking is for method = 'spectrum'"),
        ('method = "spectrum"\nline_drift = 0.05', "set line_tracking = true"),
        ('method = "spectrum"\nline_tracking = true\nline_drift = 0.7', "line_drift must be a fraction in (0, 0.5)"),
        ('method = "spectrum"\nline_tracking = "yes"', "line_tracking"),
    ],
)
def test_bad_tracking_keys_are_refused(observer, words):
    text = preset_text("paper-jitter").replace(
        'method = "bandwidth"          # L = wo B1^+, default wo = 2 pi / (50 Ts) = 628 rad/s', observer
    )
    with pytest.raises(ConfigError) as e:
        parse(tomllib.loads(text), name="bad")
    assert words in str(e.value)


def test_drift_study_predicts_it_frozen_at_each_drift(cfg, tracked):
    """At each drift (all on the table's grid) the row is the fixed design built on the lines moved there."""
    from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
    from lqrdob_casadi.spectral.drift import DEFAULT_DRIFTS, drift_study

    c, sc = tracked.controller, jitter_scenario(cfg)
    study = drift_study(cfg.axis, {"tracking": c, "fixed": c.nominal}, sc)
    for d, got in zip(DEFAULT_DRIFTS, study.residuals["tracking"]):
        moved = drifted(sc, d)
        model = augmented_model(cfg.axis, moved, cfg.loop.Ts, settling=SETTLING)
        fixed = spectrum_dob_lqr(cfg, model, c.nominal.rho, c.nominal.scale)
        assert got == pytest.approx(predict_jitter(shared_input_loop(cfg.axis, fixed), moved).residual_rms, rel=1e-6)
    # The fixed design at the nominal lines loses at the edges; the tracking one does not.
    assert study.degradation("fixed") > 1.5 > 1.05 > study.degradation("tracking")


@pytest.mark.slow  # the whole --drift comparison
def test_jitter_drift_gains_the_tracking_row(cfg):
    from types import SimpleNamespace

    from lqrdob_casadi.cli.jitter import _drift, _drift_table
    from lqrdob_casadi.loop.targets import Targets

    sc = jitter_scenario(cfg)
    cmp = SimpleNamespace(runs=(), limit=None, scenario=sc, targets=Targets(), settle=2.0)
    out = _drift(cfg, cmp)
    (name,) = out["residual_rms"]
    assert name == "DOB-LQR (spectrum, tracking)"
    g = out["tracking"]
    assert g.certificate_holds and g.meets_targets and g.line_drift == pytest.approx(0.05)
    # Its width is the narrowest with a common Lyapunov matrix: any rate, no slew limit.
    assert g.schedule_bound < 1 and math.isinf(g.max_rate_pct_per_s)
    res = out["residual_rms"][name]
    assert max(res) < 1.05 * res[out["drifts"].index(0.0)]  # on the lines at every drift
    assert "certified over +-5 % for any rate" in _drift_table(out)


def test_slow_variation_rate_is_the_lemma_on_a_scalar_family():
    """``A(x) = a(x)``, ``P = 1 / (1 - a^2)``: the rate is ``1 / (SAFETY max|P'| max a^2)``, by hand."""
    from lqrdob_casadi.spectral.schedule import SAFETY, _slow_variation_rate

    xs = np.linspace(-0.05, 0.05, 41)
    a = 0.99 + 0.1 * xs  # 0.985 .. 0.995
    rate, positive = _slow_variation_rate([np.array([[v]]) for v in a], xs)
    P = 1 / (1 - a**2)
    slope = np.max(np.abs(np.diff(P) / np.diff(xs)))
    assert positive
    assert rate == pytest.approx(1 / (SAFETY * slope * np.max(a) ** 2), rel=1e-9)
    # And the slope is the derivative's: 2 a a' / (1 - a^2)^2 at the steep end, within the grid's step.
    assert slope == pytest.approx(np.max(2 * a * 0.1 / (1 - a**2) ** 2), rel=0.05)
