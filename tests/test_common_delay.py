"""The delay margin with both inputs delayed together (loop/common_delay.py), and the target that holds it.

References, each written here: a closed form for two discrete integrators mixed by a non-orthogonal
matrix (the loci are the two scalar loops'), the spectral radius of the loop closed through an
explicit sample of delay on both inputs (built from the plant's ZOH by scipy's matrix exponential
and the controller's state space, or by python-control's interconnection), and the one-axis delay
margin of a decoupled mirror.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib

import control
import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi.analysis.tiptilt import meets_targets
from lqrdob_casadi.analysis.tiptilt_compare import coupling_of, pair_of
from lqrdob_casadi.cli import main
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.loop.common_delay import common_delay_margin
from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.loop.mimo import loop_at_a_time, mimo_loop
from lqrdob_casadi.model.tiptilt_config import load_preset_any, parse_any, tip_tilt_preset_text
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt
from lqrdob_casadi.synthesis.tiptilt_targets import coupling_corners, loop_of, misses, targets_of

V = np.array([[1.0, 0.7], [0.2, 1.0]])  # not orthogonal: the loci are not the loops at each input


def integrators(k1, k2):
    """``L(z) = V diag(k1, k2) V^-1 / (z - 1)``: a plant ``x' = B u`` (``A = 0``) under a static gain."""
    Ts = 1e-3
    Vi = np.linalg.inv(V)
    # ZOH of A = 0: Gamma = B Ts = V^-1, and -Dc Gamma = V diag(k) V^-1 with Dc = -V diag(k).
    return mimo_loop(np.zeros((2, 2)), Vi / Ts, np.eye(2), [], [], [], -V @ np.diag([k1, k2]), Ts)


def integrator_margin(k):
    """The delay margin (samples) of ``k / (z - 1)``: ``|L| = 1`` at ``w = 2 asin(k / 2)``, where its phase
    is ``-(pi / 2 + w / 2)``; the lag left to ``-pi``, over ``w``."""
    w = 2 * math.asin(k / 2)
    return (math.pi / 2 - w / 2) / w


@pytest.mark.parametrize("k", [(0.5, 1.2), (0.5, 0.8), (0.3, 0.6)])
def test_two_mixed_integrators_have_the_scalar_loops_least_margin(k):
    loop = integrators(*k)
    c = common_delay_margin(loop)
    assert c.samples == pytest.approx(min(integrator_margin(v) for v in k), rel=1e-9)
    # the loop-at-a-time margins see another loop: not the common one (V mixes the inputs)
    assert all(abs(m.delay_margin_samples - c.samples) > 1e-3 for m in loop_at_a_time(loop))
    # whole samples: z^n (z - 1) + k = 0 for each k, a polynomial written out
    for n in (1, 2, 3):
        roots = [np.roots([1.0, -1.0] + [0.0] * (n - 1) + [v]) for v in k]
        stable = max(np.max(np.abs(r)) for r in roots) < 1
        assert stable == (c.samples > n), (n, c.samples)


def zoh(A, B, Ts):
    n, m = B.shape
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
    return E[:n, :n], E[:n, n:]


def radius_with_one_sample(plant, ctrl, F=None):
    """Both inputs one sample late: state ``(x, c, u_prev)``, ``u_in = u_prev``; built from the plant's matrices."""
    F = plant.nominal if F is None else F
    Phi, Gam = zoh(plant.A(F), plant.B(F), ctrl.Ts)
    Ac, Bc, Cc, Dc = ctrl.state_space()
    nx, nc, nu = Phi.shape[0], Ac.shape[0], 2
    M = np.block(
        [
            [Phi, np.zeros((nx, nc)), Gam],
            [Bc, Ac, np.zeros((nc, nu))],
            [Dc, Cc, np.zeros((nu, nu))],
        ]
    )
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def radius_by_python_control(plant, ctrl):
    """The same loop by python-control: ``z^-1 I`` in series with controller and plant, closed positively."""
    Phi, Gam = zoh(plant.A(plant.nominal), plant.B(plant.nominal), ctrl.Ts)
    Ac, Bc, Cc, Dc = ctrl.state_space()
    Ts = ctrl.Ts
    P = control.ss(Phi, Gam, np.eye(Phi.shape[0]), 0, dt=Ts)
    C = control.ss(Ac, Bc, Cc, Dc, dt=Ts) if Ac.size else control.ss([], [], [], Dc, dt=Ts)
    delay = control.ss(np.zeros((2, 2)), np.eye(2), np.eye(2), np.zeros((2, 2)), dt=Ts)
    cl = control.feedback(delay * C * P, np.eye(2), sign=1)
    return float(np.max(np.abs(cl.poles())))


@pytest.fixture(scope="module")
def preset():
    cfg = load_preset_any("tip-tilt")
    return cfg, design_tip_tilt(cfg), pair_of(cfg)


def test_the_one_axis_pair_is_unstable_with_one_sample_on_both_inputs(preset):
    cfg, _, pair = preset
    loop = loop_of(cfg.plant, pair)
    rho = radius_with_one_sample(cfg.plant, pair)
    assert rho == pytest.approx(radius_by_python_control(cfg.plant, pair), rel=1e-9)
    assert rho > 1.02  # unstable: one late interrupt and the pair oscillates
    assert min(m.delay_margin_samples for m in loop_at_a_time(loop)) > 1.0  # which the loop-at-a-time margins miss
    assert common_delay_margin(loop).samples < 1.0
    t = targets_of(cfg)
    assert t.common_delay_margin_samples == t.delay_margin_samples == 1.0  # the default: the one-input target
    assert any("every input delayed together" in m for m in misses(loop, t))
    assert not meets_targets(cfg.plant, pair, t)


def test_the_two_axis_design_holds_the_common_delay_at_every_corner(preset):
    cfg, d, _ = preset
    for F in coupling_corners(cfg.plant):
        c = common_delay_margin(loop_of(cfg.plant, d.controller, F))
        assert c.samples >= 1.0
        assert radius_with_one_sample(cfg.plant, d.controller, F) < 1.0  # the second method agrees


@pytest.mark.parametrize("m", [0.3, 0.5])
def test_the_two_axis_design_redesigned_at_a_strong_coupling_survives_a_common_sample(preset, m):
    cfg = preset[0]
    plant = cfg.plant.with_coupling(coupling_of("symmetric", m))
    d = design_tip_tilt(dataclasses.replace(cfg, plant=plant))
    for F in coupling_corners(plant):
        assert radius_with_one_sample(plant, d.controller, F) < 1.0, F


def test_a_decoupled_mirror_has_the_one_axis_margin(preset):
    text = tip_tilt_preset_text("tip-tilt").replace("[[1.0, 0.05], [0.05, 1.0]]", "[[1.0, 0.0], [0.0, 1.0]]")
    cfg = parse_any(tomllib.loads(text.replace("coupling_uncertainty = 0.05", "coupling_uncertainty = 0.0")))
    one = design(cfg.tip)
    loop = loop_of(cfg.plant, pair_of(cfg))
    ref = loop_margins(cfg.tip.axis, one.controller).delay_margin_samples
    assert common_delay_margin(loop).samples == pytest.approx(ref, rel=1e-6)


def test_a_target_of_its_own_and_a_bad_one():
    text = tip_tilt_preset_text("tip-tilt").replace(
        "delay_margin_samples = 1.0 }", "delay_margin_samples = 1.0, common_delay_margin_samples = 0.5 }"
    )
    loose = parse_any(tomllib.loads(text))
    assert targets_of(loose).common_delay_margin_samples == 0.5
    assert meets_targets(loose.plant, pair_of(loose), targets_of(loose))  # 0.93 samples together: enough for 0.5
    bad = text.replace("common_delay_margin_samples = 0.5", "common_delay_margin_samples = -1")
    with pytest.raises(ConfigError, match=r"targets.common_delay_margin_samples must be a positive finite number"):
        parse_any(tomllib.loads(bad))


def test_analyze_json_and_compare_report_it(capsys, preset):
    assert main(["analyze", "--preset", "tip-tilt", "--compare", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cfg, d, _ = preset
    assert out["common_delay_margin_samples"] == pytest.approx(
        common_delay_margin(loop_of(cfg.plant, d.controller)).samples, rel=1e-9
    )
    two, p = out["comparison"]["rows"]
    assert two["common_delay_margin_samples"] >= 1.0 and two["meets_targets"]
    assert p["common_delay_margin_samples"] < 1.0 and not p["meets_targets"]
