"""Both axes of the realistic mirror family (issue 24 on issue 19's points): the two-axis design of every
mirror of tests/test_mirror_family.py, its axis twice with 5 % input coupling covered by the design.

At least 98 % design and certify; every failure is one of the package's errors, with its message
(never a solver's traceback). Two alike axes give the Riccati pencil every eigenvalue twice, which
the Schur method cannot order: this is the test that keeps the Newton start of synthesis/tiptilt.py.
"""

from __future__ import annotations

import tomllib

import pytest
from test_mirror_family import POINTS, REQUIRED

from lqrdob_casadi.errors import LqrdobError
from lqrdob_casadi.model.mirror import Mirror, config_text
from lqrdob_casadi.model.tiptilt_config import parse_any
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt


def _tip_tilt(m: Mirror, coupling: float = 0.05) -> dict:
    """The mirror's one-axis config, its axis as both axes of a tip-tilt config."""
    doc = tomllib.loads(config_text(m))
    ax = doc.pop("axis")
    doc["axis"] = {
        "model": "tip_tilt",
        "coupling": [[1.0, coupling], [coupling, 1.0]],
        "coupling_uncertainty": coupling,
        "tip": ax,
        "tilt": dict(ax),
    }
    return doc


def _outcome(p: dict) -> tuple[str, str, bool]:
    m = Mirror(p["f0"], p["zeta"], p["dc_gain"], p["fs"], T=p["T"], delay=p["delay"])
    try:
        d = design_tip_tilt(parse_any(_tip_tilt(m)))
    except Exception as exc:  # collected and judged below
        return type(exc).__name__, str(exc), isinstance(exc, LqrdobError)
    return ("pass", "", True) if d.certified else ("uncertified", str(d.failed_checks()), True)


pytestmark = pytest.mark.slow  # the module designs a grid of two-axis mirrors


@pytest.fixture(scope="module")
def outcomes():
    return [(p, *_outcome(p)) for p in POINTS]


def test_at_least_98_percent_of_the_two_axis_family_design_and_certify(outcomes):
    passed = sum(1 for _, kind, _, _ in outcomes if kind == "pass")
    failures = [(p, kind, msg[:200]) for p, kind, msg, _ in outcomes if kind != "pass"]
    assert passed / len(outcomes) >= REQUIRED, failures


def test_every_two_axis_failure_is_the_packages_error_with_a_message(outcomes):
    bad = [(p, kind, msg[:200]) for p, kind, msg, ours in outcomes if kind != "pass" and not (ours and msg)]
    assert not bad, bad
