"""lqrdob-casadi: disturbance-observer-based LQR tracking control for a servo axis.

The pipeline, one module a stage: :mod:`axis` (the plant and reference model) -> :mod:`config` ->
:mod:`design` (model matching, LQR and observer LMIs, numpy-checked certificates) ->
:mod:`symbolic` (CasADi Functions) -> simulation -> C code generation.

Heavy imports (cvxpy, CasADi) happen in the modules that need them, not here.
"""

from .errors import (
    CertificateError,
    CodegenError,
    ConfigError,
    DesignInfeasibleError,
    LqrdobError,
    MatchingError,
    ModelError,
    SampledLoopUnstableError,
    ScenarioError,
    SolverMissingError,
)

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "LqrdobError",
    "ConfigError",
    "ModelError",
    "MatchingError",
    "DesignInfeasibleError",
    "SolverMissingError",
    "CertificateError",
    "SampledLoopUnstableError",
    "ScenarioError",
    "CodegenError",
]
