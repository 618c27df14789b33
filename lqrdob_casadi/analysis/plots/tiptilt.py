"""The tip-tilt comparison's figure: multiloop disk margin against the coupling, two-axis design and one-axis pair."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_coupling_sweep"]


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
