"""Figures of a fit: Bode of the data against the model with its 95 % band, or measured and
simulated ``y`` with the residual. Matplotlib's object API on the Agg canvas (no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...model.fit.models import has_lag, response

__all__ = ["plot_fit"]

BAND_SAMPLES = 400  # parameter draws from the fit's covariance for the band
MAX_POINTS = 20_000


def _band(f, s: np.ndarray, seed: int = 0):
    """2.5 and 97.5 percentiles of |G| (dB) and phase (deg) over draws from N(theta, cov)."""
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(f.theta, f.cov, BAND_SAMPLES, method="eigh")
    if has_lag(f.model):
        draws[:, -1] = np.abs(draws[:, -1])
    G = np.array([response(f.model, th, s) for th in draws])
    mag = 20 * np.log10(np.abs(G))
    ph = np.degrees(np.unwrap(np.angle(G), axis=1))
    ph0 = np.degrees(np.unwrap(np.angle(response(f.model, f.theta, s))))
    ph += 360 * np.round((ph0 - ph)[:, :1] / 360)  # the same branch as the estimate
    return np.percentile(mag, [2.5, 97.5], axis=0), np.percentile(ph, [2.5, 97.5], axis=0)


def _title(result) -> str:
    f = result.best
    p = ", ".join(f"{k} = {v:.4g}" for k, v in f.params.items() if v is not None)
    return f"{result.data.source}: {f.model} ({p})"


def plot_fit(result, directory: str | Path) -> list[Path]:
    """Write the figure(s) of ``result`` into ``directory``; return their paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    f = result.best
    data = result.data
    fig = Figure(figsize=(13, 7.5) if result.kind == "frequency" else (10, 7), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(_title(result))
    if result.kind == "frequency":
        (top, dtop), (bottom, dbottom) = fig.subplots(2, 2, sharex=True, width_ratios=(3, 2))
        fd = data.frequency_hz
        fg = np.logspace(np.log10(fd[0]), np.log10(fd[-1]), 800)
        s = 2j * np.pi * fg
        G = response(f.model, f.theta, s)
        (mlo, mhi), (plo, phi) = _band(f, s)
        mag_fit = 20 * np.log10(np.abs(G))
        ph_fit = np.degrees(np.unwrap(np.angle(G)))
        ph_data = data.phase_deg
        ph_data += 360 * np.round((np.interp(fd[0], fg, ph_fit) - ph_data[0]) / 360)
        top.semilogx(fd, 20 * np.log10(np.abs(data.H)), ".", color="tab:blue", ms=4, label="data")
        top.semilogx(fg, mag_fit, color="tab:orange", lw=1.6, label=f"fit {f.model}")
        bottom.semilogx(fd, ph_data, ".", color="tab:blue", ms=4)
        bottom.semilogx(fg, ph_fit, color="tab:orange", lw=1.6)
        # The band is far narrower than the Bode plot's range: show it, and the data, about the fit.
        Gd = response(f.model, f.theta, 2j * np.pi * fd)
        dev = np.log(data.H / Gd)
        dtop.fill_between(
            fg, mlo - mag_fit, mhi - mag_fit, color="tab:orange", alpha=0.35, lw=0, label="95 % band of the fit"
        )
        dtop.semilogx(fd, 20 / np.log(10) * dev.real, ".", color="tab:blue", ms=4, label="data - fit")
        dbottom.fill_between(fg, plo - ph_fit, phi - ph_fit, color="tab:orange", alpha=0.35, lw=0)
        dbottom.semilogx(fd, np.degrees(dev.imag), ".", color="tab:blue", ms=4)
        for ax in (dtop, dbottom):
            ax.axhline(0, color="tab:orange", lw=1.2)
            ax.grid(True, which="both", alpha=0.35)
        top.set_ylabel("|G| (dB re 1 rad/V)")
        bottom.set_ylabel("phase (deg)")
        dtop.set_ylabel("magnitude: data - fit (dB)")
        dbottom.set_ylabel("phase: data - fit (deg)")
        for ax in (bottom, dbottom):
            ax.set_xlabel("frequency (Hz)")
        dtop.legend(loc="best")
        rms = f.fit_rms
        top.set_title(
            f"rms error: log-magnitude {rms['log_magnitude']:.3g} (natural log), phase {rms['phase_deg']:.3g} deg",
            fontsize=10,
        )
        name = "fit_bode.png"
    else:
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
        k = slice(None, None, max(1, data.t.size // MAX_POINTS))
        y_sim = result.model_output()
        top.plot(data.t[k], data.y[k], color="tab:blue", lw=1.0, label="measured y")
        top.plot(data.t[k], y_sim[k], color="tab:orange", lw=1.0, ls="--", label=f"simulated y ({f.model})")
        bottom.plot(data.t[k], (data.y - y_sim)[k], color="tab:gray", lw=0.6)
        top.set_ylabel("position y (rad)")
        bottom.set_ylabel("residual y - y_sim (rad)")
        bottom.set_xlabel("time t (s)")
        top.set_title(
            f"rms output error {f.fit_rms['output']:.3g} rad ({100 * f.fit_rms['relative']:.3g} % of rms y)",
            fontsize=10,
        )
        name = "fit_time.png"
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.35)
    top.legend(loc="best")
    path = d / name
    fig.savefig(path, dpi=110)
    return [path]
