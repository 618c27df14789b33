"""The ``lqrdob`` command: one parser, one module per subcommand.

Each subcommand module provides ``add_arguments(parser)`` and ``run(args) -> int`` and imports its
heavy dependencies (cvxpy, CasADi, matplotlib) inside ``run``, so ``lqrdob --help`` stays fast.
This module only parses and turns the package's errors into a one-paragraph message and the exit
code of the error's class (``errors.EXIT_CODES``, the table in README.md). No traceback and no
Python warning reaches the terminal: a warning left over from a dependency becomes a ``note:`` line.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from ..errors import EXIT_CODES, LqrdobError
from ._common import EXIT_DESIGN, EXIT_INPUT

EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a command stopped by Ctrl-C

__all__ = ["main", "parser", "COMMANDS", "EXIT_DESIGN", "EXIT_INPUT", "EXIT_CODES"]

# name -> (module in this package, one-line help)
COMMANDS = {
    "init": ("init", "write the config of a mirror from its resonance, damping, DC gain and loop rate"),
    "design": ("design", "design the controller and check its certificates"),
    "simulate": ("simulate", "simulate the sampled-data closed loop and compare"),
    "codegen": ("codegen", "generate the C controller for the loop"),
    "fit": ("fit", "fit the axis to a measured frequency response or time record"),
    "bench": ("bench", "measure the step cost and the simulator's speed"),
    "jitter": ("jitter", "residual jitter of DOB-LQR against tuned PID, ADRC and LQG"),
    "analyze": ("analyze", "margins, sensitivity and rejection of the sampled loop"),
    "robust": ("robust", "Monte Carlo of the designed controller over the plant's spread (local or Dask)"),
}


def _version() -> str:
    from .._version import __version__

    return __version__


def parser() -> argparse.ArgumentParser:
    """The whole command line: every subcommand with its arguments and its ``run``."""
    codes = "; ".join(f"{k} {v.split(' (')[0]}" for k, v in EXIT_CODES.items())
    top = argparse.ArgumentParser(
        prog="lqrdob",
        description="Disturbance-observer-based LQR tracking control of a servo axis: design, simulate, generate C.",
        epilog=f"exit codes: {codes}",
    )
    top.add_argument("--version", action="version", version=f"lqrdob {_version()}")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_) in COMMANDS.items():
        module = importlib.import_module(f"{__name__}.{module_name}")
        p = sub.add_parser(name, help=help_, description=help_)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    return top


def _message(command: str, exc: BaseException) -> str:
    # One paragraph, never wrapped: a terminal wraps at its own width, and a break inside a
    # quoted identifier ('paper-' / 'printed') makes it impossible to copy.
    return f"lqrdob {command}: {type(exc).__name__}: {' '.join(str(exc).split())}"


def main(argv: list[str] | None = None) -> int:
    top = parser()
    args = top.parse_args(sys.argv[1:] if argv is None else argv)
    if args.command is None:
        top.print_help()
        return EXIT_INPUT
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = _run(args)
    notes = dict.fromkeys(" ".join(str(w.message).split()) for w in caught)
    for note in notes:  # left-over warnings of the dependencies, once each, without their source lines
        print(f"lqrdob {args.command}: note: {note}", file=sys.stderr)
    if code == EXIT_INTERRUPTED and argv is None:
        # Run as the `lqrdob` script and stopped by Ctrl-C: everything is written and closed, and the
        # interpreter's teardown of CasADi, cvxpy and Dask takes 1-2 s more on a loaded machine, which
        # a user who pressed Ctrl-C waits through. (Called with argv, from Python, it returns.)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _run(args) -> int:
    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:  # `lqrdob design | head`: the reader left, nothing to report
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"\nlqrdob {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except LqrdobError as exc:
        print(_message(args.command, exc), file=sys.stderr)
        return exc.exit_code
    except Exception as exc:  # a bug: say so in one line; LQRDOB_DEBUG=1 shows the traceback
        if os.environ.get("LQRDOB_DEBUG"):
            raise
        print(
            _message(args.command, exc) + " (an internal error; please report it, with the traceback that "
            "LQRDOB_DEBUG=1 shows)",
            file=sys.stderr,
        )
        return 1
