"""``lqrdob fit DATA.csv [--model auto|tf2|tf3] [-o axis.toml] [--plot DIR] [--json] [--bootstrap N]``.

Reads a measured frequency response or time record, fits the axis (docs/fit.md) and prints the
parameters with their 95 % intervals; ``-o`` writes a config that ``lqrdob design`` takes as it is.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .._json import to_jsonable
from ..modes import FitModel

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("data", help="CSV with a header: frequency_hz,magnitude,phase_deg | frequency_hz,real,imag | t,u,y")
    p.add_argument(
        "--model",
        choices=tuple(m.value for m in FitModel),
        default=FitModel.AUTO.value,
        help="tf2 = K/(s^2+as+b), tf3 = tf2/(Ts+1); auto: the lower BIC (default)",
    )
    p.add_argument("-o", "--output", metavar="TOML", help="write a complete config (the paper preset's other sections)")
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
        lines.append(f"  {k:2s} = {s[k]:<12.6g} [{lo:.6g}, {hi:.6g}]")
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
    from ..errors import DataError, OutputPathError
    from ..model.fit.core import config_text, fit
    from ..model.fit.measured import read_csv
    from ._common import check_output_dir, check_output_file

    if args.bootstrap < 0:
        raise DataError(f"--bootstrap must be a number of resamples >= 0; got {args.bootstrap}")
    # Output paths before the fit (a bootstrap can take a minute), and as OutputPathError: the data
    # is fine, the place to write is not.
    if args.output:
        check_output_file(args.output, "-o")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    result = fit(read_csv(args.data), model=args.model, bootstrap=args.bootstrap, seed=args.seed)
    s = to_jsonable(result.summary())
    try:
        if args.output:
            out = Path(args.output)
            out.write_text(config_text(result, name=out.stem), encoding="utf-8")
            s["config"] = str(out)
        if args.plot:
            from ..model.fit.plot import plot_fit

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
    return 0
