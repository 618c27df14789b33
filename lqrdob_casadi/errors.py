"""The package's exceptions: one base class, each also a builtin so callers can catch either.

Every class carries the exit code the ``lqrdob`` command returns for it (``exit_code``); the table
in README.md lists them. A subclass inherits its parent's code unless it is a failure of its own kind.
"""

__all__ = [
    "LqrdobError",
    "ConfigError",
    "ModelError",
    "MatchingError",
    "ScenarioError",
    "OutputPathError",
    "DesignInfeasibleError",
    "SolverFailedError",
    "SampledLoopUnstableError",
    "CertificateError",
    "SolverMissingError",
    "DataError",
    "CodegenError",
    "SignalError",
    "EXIT_CODES",
]


class LqrdobError(Exception):
    """Base class of every error this package raises on purpose."""

    exit_code: int = 1


class ConfigError(LqrdobError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""

    exit_code = 2


class ModelError(LqrdobError, ValueError):
    """The axis or reference model violates an assumption of the method."""

    exit_code = 2


class MatchingError(ModelError):
    """The reference model cannot be matched by the plant (Assumption 2)."""


class ScenarioError(ConfigError):
    """A simulation scenario (signals, duration, options) is malformed or too large to run."""


class OutputPathError(LqrdobError, OSError):
    """An output path cannot be written (checked before any work starts)."""

    exit_code = 2


class DesignInfeasibleError(LqrdobError, RuntimeError):
    """An LMI of the design has no solution for the given data."""

    exit_code = 3


class SolverFailedError(DesignInfeasibleError):
    """The SDP solver failed numerically (neither a solution nor a proof of infeasibility)."""


class CertificateError(LqrdobError, RuntimeError):
    """A solver reported success but the certificate does not hold when checked with numpy."""

    exit_code = 3


class SampledLoopUnstableError(LqrdobError, RuntimeError):
    """The loop as it will run, sampled at Ts, is not asymptotically stable."""

    exit_code = 3


class SolverMissingError(LqrdobError, RuntimeError):
    """The requested semidefinite solver is not installed."""

    exit_code = 4


class CodegenError(LqrdobError, RuntimeError):
    """C code generation or a build of the generated code failed (CasADi output, compiler, linker)."""

    exit_code = 5


class SignalError(LqrdobError, ValueError):
    """An array handed to an analysis function (metrics) is malformed: not the config's fault."""

    exit_code = 6


# exit code -> what it means, for the CLI's help and README.md's table (tests compare the two).
EXIT_CODES = {
    0: "success",
    1: "internal error (a bug: please report it with LQRDOB_DEBUG=1 for the traceback)",
    2: "bad input: config, model, scenario or output path (ConfigError, ModelError, MatchingError, "
    "ScenarioError, OutputPathError, DataError)",
    3: "design failed: infeasible LMI, solver failure, failed certificate or unstable sampled loop "
    "(DesignInfeasibleError, SolverFailedError, CertificateError, SampledLoopUnstableError)",
    4: "the requested SDP solver is not installed (SolverMissingError)",
    5: "C generation or build failed, e.g. no compiler (CodegenError)",
    6: "malformed array handed to an analysis function (SignalError)",
    130: "interrupted (Ctrl-C)",
}


class DataError(ConfigError):
    """A measured-data file (frequency response or time record) is malformed or too short to fit."""
