"""The tip-tilt figures of the jitter comparison: residual PSD, cumulative rms, and |S| with the lines.

Matplotlib's object API with the Agg canvas, as :mod:`lqrdob_casadi.analysis.plots.time`, so nothing
touches pyplot's global state. The PSD is Welch's (Hann window, half overlap, at least
:data:`MIN_AVERAGES` segments averaged) of the simulated position after settling; the cumulative
rms is ``sqrt(int_0^f PSD)``, whose value at Nyquist is the residual rms of the table (up to the
window's leakage). The limit (the convex limit's controller, simulated on the same realization) is
drawn in both as a thick black line, so each controller's excess over it can be read where in
frequency it is left. The PSD draws the limit and the :data:`PSD_ROWS` rows of least residual, the
cumulative rms every row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.signal import welch

from ...loop.frequency import default_frequencies
from ...model.scenario.spectrum import Spectrum
from .time import group_by_curve

__all__ = ["JITTER_FIGURES", "plot_jitter", "residual_psd"]

JITTER_FIGURES = ("jitter_psd.png", "jitter_cumulative.png", "jitter_sensitivity.png")
STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)))
LIMIT_STYLE: dict[str, Any] = {"color": "k", "lw": 2.5, "alpha": 0.6, "ls": "-"}  # the yardstick, under the others


# Welch's estimate averages this many half-overlapping segments at least: one segment (a run shorter
# than 1 / resolution_hz) is a raw periodogram, whose every bin scatters by its own size (chi^2 with
# 2 degrees of freedom) and buries one curve under the next.
MIN_AVERAGES = 8
# The PSD figure draws the limit and the best rows only: eight noisy PSDs overlaid hide one another,
# and what it is read for is where the best controllers leave their residual above the limit. Every
# row stays in the cumulative rms, whose curves rise monotonically and stay apart.
PSD_ROWS = 3
# Two rows whose residuals differ by less than this share of the rms are one curve (the spectrum
# DOB-LQR and the augmented LQG can be the same controller): drawn apart, one would hide the other.
SAME_CURVE = 0.01


def residual_psd(z: np.ndarray, Ts: float, *, resolution_hz: float = 0.2):
    """``(f, PSD)`` of ``z`` (one-sided, units^2/Hz) by Welch's method.

    Segments of ``1 / resolution_hz`` s, or shorter when the run holds fewer than
    :data:`MIN_AVERAGES` of them overlapping by half: the average is what makes the estimate smooth
    enough to compare rows (its spread falls as one over the root of the segments averaged).
    """
    nper = min(round(1.0 / (resolution_hz * Ts)), max(2 * z.size // (MIN_AVERAGES + 1), 16), z.size)
    return welch(z, fs=1.0 / Ts, window="hann", nperseg=nper, detrend="constant")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.sqrt(np.mean((a - b) ** 2)) <= SAME_CURVE * np.sqrt(np.mean(a**2)))


def _figure(title):
    fig = Figure(figsize=(10, 6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    fig.suptitle(title)
    return fig, ax


def plot_jitter(cmp, out_dir) -> list[Path]:
    """Write :data:`JITTER_FIGURES` for a :class:`~lqrdob_casadi.selection.jitter.JitterComparison`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    Ts = cmp.runs[0].tuned.controller.Ts
    paths = []

    fig, ax = _figure("Residual position PSD (simulated, after settling; Welch-averaged)")
    fig2, ax2 = _figure("Cumulative residual rms from low frequency")
    curves: list[tuple[str, np.ndarray, float, dict[str, Any]]] = [
        (run.name, run.z, run.residual_rms, {"ls": STYLES[i % len(STYLES)]}) for i, run in enumerate(cmp.runs)
    ]
    lim = getattr(cmp, "limit", None)
    if lim is not None and lim.simulated_z is not None:
        curves.append(("limit (convex, any controller)", lim.simulated_z, lim.simulated_residual_rms, LIMIT_STYLE))
    rows = {c[0]: c for c in curves[: len(cmp.runs)]}
    groups = group_by_curve(list(rows), lambda k, n: _same(rows[k][1], rows[n][1]))
    groups |= {c[0]: [c[0]] for c in curves[len(cmp.runs) :]}  # the limit: its own curve
    best = set(sorted((k for k in rows if k in groups), key=lambda k: rows[k][2])[:PSD_ROWS])
    lows: list[float] = []
    for name, z, rms, style in curves:
        if name not in groups:
            continue  # on another row's curve: named in its legend entry
        who = "; ".join(groups[name]) + (" (curves coincide)" if len(groups[name]) > 1 else "")
        f, P = residual_psd(z, Ts)
        if name in best or style is LIMIT_STYLE:
            ax.loglog(f[1:], P[1:] * 1e12, label=f"{who}: {rms * 1e6:.2f} urad rms", **style)
            lows.append(float(np.percentile(P[1:], 1)) * 1e12)
        cum = np.sqrt(np.cumsum(P) * (f[1] - f[0]))
        ax2.loglog(f[1:], cum[1:] * 1e6, label=who, **style)  # log: the runs span two decades
    ax.set(xlabel="frequency (Hz)", ylabel="PSD (urad^2/Hz)")
    if lows and min(lows) > 0:
        # A decade below the drawn PSDs' 1st percentiles: a loop with a zero at Nyquist dips to 1e-12
        # in the last bin, which stretched the axis over five empty decades.
        ax.set_ylim(bottom=min(lows) / 10)
    hidden = [n for k, names in groups.items() if k in rows and k not in best for n in names]
    if hidden:
        ax.set_title(
            f"the {len(best)} curves of least residual; not drawn (every row is in {JITTER_FIGURES[1]}): "
            + "; ".join(hidden),
            fontsize=8,
            wrap=True,
        )
    ax2.set(xlabel="frequency (Hz)", ylabel="cumulative rms (urad)")
    for a in (ax, ax2):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    for name, fg in zip(JITTER_FIGURES[:2], (fig, fig2)):
        fg.savefig(out / name, dpi=110)
        paths.append(out / name)

    fig3, ax3 = _figure("|S| at the plant input, with the disturbance lines")
    f = default_frequencies(Ts, 2000, decades=4)
    for i, run in enumerate(cmp.runs):
        S = run.tuned.analysis.loop.response(f).S
        ax3.semilogx(f, 20 * np.log10(np.abs(S)), ls=STYLES[i % len(STYLES)], label=run.name)
    ax3.axhline(
        cmp.targets.peak_sensitivity_db,
        color="k",
        lw=0.8,
        ls=":",
        label=f"target {cmp.targets.peak_sensitivity_db:g} dB",
    )
    for sig in {id(s): s for s in (cmp.scenario.d, *cmp.scenario.w) if isinstance(s, Spectrum)}.values():
        for fl, _ in sig.lines:
            ax3.axvline(fl, color="tab:gray", lw=1.0, alpha=0.6)
            ax3.annotate(f"{fl:g} Hz", (fl, 0.98), xycoords=("data", "axes fraction"), fontsize=8, ha="left", va="top")
        if sig.floor > 0:
            ax3.axvspan(sig.f_min, sig.f_max, color="tab:gray", alpha=0.08, label="1/f^slope floor band")
    ax3.set(xlabel="frequency (Hz)", ylabel="|S| (dB)")
    ax3.grid(True, which="both", alpha=0.3)
    ax3.legend(fontsize=8)
    fig3.savefig(out / JITTER_FIGURES[2], dpi=110)
    paths.append(out / JITTER_FIGURES[2])
    return paths
