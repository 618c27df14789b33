"""The tip-tilt figures: the multiloop disk margin against the coupling (two-axis design and one-axis
pair), each input's loop with the other closed, the step responses of both axes, and each axis's
predicted jitter over frequency.

Matplotlib's object API with the Agg canvas, as :mod:`lqrdob_casadi.analysis.plots.time`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .loop import plot_loops
from .time import _error_floor, method_color

if TYPE_CHECKING:
    from ..tiptilt import JitterSpectrum

__all__ = [
    "AXES",
    "JITTER_FIGURE",
    "STEP_FIGURE",
    "plot_coupling_sweep",
    "plot_input_loops",
    "plot_jitter",
    "plot_steps",
]

AXES = ("tip", "tilt")
STEP_FIGURE = "tiptilt_steps.png"
JITTER_FIGURE = "tiptilt_jitter.png"


def plot_coupling_sweep(comparison, directory) -> list[Path]:
    """``tiptilt_coupling.png`` in ``directory``: alpha against ``m`` per coupling kind, the targets' misses marked."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    kinds = sorted({p.kind for p in comparison.sweep})
    fig = Figure(figsize=(9, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, max(len(kinds), 1), sharey=True, squeeze=False)[0]
    for ax, kind in zip(axes, kinds):
        pts = [p for p in comparison.sweep if p.kind == kind]
        m = np.array([p.m for p in pts])
        for attr, ok, label, style in (
            ("two_axis_alpha", "two_axis_meets_targets", "two-axis DOB-LQR (designed for each m)", "-o"),
            ("pair_alpha", "pair_meets_targets", "two one-axis DOB-LQRs (unchanged)", "-s"),
        ):
            a = np.array([getattr(p, attr) for p in pts])
            (line,) = ax.plot(m, a, style, label=label, markersize=4)
            miss = ~np.array([getattr(p, ok) for p in pts])
            ax.plot(m[miss], a[miss], "x", color=line.get_color(), markersize=9)
        crit = comparison.critical_coupling.get(kind)
        if crit is not None:
            ax.axvline(crit, color="0.5", linestyle=":", label=f"pair misses its targets from m = {crit:.3g}")
        ax.set_title({"symmetric": "M = [[1, m], [m, 1]]", "rotation": "M = [[1, m], [-m, 1]]"}.get(kind, kind))
        ax.set_xlabel("coupling m")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("multiloop disk margin alpha (x: targets missed)")
    path = out / "tiptilt_coupling.png"
    fig.savefig(path, dpi=120)
    return [path]


def plot_input_loops(loops: Mapping[str, tuple], directory, *, lines_hz=()) -> list[Path]:
    """Bode, ``|S|, |T|`` and Nyquist at each input in turn, the other loop closed, of every controller.

    ``loops`` maps a controller's name to its loops at inputs 1 and 2
    (:func:`~lqrdob_casadi.analysis.tiptilt.loops_at_a_time`): the loops whose margins ``analyze``
    prints. A set per input, ``tip_*.png`` and ``tilt_*.png`` (:data:`.loop.FREQUENCY_FIGURES`), each
    with the controllers side by side; the Nyquist plot is the first controller's.

    Parameters
    ----------
    loops : mapping of str to (LoopAnalysis, LoopAnalysis)
        Each controller's loops broken at input 1 and at input 2.
    directory : path
        Created if missing.
    lines_hz : sequence of float
        The vibration lines, dotted on ``|S|`` and ``|T|``.

    Returns
    -------
    list of Path
        The tip figures, then the tilt ones.
    """
    paths = []
    for i, axis in enumerate(AXES):
        at = {name: pair[i] for name, pair in loops.items()}
        where = f"input {i + 1} ({axis}), the other loop closed"
        paths += plot_loops(at, directory, lines_hz=lines_hz, prefix=f"{axis}_", where=where)
    return paths


def plot_steps(runs: Mapping[str, tuple], directory) -> list[Path]:
    """:data:`STEP_FIGURE`: a step on each axis's reference in turn, both axes' positions and controls.

    Parameters
    ----------
    runs : mapping of str to (SimResult, SimResult)
        Each controller's two runs (:func:`~lqrdob_casadi.analysis.tiptilt.step_runs`), the step on
        tip first. The first controller's reference-model positions (``z_r``, ``(N, 2)``) are what the
        positions follow.
    directory : path
        Created if missing.

    Returns
    -------
    list of Path

    Notes
    -----
    A column per driven axis: on top both positions against the reference model's, in the middle the
    undriven axis's ``|z|`` on a log axis (the cross-talk, 1e-7 to 1e-5 of the step: flat at 0 on the
    linear axis above), below both controls. A controller keeps its colour; tip is solid and tilt
    dashed. The first controller is drawn thin on top of the others' wider, paler lines: the two
    designs' driven-axis curves coincide to the pixel, and each must stay visible.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(12, 9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 2, sharex=True, height_ratios=(3, 2, 3))
    styles = ("-", "--")
    for col, driven in enumerate(AXES):
        top, mid, bottom = axes[:, col]
        first = next(iter(runs.values()))[col]
        leaks: list[np.ndarray] = []
        for j, axis in enumerate(AXES):
            ref = first.z_r[:, j]
            top.plot(first.t, ref, color="k", lw=2.5, alpha=0.3, ls=styles[j], label=f"reference model z_r,{axis}")
        for k, (name, pair) in enumerate(runs.items()):
            run = pair[col]
            style = {"color": method_color(name, first=k == 0), "zorder": 10 - k, "lw": 1.2 + 2.0 * k}
            style["alpha"] = 1.0 if k == 0 else 0.5
            for j, axis in enumerate(AXES):
                top.plot(run.t, run.z[:, j], ls=styles[j], label=f"{name}: z_{axis}", **style)
                bottom.plot(run.t, run.u[:, j], ls=styles[j], label=f"{name}: u_{axis}", **style)
            other = 1 - col
            leak = np.abs(run.z[:, other])
            leaks.append(leak)
            mid.semilogy(run.t, leak, ls=styles[other], label=f"{name}: |z_{AXES[other]}|", **style)
        floor = _error_floor(leaks)  # the run starts from rest: its first samples would pull the axis to 1e-20
        if floor is not None:
            mid.set_ylim(bottom=floor)
        top.set_title(f"a unit step on the {driven} reference", fontsize=10)
        top.set_ylabel("position z (rad)")
        mid.set_ylabel(f"undriven |z_{AXES[1 - col]}| (rad)")
        bottom.set_ylabel("control u (V)")
        bottom.set_xlabel("time t (s)")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.4)
            ax.legend(fontsize=7)
    fig.suptitle("Tip-tilt step responses: both axes' positions against the reference model, and both controls")
    path = out / STEP_FIGURE
    fig.savefig(path, dpi=110)
    return [path]


def plot_jitter(spectra: Mapping[str, JitterSpectrum | None], directory) -> list[Path]:
    """:data:`JITTER_FIGURE`: each axis's predicted residual PSD and its cumulative rms, per controller.

    Parameters
    ----------
    spectra : mapping of str to JitterSpectrum or None
        Each controller's :func:`~lqrdob_casadi.analysis.tiptilt.jitter_spectrum` (None: nothing to
        spread, e.g. no ``d`` spectrum), the controller that runs first.
    directory : path
        Created if missing.

    Returns
    -------
    list of Path
        The figure, or none when no controller has a spectrum.

    Notes
    -----
    A column per axis: on top the PSD (steps, one per bin: a line is a spike one bin wide), below
    ``sqrt`` of its integral from 0, which ends at the rms the legend gives (the prediction
    ``analyze`` reports). The spectrum's lines are dotted. The first controller is drawn thin on top
    of the others' wider, paler lines: the two-axis design and the one-axis pair can coincide.
    """
    drawn = {name: s for name, s in spectra.items() if s is not None}
    if not drawn:
        return []
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(12, 8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True)
    for col, axis in enumerate(AXES):
        top, bottom = axes[:, col]
        for k, (name, s) in enumerate(drawn.items()):
            style = {"color": method_color(name, first=k == 0), "zorder": 10 - k, "lw": 1.0 + 2.0 * k}
            style["alpha"] = 1.0 if k == 0 else 0.5
            label = f"{name}: {s.prediction.jitter.per_axis_rad[col] * 1e6:.4g} urad rms"
            top.loglog(s.f_hz, s.psd[:, col] * 1e12, drawstyle="steps-mid", label=label, **style)
            cum = np.sqrt(np.cumsum(s.psd[:, col]) * s.df_hz)
            bottom.semilogx(s.f_hz + s.df_hz / 2, cum * 1e6, label=label, **style)  # at each bin's upper edge
        # A decade below the 1st percentile: the noise's response dips by decades in the last bins below
        # Nyquist, which would stretch the axis over empty decades.
        lows = [np.percentile(p[p > 0], 1) for p in (s.psd[:, col] for s in drawn.values()) if np.any(p > 0)]
        if lows:
            top.set_ylim(bottom=1e12 * min(lows) / 10)
        for fl in next(iter(drawn.values())).lines_hz:
            for ax in (top, bottom):
                ax.axvline(fl, color="tab:gray", lw=0.8, ls=":")
            top.annotate(
                f"{fl:g} Hz",
                (fl, 0.98),
                xycoords=("data", "axes fraction"),
                fontsize=8,
                va="top",
                ha="right",
                rotation=90,
            )
        top.set_title(f"{axis}: predicted residual PSD of the position", fontsize=10)
        top.set_ylabel("PSD (urad^2/Hz)")
        bottom.set_ylabel("cumulative rms from 0 Hz (urad)")
        bottom.set_xlabel("frequency (Hz)")
        for ax in (top, bottom):
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(
        "Tip-tilt jitter: each axis's position under its own realisation of the spectrum and its sensor noise "
        "(dotted: the spectrum's lines)",
        fontsize=10,
    )
    path = out / JITTER_FIGURE
    fig.savefig(path, dpi=110)
    return [path]
