"""Figures of a two-axis fit: the 2x2 Bode of data against model, or both outputs measured and simulated.

Matplotlib's object API on the Agg canvas (no pyplot state), as :mod:`.fit`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...model.fit.coupled import CoupledFit
from ...model.fit.measured2 import MeasuredResponse2
from .fit import MAX_POINTS

__all__ = ["plot_coupled"]


def _title(result: CoupledFit) -> str:
    parts = [
        f"{a} {f.model} (" + ", ".join(f"{k} = {v:.4g}" for k, v in f.params.items() if v is not None) + ")"
        for a, f in result.axes.items()
    ]
    return f"{result.data.source}: " + "; ".join(parts) + f"; m12 = {result.m[0]:.4g}, m21 = {result.m[1]:.4g}"


def plot_coupled(result: CoupledFit, directory: str | Path) -> list[Path]:
    """Write the figure of ``result`` into ``directory``; return its path."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    data = result.data
    fig = Figure(figsize=(13, 10), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(_title(result), fontsize=10)
    if isinstance(data, MeasuredResponse2):
        fd = data.frequency_hz
        fg = np.logspace(np.log10(fd[0]), np.log10(fd[-1]), 800)
        G = result.response(2j * np.pi * fg)
        axs = fig.subplots(4, 2, sharex=True)
        for i in range(2):
            for j in range(2):
                mag, ph = axs[2 * i, j], axs[2 * i + 1, j]
                ph_fit = np.degrees(np.unwrap(np.angle(G[:, i, j])))
                ph_data = np.degrees(np.unwrap(np.angle(data.H[:, i, j])))
                ph_data += 360 * np.round((np.interp(fd[0], fg, ph_fit) - ph_data[0]) / 360)
                mag.semilogx(fd, 20 * np.log10(np.abs(data.H[:, i, j])), ".", color="tab:blue", ms=3, label="data")
                mag.semilogx(fg, 20 * np.log10(np.abs(G[:, i, j])), color="tab:orange", lw=1.4, label="fit")
                ph.semilogx(fd, ph_data, ".", color="tab:blue", ms=3)
                ph.semilogx(fg, ph_fit, color="tab:orange", lw=1.4)
                mag.set_title(f"input {j + 1} -> output {i + 1}", fontsize=10)
                mag.set_ylabel("|G| (dB)")
                ph.set_ylabel("phase (deg)")
                for ax in (mag, ph):
                    ax.grid(True, which="both", alpha=0.35)
        axs[0, 0].legend(loc="best")
        for ax in axs[-1]:
            ax.set_xlabel("frequency (Hz)")
        name = "fit_bode_2x2.png"
    else:
        k = slice(None, None, max(1, data.t.size // MAX_POINTS))
        y_sim = result.model_output()
        axs = fig.subplots(2, 2, sharex=True, height_ratios=(3, 2))
        for i in range(2):
            top, bottom = axs[0, i], axs[1, i]
            top.plot(data.t[k], data.y[k, i], color="tab:blue", lw=1.0, label=f"measured y{i + 1}")
            top.plot(data.t[k], y_sim[k, i], color="tab:orange", lw=1.0, ls="--", label="simulated")
            bottom.plot(data.t[k], (data.y[:, i] - y_sim[:, i])[k], color="tab:gray", lw=0.6)
            top.set_ylabel(f"y{i + 1} (rad)")
            bottom.set_ylabel(f"residual y{i + 1} - y_sim (rad)")
            bottom.set_xlabel("time t (s)")
            top.legend(loc="best")
            for ax in (top, bottom):
                ax.grid(True, alpha=0.35)
        name = "fit_time_2x2.png"
    path = d / name
    fig.savefig(path, dpi=100)
    return [path]
