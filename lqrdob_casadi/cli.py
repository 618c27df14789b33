"""The ``lqrdob`` command: ``design``, ``simulate``, ``codegen``, ``bench``.

Each subcommand lives in its stage's module, which provides ``add_arguments(parser)`` and
``run(args) -> int``; this file only parses, loads the config and turns the package's errors into a
one-paragraph message and a non-zero exit.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import textwrap

from .errors import LqrdobError

COMMANDS = {
    "design": ("lqrdob_casadi.report", "design the controller and check its certificates"),
    "simulate": ("lqrdob_casadi.simulate_cli", "simulate the sampled-data closed loop and compare"),
    "codegen": ("lqrdob_casadi.ccode.cli", "generate the C controller for the loop"),
    "bench": ("lqrdob_casadi.bench", "measure the step cost and the simulator's speed"),
}

# Exit codes: 2 bad input (config, model), 3 design failed (infeasible, uncertified, unstable at Ts).
EXIT_INPUT, EXIT_DESIGN = 2, 3


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    """CONFIG | --preset NAME, and --json: shared by every subcommand that reads an axis."""
    p.add_argument("config", nargs="?", help="TOML config of the axis (default: the built-in 'paper' preset)")
    p.add_argument("--preset", help="a built-in config: paper, paper-printed")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")


def load_config(args):
    """The config named by the arguments: a file, a preset, or the default preset."""
    from . import config as cfg

    if args.config and args.preset:
        raise cfg.ConfigError("give either a CONFIG file or --preset, not both")
    if args.config:
        return cfg.load(args.config)
    return cfg.load_preset(args.preset or cfg.DEFAULT_PRESET)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lqrdob", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_) in COMMANDS.items():
        sub.add_parser(name, help=help_)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = _parser()
    if not argv or argv[0] not in COMMANDS:
        args = parser.parse_args(argv)
        parser.print_help()
        return EXIT_INPUT
    name = argv[0]
    module_name, help_ = COMMANDS[name]
    sub = argparse.ArgumentParser(prog=f"lqrdob {name}", description=help_)
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        print(f"lqrdob: '{name}' is not available in this version", file=sys.stderr)
        return EXIT_INPUT
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except BrokenPipeError:  # `lqrdob design | head`: the reader left, nothing to report
        sys.stderr.close()
        return 0
    except LqrdobError as exc:
        from .errors import ConfigError, ModelError

        code = EXIT_INPUT if isinstance(exc, (ConfigError, ModelError)) else EXIT_DESIGN
        kind = type(exc).__name__
        print(textwrap.fill(f"lqrdob {name}: {kind}: {exc}", width=100), file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
