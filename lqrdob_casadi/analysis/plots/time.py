"""Figures like the paper's Figs. 3-5: position, speed and disturbance estimate of several runs.

Each figure has the responses with the reference on top and, below, the error on a log scale: on
the paper's scenario the runs differ by 1e-5 to 1e-2 rad, which no linear axis shows. Matplotlib's
object API with the Agg canvas is used, so importing this module never touches pyplot's global
state or needs a display.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...errors import LqrdobError
from ..metrics import step_info

__all__ = ["plot_runs", "FIGURES"]

FIGURES = ("fig3_position.png", "fig4_speed.png", "fig5_disturbance.png", "fig6_control.png")
MAX_POINTS = 20_000  # per line: the signals are smooth far below the 5 kHz sample rate
# A method keeps its colour from run to run and figure to figure: the proposed design (the first
# run) is always blue, the baselines have theirs, and any other name gets one from a hash of it.
METHOD_COLORS = {
    "LQR + DOB, H-inf": "tab:orange",
    "DOB L2-Linf, K = 0": "tab:green",
    "no observer, L = 0": "tab:red",
    "continuous LMI K": "tab:purple",
}
OTHER_COLORS = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
# Runs can overlap to the pixel (the H-infinity baseline and the proposed design do): a line style
# each keeps every run visible, and the first (proposed) run is drawn on top.
STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)), (0, (3, 1, 1, 1, 1, 1)))
# The transient window: this many reference-model settling times (the full run is the right panel).
WINDOW_SETTLING_TIMES = 3.0


def method_color(name: str, first: bool = False) -> str:
    """The colour of a method: blue for the proposed design, fixed ones for the baselines."""
    if first:
        return "tab:blue"
    if name in METHOD_COLORS:
        return METHOD_COLORS[name]
    return OTHER_COLORS[zlib.crc32(name.encode()) % len(OTHER_COLORS)]


def _stride(n: int) -> slice:
    return slice(None, None, max(1, n // MAX_POINTS))


def _window(res) -> float:
    """End of the transient window: a few settling times of the reference model, within the run."""
    t_end = float(res.t[-1])
    try:
        info = step_info(res.t, res.z_r)
        ts = info.settling_time
    except LqrdobError:  # no step in the reference (e.g. r = 0): show the whole run
        return t_end
    if not np.isfinite(ts) or ts <= 0:
        return t_end
    return min(t_end, WINDOW_SETTLING_TIMES * ts)


# Two runs are one curve when they differ by less than this share of the plot's span (top panel,
# well under a pixel of a 7-inch figure) and of each other's error (bottom panel, a log axis: a
# pixel is a few percent): drawn apart, the later one would be listed in the legend and invisible.
SAME_CURVE_SPAN, SAME_CURVE_ERROR = 2e-4, 0.02
# A figure without an error panel (u(t)) has only its linear axis: there a pixel of the 5-inch panel
# at 110 dpi, about 1/450 of the span, is what tells two curves apart.
SAME_CURVE_PIXEL = 2e-3


def _same_curve(a, b, ref, span: float, floor: float, *, alone: bool = False) -> bool:
    if a.shape != b.shape:
        return False
    gap = np.abs(a - b)
    if alone:
        return bool(np.max(gap) <= SAME_CURVE_PIXEL * span)
    if np.max(gap) > SAME_CURVE_SPAN * span:
        return False
    err = np.maximum(np.maximum(np.abs(a - ref), np.abs(b - ref)), floor)
    return bool(np.percentile(gap / err, 99) < SAME_CURVE_ERROR)


def _curves(runs, signal, reference, *, alone: bool = False) -> dict[str, list[str]]:
    """Each run to draw, with the names of the later runs that lie on it (drawn once, named together)."""
    first = next(iter(runs.values()))
    ref = signal(first) if alone else reference(first)
    span = float(np.ptp(ref)) or float(np.max(np.abs(ref))) or 1.0
    late = first.t >= 0.1  # the observers' start, where every run differs, is left out of the floor
    errs = [np.abs(signal(r) - reference(r))[late] for r in runs.values()]
    typical = [np.percentile(e[e > 0], 5) for e in errs if np.any(e > 0)]
    floor = 0.1 * min(typical) if typical else 0.0
    return group_by_curve(
        list(runs),
        lambda k, n: _same_curve(signal(runs[k]), signal(runs[n]), reference(runs[k]), span, floor, alone=alone),
    )


def group_by_curve(names, same) -> dict[str, list[str]]:
    """Each name to draw, with the later names whose curve ``same(drawn, later)`` says lies on it.

    One legend entry then names them together and the curve is drawn once: a run hidden under another's
    line would otherwise be listed in the legend and invisible (the time plots and the loop plots alike).
    """
    kept: dict[str, list[str]] = {}
    for name in names:
        host = next((k for k in kept if same(k, name)), None)
        if host is None:
            kept[name] = [name]
        else:
            kept[host].append(name)
    return kept


def _label(names: list[str]) -> str:
    return names[0] if len(names) == 1 else "; ".join(names) + " (curves coincide)"


def _figure(title: str, split: bool):
    fig = Figure(figsize=(14 if split else 10, 7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2 if split else 1, sharex="col", height_ratios=(3, 2), squeeze=False)
    fig.suptitle(title)
    return fig, axes


def _error_axis(ax, label: str) -> None:
    ax.set_yscale("log")
    ax.set_ylabel(label)
    ax.set_xlabel("time t (s)")
    ax.grid(True, which="major", alpha=0.4)


# The error axis reaches at most this many decades below the smallest run's rms error.
FLOOR_DECADES_BELOW_RMS = 3


def _error_floor(errors) -> float | None:
    """The log error axis' lower limit: a decade below the smallest typical error (5th percentile of
    the nonzero values), but no more than :data:`FLOOR_DECADES_BELOW_RMS` decades below the smallest
    run's rms.

    Zero crossings dip to 0 on a log axis, and a stretch of round-off (an estimate at 1e-16 before a
    disturbance starts) pulls the percentile down to it: the axis then ran to 1e-17, squeezing the
    errors that matter into its top decades. The rms is what the tables report, so a few decades
    below it is the smallest error worth reading.
    """
    errors = [e for e in errors if np.any(e > 0)]
    if not errors:
        return None
    typical = min(float(np.percentile(e[e > 0], 5)) for e in errors)
    rms = min(float(np.sqrt(np.mean(e**2))) for e in errors)
    return float(10 ** max(np.floor(np.log10(typical)) - 1, np.floor(np.log10(rms)) - FLOOR_DECADES_BELOW_RMS))


def _panel(runs, signal, reference, ref_label, title, ylabel, elabel, path, window):
    t_end = float(next(iter(runs.values())).t[-1])
    split = window < 0.8 * t_end
    fig, axes = _figure(title, split)
    errors = []
    curves = _curves(runs, signal, reference)
    for col in range(axes.shape[1]):
        top, bottom = axes[0, col], axes[1, col]
        t_max = window if split and col == 0 else t_end
        first = next(iter(runs.values()))
        keep = first.t <= t_max
        k = _stride(int(keep.sum()))
        top.plot(first.t[keep][k], reference(first)[keep][k], color="k", lw=2.5, alpha=0.35, label=ref_label, zorder=1)
        for i, ((name, res), style) in enumerate(zip(runs.items(), STYLES)):
            if name not in curves:
                continue  # on another run's curve: named in its legend entry
            keep = res.t <= t_max
            y, err = signal(res)[keep], np.abs(signal(res) - reference(res))[keep]
            z = 10 - i  # the first run on top
            color = method_color(name, i == 0)
            label = _label(curves[name])
            top.plot(res.t[keep][k], y[k], color=color, ls=style, lw=1.4, label=label, zorder=z)
            bottom.plot(res.t[keep][k], err[k], color=color, ls=style, lw=1.0, label=label, zorder=z)
            errors.append(err[res.t[keep] >= 0.1])
        top.set_ylabel(ylabel)
        top.grid(True, alpha=0.4)
        if split:
            top.set_title(
                f"the transient, 0 to {t_max:.3g} s" if col == 0 else f"the whole run, 0 to {t_end:.3g} s", fontsize=10
            )
        _error_axis(bottom, elabel)
        floor = _error_floor(errors)
        if floor is not None:
            bottom.set_ylim(bottom=floor)
    # Below the axes, in rows: inside them it always covers some curve of one of the figures.
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    fig.savefig(path, dpi=110)
    return path


def _control(runs, title, path, window, u_max):
    """u(t) of every run, and the actuator limit where one is set."""
    t_end = float(next(iter(runs.values())).t[-1])
    split = window < 0.8 * t_end
    fig = Figure(figsize=(14 if split else 10, 5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2 if split else 1, squeeze=False)[0]
    fig.suptitle(title)
    curves = _curves(runs, lambda r: r.u_applied, lambda r: np.zeros_like(r.u_applied), alone=True)
    for col, ax in enumerate(axes):
        t_max = window if split and col == 0 else t_end
        for i, ((name, res), style) in enumerate(zip(runs.items(), STYLES)):
            if name not in curves:
                continue  # on another run's curve: named in its legend entry
            keep = res.t <= t_max
            k = _stride(int(keep.sum()))
            ax.plot(
                res.t[keep][k],
                res.u_applied[keep][k],
                color=method_color(name, i == 0),
                ls=style,
                lw=1.2,
                label=_label(curves[name]),
                zorder=10 - i,
            )
        if np.isfinite(u_max):
            for sign in (1, -1):
                ax.axhline(sign * u_max, color="k", ls="--", lw=1.0, label="limit u_max" if sign > 0 else None)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("control u (V)")
        ax.grid(True, alpha=0.4)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    fig.savefig(path, dpi=110)
    return path


def plot_runs(
    runs: Mapping[str, object],
    folder,
    *,
    state_names=("position", "speed"),
    paper: bool = False,
    u_max: float = math.inf,
) -> list[Path]:
    """Write the four figures of ``runs`` (name -> SimResult) into ``folder`` as PNG.

    Parameters
    ----------
    runs : mapping of str to SimResult
        Runs of the same scenario; the first one's reference model is drawn as the reference.
    folder : path
        Created if missing.
    state_names : sequence of str
        The axis' state names, to find the speed.
    paper : bool
        The runs are of a paper preset: the titles name the paper's figure they reproduce.
    u_max : float
        The actuator limit, drawn in the control figure (``inf``: none).

    Returns
    -------
    list of Path
        ``fig3_position.png``, ``fig4_speed.png``, ``fig5_disturbance.png``, ``fig6_control.png``. When
        the run is much longer than the transient (a few settling times of the reference model), each
        figure has the transient on the left and the whole run on the right.
    """
    if not runs:
        raise ValueError("plot_runs needs at least one run")
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    iv = list(state_names).index("speed") if "speed" in state_names else 1
    pos, speed, dist, control = (out / f for f in FIGURES)
    window = _window(next(iter(runs.values())))

    def cf(n):
        return f" (cf. the paper's Fig. {n})" if paper else ""

    return [
        _panel(
            runs,
            lambda r: r.z,
            lambda r: r.z_r,
            "reference model z_r",
            f"Position tracking the reference{cf(3)}",
            "position z (rad)",
            "|z - z_r| (rad)",
            pos,
            window,
        ),
        _panel(
            runs,
            lambda r: r.x[:, iv],
            lambda r: r.xr[:, iv],
            "reference speed",
            f"Speed tracking the reference speed{cf(4)}",
            "speed (rad/s)",
            "|speed error| (rad/s)",
            speed,
            window,
        ),
        _panel(
            runs,
            lambda r: r.d_hat,
            lambda r: r.d,
            "disturbance d",
            f"Disturbance and its estimates{cf(5)}",
            "d and its estimate d_hat (V)",
            "|d - d_hat| (V)",
            dist,
            window,
        ),
        _control(
            runs,
            "Control applied u(t)" + (" and the actuator limit" if np.isfinite(u_max) else ""),
            control,
            window,
            u_max,
        ),
    ]
