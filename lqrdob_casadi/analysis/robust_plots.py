"""Figures of a robustness study: histograms of the measures, the stable/spec regions over two parameters.

Numpy and matplotlib on the rows of :func:`lqrdob_casadi.analysis.robust.run_robust`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .engine import Job, nominal_values

__all__ = ["plot_study", "influence"]

HISTOGRAMS = (
    ("settling_time", "position settling time (2 %), s"),
    ("tracking_rms", "tracking RMS |z - z_r|, rad"),
    ("delay_margin_samples", "delay margin, samples"),
)


def influence(rows: list[dict], params: list[str], key: str = "rho") -> dict[str, float]:
    """``|Spearman rank correlation|`` of each varying parameter with ``key`` (0 for a fixed one)."""
    y = np.array([r[key] for r in rows], float)
    out = {}
    for p in params:
        x = np.array([r[p] for r in rows], float)
        if np.ptp(x) == 0 or np.ptp(y) == 0 or len(rows) < 3:
            out[p] = 0.0
            continue
        rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
        out[p] = float(abs(np.corrcoef(rx, ry)[0, 1]))
    return out


def _two_parameters(job: Job, rows: list[dict]) -> list[str]:
    """The two varying parameters that move the outcome most (rho; then a failing spec as 0/1)."""
    params = [p for p in job.spread.parameter_names() if np.ptp([r[p] for r in rows]) > 0]
    score = influence(rows, params, "rho")
    fails = np.array([not r["passes_spec"] for r in rows], float)
    if 0 < fails.sum() < len(rows):
        for p, v in influence([dict(r, _fail=f) for r, f in zip(rows, fails)], params, "_fail").items():
            score[p] = max(score[p], v)
    return sorted(params, key=lambda p: (-score[p], params.index(p)))[:2]


def plot_study(job: Job, rows: list[dict], folder) -> list[Path]:
    """Write ``robust_<measure>.png`` histograms and ``robust_regions.png``; return the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    n = len(rows)
    for key, label in HISTOGRAMS:
        if not rows or key not in rows[0]:
            continue
        v = np.array([r[key] for r in rows], float)
        ok = np.isfinite(v)
        fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        if ok.any():
            ax.hist(v[ok], bins=min(50, max(10, int(np.sqrt(ok.sum())))), color="#4c72b0", edgecolor="white")
        bound = dict(job.spread.spec.bounds).get(key)
        if bound is not None:
            ax.axvline(bound, color="#c44e52", linestyle="--", label=f"spec {bound:g}")
            ax.legend()
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        missing = f", {int((~ok).sum())} diverged or undefined" if (~ok).any() else ""
        ax.set_title(f"{key}: {n} samples{missing}", fontsize=10)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useMathText=True)
        p = folder / f"robust_{key}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    two = _two_parameters(job, rows)
    if len(two) == 2:
        paths.append(_regions(job, rows, two, folder, plt))
    return paths


def _regions(job: Job, rows, two, folder, plt) -> Path:
    px, py = two
    x = np.array([r[px] for r in rows], float)
    y = np.array([r[py] for r in rows], float)
    stable = np.array([r["stable"] for r in rows])
    passes = np.array([r["passes_spec"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
    groups = [
        (passes, "#55a868", "o", "stable, passes spec"),
        (stable & ~passes, "#dd8452", "s", "stable, fails spec"),
        (~stable, "#c44e52", "x", "unstable (rho >= 1)"),
    ]
    for mask, color, marker, label in groups:
        if mask.any():
            ax.scatter(x[mask], y[mask], s=12, c=color, marker=marker, label=f"{label}: {int(mask.sum())}", alpha=0.8)
    nom = nominal_values(job)
    # The certified set A1 + D2 F E1 (|F| <= 1) moves no K, a, b, T and no delay: in this plane it is
    # the nominal point (for a gain on F it is the interval |F| <= 1 at the nominal plant).
    cx = [nom.get(px, np.nan)] if px != "F" else [-1.0, 1.0]
    cy = [nom.get(py, np.nan)] if py != "F" else [-1.0, 1.0]
    if len(cx) == 2 or len(cy) == 2:
        ax.plot(np.broadcast_to(cx, 2), np.broadcast_to(cy, 2), color="black", lw=3, label="certified set (D2 F E1, |F| <= 1)")
    else:
        ax.plot(cx, cy, marker="*", markersize=16, color="black", linestyle="none",
                label="certified set (D2 F E1, |F| <= 1):\nthe nominal plant in this plane")
    ax.set_xlabel(px)
    ax.set_ylabel(py)
    ax.set_title(f"{len(rows)} drawn plants, over the two most influential parameters", fontsize=10)
    ax.legend(fontsize=8, loc="best", framealpha=0.9)
    p = folder / "robust_regions.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p
