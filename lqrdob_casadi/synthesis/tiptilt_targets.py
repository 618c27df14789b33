"""The two-axis loop held to the one-axis ``[lqr] targets``: each input broken with the other loop closed.

The one-axis design chooses ``R`` for its targets on its own loop (:mod:`.targets`); two such
choices side by side are where the two-axis design starts (:func:`.tiptilt.design_tip_tilt`). The
coupling moves the loops' margins, so the coupled loop is checked against the same targets: peak
``sigma_max(S)`` at the plant inputs (every input direction) against ``peak_sensitivity_db``, and
the delay margin and disk alpha of each input, the other loop closed (loop-at-a-time), against
``delay_margin_samples`` and ``disk_alpha``, and the delay margin with both inputs delayed together
(:func:`~lqrdob_casadi.loop.common_delay.common_delay_margin`) against
``common_delay_margin_samples``, at the nominal coupling and at every corner of the coupling's
uncertainty. Where they miss, both axes' ``R`` are scaled up together (:data:`STEP_UP` a step)
until they hold.

The common delay is the one that happens: one interrupt runs both axes, so a late sample delays
both inputs at once, and the loop-at-a-time margins do not bound it (the two loops' phase losses
add through the coupling: on the ``tip-tilt`` preset the one-axis pair has 1.004 samples at each
input alone and 0.93 with both delayed). Without the key, ``common_delay_margin_samples`` is the
``delay_margin_samples`` target, so every config that sets a delay margin gets the check.
"""

from __future__ import annotations

from ..loop.common_delay import common_delay_margin
from ..loop.mimo import MimoLoop, loop_at_a_time, mimo_loop, sigma

__all__ = ["COMMON", "DEFAULT_TARGETS", "MAX_STEPS", "STEP_UP", "coupling_corners", "loop_of", "misses", "targets_of"]

# The targets the coupled loop is held to when the config sets none: the paper presets'.
DEFAULT_TARGETS = {"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0}
COMMON = "common_delay_margin_samples"  # the target on the delay of both inputs together
STEP_UP = 1.25  # on both axes' R per step of the coupled loop's search
MAX_STEPS = 40  # 1.25^40 = 7500: beyond that the targets are not for this mirror


def targets_of(config) -> dict:
    """The tip axis's ``[lqr] targets`` (one ``[lqr]`` serves both axes), else :data:`DEFAULT_TARGETS`;
    ``common_delay_margin_samples`` defaults to ``delay_margin_samples`` (the module's docstring)."""
    t = dict(config.tip.lqr.targets or DEFAULT_TARGETS)
    if "delay_margin_samples" in t:
        t.setdefault(COMMON, t["delay_margin_samples"])
    return t


def loop_of(plant, controller, F=None) -> MimoLoop:
    """The two-input sampled loop of ``controller`` on ``plant`` (at its uncertainty value ``F``)."""
    F = plant.nominal if F is None else F
    Ac, Bc, Cc, Dc = controller.state_space()
    return mimo_loop(plant.A(F), plant.B(F), plant.C1, Ac, Bc, Cc, Dc, controller.Ts)


def coupling_corners(plant) -> tuple:
    """The nominal plant and the corners of its coupling's uncertainty (the axes at their nominal ``F``)."""
    if not plant.coupling_uncertainty > 0:
        return (plant.nominal,)
    return (plant.nominal, *((0.0, 0.0, a, b) for a in (-1.0, 1.0) for b in (-1.0, 1.0)))


def misses(loop: MimoLoop, targets: dict, f=None) -> list[str]:
    """The targets the loop misses, in words (empty: all met; an unstable loop misses them all).

    ``f``: the frequency grid (Hz; default :func:`~lqrdob_casadi.loop.frequency.default_frequencies`;
    a search may pass a coarser one, the peaks being refined on the exact response either way).
    """
    if not loop.stable:
        return [f"the loop is unstable (spectral radius {loop.spectral_radius:.6g})"]
    out = []
    if "peak_sensitivity_db" in targets:
        peak = sigma(loop, f).peak_sigma_sensitivity_db
        if peak > targets["peak_sensitivity_db"] + 1e-9:
            out.append(f"peak sigma_max(S) {peak:.3f} dB > {targets['peak_sensitivity_db']:g}")
    for m in loop_at_a_time(loop, f):
        if "delay_margin_samples" in targets and m.delay_margin_samples < targets["delay_margin_samples"] - 1e-9:
            out.append(
                f"input {m.input}: delay margin {m.delay_margin_samples:.3f} < {targets['delay_margin_samples']:g}"
            )
        if "disk_alpha" in targets and m.disk_alpha < targets["disk_alpha"] - 1e-9:
            out.append(f"input {m.input}: disk alpha {m.disk_alpha:.3f} < {targets['disk_alpha']:g}")
    if COMMON in targets:
        c = common_delay_margin(loop, f).samples
        if c < targets[COMMON] - 1e-9:
            out.append(f"both inputs delayed together: delay margin {c:.3f} < {targets[COMMON]:g}")
    return out
