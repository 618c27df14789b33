"""Figures of the sampled loop: Bode of ``L`` with its margins, ``|S|`` and ``|T|`` with the vibration
lines, and the Nyquist plot of ``L`` with the disk the balanced disk margin keeps it out of.

Matplotlib's object API with the Agg canvas, as in :mod:`lqrdob_casadi.analysis.plots.time`: no pyplot
state, no display needed.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ...loop.margins import LoopAnalysis
from .time import STYLES, group_by_curve, method_color

__all__ = ["FREQUENCY_FIGURES", "plot_loops"]

FREQUENCY_FIGURES = ("bode_L.png", "sensitivity.png", "nyquist_L.png")


def _db(v):
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(v))


def _fig(rows: int, title: str, size=(10, 7)):
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title)
    return fig, axes


def _fmin(loops) -> float:
    """Left edge of the plots: 0.1 Hz, or a decade below the lowest crossover or line."""
    fc = [a.crossover_hz for a in loops.values() if np.isfinite(a.crossover_hz)]
    return min([0.1] + [f / 10 for f in fc])


def _bode(loops: Mapping[str, LoopAnalysis], path: Path, where: str) -> None:
    fig, (mag, ph) = _fig(2, f"Loop gain L of the sampled loop, broken at {where}")
    groups = _groups(loops)  # S = 1 / (1 + L): the same S and T is the same L
    for i, ((name, a), style) in enumerate(zip(loops.items(), STYLES)):
        if name not in groups:
            continue  # on another loop's curves: named in its legend entry
        color = method_color(name, first=i == 0)
        r = a.response
        z = 10 - i
        gm = "none" if a.gain_margin_db is None else f"{a.gain_margin_db:.1f} dB"
        who = "; ".join(groups[name]) + (" (curves coincide)" if len(groups[name]) > 1 else "")
        dm = f"{a.delay_margin_samples:.3g}"
        label = f"{who}: PM {a.phase_margin_deg:.1f}°, DM {dm} sample{'' if dm == '1' else 's'}, GM {gm}"
        mag.semilogx(r.f, _db(r.L), color=color, ls=style, lw=1.4, label=label, zorder=z)
        phase = np.degrees(np.unwrap(np.angle(r.L)))
        phase -= 360 * np.round((phase[0] + 90) / 360)  # low frequencies near -90 deg (the observer's integrator)
        ph.semilogx(r.f, phase, color=color, ls=style, lw=1.4, zorder=z)
        arrow = {"arrowstyle": "<->", "color": color, "lw": 1.2}
        if np.isfinite(a.crossover_hz):  # the phase margin: from -180 deg up to the phase at the crossover
            fc = a.crossover_hz
            pc = float(np.interp(np.log(fc), np.log(r.f), phase))
            mag.plot([fc], [0], "o", color=color, zorder=z)
            ph.annotate("", xy=(fc, pc), xytext=(fc, pc - a.phase_margin_deg), arrowprops=arrow)
        fg = a.phase_crossover_hz
        if (
            a.gain_margin_db is not None and fg is not None
        ):  # the gain margin: from |L| at the phase crossover up to 0 dB
            lg = float(np.interp(np.log(fg), np.log(r.f), _db(r.L)))
            mag.annotate("", xy=(fg, 0), xytext=(fg, lg), arrowprops=arrow)
    mag.axhline(0, color="k", lw=0.8)
    ph.axhline(-180, color="k", lw=0.8)
    first = next(iter(loops.values()))
    lo = min(-60.0, float(np.nanmin(_db(first.response.L))) - 5)
    mag.set_ylim(lo, 100.0)
    mag.set_ylabel("|L| (dB)")
    ph.set_ylabel("phase of L (deg)")
    ph.set_xlabel("frequency (Hz), up to Nyquist")
    for ax in (mag, ph):
        ax.grid(True, which="both", alpha=0.3)
    mag.legend(loc="lower left", fontsize=8)
    ph.set_xlim(_fmin(loops), first.response.f[-1] * 1.05)
    fig.savefig(path, dpi=110)


SAME_CURVE_DB = 0.1  # two loops whose |S| and |T| differ by less everywhere are one curve on the plot


def _groups(loops: Mapping[str, LoopAnalysis]) -> dict[str, list[str]]:
    """Each loop to draw, with the later loops whose |S| and |T| lie on it (named together, drawn once)."""

    def same(k: str, n: str) -> bool:
        a, b = loops[k].response, loops[n].response
        if a.f.shape != b.f.shape or not np.allclose(a.f, b.f):
            return False
        gap = max(float(np.max(np.abs(_db(a.S) - _db(b.S)))), float(np.max(np.abs(_db(a.T) - _db(b.T)))))
        return gap < SAME_CURVE_DB

    return group_by_curve(list(loops), same)


def _db_limits(curves, fmask, *, floor: float, pad: float = 5.0, least: float = 12.0) -> tuple[float, float]:
    """The data's range over the shown frequencies, padded, at least ``least`` dB tall, above ``floor``.

    A fixed range (-80 to 20 dB) made a flat |T| a line on the edge of an empty panel; the range of
    what is drawn shows its ripple and keeps the 0 and -3 dB lines in view.
    """
    vals = np.concatenate([c[fmask] for c in curves])
    vals = vals[np.isfinite(vals)]
    lo, hi = (float(vals.min()), float(vals.max())) if vals.size else (-20.0, 0.0)
    lo, hi = min(lo, -3.0) - pad, max(hi, 0.0) + pad
    if hi - lo < least:
        mid = 0.5 * (hi + lo)
        lo, hi = mid - least / 2, mid + least / 2
    return max(lo, floor), hi


def _sensitivity(loops: Mapping[str, LoopAnalysis], lines_hz, path: Path, where: str) -> None:
    fig, (sa, ta) = _fig(2, f"Sensitivity |S| (error rejection) and complementary sensitivity |T| at {where}")
    groups = _groups(loops)
    f_lo = _fmin(loops)
    s_curves, t_curves, masks = [], [], []
    for i, ((name, a), style) in enumerate(zip(loops.items(), STYLES)):
        if name not in groups:
            continue  # on another loop's curves: named in its legend entry
        color = method_color(name, first=i == 0)
        r = a.response
        z = 10 - i
        names = groups[name]
        who = names[0] if len(names) == 1 else "; ".join(names) + " (curves coincide)"
        # round first: a peak of -0.04 dB prints as 0.0, not -0.0
        label = (
            f"{who}: peak |S| {round(a.peak_sensitivity_db, 1) + 0.0:.1f} dB, "
            f"peak |T| {round(a.peak_complementary_db, 1) + 0.0:.1f} dB"
        )
        S, T = _db(r.S), _db(r.T)
        sa.semilogx(r.f, S, color=color, ls=style, lw=1.4, label=label, zorder=z)
        ta.semilogx(r.f, T, color=color, ls=style, lw=1.4, zorder=z)
        sa.plot([a.peak_sensitivity_hz], [a.peak_sensitivity_db], "v", color=color, zorder=z)
        s_curves.append(S)
        t_curves.append(T)
        masks.append(r.f >= f_lo)
    for f in lines_hz:
        for ax in (sa, ta):
            ax.axvline(f, color="0.4", ls=":", lw=1)
        sa.text(f, 1.0, f" {f:g} Hz", transform=sa.get_xaxis_transform(), fontsize=8, va="bottom", color="0.3")
    for ax, label in ((sa, "|S| (dB)"), (ta, "|T| (dB)")):
        ax.axhline(0, color="k", lw=0.8)
        ax.axhline(-3, color="k", lw=0.5, ls="--")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    mask = masks[0]
    sa.set_ylim(*_db_limits(s_curves, mask, floor=-160.0))
    ta.set_ylim(*_db_limits(t_curves, mask, floor=-160.0))
    ta.set_xlabel("frequency (Hz), up to Nyquist")
    ta.set_xlim(f_lo, next(iter(loops.values())).response.f[-1] * 1.05)
    # Below the panels: inside, it covered the low-frequency end of |S|, where the designs differ most.
    fig.legend(*sa.get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    fig.savefig(path, dpi=110)


def _nyquist(name: str, a: LoopAnalysis, path: Path, where: str) -> None:
    fig = Figure(figsize=(7.5, 7), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    L = a.response.L
    ax.plot(L.real, L.imag, color=method_color(name, first=True), lw=1.5, label=f"L, 0 < f <= Nyquist ({name})")
    ax.plot(
        L.real,
        -L.imag,
        color=method_color(name, first=True),
        lw=0.8,
        ls="--",
        alpha=0.6,
        label="L, negative frequencies",
    )
    ax.add_patch(Circle((0, 0), 1, fill=False, color="0.5", lw=0.8, ls=":"))
    alpha = a.disk.alpha
    if alpha < 2:
        # 1 + f L = 0 for f = (1 + alpha delta / 2) / (1 - alpha delta / 2), |delta| <= 1: L = -1/f fills
        # the disk on the negative real axis between -(2 + alpha)/(2 - alpha) and -(2 - alpha)/(2 + alpha).
        lo, hi = (2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)
        ax.add_patch(
            Circle(
                (-(lo + hi) / 2, 0),
                (hi - lo) / 2,
                color="tab:red",
                alpha=0.2,
                label=f"disk-margin exclusion region (alpha = {alpha:.2f})",
            )
        )
    else:
        ax.axvspan(
            -10, 0, color="tab:red", alpha=0.1, label=f"alpha = {alpha:.2f} >= 2: the left half-plane is excluded"
        )
    ax.plot([-1], [0], "k+", ms=12, mew=2, label="-1")
    if np.isfinite(a.crossover_hz):
        Lc = a.loop.loop_gain(a.crossover_hz)[0]
        ax.plot(
            [Lc.real],
            [Lc.imag],
            "o",
            color="tab:green",
            label=f"crossover {a.crossover_hz:.4g} Hz, PM {a.phase_margin_deg:.1f}°",
        )
    ax.set_xlim(-3, 1.5)
    ax.set_ylim(-2.25, 2.25)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title(f"Nyquist plot of L, broken at {where} (zoom on -1; |L| is large at low frequency)", wrap=True)
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(path, dpi=110)


def plot_loops(
    loops: Mapping[str, LoopAnalysis], directory, *, lines_hz=(), prefix: str = "", where: str = "the plant input"
) -> list[Path]:
    """Write :data:`FREQUENCY_FIGURES` into ``directory``: Bode and ``|S|, |T|`` of every loop, the
    first loop's Nyquist plot.

    Parameters
    ----------
    loops : mapping of str to LoopAnalysis
        The loops to draw, by name; the first is the Nyquist plot's.
    directory : path
        Created if missing.
    lines_hz : sequence of float
        The vibration lines, dotted on ``|S|`` and ``|T|``.
    prefix : str
        Put before each file name: a tip-tilt mirror writes a set per input (``tip_bode_L.png``).
    where : str
        Where the loops are broken, for the titles.

    Returns
    -------
    list of Path
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{prefix}{n}" for n in FREQUENCY_FIGURES]
    _bode(loops, paths[0], where)
    _sensitivity(loops, lines_hz, paths[1], where)
    name, first = next(iter(loops.items()))
    _nyquist(name, first, paths[2], where)
    return paths
