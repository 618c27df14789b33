"""The JSON documents of ``lqrdob analyze`` and ``lqrdob simulate``: one function each for the command and the API.

The command prints the document (adding what its options add) and ``lq.analyze(...).to_json()`` /
``lq.simulate(...).to_json()`` return it, so the two cannot drift apart (issue 35). The loop's
transfer functions as CSV (``lqrdob analyze --csv DIR``) are :func:`write_loop_csv`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._json import to_jsonable

__all__ = [
    "ESTIMATORS",
    "analysis_document",
    "analysis_report",
    "analysis_summary",
    "simulation_summary",
    "weighting_of",
    "write_loop_csv",
    "LOOP_CSV",
]

# file -> (what it holds, docs/analysis.md; the FrequencyResponse attribute, None: the position controller)
LOOP_CSV = {
    "loop.csv": ("L, the loop gain at the plant input", "L"),
    "sensitivity.csv": ("S = 1 / (1 + L)", "S"),
    "complementary.csv": ("T = L / (1 + L)", "T"),
    "controller.csv": ("K_eq = L / P1, the controller as the position sees it (u = -K_eq y)", None),
}


# The families whose step estimates the input disturbance with an observer of its own (d_hat is an
# estimate there); a PID has none (its d_hat is the integral's value), so its report has no d_hat error.
ESTIMATORS = {"DOB-LQR": "observer", "ADRC": "extended state observer", "LQG": "Kalman filter"}


def _num(v):
    """A float for JSON: None for nan and infinities."""
    return float(v) if v is not None and math.isfinite(v) else None


def analysis_summary(a, lines_hz) -> dict:
    """The JSON contract of ``lqrdob analyze`` for one :class:`~lqrdob_casadi.loop.margins.LoopAnalysis`."""
    f_nyq = 0.5 / a.Ts
    return {
        # The worst crossover (smallest |phase margin|) and its margin; every crossover follows.
        "crossover_hz": _num(a.crossover_hz),
        "phase_margin_deg": _num(a.phase_margin_deg),
        "crossovers_hz": [c.frequency_hz for c in a.crossovers],
        "crossovers": [
            {
                "frequency_hz": c.frequency_hz,
                "phase_margin_deg": c.phase_margin_deg,
                "delay_margin_samples": _num(c.delay_margin_s / a.Ts),
            }
            for c in a.crossovers
        ],
        "delay_margin_hz": _num(a.delay_margin_hz),
        "gain_margin_db": _num(a.gain_margin_db),
        "phase_crossover_hz": _num(a.phase_crossover_hz),
        "delay_margin_s": _num(a.delay_margin_s),
        "delay_margin_samples": _num(a.delay_margin_samples),
        "delay_margin_phase_samples": _num(a.delay_margin_phase_samples),
        "delay_margin_whole_samples": a.delay_margin_whole_samples,
        "disk_margin": {
            "alpha": _num(a.disk.alpha),
            "gain_margin_db": [_num(g) for g in a.disk.gain_margin_db],
            "phase_margin_deg": _num(a.disk.phase_margin_deg),
        },
        "peak_sensitivity_db": _num(a.peak_sensitivity_db),
        "peak_sensitivity_hz": _num(a.peak_sensitivity_hz),
        "peak_complementary_db": _num(a.peak_complementary_db),
        "rejection_bandwidth_hz": _num(a.rejection_bandwidth_hz),
        "lines": [
            {
                "frequency_hz": r["frequency_hz"],
                "sensitivity_db": _num(r["sensitivity_db"]),
                "w_to_error_db": _num(r["w_to_error_db"]),
            }
            for r in a.lines([f for f in lines_hz if f <= f_nyq])
        ],
        "poles": [
            {"z_abs": p.z_abs, "freq_hz": _num(p.freq_hz), "zeta": _num(p.zeta), "tau_s": _num(p.tau_s)}
            for p in a.poles
        ],
        "spectral_radius": a.spectral_radius,
        "Ts": a.Ts,
        "delay": a.delay,
    }


def weighting_of(d):
    w = getattr(d, "weighting", None)
    return None if w is None else w.summary()


def _targets_missed(config, d, target, a) -> list[str] | None:
    """The config's ``[lqr] targets`` this DOB-LQR loop misses (a ``--knob`` moves it off the chosen R).

    None without targets, for another family (its knob follows its own rule, docs/jitter.md) and
    for the design itself: it was checked at every vertex and its ``weighting`` line says what it
    reached (a delay margin chosen at exactly 1 sample must not read as "0.99999 < 1" here).
    """
    from ..loop.targets import Targets, loop_figures

    if config.lqr.targets is None or target.family != "DOB-LQR" or target.controller is d.controller:
        return None
    lines = tuple(config.lqr.targets.get("sensitivity_at", {}).get("hz", ()))  # |S| at them: sensitivity_at
    return Targets.of(config.lqr.targets).misses(loop_figures(a, lines))


def analysis_report(config, d, target, lines_hz) -> tuple:
    """The loop of ``target`` analysed, and the ``lqrdob analyze --json`` document of it.

    The one place that document is built: the command prints it (adding ``baselines`` with
    ``--compare`` and the paths in ``figures`` with ``--plot``) and ``lq.analyze(...).to_json()``
    returns it, so the two cannot drift apart (issue 35). ``figures`` is always there, empty until
    figures are written, so a script reads the same keys from either.

    Parameters
    ----------
    config : Config
    d : Design
        The config's certified design: its ``weighting`` is reported when ``target`` is its controller.
    target : Choice or Target
        The controller analysed (``choose(config, family, knob=..., design=d)``).
    lines_hz : sequence of float
        The vibration lines of the rejection table.

    Returns
    -------
    a : LoopAnalysis
    doc : dict
    """
    from ..loop.margins import loop_margins

    a = loop_margins(target.axis, target.controller)
    s = {"name": config.name, "controller": target.family, "knob": target.knob, **analysis_summary(a, lines_hz)}
    missed = _targets_missed(config, d, target, a)
    if missed is not None:
        s["targets_missed"] = missed
    weighting = weighting_of(d) if target.controller is d.controller else None
    if weighting:
        s["weighting"] = to_jsonable(weighting)
    s["figures"] = []
    return a, s


def simulation_summary(
    res, perf, comparison=None, *, name: str, step: str, target=None, warnings=(), figures=()
) -> dict:
    """The ``lqrdob simulate --json`` document: everything the command reports, as JSON-able values (nan as None).

    The one place it is built: the command prints it and ``lq.simulate(...).to_json()`` returns it,
    so the two cannot drift apart (issue 35). ``warnings`` are the config's design's (what the
    command prints under the run); ``figures`` the paths ``--plot`` wrote, an empty list without it,
    so a script reads the same keys from either.
    """

    out = {
        "name": name,
        "controller": "DOB-LQR" if target is None else target.family,
        "knob": None if target is None else target.knob,
        "step": step,
        "compiled": res.compiled,
        "Ts": res.Ts,
        "duration": float(res.t[-1]),
        "samples": int(res.t.size),
        "substeps": res.substeps,
        "delay": res.delay,
        "wall_s": res.wall_s,
        "compile_s": res.compile_s,
        "build_s": res.build_s,
    }
    out |= perf.as_dict()
    if out["controller"] not in ESTIMATORS:
        out["dob_error_rms"] = None  # no observer, no estimate to measure (see format_summary)
    ref = {"position": perf.reference_position, "speed": perf.reference_speed}
    out["reference_model"] = {k: None if v is None else v.as_dict() for k, v in ref.items()}
    if comparison is not None:
        out["comparison"] = comparison.as_dict()["rows"]
    out["figures"] = [str(f) for f in figures]
    out["warnings"] = list(warnings)
    return out


def analysis_document(cfg, a) -> dict:
    """The ``lqrdob analyze --json`` document of the two-axis analysis ``a``, and of ``lq.analyze``'s to_json.

    One function for both, so they cannot drift apart (issue 35); ``--compare`` adds ``comparison``
    and ``--plot`` fills ``figures``, empty otherwise, so a script reads the same keys from either.
    """
    from .tiptilt import contract

    return {"name": cfg.name, **contract(a), "figures": []}


def write_loop_csv(a, directory) -> list[Path]:
    """Write :data:`LOOP_CSV` of the loop analysis ``a`` into ``directory``, on its analysis grid.

    Each file has the columns ``frequency_hz,magnitude_db,phase_deg`` (the phase wrapped to
    (-180, 180]), 12 significant digits: enough to rebuild the complex values (``S + T = 1``) to 1e-10.

    Parameters
    ----------
    a : LoopAnalysis
    directory : path
        Created if absent.

    Returns
    -------
    list of Path
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    r = a.response
    paths = []
    for name, (_, attr) in LOOP_CSV.items():
        v = getattr(r, attr) if attr else a.loop.position_controller(r.f)
        db, deg = 20 * np.log10(np.abs(v)), np.degrees(np.angle(v))
        rows = "".join(f"{f:.12g},{m:.12g},{p:.12g}\n" for f, m, p in zip(r.f, db, deg, strict=True))
        path = out / name
        path.write_text("frequency_hz,magnitude_db,phase_deg\n" + rows, encoding="utf-8")
        paths.append(path)
    return paths
