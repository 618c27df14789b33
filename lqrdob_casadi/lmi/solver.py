"""The one place that calls the SDP solver: status checks and solver errors in plain words."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from .._cache import Cache
from ..errors import DesignInfeasibleError, SolverFailedError, SolverMissingError

DEFAULT_SOLVER = "CLARABEL"
# Clarabel's default 1e-8 leaves the LQR gains 1e-3 from the Riccati ones for the paper's axis with
# Q11 = 1e5 (its gramian spans ten decades); 1e-10 brings them to 4e-5 at no measurable cost.
CLARABEL_OPTIONS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)


def solve(problem, *, what: str, relax: str | Callable[[], str], solver: str | None = None) -> None:
    """Solve a cvxpy problem or raise an error that names the LMI and what to relax.

    ``relax`` may be a function: a diagnosis that costs work is then made only when it is needed.

    ``optimal_inaccurate`` is accepted here only because every caller checks its certificate with
    numpy afterwards; the solver's word alone never certifies anything.
    """
    import cvxpy as cp

    name = (solver or DEFAULT_SOLVER).upper()
    if name not in cp.installed_solvers():
        raise SolverMissingError(
            f"the SDP solver {name!r} is not installed (installed: {', '.join(cp.installed_solvers())}); "
            "install it, e.g. `pip install clarabel`, or choose another with the config's top-level key "
            'solver = "..."'
        )
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # cvxpy warns on optimal_inaccurate; the caller's numpy certificate is the judge. Its
            # other warnings (and numpy's) carry no advice a user can act on: the status check does.
            warnings.simplefilter("ignore")
            problem.solve(solver=name, **(CLARABEL_OPTIONS if name == "CLARABEL" else {}))
    except cp.error.SolverError:
        # Clarabel gives up rather than certify infeasibility on some infeasible LMIs.
        raise DesignInfeasibleError(f"{what} has no solution (the solver {name} gave up); {_text(relax)}") from None
    except (ValueError, ArithmeticError, cp.error.DCPError) as exc:
        # cvxpy refuses data with NaN/Inf ("Problem data contains NaN or Inf"): an intermediate
        # (a scaling, a ZOH) overflowed. The config's range checks keep this from user data.
        raise SolverFailedError(
            f"{what}: the solver {name} cannot take the problem data ({' '.join(str(exc).split())}); an "
            "intermediate overflowed: the axis' numbers span more than a double-precision SDP carries "
            "(docs/config.md gives the ranges it is tested on)"
        ) from None
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise DesignInfeasibleError(f"{what} has no solution (solver status {problem.status!r}); {_text(relax)}")


def _text(relax: str | Callable[[], str]) -> str:
    return relax() if callable(relax) else relax


# Compiling an LMI into the solver's form costs ten times solving it. The design's LMIs are built
# once per shape with cvxpy Parameters for their data (DPP), kept here, and re-solved with new data:
# one bounded cache, least recently used first out; the lock makes a shared problem safe to solve
# from several threads (one at a time).
PROBLEMS: Cache[Any] = Cache("compiled LMIs", 16)
LOCK = PROBLEMS.lock


def cached_problem(key: tuple, build: Callable[[], Any]) -> Any:
    """The problem ``build()`` makes for ``key`` (its shape), built once and kept (:data:`PROBLEMS`).

    Call it, set the parameters and solve while holding :data:`LOCK`.
    """
    return PROBLEMS.get(key, build)
