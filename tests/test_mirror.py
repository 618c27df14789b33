"""The mirror constructor builds the axis its physical parameters describe, weighted by the documented rule.

Expected values are computed here from the parameters (the transfer function evaluated at s = 0
and at the resonance, the eigenvalues of the matrices), not copied from the module.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from lqrdob_casadi.errors import ModelError
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.model.mirror import Mirror, config_text, mirror_config, weighting

MIRRORS = [
    Mirror(100.0, 0.05, 5e-3, 5e3),
    Mirror(1000.0, 0.5, 1e-2, 2e3, delay=1),
    Mirror(20.0, 0.02, 1e-3, 20e3, T=5e-4, u_max=5.0),
]


def _response(cfg, s: complex) -> complex:
    """Position per volt of the config's axis at ``s``: ``C1 (s I - A1)^-1 B1``."""
    ax = cfg.axis
    return complex((ax.C1 @ np.linalg.solve(s * np.eye(ax.nx) - ax.A1, ax.B1))[0, 0])


@pytest.mark.parametrize("m", MIRRORS, ids=lambda m: m.label)
def test_axis_has_the_mirrors_dc_gain_resonance_and_lag(m):
    cfg = mirror_config(m)
    w0 = 2 * math.pi * m.f0
    assert _response(cfg, 0.0).real == pytest.approx(m.dc_gain, rel=1e-12)
    # At s = j w0 a second-order resonance is dc_gain / (2 j zeta); the lag multiplies by 1/(j w0 T + 1).
    want = m.dc_gain / (2j * m.zeta) / (1j * w0 * m.T + 1)
    assert _response(cfg, 1j * w0) == pytest.approx(want, rel=1e-9)
    assert cfg.axis.nx == (3 if m.T > 0 else 2)
    assert not cfg.axis.is_uncertain


@pytest.mark.parametrize("m", MIRRORS, ids=lambda m: m.label)
def test_loop_and_targets_are_the_mirrors(m):
    cfg = mirror_config(m)
    assert cfg.loop.Ts == pytest.approx(1 / m.fs, rel=1e-15)
    assert cfg.loop.delay == m.delay
    assert cfg.loop.u_max == m.u_max
    assert cfg.lqr.method == "sampled"
    assert cfg.lqr.targets == {"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0}
    assert cfg.observer.bandwidth == pytest.approx(2 * math.pi * m.fs / 50, rel=1e-12)


@pytest.mark.parametrize("m", MIRRORS, ids=lambda m: m.label)
def test_bryson_weights_from_range_and_u_max(m):
    cfg = mirror_config(m)
    rng = m.dc_gain * m.u_max  # the full static deflection, rad
    wn = min(2 * math.pi * m.f0, 2 * math.pi * m.fs / 40)
    want = np.diag([1 / rng**2, 1 / (rng * wn) ** 2] + ([0.0] if m.T > 0 else []))
    np.testing.assert_allclose(cfg.lqr.Q, want, rtol=1e-12, atol=0)
    assert cfg.lqr.R[0, 0] == pytest.approx(1 / m.u_max**2, rel=1e-12)


@pytest.mark.parametrize("m", MIRRORS, ids=lambda m: m.label)
def test_reference_model_has_the_rules_poles_and_unit_dc_gain(m):
    cfg = mirror_config(m)
    wn, zeta = min(2 * math.pi * m.f0, 2 * math.pi * m.fs / 40), 0.707
    want = [complex(-zeta * wn, s * wn * math.sqrt(1 - zeta**2)) for s in (1, -1)]
    if m.T > 0:
        want.append(complex(-1 / m.T, 0))
    got = np.linalg.eigvals(cfg.ref.Ar)
    for p in want:
        assert np.min(np.abs(got - p)) <= 1e-7 * abs(p), (p, got)
    dc = -(np.eye(1, cfg.axis.nx) @ np.linalg.solve(cfg.ref.Ar, cfg.ref.Br))[0, 0]
    assert dc == pytest.approx(1.0, rel=1e-9)


def test_reference_bandwidth_is_capped_by_the_loop_rate():
    # A 1 kHz mirror at 2 kHz: the rate's cap, 2 pi 2000 / 40, is below the resonance.
    assert weighting(Mirror(1000.0, 0.1, 1e-3, 2e3)).wn == pytest.approx(2 * math.pi * 50.0)
    # A 20 Hz mirror at 20 kHz: the resonance is the cap.
    assert weighting(Mirror(20.0, 0.1, 1e-3, 20e3)).wn == pytest.approx(2 * math.pi * 20.0)


@pytest.mark.parametrize("m", MIRRORS, ids=lambda m: m.label)
def test_toml_text_is_the_config(m):
    text = config_text(m)
    cfg = parse(tomllib.loads(text), name="x")
    ref = mirror_config(m)
    assert cfg.name == m.label
    for a, b in (
        (cfg.axis.A1, ref.axis.A1),
        (cfg.axis.B1, ref.axis.B1),
        (cfg.ref.Ar, ref.ref.Ar),
        (cfg.lqr.Q, ref.lqr.Q),
    ):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"f0": 0.0},
        {"zeta": -0.1},
        {"dc_gain": float("nan")},
        {"fs": float("inf")},
        {"T": -1e-4},
        {"delay": 2.5},
        {"delay": True},
        {"u_max": 0.0},
        {"name": "no spaces"},
    ],
)
def test_bad_parameters_are_refused_by_name(kwargs):
    args = {"f0": 100.0, "zeta": 0.05, "dc_gain": 5e-3, "fs": 5e3, **kwargs}
    key = next(iter(kwargs))
    with pytest.raises(ModelError, match=key):
        Mirror(**args)


def test_a_transfer_function_maps_onto_the_mirror_it_describes():
    # The paper's axis, eq. (38): K / (s^2 + a s + b) with a 1 ms lag; f0, zeta and the DC gain by hand.
    K, a, b, T = 207.0, 25.78, 1151.2, 1e-3
    m = Mirror.from_transfer_function(K, a, b, T, fs=5e3)
    assert m.f0 == pytest.approx(math.sqrt(b) / (2 * math.pi), rel=1e-15)
    assert m.zeta == pytest.approx(a / (2 * math.sqrt(b)), rel=1e-15)
    assert m.dc_gain == pytest.approx(K / b, rel=1e-15) and m.T == T
    np.testing.assert_allclose(m.tf, (K, a, b), rtol=1e-14)


@pytest.mark.parametrize("K, a, b", [(207.0, 25.78, -100.0), (207.0, 0.0, 1151.2), (-207.0, 25.78, 1151.2)])
def test_a_transfer_function_without_a_damped_resonance_is_no_mirror(K, a, b):
    with pytest.raises(ModelError, match="damped resonance"):
        Mirror.from_transfer_function(K, a, b, fs=5e3)


@pytest.mark.parametrize(
    "f0, T, want",
    [
        (50.0, 2e-4, 5000.0),  # 40 f0 = 2 kHz; 5 / (2 pi 0.2 ms) = 3979 Hz: the lag asks more, 5 kHz
        (25.0, 0.0, 1000.0),  # 40 f0 is 1 kHz exactly, kept
        (300.0, 0.0, 20000.0),  # 12 kHz, rounded up to 2 x 10^4
        (80.0, 3e-4, 5000.0),  # 3200 Hz and 2653 Hz
    ],
)
def test_loop_rate_is_the_larger_of_the_mode_and_the_lag_rounded_up(f0, T, want):
    from lqrdob_casadi.model.mirror import loop_rate

    assert loop_rate(f0, T) == want
