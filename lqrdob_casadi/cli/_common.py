"""What every subcommand shares: the config arguments, loading the config, output paths, progress."""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from pathlib import Path

from ..errors import EXIT_CODES, OutputPathError

__all__ = [
    "EXIT_OK",
    "EXIT_INPUT",
    "EXIT_DESIGN",
    "EXIT_CODES",
    "add_config_arguments",
    "load_config",
    "on_track",
    "lines_of",
    "check_memory",
    "check_output_dir",
    "check_output_file",
    "Progress",
    "ProgressLines",
    "add_progress_argument",
    "progress_reporter",
]

# The exit code of each failure class is the ``exit_code`` of its error (errors.EXIT_CODES, README).
EXIT_OK, EXIT_INPUT, EXIT_DESIGN = 0, 2, 3


def add_config_arguments(p: argparse.ArgumentParser, *, default_preset: str = "paper") -> None:
    """CONFIG | --preset NAME, and --json: shared by every subcommand that reads an axis.

    ``default_preset`` is the preset the command loads without either (``jitter``: ``paper-jitter``).
    """
    p.add_argument(
        "config", nargs="?", help=f"TOML config of the axis (default: the built-in {default_preset!r} preset)"
    )
    from ..model.presets import PRESETS  # imports nothing: --help stays fast

    p.add_argument("--preset", help=f"a built-in config: {', '.join(PRESETS)}")
    p.add_argument("--json", action="store_true", help="print one JSON object for scripts")


def add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """--controller and --knob: which controller of the config (the DOB-LQR design or a competitor)."""
    from ..modes import Family

    p.add_argument(
        "--controller",
        choices=tuple(f.value for f in Family),
        default="dob-lqr",
        help="the config's DOB-LQR design (default), or the PID, ADRC or LQG of the jitter comparison",
    )
    p.add_argument(
        "--knob",
        type=float,
        metavar="V",
        help="the family's one knob (PID crossover Hz, ADRC wc rad/s, LQG q, DOB-LQR R scale); default: a "
        "competitor tuned by the jitter rule on the config's spectral scenario, or without a spectrum the "
        "most aggressive knob with peak |S| <= 6 dB and delay margin >= 1 sample; DOB-LQR as designed",
    )


# Vibration lines of a mirror's mount: 1 and 10 Hz (pointing, wind), 29 Hz (a telescope structure), 100 Hz.
DEFAULT_LINES_HZ = (1.0, 10.0, 29.0, 100.0)


def parse_lines(text: str) -> tuple[float, ...]:
    """``--lines HZ,HZ,...`` as frequencies (Hz), every one positive and finite."""
    from ..errors import ConfigError

    try:
        out = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(
            f"--lines must be comma-separated frequencies in Hz, e.g. 1,10,29,100; got {text!r}"
        ) from None
    if not out or not all(0 < f < math.inf for f in out):
        raise ConfigError(f"--lines must be positive frequencies in Hz; got {text!r}")
    return out


def lines_of(args) -> tuple[float, ...]:
    """``--lines``, else :data:`DEFAULT_LINES_HZ` (the API's default too)."""
    text = getattr(args, "lines", None)
    return parse_lines(text) if text else DEFAULT_LINES_HZ


def check_lines(lines_hz, Ts: float) -> None:
    """Refuse ``--lines`` above the Nyquist frequency ``1 / (2 Ts)``: a sampled loop has no response there.

    Without this the rejection table is silently empty (issue 35). Raises
    :class:`~lqrdob_casadi.errors.ConfigError` naming ``--lines``, the Nyquist frequency and the values.
    """
    from ..errors import ConfigError

    f_nyq = 0.5 / Ts
    above = [f for f in lines_hz if f > f_nyq]
    if above:
        raise ConfigError(
            f"--lines must be at or below the Nyquist frequency {f_nyq:g} Hz of Ts = {Ts:g} s (the sampled loop "
            f"has no response above it); got {', '.join(f'{f:g}' for f in above)} Hz"
        )


def load_config(args, *, tip_tilt: str | None = None):
    """The config named by the arguments: a file, a preset, or the default preset.

    A tip-tilt config (``[axis] model = "tip_tilt"``) is returned as a
    :class:`~lqrdob_casadi.model.tiptilt_config.TipTiltConfig` where the command has a two-axis path;
    ``tip_tilt`` is the command's name where it has none, and such a config is then refused by name.
    """
    from ..model import config as cfg
    from ..model.tiptilt_config import TipTiltConfig, load_any, load_preset_any

    if args.config and args.preset:
        raise cfg.ConfigError("give either a CONFIG file or --preset, not both")
    out = load_any(args.config) if args.config else load_preset_any(args.preset or cfg.DEFAULT_PRESET)
    if tip_tilt is not None and isinstance(out, TipTiltConfig):
        raise cfg.ConfigError(
            f"lqrdob {tip_tilt} runs one axis; {out.name!r} is a tip-tilt config ([axis] model = 'tip_tilt'): "
            "`lqrdob design`, `analyze`, `simulate`, `robust` and `codegen` run both axes"
        )
    return out


def on_track(args, config, one_axis, mirror) -> int:
    """``one_axis(args, config)``, or for a tip-tilt config ``mirror(args, config)``: its two-axis path.

    The one place a command asks which track its config is on (the two-axis paths are in
    :mod:`lqrdob_casadi.cli.tiptilt`); a command with none loads its config with ``load_config(args,
    tip_tilt=NAME)``, which refuses a tip-tilt config by name.
    """
    from ..model.tiptilt_config import TipTiltConfig

    return (mirror if isinstance(config, TipTiltConfig) else one_axis)(args, config)


def check_memory(config, *, scenario=None, runs: int = 1) -> None:
    """Refuse, before any design, tuning or allocation, a ``[scenario]`` whose run exceeds the memory budget.

    The one check of ``[scenario] duration`` for every command that runs or samples the scenario in
    time (simulate, robust, codegen, jitter): a run of 1e9 s would otherwise fail minutes later
    with a ``MemoryError``, or after the tuning. It is
    :func:`~lqrdob_casadi.analysis.simulate.check_run_length` on each axis of the config (both of a
    tip-tilt config: a lower bound of the two-axis run's memory, so nothing the run could hold is let
    through unchecked). ``scenario`` replaces the config's (``jitter --duration``); ``runs`` is how
    many runs are held at once.

    Raises
    ------
    ScenarioError
        Naming ``[scenario] duration`` with the samples and memory the run would need.
    """
    from ..analysis.simulate import check_run_length

    for axis_config in config.axes:
        sc = scenario if scenario is not None else axis_config.scenario
        if sc is None:  # no [scenario]: the paper's 40 s run
            continue
        loop = axis_config.loop
        # The DOB-LQR step's state (observer, integrator, delay line): the family every config designs.
        ns = axis_config.axis.nx + 2 + loop.delay
        sensors = getattr(loop, "sensors", "state")
        if sensors == "position":  # the estimator's prediction of x
            ns += axis_config.axis.nx
        elif sensors == "differenced":  # y_prev and the flag primed
            ns += 2
        check_run_length(axis_config.axis, sc, loop.Ts, ns=ns, runs=runs)


def check_output_dir(path, option: str = "-o") -> Path:
    """Check, before any work, that ``path`` is a folder this process can create or write into.

    Nothing is created: the folder is made only when the results are written. Raises
    :class:`~lqrdob_casadi.errors.OutputPathError` naming the option and the path.
    """
    p = Path(path).expanduser()

    def fail(why: str) -> OutputPathError:
        return OutputPathError(f"{option} {str(path)!r}: {why}; give a folder you can write to")

    if p.exists():
        if not p.is_dir():
            raise fail("exists and is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise fail("is a folder you cannot write into")
        return p
    parent = p.parent
    while not parent.exists():  # the nearest existing ancestor decides whether it can be created
        if parent == parent.parent:
            raise fail("no ancestor folder exists")
        parent = parent.parent
    if not parent.is_dir():
        raise fail(f"{str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise fail(f"cannot create it: {str(parent)!r} is not writable")
    # /proc and /sys accept no new folders even as root: probe by creating and removing one.
    probe = parent / f".lqrdob-probe-{os.getpid()}"
    try:
        probe.mkdir()
    except OSError as exc:
        raise fail(f"cannot create it in {str(parent)!r} ({exc.strerror})") from None
    probe.rmdir()
    return p


def check_output_file(path, option: str) -> Path:
    """Check, before any work, that ``path`` names a file this process can write (it may exist).

    Raises :class:`~lqrdob_casadi.errors.OutputPathError` naming the option and the path.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputPathError(f"{option} {str(path)!r}: is a folder; give a file name")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{option} {str(path)!r}: exists and is not writable; give a file you can write")
    check_output_dir(p.parent, f"{option} {str(path)!r}: its folder")
    return p


class Progress:
    """One status line on stderr for work that takes more than ``after`` seconds.

    It updates in place (``\\r``) with the phase and the elapsed time, and is silent when ``quiet``
    (``--json``) or when stderr is not a terminal. Use as a context manager; ``phase(text)`` names
    the current step.
    """

    def __init__(self, command: str, *, quiet: bool = False, after: float = 2.0, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = not quiet and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.command, self.after = command, after
        self._text, self._t0, self._shown = "", time.monotonic(), False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True) if self.enabled else None

    def phase(self, text: str) -> None:
        self._text = text

    def _line(self) -> str:
        return f"lqrdob {self.command}: {self._text} ... {time.monotonic() - self._t0:.0f} s"

    def _run(self) -> None:
        while not self._stop.wait(0.5):
            if time.monotonic() - self._t0 >= self.after:
                self.stream.write("\r" + self._line()[:119].ljust(80))
                self.stream.flush()
                self._shown = True

    def __enter__(self):
        if self._thread is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc):
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            if self._shown:
                self.stream.write("\r" + " " * 80 + "\r")
                self.stream.flush()
        return False


class ProgressLines:
    """One line on stderr each time the work passes another 10 %: progress for a log or a pipe.

    An in-place bar (``\\r``) is unreadable in a file, and a run that prints nothing for minutes
    looks hung; ten short lines are neither. Call as ``report(done, total)``.
    """

    def __init__(self, command: str, unit: str = "", *, stream=None, step: int = 10):
        self.command, self.unit, self.step = command, unit, step
        self.stream = stream or sys.stderr
        self._next, self._t0 = step, time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if total <= 0:
            return
        percent = 100 * done // total
        if percent < self._next:
            return
        self._next = (percent // self.step + 1) * self.step  # several steps at once print one line
        unit = f" {self.unit}" if self.unit else ""
        self.stream.write(
            f"lqrdob {self.command}: {percent} % ({done} of {total}{unit}, {time.monotonic() - self._t0:.0f} s)\n"
        )
        self.stream.flush()


def add_progress_argument(p: argparse.ArgumentParser) -> None:
    """--progress: the line-per-10 % progress on stderr even with --json or on a terminal."""
    p.add_argument(
        "--progress",
        action="store_true",
        help="print one progress line per 10 %% on stderr (the default when stderr is not a terminal, "
        "except with --json)",
    )


def progress_reporter(args, command: str, unit: str = ""):
    """What a long command reports progress with: ``True`` (a live bar on a terminal), a
    :class:`ProgressLines` (stderr is a file or a pipe, or ``--progress``) or ``False`` (``--json``)."""
    if getattr(args, "progress", False):
        return ProgressLines(command, unit)
    if getattr(args, "json", False):
        return False
    return True if sys.stderr.isatty() else ProgressLines(command, unit)
