"""The package's exceptions: one base class, each also a builtin so callers can catch either."""

__all__ = [
    "LqrdobError",
    "ConfigError",
    "ModelError",
    "MatchingError",
    "DesignInfeasibleError",
    "SolverMissingError",
    "SampledLoopUnstableError",
    "CertificateError",
    "ScenarioError",
    "DataError",
    "CodegenError",
]


class LqrdobError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(LqrdobError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class ModelError(LqrdobError, ValueError):
    """The axis or reference model violates an assumption of the method."""


class MatchingError(ModelError):
    """The reference model cannot be matched by the plant (Assumption 2)."""


class DesignInfeasibleError(LqrdobError, RuntimeError):
    """An LMI of the design has no solution for the given data."""


class SolverMissingError(LqrdobError, RuntimeError):
    """The requested semidefinite solver is not installed."""


class CertificateError(LqrdobError, RuntimeError):
    """A solver reported success but the certificate does not hold when checked with numpy."""


class SampledLoopUnstableError(LqrdobError, RuntimeError):
    """The loop as it will run, sampled at Ts, is not asymptotically stable."""


class ScenarioError(ConfigError):
    """A simulation scenario (signals, duration, options) is malformed."""


class CodegenError(LqrdobError, RuntimeError):
    """C code generation or a build of the generated code failed (CasADi output, compiler, linker)."""


class DataError(ConfigError):
    """A measured-data file (frequency response or time record) is malformed or too short to fit."""
