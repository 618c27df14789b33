"""The one closed-loop builder (:mod:`lqrdob_casadi.loop.closed`) against loops written independently.

Expected values: the DOB-LQR loop transcribed by hand from the law (``oracles.closed_loop_matrix``)
for the full-state designs of one axis and of the tip-tilt mirror, and the whole loop linearised by
CasADi in one Jacobian (``conftest.loop_matrix_via_casadi``) for the step that reads the position
alone. Each at every vertex of the uncertainty and with 0 and 1 sample of delay.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from oracles import closed_loop_matrix

from lqrdob_casadi.errors import ModelError
from lqrdob_casadi.loop.closed import closed_loop, loop_structure, structure
from lqrdob_casadi.loop.frequency import sampled_loop
from lqrdob_casadi.model.config import load, load_preset
from lqrdob_casadi.model.mirror import Mirror, mirror_config
from lqrdob_casadi.model.sampling import zoh
from lqrdob_casadi.model.tiptilt_config import load_preset_any
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

from conftest import loop_matrix_via_casadi, with_loop

DATA = Path(__file__).parent / "data"


def _close(got: np.ndarray, expected: np.ndarray) -> None:
    # 1e-12 of the loop's largest entry: the gains' scale (K of order 1e3 V/rad) sets the round-off.
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))


@pytest.fixture(scope="module")
def one_axis_designs():
    return {"paper": design(load_preset("paper")), "lag mirror": design(load(DATA / "mirror-1khz-lag.toml"))}


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("name", ["paper", "lag mirror"])
def test_the_builder_is_the_hand_written_loop_of_one_axis(one_axis_designs, name, delay):
    d = one_axis_designs[name]
    ctrl = dataclasses.replace(d.controller, delay=delay)  # the same gains, the step predicting with delay 1
    assert ctrl.ns == d.axis.nx + 2 + delay
    for F in (-1.0, 0.0, 1.0):
        _close(closed_loop(d.axis, ctrl, F), closed_loop_matrix(d.axis, ctrl, F))


@pytest.mark.parametrize("delay", [0, 1])
def test_the_builder_is_the_hand_written_loop_of_the_tip_tilt_mirror(delay):
    d = design_tip_tilt(load_preset_any("tip-tilt"))
    ctrl, plant = dataclasses.replace(d.controller, delay=delay), d.plant
    assert ctrl.nu == 2 and len(plant.vertices(nominal=True)) == 17
    for F in plant.vertices(nominal=True):
        _close(closed_loop(plant, ctrl, F), closed_loop_matrix(plant, ctrl, F))


@pytest.mark.parametrize("delay", [0, 1])
def test_the_builder_is_casadis_whole_loop_jacobian_when_the_position_alone_is_read(delay):
    # A stiff mirror (tests/test_sensors.py's): the paper's axis cannot place the estimator's poles.
    cfg = with_loop(mirror_config(Mirror(f0=300, zeta=0.05, dc_gain=5e-3, fs=10e3)), sensors="position", delay=delay)
    d = design(cfg)
    assert d.controller.ny == 1 < d.axis.nx and d.controller.delay == delay
    for F in (-1.0, 0.0, 1.0):
        _close(closed_loop(d.axis, d.controller, F), loop_matrix_via_casadi(d.axis, d.controller, F))


def test_the_frequency_loop_is_the_builders_without_the_reference_states(one_axis_designs):
    # sampled_loop drops e_r and r_prev (autonomous at r = 0): what is left of the certified loop.
    d = one_axis_designs["paper"]
    nx, keep = d.axis.nx, [0, 1, 4]  # z = (x, e_r, sigma, r_prev): x and sigma
    _close(
        sampled_loop(d.axis, d.controller, F=1.0).A_cl,
        closed_loop_matrix(d.axis, d.controller, 1.0)[np.ix_(keep, keep)],
    )
    assert nx == 2


def test_a_plant_latency_the_design_did_not_assume_is_a_buffer_in_front_of_the_plant(one_axis_designs):
    # Second method: the hand-written undelayed loop with its plant input routed through one sample
    # of memory; the control is read off its plant rows, Phi x + Gamma u.
    d = one_axis_designs["paper"]
    ctrl, n = d.controller, d.axis.nx
    M0 = closed_loop_matrix(d.axis, ctrl, 0.0)
    Phi, Gam = zoh(d.axis.A(0.0), d.axis.B1, ctrl.Ts)
    U = np.linalg.lstsq(Gam, M0[:n] - np.hstack([Phi, np.zeros((n, M0.shape[0] - n))]), rcond=None)[0]
    nz = M0.shape[0]
    expected = np.zeros((nz + 1, nz + 1))
    expected[n:nz, :nz] = M0[n:]
    expected[:n, :n], expected[:n, nz:] = Phi, Gam
    expected[nz, :nz] = U
    s1 = loop_structure(ctrl, n, delay=1, reference=True)
    np.testing.assert_allclose(s1.close(Phi, Gam), expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    assert s1.order["u_buf"] == slice(nz, nz + 1)


def test_a_controller_reading_more_states_than_the_plant_has_is_refused():
    with pytest.raises(ModelError, match="reads 3 plant states; the plant has 2"):
        structure(np.zeros((1, 1)), np.zeros((1, 3)), np.zeros((1, 1)), np.zeros((1, 3)), 2)
    with pytest.raises(ModelError, match="latency"):
        structure(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)), 2, latency=-1)
