"""The two-input sampled loop (loop/mimo.py) against independent references.

Two copies of the single-axis design, stacked block-diagonally and coupled at the plant input by a
matrix ``M`` (``B = blockdiag(B1, B1) @ M``). References: the single-axis analysis (``M = I`` must
give it back), python-control on a loop built here from scipy's matrix exponential, a closed form
for a one-state-per-axis plant under a static gain, and the disk margin checked by closing the loop
with complex gains at both inputs and looking at its eigenvalues.
"""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from lqrdob_casadi._json import to_jsonable
from lqrdob_casadi.errors import ModelError
from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.loop.mimo import (
    CLAMP_DB,
    CrossAxis,
    LoopMargins,
    MultiloopDiskMargin,
    cross_axis,
    loop_at_a_time,
    mimo_loop,
    multiloop_disk_margin,
    sigma,
    structured_singular_value,
)
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.synthesis.pipeline import design

COUPLED = np.array([[1.0, 0.3], [0.3, 1.0]])


def paper_design(delay=0):
    c = load_preset("paper")
    return design(dataclasses.replace(c, loop=dataclasses.replace(c.loop, delay=delay)))


@pytest.fixture(scope="module")
def d0():
    return paper_design(0)


@pytest.fixture(scope="module")
def d1():
    return paper_design(1)


def two_axes(d, M):
    """``(A, B, Cz, Ac, Bc, Cc, Dc, Ts)`` of two copies of design ``d`` coupled at the plant input by ``M``."""
    ax, ctrl = d.axis, d.controller
    Ac, Bc, Cc, Dc = ctrl.state_space()
    bd = sla.block_diag
    return (
        bd(ax.A1, ax.A1),
        bd(ax.B1, ax.B1) @ M,
        bd(ax.C1, ax.C1),
        bd(Ac, Ac),
        bd(Bc, Bc),
        bd(Cc, Cc),
        bd(Dc, Dc),
        ctrl.Ts,
    )


def expm_zoh(A, B, Ts):
    """The ZOH by one matrix exponential, written here (not model.sampling's cached one)."""
    n, m = B.shape
    E = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
    return E[:n, :n], E[:n, n:]


def control_loop(arrays):
    """python-control's plant (states out) and controller, named for interconnect."""
    A, B, _, Ac, Bc, Cc, Dc, Ts = arrays
    Phi, Gam = expm_zoh(A, B, Ts)
    nx, nu = B.shape
    xs = [f"x{k}" for k in range(nx)]
    P = control.ss(Phi, Gam, np.eye(nx), 0, dt=Ts, inputs=["w1", "w2"][:nu], outputs=xs, name="P")
    C = control.ss(Ac, Bc, Cc, Dc, dt=Ts, inputs=xs, outputs=["u1", "u2"][:nu], name="C")
    return P, C


def freq(sys, f):
    """python-control's frequency response at ``f`` Hz as ``(N, outputs, inputs)``."""
    return np.moveaxis(control.frequency_response(sys, 2 * np.pi * np.asarray(f), squeeze=False).complex, -1, 0)


def rel(a, b):
    return np.linalg.norm(a - b, axis=(-2, -1)) / np.linalg.norm(b, axis=(-2, -1))


F_CHECK = np.geomspace(0.1, 2499.0, 37)  # below Nyquist (2500 Hz), where python-control warns


# --- decoupled: the single-axis analysis must come back ---


@pytest.mark.parametrize("which", ["d0", "d1"])
def test_decoupled_loop_gives_the_single_axis_margins(which, request):
    d = request.getfixturevalue(which)
    loop = mimo_loop(*two_axes(d, np.eye(2)))
    one = loop_margins(d.axis, d.controller, transfers=False)
    assert loop.stable and one.stable
    for m in loop_at_a_time(loop):
        assert m.gain_margin_db == pytest.approx(one.gain_margin_db, rel=1e-9)
        assert m.phase_margin_deg == pytest.approx(one.phase_margin_deg, rel=1e-9)
        assert m.delay_margin_samples == pytest.approx(one.delay_margin_samples, rel=1e-9)
        assert m.disk_alpha == pytest.approx(one.disk.alpha, rel=1e-9)
    mm = multiloop_disk_margin(loop)
    assert mm.alpha == pytest.approx(one.disk.alpha, rel=1e-9)
    assert mm.phase_margin_deg == pytest.approx(one.disk.phase_margin_deg, rel=1e-9)
    assert sigma(loop).peak_sigma_sensitivity_db == pytest.approx(one.peak_sensitivity_db, abs=1e-9)
    # No path between the axes: every cross ratio is the clamp, not -inf (and JSON writes a number).
    for c in cross_axis(loop, [1.0, 50.0, 700.0]):
        assert c.db_12 == c.db_21 == CLAMP_DB


def test_decoupled_disturbance_to_position_is_the_single_axis_one(d0):
    from lqrdob_casadi.loop.frequency import sampled_loop

    loop = mimo_loop(*two_axes(d0, np.eye(2)))
    G = loop.d_to_position(F_CHECK)
    ref = sampled_loop(d0.axis, d0.controller).response(F_CHECK).d_to_error
    assert np.allclose(G[:, 0, 0], ref, rtol=1e-10, atol=0)
    assert np.allclose(G[:, 1, 1], ref, rtol=1e-10, atol=0)
    assert not G[:, 0, 1].any() and not G[:, 1, 0].any()


# --- python-control on the same loop ---


@pytest.mark.parametrize("which", ["d0", "d1"])
def test_S_and_T_match_python_control(which, request):
    arrays = two_axes(request.getfixturevalue(which), COUPLED)
    P, C = control_loop(arrays)
    Lsys = -(C * P)
    I2 = control.ss([], [], [], np.eye(2), dt=arrays[-1])
    Sref, Tref = freq(control.feedback(I2, Lsys), F_CHECK), freq(control.feedback(Lsys, I2), F_CHECK)
    loop = mimo_loop(*arrays)
    assert np.all(rel(loop.loop_gain(F_CHECK), freq(Lsys, F_CHECK)) < 1e-9)
    assert np.all(rel(loop.sensitivity(F_CHECK), Sref) < 1e-9)
    assert np.all(rel(loop.complementary(F_CHECK), Tref) < 1e-9)
    sv = sigma(loop, F_CHECK)
    assert np.allclose(sv.sensitivity, np.linalg.svd(Sref, compute_uv=False), rtol=1e-9)
    assert np.allclose(sv.complementary, np.linalg.svd(Tref, compute_uv=False), rtol=1e-9)


def broken_in_control(arrays, i):
    """The loop broken at input ``i`` (0-based), the other closed, by python-control's interconnect."""
    P, C = control_loop(arrays)
    j = 1 - i
    nx = arrays[0].shape[0]
    conns = [[f"P.w{j + 1}", f"C.u{j + 1}"]] + [[f"C.x{k}", f"P.x{k}"] for k in range(nx)]
    G = control.interconnect([P, C], connections=conns, inplist=[f"P.w{i + 1}"], outlist=[f"C.u{i + 1}"])
    return -control.ss(G)


NYQUIST_WARNING = "ignore:.*evaluation above Nyquist frequency"  # python-control, at 2 pi 2500 rad/s itself


@pytest.mark.filterwarnings(NYQUIST_WARNING)
@pytest.mark.parametrize("i", [0, 1])
def test_loop_at_a_time_matches_python_control(d0, i):
    M = np.array([[1.0, 0.3], [0.15, 1.0]])  # asymmetric: the two inputs see different loops
    arrays = two_axes(d0, M)
    Li = broken_in_control(arrays, i)
    loop = mimo_loop(*arrays)
    assert np.allclose(loop.broken_at(i).loop_gain(F_CHECK), freq(Li, F_CHECK)[:, 0, 0], rtol=1e-9, atol=0)
    m = loop_at_a_time(loop)[i]
    assert m.input == i + 1
    _, pm, _, _ = control.margin(Li)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    w = 2 * np.pi * np.geomspace(1e-3, 2500, 100_001)
    dm, _, _ = control.disk_margins(Li, w, skew=0.0)
    assert m.disk_alpha == pytest.approx(dm, rel=1e-6)


def test_disturbance_to_position_matches_a_block_exponential(d0):
    """``d_to_position`` against the per-sample integral by one complex matrix exponential per frequency."""
    A, B, Cz, Ac, Bc, Cc, Dc, Ts = arrays = two_axes(d0, COUPLED)
    Phi, Gam = expm_zoh(A, B, Ts)
    nx, nc = A.shape[0], Ac.shape[0]
    Acl = np.block([[Phi + Gam @ Dc, Gam @ Cc], [Bc, Ac]])
    got = mimo_loop(*arrays).d_to_position(F_CHECK[::4])
    for f, g in zip(F_CHECK[::4], got):
        w = 2 * np.pi * f
        E = sla.expm(np.block([[A - 1j * w * np.eye(nx), B], [np.zeros((2, nx + 2))]]) * Ts)
        Gd = np.exp(1j * w * Ts) * E[:nx, nx:]
        X = np.linalg.solve(np.exp(1j * w * Ts) * np.eye(nx + nc) - Acl, np.vstack([Gd, np.zeros((nc, 2))]))
        # 1e-8, not 1e-9: at 0.1 Hz the integral action leaves 1e-5 of d, and zI - A_cl has condition
        # 1.7e5 there (two closed-loop poles at |z| = 0.99937): the two solves differ by 1.3e-9.
        assert rel(g, Cz @ X[:nx]) < 1e-8


# --- a closed form: one state per axis, a static gain ---


def test_loop_gain_of_first_order_axes_under_a_static_gain():
    a, b, k, Ts = np.array([30.0, 80.0]), np.array([2.0, 5.0]), np.array([40.0, 15.0]), 1e-3
    M = np.array([[1.0, 0.4], [-0.2, 1.0]])
    loop = mimo_loop(np.diag(-a), np.diag(b) @ M, np.eye(2), [], [], [], -np.diag(k), Ts)
    phi = np.exp(-a * Ts)
    g = b * (1 - phi) / a  # each axis's ZOH of b / (s + a)
    f = np.array([0.3, 7.0, 120.0, 499.0])
    z = np.exp(2j * np.pi * f * Ts)
    # u = -K x and x = (zI - Phi)^-1 diag(g) M u_in, so L = K (zI - Phi)^-1 diag(g) M:
    # row i is k_i g_i M[i] / (z - phi_i)
    L = (k * g)[None, :, None] * M[None, :, :] / (z[:, None, None] - phi[None, :, None])
    assert np.allclose(loop.loop_gain(f), L, rtol=1e-12, atol=0)
    # Broken at input 1 with input 2 closed: L11 - L12 L21 / (1 + L22).
    L1 = L[:, 0, 0] - L[:, 0, 1] * L[:, 1, 0] / (1 + L[:, 1, 1])
    assert np.allclose(loop.broken_at(0).loop_gain(f), L1, rtol=1e-12, atol=0)
    # The disturbance through b M: per sample exp(j w Ts) (1 - exp(-(a + j w) Ts)) / (a + j w) b M.
    w = 2 * np.pi * f
    gd = np.exp(1j * w * Ts)[:, None] * (1 - np.exp(-(a[None, :] + 1j * w[:, None]) * Ts)) / (a + 1j * w[:, None])
    Gd = (gd * b)[:, :, None] * M
    Acl = np.diag(phi) - np.diag(g) @ M @ np.diag(k)
    ref = np.linalg.solve(z[:, None, None] * np.eye(2) - Acl, Gd)
    assert np.allclose(loop.d_to_position(f), ref, rtol=1e-12, atol=0)


# --- the multiloop disk margin, checked by closing the loop ---


def closed_with_gains(arrays, delta):
    """Spectral radius of the loop closed with ``u_in,i = f(delta_i) u_i``, ``f(delta) = (1 + delta / 2) /
    (1 - delta / 2)``, for each row ``(delta_1, delta_2)`` of ``delta``: written from the arrays, not from mimo.py."""
    A, B, _, Ac, Bc, Cc, Dc, Ts = arrays
    Phi, Gam = expm_zoh(A, B, Ts)
    fd = (1 + delta / 2) / (1 - delta / 2)  # (n, 2)
    GF = Gam[None, :, :] * fd[:, None, :]  # Gamma diag(f)
    ctrl = np.hstack([Bc, Ac])
    top = np.concatenate([Phi + GF @ Dc, GF @ Cc], axis=2)
    closed = np.concatenate([top, np.broadcast_to(ctrl, (len(delta), *ctrl.shape))], axis=1)
    return np.max(np.abs(np.linalg.eigvals(closed)), axis=1)


def test_multiloop_disk_margin_separates_stable_from_unstable(d0):
    arrays = two_axes(d0, COUPLED)
    loop = mimo_loop(*arrays)
    mm = multiloop_disk_margin(loop)
    th = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    phases = np.exp(1j * np.array(np.meshgrid(th, th)).reshape(2, -1).T)
    # Inside the disk (radii up to 0.99 alpha, every pair of phases on the grid): stable.
    for r in (0.25, 0.5, 0.75, 0.99):
        assert np.all(closed_with_gains(arrays, r * mm.alpha * phases) < 1)
    # Just outside it some pair of phases destabilises the loop.
    assert np.any(closed_with_gains(arrays, 1.02 * mm.alpha * phases) > 1)
    # Simultaneous perturbations at both inputs cost margin: less than either loop at a time.
    lat = loop_at_a_time(loop)
    assert mm.alpha < min(m.disk_alpha for m in lat) - 1e-3
    assert mm.gain_margin_db[1] == pytest.approx(20 * math.log10((2 + mm.alpha) / (2 - mm.alpha)), rel=1e-12)
    assert mm.phase_margin_deg == pytest.approx(math.degrees(2 * math.atan(mm.alpha / 2)), rel=1e-12)


def test_the_loop_at_a_time_alphas_are_separating_too(d0):
    """Each loop-at-a-time alpha by eigenvalues: one input perturbed, the other not (delta = 0)."""
    arrays = two_axes(d0, COUPLED)
    one_input = np.exp(1j * np.linspace(0, 2 * np.pi, 720, endpoint=False))
    for m in loop_at_a_time(mimo_loop(*arrays)):
        for r, stable in ((0.99, True), (1.02, False)):
            delta = np.zeros((one_input.size, 2), dtype=complex)
            delta[:, m.input - 1] = r * m.disk_alpha * one_input
            rho = closed_with_gains(arrays, delta)
            assert np.all(rho < 1) if stable else np.any(rho > 1)


def test_triangular_coupling_keeps_the_diagonal_margins(d0):
    """With ``M`` triangular ``S_i`` is triangular and ``mu`` its largest diagonal entry: the single-axis alpha."""
    loop = mimo_loop(*two_axes(d0, np.array([[1.0, 0.3], [0.0, 1.0]])))
    one = loop_margins(d0.axis, d0.controller, transfers=False)
    assert multiloop_disk_margin(loop).alpha == pytest.approx(one.disk.alpha, rel=1e-9)


def test_mu_is_the_infimum_of_the_scaled_norm():
    """mu of two complex scalar blocks against scipy's search over log d of sigma_max(D M D^-1)."""
    rng = np.random.default_rng(7)
    Ms = rng.normal(size=(40, 2, 2)) + 1j * rng.normal(size=(40, 2, 2))
    Ms[0, 0, 1] = 0  # triangular: mu is the largest diagonal entry
    Ms[1, 1, 0] = 0
    Ms[2] = np.array([[0.5, 2.0], [1e-6, 0.5j]])  # strongly unbalanced off-diagonals
    got = structured_singular_value(Ms)
    for M, mu in zip(Ms, got):

        def scaled(t, M=M):
            D = np.diag([np.exp(t), 1.0])
            return np.linalg.norm(D @ M @ np.linalg.inv(D), 2)

        best = minimize_scalar(scaled, bounds=(-25, 25), method="bounded", options={"xatol": 1e-10}).fun
        assert mu == pytest.approx(best, rel=1e-7)
        assert mu <= np.linalg.norm(M, 2) * (1 + 1e-12)
        assert mu >= np.max(np.abs(np.linalg.eigvals(M))) * (1 - 1e-12)
    assert got[0] == pytest.approx(max(abs(Ms[0, 0, 0]), abs(Ms[0, 1, 1])), rel=1e-12)
    with pytest.raises(ValueError):
        structured_singular_value(np.eye(3))


# --- cross-axis, sigma peak, JSON, bad input ---


def test_cross_axis_of_a_one_way_coupling(d0):
    m = 0.2
    arrays = two_axes(d0, np.array([[1.0, m], [0.0, 0.7]]))  # 0.7: axis 2 unlike axis 1 on its own
    f = [2.0, 40.0, 900.0]
    loop = mimo_loop(*arrays)
    assert loop.stable
    ca = cross_axis(loop, f)
    assert [c.frequency_hz for c in ca] == f
    # d1 enters axis 1 only and axis 2 never sees axis 1: nothing of d1 reaches z2.
    assert all(c.db_21 == CLAMP_DB for c in ca)
    # d2 reaches z1 through m: the ratio |z1 <- d2| / |z2 <- d2| from the per-sample integral of d2 by
    # a block exponential and the closed loop solved here.
    A, B, Cz, Ac, Bc, Cc, Dc, Ts = arrays
    Phi, Gam = expm_zoh(A, B, Ts)
    nx, nc = 4, Ac.shape[0]
    Acl = np.block([[Phi + Gam @ Dc, Gam @ Cc], [Bc, Ac]])
    for fi, c in zip(f, ca):
        w = 2 * np.pi * fi
        E = sla.expm(np.block([[A - 1j * w * np.eye(nx), B[:, [1]]], [np.zeros((1, nx + 1))]]) * Ts)
        X = np.linalg.solve(
            np.exp(1j * w * Ts) * np.eye(nx + nc) - Acl, np.r_[np.exp(1j * w * Ts) * E[:nx, nx:], np.zeros((nc, 1))]
        )
        z = Cz @ X[:nx, 0]
        assert math.isfinite(c.db_12) and c.db_12 > CLAMP_DB
        assert c.db_12 == pytest.approx(20 * math.log10(abs(z[0]) / abs(z[1])), abs=1e-8)


@pytest.mark.filterwarnings(NYQUIST_WARNING)
def test_sigma_peak_is_the_dense_grid_maximum(d0):
    arrays = two_axes(d0, COUPLED)
    P, C = control_loop(arrays)
    I2 = control.ss([], [], [], np.eye(2), dt=arrays[-1])
    f = np.geomspace(1.0, 2500.0, 20_001)
    dense = np.linalg.svd(freq(control.feedback(I2, -(C * P)), f), compute_uv=False)[:, 0]
    sv = sigma(mimo_loop(*arrays))
    assert sv.peak_sigma_sensitivity_db == pytest.approx(20 * np.log10(dense.max()), abs=1e-6)
    assert sv.peak_sigma_sensitivity_db >= 20 * np.log10(dense.max()) - 1e-9


def test_results_are_json_with_the_agreed_field_names(d0):
    loop = mimo_loop(*two_axes(d0, np.eye(2)))
    lat = loop_at_a_time(loop)
    mm = multiloop_disk_margin(loop)
    ca = cross_axis(loop, [10.0])
    assert [f.name for f in dataclasses.fields(LoopMargins)] == [
        "input",
        "gain_margin_db",
        "phase_margin_deg",
        "delay_margin_samples",
        "disk_alpha",
    ]
    assert [f.name for f in dataclasses.fields(MultiloopDiskMargin)][:3] == [
        "alpha",
        "gain_margin_db",
        "phase_margin_deg",
    ]
    assert [f.name for f in dataclasses.fields(CrossAxis)] == ["frequency_hz", "db_12", "db_21"]
    out = json.loads(json.dumps(to_jsonable({"lat": lat, "multi": mm, "cross": ca, "sigma": sigma(loop, [1.0, 2.0])})))
    assert out["lat"][1]["input"] == 2 and out["cross"][0]["db_12"] == CLAMP_DB
    assert out["multi"]["alpha"] == pytest.approx(mm.alpha)


def test_bad_shapes_are_refused(d0):
    A, B, Cz, Ac, Bc, Cc, Dc, Ts = two_axes(d0, np.eye(2))
    with pytest.raises(ModelError, match="Cz"):
        mimo_loop(A, B, Cz[:1], Ac, Bc, Cc, Dc, Ts)
    with pytest.raises(ModelError, match="Bc"):
        mimo_loop(A, B, Cz, Ac, Bc[:, :2], Cc, Dc, Ts)
    with pytest.raises(ValueError, match="two axes"):
        cross_axis(mimo_loop(A[:2, :2], B[:2, :1], Cz[:1, :2], Ac[:1, :1], Bc[:1, :2], Cc[:1, :1], Dc[:1, :2], Ts), [1])
