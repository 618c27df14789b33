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
from ..loop.targets import Targets

__all__ = [
    "COUPLED",
    "DEFAULT_TARGETS",
    "MAX_STEPS",
    "STEP_UP",
    "coupled_figures",
    "coupling_corners",
    "loop_of",
    "misses",
    "targets_of",
]

# The targets the coupled loop is held to when the config sets none: the paper presets'.
DEFAULT_TARGETS = {"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0}
# The targets of the loop's robustness that the coupled loop is held to; the rest (the crossover, the
# rejection) each axis's own design meets on its own loop (:func:`.tiptilt.design_tip_tilt`).
COUPLED = ("peak_sensitivity_db", "delay_margin_samples", "common_delay_margin_samples", "disk_alpha")
STEP_UP = 1.25  # on both axes' R per step of the coupled loop's search
MAX_STEPS = 40  # 1.25^40 = 7500: beyond that the targets are not for this mirror


def targets_of(config) -> Targets:
    """The tip axis's ``[lqr] targets`` (one ``[lqr]`` serves both axes), else :data:`DEFAULT_TARGETS`,
    those of :data:`COUPLED`; ``common_delay_margin_samples`` defaults to ``delay_margin_samples`` (the
    module's docstring)."""
    t = {k: v for k, v in (config.tip.lqr.targets or DEFAULT_TARGETS).items() if k in COUPLED}
    if "delay_margin_samples" in t:
        t.setdefault("common_delay_margin_samples", t["delay_margin_samples"])
    return Targets.of(t)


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


def coupled_figures(loop: MimoLoop, targets: Targets, f=None) -> tuple[dict, dict]:
    """The figures of the stable coupled loop that ``targets`` bound, and where each was found.

    Peak ``sigma_max(S)`` at the plant inputs (every input direction), the least delay margin and disk
    alpha over the inputs, each broken with the others closed, and the delay margin with every input
    delayed together; each computed only when a target asks for it (the loop-at-a-time margins cost
    the most). ``f``: the frequency grid (Hz; default
    :func:`~lqrdob_casadi.loop.frequency.default_frequencies`; a search may pass a coarser one, the
    peaks being refined on the exact response either way).
    """
    fig: dict = {}
    where: dict = {}
    if targets.peak_sensitivity_db is not None:
        fig["peak_sensitivity_db"] = sigma(loop, f).peak_sigma_sensitivity_db
        where["peak_sensitivity_db"] = "sigma_max over the input directions"
    if targets.delay_margin_samples is not None or targets.disk_alpha is not None:
        each = loop_at_a_time(loop, f)
        for key in ("delay_margin_samples", "disk_alpha"):  # LoopMargins' fields of the targets' names
            worst = min(each, key=lambda m: getattr(m, key))
            fig[key], where[key] = getattr(worst, key), f"input {worst.input}, the other loop closed"
    if targets.common_delay_margin_samples is not None:
        fig["common_delay_margin_samples"] = common_delay_margin(loop, f).samples
    return fig, where


def misses(loop: MimoLoop, targets: Targets, f=None) -> list[str]:
    """The targets the coupled loop misses, in words (empty: all met; an unstable loop misses them all),
    by the one rule (:meth:`~lqrdob_casadi.loop.targets.Targets.misses`) on :func:`coupled_figures`."""
    if not loop.stable:
        return targets.unstable(loop.spectral_radius)
    return targets.misses(*coupled_figures(loop, targets, f))
