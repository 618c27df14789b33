"""``lqrdob codegen``: write the C controller and its golden vectors into a folder."""

from __future__ import annotations

import json

from ._common import add_config_arguments, load_config
from ..ccode.options import REALS, VECTORS, CodegenOptions

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    add_config_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="folder to write into (created; only the generated files are replaced)")
    p.add_argument("--real", choices=REALS, default="double", help="C type of every number (default: double)")
    p.add_argument("--prefix", default="lqrdob", help="prefix of every C symbol, macro and file (default: lqrdob)")
    p.add_argument("--params", action="store_true",
                   help="gains in a <prefix>_params struct (retunable without recompiling) instead of constants")
    p.add_argument("--no-vectors", action="store_true", help=f"skip {VECTORS} (the 40 s golden trajectory)")


def run(args) -> int:
    from ..design import design
    from ..ccode.generate import generate

    options = CodegenOptions(prefix=args.prefix, real=args.real, params=args.params)
    d = design(load_config(args))
    code = generate(d, args.output, options=options, vectors=not args.no_vectors)
    files = sorted(code.files) + ([VECTORS] if code.vectors else [])
    if args.json:
        print(json.dumps({"directory": str(code.directory), "files": files, "design_sha256": code.design_hash,
                          "prefix": options.prefix, "real": options.real, "params": options.params,
                          "certified": bool(d.certified)}, indent=2))
    else:
        print(f"{d.config.name}: wrote {', '.join(files)} to {code.directory}")
        print(f"  real = {options.real}, prefix = {options.prefix}, "
              f"{'gains in ' + options.prefix + '_params' if options.params else 'gains baked in'}; "
              f"design sha256 {code.design_hash[:16]}")
    return 0
