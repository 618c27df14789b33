"""Reports that do not alarm wrongly: warnings only about what the user can change, margins led by the
ones that cover every crossover.

Three mirrors of the realistic family (``lqrdob_casadi.model.mirror``, weighted by the rule of
docs/design.md) show each case:

- a driver lag's real pole ``-1/T`` above the 20-samples-a-period rule: the ZOH samples a real mode
  exactly, so neither the plant's pole nor the reference model's copy of it asks for a faster ``Ts``;
- a loop slower than its reference model with ``[lqr] targets`` in force: the targets rescale ``R``, so
  "raise Q relative to R" is no remedy; the one named (slow the reference model) is followed and works;
- a loop with three gain crossovers, one at the resonance phase-stabilised (its phase margin negative
  although the loop is stable): the report leads with the delay and disk margins, and names the
  crossover each phase margin belongs to.
"""

from __future__ import annotations

import json
import re
import tomllib

import numpy as np
import pytest
from test_frequency import independent_crossings, independent_loop

from lqrdob_casadi.cli import main
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.model.mirror import Mirror, config_text, mirror_config
from lqrdob_casadi.synthesis.pipeline import design

LAG = Mirror(141.0, 0.1, 3.16e-3, 6.32e3, T=2.5e-4, delay=0)  # 1/T = 4000 rad/s at Ts = 158 us
SLOW = Mirror(1000.0, 0.02, 1e-3, 2e3, delay=1)  # a 1 kHz mode at 2 kHz: the loop's error decays in seconds
THREE = Mirror(141.0, 0.1, 3.16e-3, 2e3, T=2.5e-4, delay=0)  # crosses 0 dB three times


def _rate_warnings(d) -> list[str]:
    return [w for w in d.warnings if w.startswith("sample rate too slow")]


def test_a_driver_lag_above_the_rate_rule_raises_no_rate_warning():
    cfg = mirror_config(LAG)
    lam = np.linalg.eigvals(cfg.axis.A1)
    real = lam[np.abs(lam.imag) < 1e-9]
    osc = lam[np.abs(lam.imag) >= 1e-9]
    rule = 2 * np.pi / 20
    # The case is the one the old rule flagged: the real lag pole breaks Ts |lambda| <= 2 pi / 20, the
    # mode's pair does not, and the reference model keeps the lag's pole (Assumption 2).
    assert np.allclose(real, -1 / LAG.T) and cfg.loop.Ts / LAG.T > rule
    assert np.all(cfg.loop.Ts * np.abs(osc) < rule)
    assert np.any(np.isclose(np.linalg.eigvals(cfg.ref.Ar), -1 / LAG.T))
    assert _rate_warnings(design(cfg)) == []


def test_an_undersampled_oscillatory_mode_still_warns():
    # The same mirror's resonance at 1 kHz sampled at 2 kHz: the pair breaks the rule; that is the user's Ts.
    d = design(mirror_config(SLOW))
    (w,) = [w for w in _rate_warnings(d) if "plant" in w]
    assert "oscillatory mode is 6283 rad/s" in w


def _with_reference(text: str, tau: float) -> str:
    """``text`` with its reference model slowed to ``tau`` s (critically damped, ``wn = 1/tau``)."""
    wn = 1.0 / tau
    out = re.sub(r"(?m)^wn = .*$", f"wn = {wn!r}", text)
    return re.sub(r"(?m)^zeta = .*$", "zeta = 1.0", out)


def test_a_slow_loop_under_targets_names_a_remedy_that_works():
    text = config_text(SLOW)
    d = design(parse(tomllib.loads(text), name="slow"))
    (w,) = [w for w in d.warnings if w.startswith("the feedback loop's slowest error mode")]
    assert "raise Q relative to R" not in w and "[lqr] targets choose R" in w
    tau = float(re.search(r"time constant ([0-9.e+-]+) s", w).group(1))
    # Followed: the reference model slowed past the loop's slowest mode, the warning is gone.
    followed = design(parse(tomllib.loads(_with_reference(text, 2 * tau)), name="slow-followed"))
    assert not [w for w in followed.warnings if w.startswith("the feedback loop's slowest error mode")]


def test_an_unasked_observer_level_is_no_warning_but_an_asked_one_is():
    text = config_text(SLOW)
    d = design(parse(tomllib.loads(text), name="slow"))
    bound = d.dob.gamma * np.sqrt(d.dob.mu)
    assert bound > 10.0  # the default level is not reached on this mirror
    assert not [w for w in d.warnings if "L2-Linf" in w]
    asked = text.replace('method = "bandwidth"', 'method = "bandwidth"\ngamma = 10.0', 1)
    d2 = design(parse(tomllib.loads(asked), name="slow-asked"))
    assert [w for w in d2.warnings if "L2-Linf" in w and "exceeds [observer] gamma = 10" in w]


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    path = tmp_path_factory.mktemp("three") / "three.toml"
    path.write_text(config_text(THREE), encoding="utf-8")
    return path


def test_a_phase_stabilised_crossover_is_named_and_the_margins_lead(three, capsys):
    assert main(["analyze", str(three)]) == 0
    out = capsys.readouterr().out.splitlines()
    # Second method: python-control's crossovers of the loop built apart (scipy's ZOH, the step's Jacobians).
    d = design(mirror_config(THREE))
    P, C = independent_loop(d)
    f_cross, pms = independent_crossings(-(C * P))
    assert len(f_cross) == 3 and sum(pms < 0) == 1
    margins = [i for i, line in enumerate(out) if line.lstrip().startswith(("delay margin", "disk margin"))]
    cross = [i for i, line in enumerate(out) if "gain crossovers" in line]
    assert margins and cross and max(margins) < cross[0]  # the margins that cover every crossover come first
    line = out[cross[0]]
    neg = float(f_cross[int(np.argmin(pms))])
    (stab,) = re.findall(r"([0-9.]+) Hz \(phase margin (-[0-9.]+) deg, delay margin [^)]*phase-stabilised\)", line)
    assert float(stab[0]) == pytest.approx(neg, rel=2e-3)
    assert float(stab[1]) == pytest.approx(min(pms), abs=0.2)


def test_a_run_shorter_than_the_estimates_window_simulates_and_sweeps(tmp_path, capsys):
    # A stiff mirror's config (the rule's duration: ten settling times of its fast reference model,
    # 30 ms) ends before the 0.1 s from which the paper measures the disturbance estimate: simulate
    # and robust ran into a SignalError; the measure is undefined there, said so, and the rest stands.
    path = tmp_path / "stiff.toml"
    path.write_text(config_text(Mirror(300.0, 0.05, 5e-3, 10e3)), encoding="utf-8")
    duration = tomllib.loads(path.read_text())["scenario"]["duration"]
    assert duration < 0.1
    assert main(["simulate", str(path), "--no-compare", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dob_error_rms"] is None and out["tracking_rms"] > 0
    assert main(["simulate", str(path), "--no-compare"]) == 0
    assert "dob_error_rms undefined (the run ends before t = 0.1 s" in capsys.readouterr().out
    assert main(["robust", str(path), "--samples", "3"]) == 0
    assert "dob_error_rms" in capsys.readouterr().out
