"""The realistic mirror family (issue 19, item 5): at least 98 % design and certify, every failure says why.

The points cover the family of the issue (resonance 20 Hz-1 kHz, damping 0.02-0.5, DC gain
1e-3-1e-2 rad/V, driver lag 0-0.5 ms, loop rate 2-20 kHz, delay 0/1), weighted by the rule of
docs/design.md ("How to weight a mirror"):

- the 32 corners of a half fraction of the 2^6 box (delay = the product of the other five signs),
  a resolution VI design: every pair and triple of parameters meets all their combinations of ends;
- the middle of every range (geometric for the log-spread ones, 0.25 ms for the lag) at both delays;
- each range's two ends with the others at the middle, at both delays.

54 points: one failure already drops the rate below 98 %. ``benchmarks/mirror_grid.py`` runs
the full 720-point grid.
"""

from __future__ import annotations

import itertools

import pytest

from lqrdob_casadi.errors import LqrdobError
from lqrdob_casadi.model.mirror import Mirror, mirror_config
from lqrdob_casadi.synthesis.pipeline import design

ENDS = {"f0": (20.0, 1000.0), "zeta": (0.02, 0.5), "dc_gain": (1e-3, 1e-2), "T": (0.0, 5e-4), "fs": (2e3, 20e3)}
MIDDLE = {"f0": 141.0, "zeta": 0.1, "dc_gain": 3.16e-3, "T": 2.5e-4, "fs": 6.32e3}
REQUIRED = 0.98


def _points() -> list[dict]:
    pts = []
    for signs in itertools.product((0, 1), repeat=5):
        p = {k: ENDS[k][s] for k, s in zip(ENDS, signs)}
        p["delay"] = sum(signs) % 2
        pts.append(p)
    for delay in (0, 1):
        pts.append({**MIDDLE, "delay": delay})
        for k, ends in ENDS.items():
            pts += [{**MIDDLE, k: end, "delay": delay} for end in ends]
    return pts


POINTS = _points()


def _outcome(p: dict) -> tuple[str, str, bool]:
    """``("pass", "", True)``, or the failure's class, its message and whether it is an LqrdobError."""
    m = Mirror(p["f0"], p["zeta"], p["dc_gain"], p["fs"], T=p["T"], delay=p["delay"])
    try:
        d = design(mirror_config(m))
    except Exception as exc:  # every failure is collected and judged below, none stops the survey
        return type(exc).__name__, str(exc), isinstance(exc, LqrdobError)
    return ("pass", "", True) if d.certified else ("uncertified", str(d.failed_checks()), True)


@pytest.fixture(scope="module")
def outcomes():
    return [(p, *_outcome(p)) for p in POINTS]


def test_the_points_cover_every_end_and_middle():
    # Guards the survey itself: every end and middle of every parameter is designed, at both delays.
    assert len(POINTS) == 54 and len({tuple(sorted(p.items())) for p in POINTS}) == 54
    for k in ENDS:
        for value in (*ENDS[k], MIDDLE[k]):
            assert {p["delay"] for p in POINTS if p[k] == value} == {0, 1}, (k, value)


def test_at_least_98_percent_design_and_certify(outcomes):
    failed = [(p, cls, msg) for p, cls, msg, _ in outcomes if cls != "pass"]
    rate = 1 - len(failed) / len(outcomes)
    report = "\n".join(f"{p}: {cls}: {msg[:200]}" for p, cls, msg in failed)
    assert rate >= REQUIRED, f"{len(outcomes) - len(failed)} of {len(outcomes)} ({100 * rate:.1f} %) passed:\n{report}"


def test_every_failure_names_its_reason(outcomes):
    # A failure must be one of the package's errors (a bare numpy or solver exception is a bug)
    # and its message must say what failed: more than a class name.
    bad = [(p, cls, msg) for p, cls, msg, ours in outcomes if cls != "pass" and (not ours or len(msg.split()) < 5)]
    assert not bad, "\n".join(f"{p}: {cls}: {msg!r}" for p, cls, msg in bad)
