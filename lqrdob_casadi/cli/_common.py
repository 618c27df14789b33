"""What every subcommand shares: the config arguments, loading the config, the exit codes."""

from __future__ import annotations

import argparse

__all__ = ["EXIT_OK", "EXIT_INPUT", "EXIT_DESIGN", "add_config_arguments", "load_config"]

# Exit codes: 2 bad input (config, model), 3 design failed (infeasible, uncertified, unstable at Ts).
EXIT_OK, EXIT_INPUT, EXIT_DESIGN = 0, 2, 3


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    """CONFIG | --preset NAME, and --json: shared by every subcommand that reads an axis."""
    p.add_argument("config", nargs="?", help="TOML config of the axis (default: the built-in 'paper' preset)")
    p.add_argument("--preset", help="a built-in config: paper, paper-printed")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")


def load_config(args):
    """The config named by the arguments: a file, a preset, or the default preset."""
    from ..model import config as cfg

    if args.config and args.preset:
        raise cfg.ConfigError("give either a CONFIG file or --preset, not both")
    if args.config:
        return cfg.load(args.config)
    return cfg.load_preset(args.preset or cfg.DEFAULT_PRESET)
