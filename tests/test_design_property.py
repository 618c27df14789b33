"""Property: any second-order axis either gets a design whose loop is stable at Ts, checked here by a
second method, or a documented error; never a silent bad gain."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lqrdob_casadi.errors import (
    CertificateError,
    ConfigError,
    DesignInfeasibleError,
    ModelError,
    SampledLoopUnstableError,
)
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.synthesis.pipeline import design

from conftest import loop_matrix_via_casadi

DOCUMENTED = (CertificateError, ConfigError, DesignInfeasibleError, ModelError, SampledLoopUnstableError)
EXAMPLES = 30
# At least half of the examples must get a design: otherwise the property would hold by every example
# raising a documented error. The examples are derandomized, so the count is reproducible (-s shows it).
MIN_DESIGNS = EXAMPLES // 2
outcomes: list[str] = []


axes = st.fixed_dictionaries(
    {
        "K": st.floats(1.0, 2000.0),
        "a": st.floats(-40.0, 60.0),
        "b": st.floats(-3000.0, 3000.0),
        "zeta": st.floats(0.3, 1.2),
        "wn": st.floats(0.5, 30.0),
        "q1": st.floats(0.1, 1e3),
        "q2": st.floats(1e-2, 1e4),
        "R": st.floats(1e-3, 10.0),
        "unc": st.floats(0.0, 0.05),
        "Ts": st.sampled_from([2e-4, 1e-3]),
    }
)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(axes)
def check_random_axis(p):
    u = [p["unc"], p["unc"]]
    cfg = {
        "axis": {"model": "transfer_function", "K": p["K"], "a": p["a"], "b": p["b"], "D2": u, "E1": u, "Dw": u},
        "reference": {"Ar": [[0.0, 1.0], [-(p["wn"] ** 2), -2 * p["zeta"] * p["wn"]]], "Br": [0.0, p["wn"] ** 2]},
        "loop": {"Ts": p["Ts"]},
        "lqr": {"Q": [[p["q1"], 0.0], [0.0, p["q2"]]], "R": p["R"]},
        "observer": {},
    }
    try:
        d = design(parse(cfg))
    except DOCUMENTED as exc:
        outcomes.append(type(exc).__name__)
        return
    outcomes.append("designed")
    for F in (-1.0, 0.0, 1.0):
        assert np.max(np.abs(np.linalg.eigvals(loop_matrix_via_casadi(d.axis, d.controller, F)))) < 1


def test_random_axes_get_a_stable_design_or_a_documented_error():
    outcomes.clear()
    check_random_axis()
    designed = outcomes.count("designed")
    print(f"{designed} of {len(outcomes)} random axes designed; the rest: {sorted(set(outcomes) - {'designed'})}")
    if designed < MIN_DESIGNS:
        pytest.fail(f"only {designed} of {len(outcomes)} random axes got a design (at least {MIN_DESIGNS} expected)")
