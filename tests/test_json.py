"""The one JSON walker: standard JSON out of every result dataclass (no NaN, no Infinity)."""

import json
import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from lqrdob_casadi._json import FLAT, SKIP, to_jsonable
from lqrdob_casadi.synthesis.pipeline import LqrKind


@dataclass(frozen=True)
class _Inner:
    value: float
    kind: LqrKind


@dataclass(frozen=True, eq=False)
class _Outer:
    K: np.ndarray = field(metadata=FLAT)
    P: np.ndarray
    inner: tuple[_Inner, ...]
    by_F: dict
    run: object = field(default=None, metadata=SKIP)


def test_walker_writes_standard_json_with_null_for_nan_and_inf():
    obj = _Outer(
        K=np.array([[-0.06, -0.003]]),
        P=np.eye(2),
        inner=(_Inner(math.nan, LqrKind.SAMPLED), _Inner(np.float64(-math.inf), LqrKind.GIVEN)),
        by_F={"+1": np.float32(0.5)},
        run=object(),  # left out: it has no JSON form
    )
    text = json.dumps(to_jsonable(obj), allow_nan=False)  # raises on NaN/Infinity
    assert json.loads(text) == {
        "K": [-0.06, -0.003],
        "P": [[1.0, 0.0], [0.0, 1.0]],
        "inner": [{"value": None, "kind": "sampled"}, {"value": None, "kind": "given"}],
        "by_F": {"+1": 0.5},
    }


def test_walker_refuses_a_value_without_json_form():
    with pytest.raises(TypeError, match="no JSON form for a object"):
        to_jsonable({"x": object()})
    with pytest.raises(TypeError, match="mapping keys must be str"):
        to_jsonable({1.0: 2.0})


def test_design_cross_checks_are_a_json_object_with_the_report_keys(paper_design):
    cc = to_jsonable(paper_design.cross_checks)
    assert set(cc) == {"continuous", "sampled", "continuous_riccati_at_Ts", "R"}
    assert cc["R"] == float(paper_design.config.lqr.R[0, 0])  # the design's R, which every check runs at
    assert set(cc["continuous"]) == {"K_lmi", "K_riccati", "relative_error", "failed"}
    assert cc["continuous"]["failed"] is None and cc["sampled"]["failed"] is None
    assert len(cc["sampled"]["K_riccati"]) == paper_design.axis.nx  # flat, as the report prints it


# The keys scripts read from `lqrdob design --json` (README.md, docs/design.md): they stay as they are.
DESIGN_JSON_KEYS = {
    "name",
    "Ts",
    "u_max",
    "lqr_method",
    "lqr_source",
    "observer_method",
    "K1",
    "K2",
    "K",
    "L",
    "observer_bandwidth",
    "certified",
    "sampled_spectral_radius",
    "sampled_spectral_radius_by_F",
    "feedback_loop",
    "warnings",
    "lqr_certificate",
    "dob_certificate",
    "cross_checks",
    "weighting",
}


@pytest.mark.parametrize("cross_check", [True, False])
def test_design_json_has_the_documented_keys_and_the_designs_numbers(paper_design, printed_design, cross_check):
    d = paper_design if cross_check else printed_design
    s = json.loads(json.dumps(to_jsonable(d.summary()), allow_nan=False))
    assert set(s) == DESIGN_JSON_KEYS
    np.testing.assert_array_equal(s["K"], np.ravel(d.K))
    np.testing.assert_array_equal(s["L"], np.ravel(d.L))
    assert s["u_max"] is None  # no actuator limit in either preset: JSON null, never Infinity
    assert s["sampled_spectral_radius"] == max(d.sampled.spectral_radius.values())
    assert (s["cross_checks"] == {}) is (not cross_check)
    assert (s["weighting"] is None) is (d.config.lqr.targets is None)
