"""The trade between the nominal residual and line drift: ``python docs/examples/drift_tradeoff.py [DIR]``.

On the paper-jitter preset, each fixed controller (designed once, its lines where the scenario puts
them) is predicted with every line moved by -5 % .. +5 % (:mod:`lqrdob_casadi.spectral.drift`), beside
the drift limit: for each ``delta`` the least worst residual over the lines moved anywhere within
``+-delta`` that any stabilising controller leaves within the targets
(:func:`lqrdob_casadi.limits.convex_limit` with ``drift = delta``, a controller of its own for each).
Prints the table of docs/jitter.md ("When the lines drift") and, with ``DIR``, writes
``DIR/drift_tradeoff.png``. Takes about 30-40 minutes on two shared cores: each drift limit is a program over
the lines moved to a dozen or more places.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lqrdob_casadi.limits import convex_limit
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.selection.jitter import DEFAULT_SETTLE, compare_jitter, jitter_scenario
from lqrdob_casadi.spectral.drift import drift_study
from lqrdob_casadi.spectral.search import search_line_settling

DRIFTS = tuple(float(d) for d in np.round(np.linspace(-0.05, 0.05, 21), 4))
DELTAS = (0.01, 0.02, 0.05)  # the drift limit's +-delta
ROWS = ("PID (tuned)", "PID-RESONANT (tuned)", "DOB-LQR (spectrum)")


def main(out: Path | None) -> None:
    cfg = load_preset("paper-jitter")
    sc = jitter_scenario(cfg)
    cmp = compare_jitter(cfg)
    assert cmp.limit is not None
    fixed = {r.name: r.tuned.controller for r in cmp.runs if r.name in ROWS or "line_settling" in r.name}
    fixed["limit's controller (no drift)"] = cmp.limit.controller
    for delta in (0.02, 0.05):
        d, _ = search_line_settling(cfg, sc, settle=DEFAULT_SETTLE, drift=delta)
        fixed[f"DOB-LQR (spectrum, width searched for +-{delta * 100:g} %: {d.model.settling:g} s)"] = d.controller
    study = drift_study(cfg.axis, fixed, sc, drifts=DRIFTS)
    limits = {0.0: cmp.limit.achieved}
    for delta in DELTAS:
        limits[delta] = convex_limit(cfg, sc, settle=DEFAULT_SETTLE, drift=delta).achieved

    pick = [k for k, d in enumerate(DRIFTS) if abs(d) in (0.0, *DELTAS)]
    print("predicted residual (urad), lines moved by " + " ".join(f"{DRIFTS[k] * 100:+.0f}%" for k in pick))
    for name, res in study.residuals.items():
        print(f"{name:<62} " + " ".join(f"{res[k] * 1e6:7.3f}" for k in pick))
    for delta, value in limits.items():
        within = [k for k, d in enumerate(DRIFTS) if abs(d) <= delta + 1e-12]
        worst = {n: max(res[k] for k in within) for n, res in study.residuals.items()}
        best = min(worst, key=worst.__getitem__)
        print(
            f"+-{delta * 100:g} %: drift limit {value * 1e6:.3f} urad; best fixed row {best} "
            f"{worst[best] * 1e6:.3f} ({worst[best] / value:.2f}x)"
        )
    if out is None:
        return
    fig = Figure(figsize=(8, 5))
    ax = fig.add_subplot()
    x = 100 * np.array(DRIFTS)
    for name, res in study.residuals.items():
        ax.plot(x, 1e6 * np.array(res), label=name)
    d = np.array(sorted(limits))
    v = 1e6 * np.array([limits[k] for k in d])
    both = np.concatenate([-100 * d[::-1], 100 * d]), np.concatenate([v[::-1], v])
    ax.plot(*both, "k-o", lw=2.5, label="drift limit over +-|drift|")
    ax.set(xlabel="line drift (%)", ylabel="residual (urad rms, predicted)", yscale="log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    out.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig).print_png(out / "drift_tradeoff.png")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
