"""``lqrdob init --mirror --f0 HZ --zeta Z --dc-gain RAD_PER_V --fs HZ --u-max V -o FILE``.

Writes the config of a fast steering mirror from the numbers of its data sheet: the axis, and the
weights, reference model, targets and drive limit of the mirror rule (docs/design.md, "How to weight
a mirror"; :func:`lqrdob_casadi.model.mirror.config_text`). ``lqrdob design FILE`` and
``lqrdob codegen FILE -o DIR`` take it as it is. A measured mirror gets the same kind of file from
``lqrdob fit DATA -o FILE``.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["add_arguments", "run"]

# flag -> (Mirror field, what the number is); the order is the data sheet's
FLAGS = {
    "--f0": ("f0", "the resonance, Hz"),
    "--zeta": ("zeta", "the resonance's damping ratio"),
    "--dc-gain": ("dc_gain", "the static gain, rad/V"),
    "--fs": ("fs", "the loop rate, Hz"),
    "--u-max": ("u_max", "the drive limit |u| <= u_max, V"),
}


def add_arguments(p) -> None:
    p.add_argument(
        "--mirror",
        action="store_true",
        help="a fast steering mirror axis K/(s^2 + a s + b) from its resonance, damping and DC gain (the kind "
        "of config init writes; required)",
    )
    for flag, (_, what) in FLAGS.items():
        p.add_argument(flag, type=float, metavar=flag[2:].upper().replace("-", "_"), help=f"{what} (required)")
    p.add_argument(
        "--lag-s",
        type=float,
        default=0.0,
        metavar="T",
        help="the driver's lag 1/(T s + 1), s (default 0: none)",
    )
    p.add_argument(
        "--delay",
        type=float,
        default=0,
        metavar="D",
        help="samples between reading x and applying u, in [0, 2], e.g. 0.3 (default 0)",
    )
    p.add_argument("--name", help="the config's name (default: the parameters spelled out)")
    p.add_argument("-o", "--output", metavar="TOML", help="the config file to write (required)")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")


def _mirror(args):
    """The :class:`~lqrdob_casadi.model.mirror.Mirror` of the flags, each checked and named by its flag."""
    from .. import _validate as v
    from ..errors import ConfigError
    from ..model.mirror import Mirror

    got = {}
    for flag, (key, what) in FLAGS.items():
        value = getattr(args, key)
        if value is None:
            raise ConfigError(f"lqrdob init --mirror needs {flag} ({what})")
        got[key] = v.number(flag, value, positive=True)
    T = v.number("--lag-s", args.lag_s, nonneg=True, expected="a lag >= 0 in s (0: none)")
    delay = v.latency("--delay", args.delay)
    nyquist = got["fs"] / 2
    if got["f0"] >= nyquist:
        raise ConfigError(
            f"--f0 must lie below the Nyquist frequency --fs / 2 = {nyquist:g} Hz (a loop at {got['fs']:g} Hz "
            f"cannot see a faster resonance); got {got['f0']:g} Hz"
        )
    if args.name is not None:
        v.safe_name("--name", args.name)
    return Mirror(**got, T=T, delay=delay, name=args.name)


def run(args) -> int:
    from ..errors import ConfigError, OutputPathError
    from ..model.mirror import config_text
    from ._common import check_output_file

    if not args.mirror:
        raise ConfigError(
            "lqrdob init writes a mirror's config: give --mirror with --f0, --zeta, --dc-gain, --fs, --u-max"
        )
    if not args.output:
        raise ConfigError("lqrdob init needs -o FILE, the config to write")
    out = check_output_file(args.output, "-o")
    if out.exists() and not args.force:
        raise OutputPathError(f"-o {str(args.output)!r}: exists; give --force to overwrite it")
    m = _mirror(args)
    text = config_text(m)
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise OutputPathError(f"cannot write {exc.filename!r}: {exc.strerror}") from None
    s = {"config": str(args.output), "name": m.label, "Ts": m.Ts, "u_max": m.u_max, "nx": 3 if m.T > 0 else 2}
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print(f"config: {args.output} ({m.label}: {s['nx']} states, Ts = {m.Ts:g} s, |u| <= {m.u_max:g} V)")
        print(f"next: lqrdob design {args.output} && lqrdob codegen {args.output} -o {Path(args.output).stem}-c")
    return 0
