"""Both axes of a tip-tilt mirror in the sampled loop: the controller step at the samples, the coupled plant between.

The step is the controller's own CasADi step (one step for both axes, or two one-axis steps side
by side, :class:`~lqrdob_casadi.controllers.pair.AxisPair`), the function the C generator
generates. The plant is linear and time-invariant over a run, so its zero-order-hold map over a
sample is exact (``x+ = Phi x + Gamma (u + d)``, the disturbance ``d`` held over the sample as the
control is): no integrator error to separate from the controller's behaviour. The single-axis
simulator (:mod:`.simulate`) integrates a time-varying ``F(t)`` and continuous disturbances; the
two-axis study needs neither (its disturbances are the spectrum, analysed in frequency,
:mod:`.tiptilt`, and the steps of the cross-talk test).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._json import SKIP
from ..controllers.base import Controller
from ..model.sampling import zoh

__all__ = ["TipTiltRun", "cross_talk_of", "reference_positions", "simulate_tip_tilt", "step_cross_talk", "step_runs"]


@dataclass(frozen=True)
class TipTiltRun:
    """A run of both axes: the signals at the samples, ``(N, 2)`` per axis pair.

    Attributes
    ----------
    t : (N,) array
    z : (N, 2) array
        Positions of tip and tilt.
    r : (N, 2) array
    u : (N, 2) array
        The control computed at each sample (applied a sample later with ``delay = 1``).
    x : (N, nx) array
    """

    t: np.ndarray = field(metadata=SKIP)
    z: np.ndarray = field(metadata=SKIP)
    r: np.ndarray = field(metadata=SKIP)
    u: np.ndarray = field(metadata=SKIP)
    x: np.ndarray = field(metadata=SKIP)


def _sample_function(Phi, Gamma, step: ca.Function, delay: int) -> ca.Function:
    nx, ns = Phi.shape[0], step.size1_in(2)
    acc, data = ca.SX.sym("acc", nx + ns + 2), ca.SX.sym("data", 4 + nx)
    x, s, u_prev = acc[:nx], acc[nx : nx + ns], acc[nx + ns :]
    r, d, noise = data[:2], data[2:4], data[4:]
    u, s_next, _, _ = step(x + noise, r, s)
    applied = u_prev if delay else u
    x_next = ca.mtimes(ca.DM(Phi), x) + ca.mtimes(ca.DM(Gamma), applied + d)
    return ca.Function("tiptilt_sample", [acc, data], [ca.vertcat(x_next, s_next, u), ca.vertcat(x, u)])


def simulate_tip_tilt(plant, controller: Controller, r, *, d=None, noise=None, F=None, step=None) -> TipTiltRun:
    """Run ``controller`` on ``plant`` (a :class:`~lqrdob_casadi.model.tiptilt.TipTilt`) from rest.

    Parameters
    ----------
    plant : TipTilt
        The plant as it is (its coupling may differ from the one the controller was designed for).
    controller : Controller
        Two inputs (``controller.nu == 2``), ``plant.nx`` measured states.
    r : (N, 2) array
        The reference of each axis at the samples; its length sets the run's.
    d : (N, 2) array, optional
        Input disturbance (units of u), held over each sample.
    noise : (N, nx) array, optional
        Added to the measured state.
    F : vertex, optional
        The plant's uncertainty value (default nominal).
    step : casadi.Function, optional
        ``(x, r, s) -> (u, s_next, d_hat, u_raw)`` to run instead of the controller's own step (the C
        generator's golden vectors run the very Function it generated).
    """
    r = np.atleast_2d(np.asarray(r, float))
    n = r.shape[0]
    F = plant.nominal if F is None else F
    Phi, Gam = zoh(plant.A(F), plant.B(F), controller.Ts)
    step = controller.step_function() if step is None else step
    sample = _sample_function(Phi, Gam, step, controller.delay)
    d = np.zeros((n, 2)) if d is None else np.asarray(d, float)
    noise = np.zeros((n, plant.nx)) if noise is None else np.asarray(noise, float)
    data = np.hstack([r, d, noise])
    run = sample.mapaccum("tiptilt_run", n)
    acc0 = np.zeros(plant.nx + step.size1_in(2) + 2)
    _, y = run(acc0, data.T)
    y = np.asarray(y).T
    x, u = y[:, : plant.nx], y[:, plant.nx :]
    return TipTiltRun(t=np.arange(n) * controller.Ts, z=x @ plant.C1.T, r=r, u=u, x=x)


def reference_positions(ref, plant, r, Ts: float) -> np.ndarray:
    """``(N, 2)`` positions of the reference model ``ref`` (both axes) driven by ``r`` at the samples.

    What the DOB-LQR's ``K1 xr + K2 r`` makes each axis follow, and so what its position is to be
    compared with: the raw ``r`` is a step the reference model shapes (the paper's settles in about
    3 s). Exact at the samples for a ``r`` held over each one (ZOH of ``xr' = Ar xr + Br r``).

    Parameters
    ----------
    ref : ReferenceModel
        Both axes' reference models side by side (``TipTiltConfig.ref``).
    plant : TipTilt
        Its ``C1`` picks the positions out of the reference model's state.
    r : (N, 2) array
        The reference at the samples.
    Ts : float
        Sample period, s.

    Returns
    -------
    (N, 2) array
    """
    r = np.atleast_2d(np.asarray(r, float))
    Phi, Gam = zoh(ref.Ar, ref.Br, Ts)
    xr = np.zeros((r.shape[0], Phi.shape[0]))
    for k in range(r.shape[0] - 1):
        xr[k + 1] = Phi @ xr[k] + Gam @ r[k]
    return xr @ plant.C1.T


def step_runs(
    plant, controller: Controller, *, duration: float = 2.0, amplitude: float = 1.0
) -> tuple[TipTiltRun, ...]:
    """A step of ``amplitude`` on each axis's reference in turn, from rest: the two runs, tip's first.

    What :func:`step_cross_talk` measures and ``lqrdob simulate --plot`` draws, run once for both.

    Parameters
    ----------
    plant : TipTilt
    controller : Controller
    duration : float
        Of each run, s.
    amplitude : float
        Of the step.

    Returns
    -------
    (TipTiltRun, TipTiltRun)
    """
    n = round(duration / controller.Ts) + 1
    runs = []
    for i in (0, 1):
        r = np.zeros((n, 2))
        r[:, i] = amplitude
        runs.append(simulate_tip_tilt(plant, controller, r))
    return tuple(runs)


def cross_talk_of(runs) -> list[dict]:
    """The measures of :func:`step_cross_talk` from its runs.

    Parameters
    ----------
    runs : sequence of TipTiltRun
        From :func:`step_runs`: run ``i`` steps axis ``i``.

    Returns
    -------
    list of dict
        As :func:`step_cross_talk`.
    """
    out = []
    for i, run in enumerate(runs):
        final, other = float(run.z[-1, i]), float(np.max(np.abs(run.z[:, 1 - i])))
        out.append({"driven": i + 1, "final": final, "peak_other": other, "cross_talk": other / abs(final)})
    return out


def step_cross_talk(plant, controller: Controller, *, duration: float = 2.0, amplitude: float = 1.0) -> list[dict]:
    """A step on each axis's reference in turn: how far the other axis moves.

    Returns, per driven axis, ``{"driven", "final", "peak_other", "cross_talk"}``: the driven axis's
    final position, the other axis's largest excursion, and their ratio (0 for a decoupled loop).
    """
    return cross_talk_of(step_runs(plant, controller, duration=duration, amplitude=amplitude))
