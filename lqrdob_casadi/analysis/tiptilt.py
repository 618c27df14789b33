"""Both axes judged: the two-input loop's margins, its cross-axis leakage and its jitter, for any two-input controller.

:func:`analyze_tip_tilt` is what ``lqrdob analyze`` gives for a tip-tilt config: loop-at-a-time
margins (each input broken with the other loop closed), the multiloop disk margin (both inputs
perturbed at once), the peak of ``sigma_max(S)``, the cross-axis ratios at the vibration lines and
the jitter of each axis and their vector sum, all from :mod:`lqrdob_casadi.loop.mimo` on the
exact sampled loop.

**Jitter.** Each axis suffers the scenario's input-disturbance spectrum, independently of the other
(two uncorrelated realisations of the same spectrum), and the sensor noise of its states. Axis
``i``'s variance is ``sum_j sum_k P_k |H_ij(f_k)|^2`` over the spectrum's lines and floor
(:mod:`lqrdob_casadi.model.scenario.spectrum`) with ``H = d_to_position``, plus the noise part from
the discrete Lyapunov equation of the closed loop, as :mod:`.jitter` does for one axis. The
line-of-sight error of the mirror is the vector sum ``sqrt(rms_1^2 + rms_2^2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..controllers.base import Controller
from ..design.tiptilt_targets import loop_of, misses
from ..loop.mimo import (
    CrossAxis,
    LoopMargins,
    MultiloopDiskMargin,
    cross_axis,
    loop_at_a_time,
    multiloop_disk_margin,
    sigma,
)
from ..model.scenario.spectrum import Spectrum

__all__ = ["Jitter", "TipTiltAnalysis", "analyze_tip_tilt", "contract", "meets_targets"]


@dataclass(frozen=True)
class Jitter:
    """Predicted stationary rms of each axis's position (rad) and of the line of sight (their vector sum)."""

    per_axis_rad: tuple[float, float]
    vector_sum_rad: float


@dataclass(frozen=True)
class TipTiltAnalysis:
    """The two-input loop analysed (see the module's docstring); ``analyze --json`` walks it.

    ``peak_sigma_sensitivity_db`` is the largest singular value of ``S`` at the plant inputs over
    frequency (the worst input direction); ``jitter`` is None for a scenario without a spectrum.
    """

    controller: str
    stable: bool
    spectral_radius: float
    loop_at_a_time: tuple[LoopMargins, ...]
    multiloop_disk_margin: MultiloopDiskMargin
    peak_sigma_sensitivity_db: float
    peak_sigma_sensitivity_hz: float
    cross_axis: tuple[CrossAxis, ...]
    jitter: Jitter | None


def _jitter(loop, plant, scenario) -> Jitter | None:
    if scenario is None or not isinstance(scenario.d, Spectrum):
        return None
    spec = scenario.d
    var = np.zeros(2)
    if spec.frequencies.size:
        H = loop.d_to_position(spec.frequencies)  # (N, 2, 2): position i per unit d_j
        var += np.einsum("k,kij->i", spec.power, np.abs(H) ** 2)
    if scenario.has_noise and loop.stable:
        std = np.concatenate([np.asarray(scenario.noise_std, float)] * 2)[: plant.nx]
        Bn = np.vstack([loop.Gamma @ loop.Dc, loop.Bc])
        Ab, (sc, _) = sla.matrix_balance(loop.A_cl, permute=False, separate=True)
        W = Bn @ np.diag(std**2) @ Bn.T
        Sb = sla.solve_discrete_lyapunov(Ab, W / sc[:, None] / sc[None, :])
        Sigma = sc[:, None] * Sb * sc[None, :]
        Cp = np.hstack([plant.C1, np.zeros((2, loop.A_cl.shape[0] - plant.nx))])
        var += np.diag(Cp @ Sigma @ Cp.T)
    elif scenario.has_noise:
        var[:] = math.inf
    rms = np.sqrt(var)
    return Jitter((float(rms[0]), float(rms[1])), float(math.hypot(*rms)))


def analyze_tip_tilt(plant, controller: Controller, *, scenario=None, lines_hz=(1.0, 10.0, 29.0, 100.0), F=None):
    """The two-input loop of ``controller`` on ``plant`` analysed.

    Parameters
    ----------
    plant : TipTilt
        The plant as it is (its coupling may differ from the one ``controller`` was designed for).
    controller : Controller
        Two inputs: the two-axis DOB-LQR, or :class:`~lqrdob_casadi.controllers.pair.AxisPair`.
    scenario : Scenario, optional
        Its ``d`` spectrum and sensor noise give the jitter (the config's ``[scenario]``).
    lines_hz : sequence of float
        Where the cross-axis ratios are reported.
    F : vertex, optional
        The plant's uncertainty value (default nominal).
    """
    loop = loop_of(plant, controller, F)
    sg = sigma(loop)
    return TipTiltAnalysis(
        controller=controller.name,
        stable=loop.stable,
        spectral_radius=loop.spectral_radius,
        loop_at_a_time=loop_at_a_time(loop),
        multiloop_disk_margin=multiloop_disk_margin(loop),
        peak_sigma_sensitivity_db=sg.peak_sigma_sensitivity_db,
        peak_sigma_sensitivity_hz=sg.peak_sigma_sensitivity_hz,
        cross_axis=cross_axis(loop, lines_hz),
        jitter=_jitter(loop, plant, scenario),
    )


def contract(a: TipTiltAnalysis) -> dict:
    """``a`` as ``lqrdob analyze --json`` and the API's ``to_json`` give it: the issue's contract, the
    multiloop ``gain_margin_db`` as its upper (the symmetric) bound."""
    from .._json import to_jsonable

    out = to_jsonable(a)
    out["multiloop_disk_margin"]["gain_margin_db"] = out["multiloop_disk_margin"]["gain_margin_db"][1]
    return out


def meets_targets(plant, controller: Controller, targets: dict, F=None) -> bool:
    """Whether the loop meets the one-axis targets as the two-axis design holds them.

    See :mod:`lqrdob_casadi.design.tiptilt_targets`.
    """
    return not misses(loop_of(plant, controller, F), targets)
