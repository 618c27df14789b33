"""``lqrdob fit DATA.csv [--model auto|tf2|tf3|modesN[-lag]] [-o axis.toml [--u-max V] [--fs HZ]] [--plot DIR]``.

Reads a measured frequency response or time record, fits the axis (docs/fit.md) and prints the
parameters with their 95 % intervals; ``-o`` writes a config that ``lqrdob design`` and ``lqrdob
codegen`` take as it is: the fitted axis as a mirror, weighted by the mirror rule
(:mod:`lqrdob_casadi.model.fit.mirror_config`), or with ``--preset NAME`` that preset's sections
around it (the paper's reproduction).
A two-axis file (``frequency_hz,input,output,...`` or ``t,u1,u2,y1,y2``) gets the coupled tip-tilt
fit instead, and ``-o`` its tip-tilt config.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from .._json import to_jsonable
from ..modes import FitModel

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument(
        "data",
        help="CSV with a header: frequency_hz,magnitude,phase_deg | frequency_hz,real,imag | t,u,y; two axes: "
        "frequency_hz,input,output,magnitude,phase_deg | frequency_hz,input,output,real,imag | t,u1,u2,y1,y2",
    )
    p.add_argument(
        "--model",
        choices=tuple(m.value for m in FitModel),
        default=FitModel.AUTO.value,
        help="tf2 = K/(s^2+as+b), tf3 = tf2/(Ts+1), modesN = sum of N such modes, modesN-lag = modesN/(Ts+1) "
        "(frequency data); auto: the lowest BIC (default)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="TOML",
        help="write a complete config: the fitted axis, its uncertainty, and the mirror rule's weights, reference "
        "model, targets, loop rate and drive limit (docs/fit.md)",
    )
    p.add_argument(
        "--u-max",
        type=float,
        metavar="V",
        help="the driver's range |u| <= u_max, V, for -o (default: a placeholder of 10 V, marked in the file)",
    )
    p.add_argument(
        "--fs", type=float, metavar="HZ", help="the loop rate for -o, Hz (default: the rule's, from mode and lag)"
    )
    p.add_argument(
        "--preset",
        metavar="NAME",
        help="with -o: the preset's sections around the fitted axis instead of the mirror rule (paper: the "
        "paper's weights and scenario, to reproduce it; no u_max)",
    )
    p.add_argument(
        "--plot", metavar="DIR", help="write the figure (Bode with the 95 %% band, or y and residual) into DIR"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")
    p.add_argument(
        "--bootstrap",
        type=int,
        default=0,
        metavar="N",
        help="replace the Jacobian intervals by those of N residual-bootstrap refits",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")


def _report(s: dict) -> str:
    lines = [
        (
            f"{s['data']} data, {s['n_points']} points: model {s['model']} (by {s['criterion']}; "
            f"95 % intervals: {s['ci_method']})"
        )
    ]
    for k, (lo, hi) in s["ci95"].items():
        lines.append(f"  {k:2s} = {s['params'][k]:<12.6g} [{lo:.6g}, {hi:.6g}]")
    for i, md in enumerate(s.get("modes") or [], 1):
        if "f0_hz" in md:
            lines.append(f"  mode {i}: {md['f0_hz']:.6g} Hz, zeta {md['zeta']:.4g}, gain {md['gain']:.6g} rad/V")
    lines.append("  fit rms: " + ", ".join(f"{k} {v:.3g}" for k, v in s["fit_rms"].items()))
    for m, c in s["candidates"].items():
        lines.append(f"  candidate {m}: BIC {c['bic']:.1f}, AIC {c['aic']:.1f}")
    lines += [f"  note: {n}" for n in s.get("notes", [])]
    return "\n".join(lines)


def _finite(v):
    """JSON has no NaN or infinity: an undefined number (an interval of an unidentifiable parameter) is null."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def run(args) -> int:
    from ..errors import DataError, ModelError, OutputPathError
    from ..model.fit.core import fit
    from ..model.fit.measured2 import MeasuredResponse2, TimeRecord2, read_any
    from ._common import check_output_dir, check_output_file

    if args.bootstrap < 0:
        raise DataError(f"--bootstrap must be a number of resamples >= 0; got {args.bootstrap}")
    _check_config_options(args)
    # Output paths before the fit (a bootstrap can take a minute), and as OutputPathError: the data
    # is fine, the place to write is not.
    if args.output:
        check_output_file(args.output, "-o")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    data = read_any(args.data)
    if isinstance(data, (MeasuredResponse2, TimeRecord2)):
        if args.u_max is not None or args.fs is not None or args.preset is not None:
            raise DataError(
                "--u-max, --fs and --preset are for single-axis data; the two-axis config has the 'paper' "
                "preset's sections (docs/fit.md, 'Two-axis mirror')"
            )
        return _run_coupled(args, data)
    result = fit(data, model=args.model, bootstrap=args.bootstrap, seed=args.seed)
    s = to_jsonable(result.summary())
    text: str | None = None
    notes: list[str] = []
    refused: ModelError | None = None
    if args.output:
        try:
            text, notes = _config(args, result, Path(args.output).stem)
        except ModelError as exc:  # the fit stands: print it, then refuse the config
            refused = exc
    try:
        if text is not None:
            Path(args.output).write_text(text, encoding="utf-8")
            s["config"] = str(args.output)
            if notes:
                s["config_notes"] = notes
        if args.plot:
            from ..analysis.plots.fit import plot_fit

            s["figures"] = [str(p) for p in plot_fit(result, args.plot)]
    except OSError as exc:
        raise OutputPathError(f"cannot write {exc.filename!r}: {exc.strerror}") from None
    if args.json:
        print(json.dumps(_finite(s), indent=2, allow_nan=False))
    else:
        print(_report(s))
        for key in ("config", "figures"):
            if key in s:
                print(f"{key}: {s[key] if key == 'config' else ', '.join(s[key])}")
    for note in notes:  # on stderr, also with --json: what the user must still do to the file
        print(f"lqrdob fit: note: {note}", file=sys.stderr)
    if refused is not None:
        raise refused
    return 0


def _check_config_options(args) -> None:
    """``--u-max``, ``--fs`` and ``--preset`` shape the config of ``-o``: refused without it, or mixed."""
    from .. import _validate as v
    from ..errors import ConfigError
    from ..model.presets import PRESETS

    options = (("--u-max", args.u_max), ("--fs", args.fs), ("--preset", args.preset))
    given = [flag for flag, value in options if value is not None]
    if given and not args.output:
        raise ConfigError(f"{', '.join(given)}: only for the config that -o writes; give -o FILE")
    if args.preset is not None:
        if args.preset not in PRESETS:
            raise ConfigError(f"--preset must be one of {', '.join(PRESETS)}; got {args.preset!r}")
        if args.u_max is not None or args.fs is not None:
            raise ConfigError(
                "--preset copies the preset's [loop] as it is; --u-max and --fs set the mirror rule's: give one "
                "or the other"
            )
    for flag, value in (("--u-max", args.u_max), ("--fs", args.fs)):
        if value is not None:
            v.number(flag, value, positive=True)


def _config(args, result, name: str) -> tuple[str, list[str]]:
    """The text ``-o`` writes and the notes on what the file still needs."""
    from ..errors import ConfigError, ModelError
    from ..model.fit import core, mirror_config

    if args.preset is not None:
        return core.config_text(result, name=name, preset=args.preset), []
    try:
        m = mirror_config.mirror_of(result, fs=args.fs, u_max=args.u_max, name=name)
    except ModelError as exc:  # an unstable or undamped axis: no resonance for the rule to scale by
        raise ModelError(
            f"no config written: {exc}; give --preset paper to write the paper's sections around the fitted axis"
        ) from None
    if m.f0 >= m.fs / 2:
        raise ConfigError(f"--fs must be above twice the fitted resonance, {2 * m.f0:g} Hz; got {m.fs:g} Hz")
    notes = []
    if args.u_max is None:
        notes.append(
            f"[loop] u_max = {mirror_config.PLACEHOLDER_U_MAX:g} V in {args.output} is a placeholder: the data "
            "gives no drive limit, and Bryson's weights and the C's clamp follow from it; run the fit again "
            "with --u-max V, the driver's range"
        )
    return mirror_config.config_text(result, name=name, fs=args.fs, u_max=args.u_max), notes


def _report_coupled(s: dict) -> str:
    lines = [
        f"{s['data']} data, {s['n_points']} points, two axes: y_i = G_i(s) (u_i + m_ij u_j), static coupling only "
        f"(95 % intervals: {s['ci_method']})"
    ]
    for axis in ("tip", "tilt"):
        a = s[axis]
        lines.append(f"{axis}: model {a['model']} (by {s['criterion']})")
        for k, (lo, hi) in a["ci95"].items():
            lines.append(f"  {k:2s} = {a[k]:<12.6g} [{lo:.6g}, {hi:.6g}]")
        rms = a["fit_rms"]
        if "relative" in rms:
            lines.append(f"  fit {100 * (1 - rms['relative']):.2f} % (rms output error {rms['output']:.3g} rad)")
        else:
            lines.append("  fit rms: " + ", ".join(f"{k} {v:.3g}" for k, v in rms.items()))
        lines += [f"  note: {n}" for n in a.get("notes", [])]
    c = s["coupling"]
    lines.append("coupling: M = [[1, m12], [m21, 1]]")
    for k in ("m12", "m21"):
        lo, hi = c["ci95"][k]
        lines.append(f"  {k} = {c[k]:<12.6g} [{lo:.6g}, {hi:.6g}]")
    if not s["converged"]:
        lines.append("  note: the joint least squares stopped at its evaluation limit before its tolerances")
    return "\n".join(lines)


def _run_coupled(args, data) -> int:
    """The two-axis fit of ``data`` (a ``MeasuredResponse2`` or ``TimeRecord2``): report, ``-o``, ``--plot``."""
    from ..errors import DataError, OutputPathError
    from ..model.fit.coupled import fit_coupled
    from ..model.fit.coupled_config import tip_tilt_config_text

    if args.bootstrap:
        raise DataError("--bootstrap is for single-axis data; the two-axis fit gives the Jacobian's 95 % intervals")
    result = fit_coupled(data, model=args.model)
    s = to_jsonable(result.summary())
    text = refused = None
    if args.output:
        try:
            text = tip_tilt_config_text(result, name=Path(args.output).stem)
        except DataError as exc:  # the fit stands: print it, then refuse the config
            refused = exc
    try:
        if text is not None:
            Path(args.output).write_text(text, encoding="utf-8")
            s["config"] = str(args.output)
        if args.plot:
            from ..analysis.plots.fit_coupled import plot_coupled

            s["figures"] = [str(p) for p in plot_coupled(result, args.plot)]
    except OSError as exc:
        raise OutputPathError(f"cannot write {exc.filename!r}: {exc.strerror}") from None
    if args.json:
        print(json.dumps(_finite(s), indent=2, allow_nan=False))
    else:
        print(_report_coupled(s))
        for key in ("config", "figures"):
            if key in s:
                print(f"{key}: {s[key] if key == 'config' else ', '.join(s[key])}")
    if refused is not None:
        raise refused
    return 0
