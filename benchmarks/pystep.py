"""Item 2: one controller step called from Python, three ways.

* the CasADi Function ``controller_step(ctrl)`` called with numpy arrays (CasADi's VM);
* the shipped C step through ``ccode.sil.compiled_step`` (a ``casadi.external``, same call);
* :class:`benchmarks.numpy_impl.NumpyStep`, the same step in plain numpy.

Before timing, the numpy step is checked against the CasADi step on random inputs.
"""

from __future__ import annotations

import numpy as np

from .numpy_impl import NumpyStep
from .stats import log, median, per_call_us

AGREE_TOL = 1e-12


def _outputs(res) -> np.ndarray:
    return np.concatenate([np.asarray(v, dtype=float).ravel() for v in res])


def agreement(ctrl, step, *, n: int = 20, seed: int = 0) -> float:
    """Largest difference, relative to max(1, |value|), of NumpyStep against ``step`` on random inputs."""
    rng = np.random.default_rng(seed)
    ref = NumpyStep(ctrl)
    ns = step.size1_in(2)
    if ns != ref.ns:
        raise AssertionError(
            f"the CasADi step's state has {ns} entries, NumpyStep's {ref.ns}: update benchmarks/numpy_impl.py"
        )
    worst = 0.0
    for _ in range(n):
        x, r, s = rng.normal(size=ctrl.nx), float(rng.normal()), rng.normal(size=ns)
        a = _outputs(step(x, r, s))
        b = _outputs(ref(x, r, s))
        worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a)))))
    return worst


def run(design, *, smoke: bool) -> dict:
    from lqrdob_casadi.ccode import compiled_step
    from lqrdob_casadi.symbolic import controller_step

    ctrl = design.controller
    casadi_step = controller_step(ctrl)
    ns = casadi_step.size1_in(2)
    rng = np.random.default_rng(1)
    x, r, s = rng.normal(size=ctrl.nx) * 0.1, 1.0, rng.normal(size=ns) * 0.1
    log("Python step: agreement and timing")
    worst = agreement(ctrl, casadi_step)
    np_step = NumpyStep(ctrl)
    c_step = compiled_step(design)
    repeats, number = (3, 200) if smoke else (15, 2000)
    out = {
        "repeats": repeats,
        "calls_per_repeat": number,
        "state_size": ns,
        "numpy_vs_casadi_max_rel_diff": worst,
        "agreement_tolerance": AGREE_TOL,
    }
    out["compiled_vs_casadi_max_rel_diff"] = max(
        float(np.max(np.abs(_outputs(c_step(xi, 1.0, si)) - _outputs(casadi_step(xi, 1.0, si)))))
        for xi, si in ((rng.normal(size=ctrl.nx), rng.normal(size=ns)) for _ in range(5))
    )
    import casadi as ca

    x_dm, s_dm = ca.DM(x), ca.DM(s)
    for key, fn in (
        ("casadi_function", lambda: casadi_step(x, r, s)),
        ("compiled_step", lambda: c_step(x, r, s)),
        ("numpy", lambda: np_step(x, r, s)),
        # Diagnostic: the same call with the inputs already DM, to show the numpy -> DM conversion.
        ("casadi_function_dm_inputs", lambda: casadi_step(x_dm, r, s_dm)),
    ):
        us = per_call_us(fn, repeats=repeats, number=number)
        out[key] = {"us_median": median(us), "us_min": float(min(us))}
    return out
