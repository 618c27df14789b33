"""The ``lqrdob`` command: one parser, one module per subcommand.

Each subcommand module provides ``add_arguments(parser)`` and ``run(args) -> int`` and imports its
heavy dependencies (cvxpy, CasADi, matplotlib) inside ``run``, so ``lqrdob --help`` stays fast.
This module only parses and turns the package's errors into a one-paragraph message and a
non-zero exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import textwrap

from ..errors import LqrdobError
from ._common import EXIT_DESIGN, EXIT_INPUT

__all__ = ["main", "COMMANDS"]

# name -> (module in this package, one-line help)
COMMANDS = {
    "design": ("design", "design the controller and check its certificates"),
    "simulate": ("simulate", "simulate the sampled-data closed loop and compare"),
    "codegen": ("codegen", "generate the C controller for the loop"),
    "bench": ("bench", "measure the step cost and the simulator's speed"),
    "analyze": ("analyze", "margins, sensitivity and rejection of the sampled loop"),
    "robust": ("robust", "Monte Carlo of the designed controller over the plant's spread (local or Dask)"),
}


def parser() -> argparse.ArgumentParser:
    """The whole command line: every subcommand with its arguments and its ``run``."""
    top = argparse.ArgumentParser(
        prog="lqrdob",
        description="Disturbance-observer-based LQR tracking control of a servo axis: design, simulate, generate C.",
    )
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_) in COMMANDS.items():
        module = importlib.import_module(f"{__name__}.{module_name}")
        p = sub.add_parser(name, help=help_, description=help_)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    return top


def main(argv: list[str] | None = None) -> int:
    top = parser()
    args = top.parse_args(sys.argv[1:] if argv is None else argv)
    if args.command is None:
        top.print_help()
        return EXIT_INPUT
    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:  # `lqrdob design | head`: the reader left, nothing to report
        sys.stderr.close()
        return 0
    except LqrdobError as exc:
        from ..errors import ConfigError, ModelError

        code = EXIT_INPUT if isinstance(exc, (ConfigError, ModelError)) else EXIT_DESIGN
        kind = type(exc).__name__
        print(textwrap.fill(f"lqrdob {args.command}: {kind}: {exc}", width=100), file=sys.stderr)
        return code
