"""Figures like the paper's Figs. 3-5: position, speed and disturbance estimate of several runs.

Each figure has the responses with the reference on top and, below, the error on a log scale: on
the paper's scenario the runs differ by 1e-5 to 1e-2 rad, which no linear axis shows. Matplotlib's
object API with the Agg canvas is used, so importing this module never touches pyplot's global
state or needs a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_runs", "FIGURES"]

FIGURES = ("fig3_position.png", "fig4_speed.png", "fig5_disturbance.png")
MAX_POINTS = 20_000  # per line: the signals are smooth far below the 5 kHz sample rate
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
# Runs can overlap to the pixel (the H-infinity baseline and the proposed design do): a line style
# each keeps every run visible, and the first (proposed) run is drawn on top.
STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)), (0, (3, 1, 1, 1, 1, 1)))


def _stride(n: int) -> slice:
    return slice(None, None, max(1, n // MAX_POINTS))


def _figure(title: str):
    fig = Figure(figsize=(10, 7), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    fig.suptitle(title)
    return fig, top, bottom


def _error_axis(ax, label: str) -> None:
    ax.set_yscale("log")
    ax.set_ylabel(label)
    ax.set_xlabel("time t (s)")
    ax.grid(True, which="major", alpha=0.4)


def _panel(runs, signal, reference, ref_label, title, ylabel, elabel, path):
    fig, top, bottom = _figure(title)
    first = next(iter(runs.values()))
    k = _stride(first.t.size)
    top.plot(first.t[k], reference(first)[k], color="k", lw=2.5, alpha=0.35, label=ref_label, zorder=1)
    errors = []
    for i, ((name, res), color, style) in enumerate(zip(runs.items(), COLORS, STYLES)):
        y, err = signal(res), np.abs(signal(res) - reference(res))
        z = 10 - i  # the first run on top
        top.plot(res.t[k], y[k], color=color, ls=style, lw=1.4, label=name, zorder=z)
        bottom.plot(res.t[k], err[k], color=color, ls=style, lw=1.0, label=name, zorder=z)
        errors.append(err[res.t >= 0.1])
    top.set_ylabel(ylabel)
    top.grid(True, alpha=0.4)
    # Below the axes, in rows: inside them it always covers some curve of one of the three figures.
    fig.legend(*top.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    _error_axis(bottom, elabel)
    # The floor: a decade below the smallest typical error; zero crossings dip to 0 on a log axis.
    typical = [np.percentile(e[e > 0], 5) for e in errors if np.any(e > 0)]
    if typical:
        bottom.set_ylim(bottom=10 ** np.floor(np.log10(min(typical)) - 1))
    fig.savefig(path, dpi=110)
    return path


def plot_runs(runs: Mapping[str, object], folder, *, state_names=("position", "speed")) -> list[Path]:
    """Write the three figures of ``runs`` (name -> SimResult) into ``folder`` as PNG.

    Parameters
    ----------
    runs : mapping of str to SimResult
        Runs of the same scenario; the first one's reference model is drawn as the reference.
    folder : path
        Created if missing.
    state_names : sequence of str
        The axis' state names, to find the speed.

    Returns
    -------
    list of Path
        ``fig3_position.png``, ``fig4_speed.png``, ``fig5_disturbance.png``.
    """
    if not runs:
        raise ValueError("plot_runs needs at least one run")
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    iv = list(state_names).index("speed") if "speed" in state_names else 1
    pos, speed, dist = (out / f for f in FIGURES)
    return [
        _panel(
            runs, lambda r: r.z, lambda r: r.z_r, "reference model z_r",
            "Position tracking the reference (cf. the paper's Fig. 3)", "position z (rad)", "|z - z_r| (rad)", pos,
        ),
        _panel(
            runs, lambda r: r.x[:, iv], lambda r: r.xr[:, iv], "reference speed",
            "Speed tracking the reference speed (cf. Fig. 4)", "speed (rad/s)", "|speed error| (rad/s)", speed,
        ),
        _panel(
            runs, lambda r: r.d_hat, lambda r: r.d, "disturbance d",
            "Disturbance and its estimates (cf. Fig. 5)", "d and its estimate d_hat (V)", "|d - d_hat| (V)", dist,
        ),
    ]
