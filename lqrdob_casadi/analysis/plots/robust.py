"""Figures of a robustness study: histograms of the measures, the stable/spec regions over two parameters.

Numpy and matplotlib on the rows of :func:`lqrdob_casadi.analysis.robust.study.run_robust`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..robust.engine import Job, nominal_values

__all__ = ["influence", "plot_study"]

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
    """The two varying continuous parameters that move the outcome most (|Spearman| with rho, the
    margins, or a failing spec as 0/1).

    ``delay`` takes two values: the regions figure has a panel per latency instead.
    """
    params = [p for p in job.spread.parameter_names() if p != "delay" and np.ptp([r[p] for r in rows]) > 0]
    # rho sits on the reference model's pole for every stable plant: the margins tell plants apart.
    keys = [k for k in ("rho", "delay_margin_samples", "peak_sensitivity_db") if k in rows[0]]
    score = {p: max(influence(rows, params, k)[p] for k in keys) for p in params}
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
        bins = min(50, max(10, int(np.sqrt(max(ok.sum(), 1)))))
        if ok.any():
            ax.hist(v[ok], bins=bins, color="#4c72b0", edgecolor="white", label="samples")
        bound = dict(job.spread.spec.bounds).get(key)
        if bound is not None and ok.any():
            lo, hi = v[ok].min(), v[ok].max()
            span = max(hi - lo, 1e-12 * max(abs(hi), 1.0))
            if lo - 2 * span <= bound <= hi + 2 * span:  # in view next to the data: draw it
                ax.axvline(bound, color="#c44e52", linestyle="--", label=f"spec {bound:g}")
            else:  # far away: a line there would squeeze the data into one bar
                side = "above" if bound > hi else "below"
                ax.plot(
                    [], [], color="#c44e52", linestyle="--", label=f"spec {bound:g}: off the axis, {side} every sample"
                )
            ax.legend(fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        why = _missing(job, rows, key, ok)
        ax.set_title(f"{key}: {n} samples" + "".join(f", {k} {w}" for w, k in why.items()), fontsize=10)
        if not ok.any():  # an empty panel says why it is empty, not only its title
            ax.text(
                0.5,
                0.5,
                "no sample to count:\n" + "\n".join(f"{k} {w}" for w, k in why.items()),
                transform=ax.transAxes,
                ha="center",
                va="center",
                fontsize=10,
            )
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useMathText=True)
        p = folder / f"robust_{key}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    two = _two_parameters(job, rows)
    if len(two) == 2:
        paths.append(_regions(job, rows, two, folder, plt))
    return paths


def _missing(job: Job, rows: list[dict], key: str, ok: np.ndarray) -> dict[str, int]:
    """Why ``key`` is undefined in the rows it is not finite in: ``{reason: count}``, largest first.

    A run that diverged, an unstable loop (no margin: nothing to measure), and a run that did not
    settle within its length (stable and bounded, the 2 % band not held by the end) are three
    different findings: one "diverged or undefined" count hid the last behind the first.
    """
    why: dict[str, int] = {}
    t_end = getattr(getattr(getattr(job, "config", None), "scenario", None), "duration", None)
    run = f"the {t_end:g} s run" if t_end is not None else "the run"
    for r, good in zip(rows, ok):
        if good:
            continue
        if np.isfinite(r.get("diverged_at", np.nan)):
            w = "diverged"
        elif not r.get("stable", True):
            w = "unstable (rho >= 1)"
        elif key.endswith("settling_time"):
            w = f"not settled within {run}"
        else:
            w = "undefined"
        why[w] = why.get(w, 0) + 1
    return dict(sorted(why.items(), key=lambda kv: -kv[1]))


def _axis_label(name: str) -> str:
    """A drawn parameter with its unit, from the config's schema (``K`` -> ``K (rad/s^2/V)``)."""
    from ...model.schema import SCHEMA

    if name == "F":
        return "F, the uncertainty's gain (-)"
    unit = next((k.unit for k in SCHEMA if k.section == "axis" and k.key == name), None)
    if unit is None:  # an entry of A1 or B1: the perturbed value, in that entry's own unit
        return f"{name} (value of the entry)"
    return f"{name} ({unit})"


def _regions(job: Job, rows, two, folder, plt) -> Path:
    px, py = two
    delays = sorted({r["delay"] for r in rows})
    fig, axes = plt.subplots(
        1,
        len(delays),
        figsize=(5.2 * len(delays) + 1.2, 5.0),
        layout="constrained",
        sharex=True,
        sharey=True,
        squeeze=False,
    )
    nom = nominal_values(job)
    for ax, dl in zip(axes[0], delays):
        sub = [r for r in rows if r["delay"] == dl]
        x = np.array([r[px] for r in sub], float)
        y = np.array([r[py] for r in sub], float)
        stable = np.array([r["stable"] for r in sub])
        passes = np.array([r["passes_spec"] for r in sub])
        groups = [
            (passes, "#55a868", "o", "stable, passes spec"),
            (stable & ~passes, "#dd8452", "s", "stable, fails spec"),
            (~stable, "#c44e52", "x", "unstable (rho >= 1)"),
        ]
        for mask, color, marker, label in groups:
            if mask.any():
                ax.scatter(
                    x[mask], y[mask], s=14, c=color, marker=marker, label=f"{label}: {int(mask.sum())}", alpha=0.8
                )
        if dl == job.controller.latency:
            # The certified set A1 + D2 F E1 (|F| <= 1) moves no K, a, b, T: in this plane it is the
            # nominal point, or the segment |F| <= 1 at it when F is one of the axes.
            cx = [-1.0, 1.0] if px == "F" else [nom.get(px, np.nan)] * 2
            cy = [-1.0, 1.0] if py == "F" else [nom.get(py, np.nan)] * 2
            if "F" in (px, py):
                ax.plot(cx, cy, color="black", lw=3, label="certified set (D2 F E1, |F| <= 1)")
            else:
                ax.plot(
                    cx[:1],
                    cy[:1],
                    marker="*",
                    markersize=16,
                    color="black",
                    linestyle="none",
                    label="certified set (D2 F E1, |F| <= 1):\nthe nominal plant in this plane",
                )
        ax.set_xlabel(_axis_label(px))
        ax.set_title(f"plant latency delay = {dl}: {len(sub)} plants", fontsize=10)
        # Under the panel: inside it, any place covers some of the points it describes.
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    axes[0][0].set_ylabel(_axis_label(py))
    fig.suptitle(f"{len(rows)} drawn plants over the two most influential parameters", fontsize=11)
    p = folder / "robust_regions.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p
