"""The rejection a mirror engineer states (issue 31, item 5): targets, the wider search, the limit named.

``[lqr] targets`` gains ``rejection_bandwidth_hz`` (``|S|`` <= -3 dB from 0 up to f) and
``sensitivity_at = { hz = [...], db = ... }``; with either set, the design searches the observer's
bandwidth and the speed weight with ``R`` (synthesis/reach.py). The figures are checked here by
their definitions on a dense grid of their own, at every vertex of the uncertainty, not by the
search's refined crossings; the limit a failure names is followed as a user would follow it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq
from test_frequency import independent_loop

from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.model.mirror import TARGETS, Mirror, config_text, mirror_config
from lqrdob_casadi.synthesis import reach
from lqrdob_casadi.synthesis.bandwidth import bandwidth_gain
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.targets import choose_weighting

from conftest import load_script

GRID = Path(__file__).resolve().parents[1] / "docs" / "examples" / "bandwidth_grid.py"
# The most demanding mirror: a 1 kHz mode, zeta 0.02, 10 kHz, a 0.1 ms lag, one sample of delay.
STIFF = Mirror(1000.0, 0.02, 1e-3, 10e3, T=1e-4, delay=1)


def _with(targets: dict, m: Mirror = STIFF):
    return mirror_config(m, targets={**TARGETS, **targets})


def _S_db(d, F: float):
    """``f -> |S|`` (dB) by python-control, on the loop test_frequency builds at uncertainty ``F``."""
    P, C = independent_loop(d, F)
    S = control.feedback(1, -(C * P))
    return lambda f: 20 * np.log10(np.abs(control.frequency_response(S, 2 * np.pi * f).complex.ravel()))


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (-100.0, r"targets\.rejection_bandwidth_hz must be a positive finite number"),
        ("100", r"targets\.rejection_bandwidth_hz must be a positive finite number \(Hz\); got '100'"),
        ({"hz": [50.0]}, r"targets\.sensitivity_at must be a table \{ hz = \[\.\.\.\], db = \.\.\. \}"),
        ({"hz": [], "db": -20.0}, r"targets\.sensitivity_at\.hz must list at least one line"),
        ({"hz": [50.0, -3.0], "db": -20.0}, r"targets\.sensitivity_at\.hz must be a positive finite frequency"),
        ({"hz": [50.0], "db": "low"}, r"targets\.sensitivity_at\.db must be a finite level in dB"),
    ],
)
def test_malformed_targets_are_refused_naming_the_key(value, match):
    data = tomllib.loads(config_text(STIFF))
    key = "sensitivity_at" if isinstance(value, dict) else "rejection_bandwidth_hz"
    data["lqr"]["targets"][key] = value
    with pytest.raises(ConfigError, match=match):
        parse(data)


def test_a_rejection_target_alone_or_above_nyquist_is_refused():
    cfg = mirror_config(STIFF, targets={"rejection_bandwidth_hz": 100.0})
    with pytest.raises(ConfigError, match="needs a robustness target beside it"):
        design(cfg)
    with pytest.raises(ConfigError, match=r"sensitivity_at\.hz must lie below Nyquist, 5000 Hz"):
        design(_with({"sensitivity_at": {"hz": [6000.0], "db": -3.0}}))


def test_without_a_rejection_target_the_single_r_search_is_the_same_call():
    cfg = mirror_config(STIFF)
    rho, at_bound, binding, _, knobs = reach.choose(cfg)
    rho0, _, binding0, at_bound0, _ = choose_weighting(cfg)
    assert (rho, binding, at_bound, knobs) == (rho0, binding0, at_bound0, (1.0, 1.0))  # exactly, not approx


def test_the_stiff_mirror_reaches_fs_40_with_more_than_r_and_every_vertex_shows_it():
    asked, lines = STIFF.fs / 40, [10.0, 50.0]
    # R alone, the observer at fs/50: the robustness targets bind below the bandwidth asked.
    _, figs_r, _, _, _ = choose_weighting(mirror_config(STIFF))
    assert figs_r["rejection_bandwidth_hz"] < asked
    b = STIFF.tf[2]
    unc = (np.array([0.0, 0.03 * b, 0.0]), np.array([-1.0, 0.0, 0.0]))  # the stiffness +-3 %
    targets = {**TARGETS, "rejection_bandwidth_hz": asked, "sensitivity_at": {"hz": lines, "db": -12.0}}
    cfg = parse(tomllib.loads(config_text(STIFF, uncertainty=unc, targets=targets)))
    d = design(cfg)
    assert d.certified
    ko, ks = d.weighting.knobs
    assert (ko, ks) != (1.0, 1.0)
    # The knobs reach the design's config, its observer gain and what every later path reads (d.config).
    assert d.config.observer.bandwidth == pytest.approx(ko * cfg.observer.bandwidth, rel=1e-12)
    assert d.config.lqr.Q[1, 1] == pytest.approx(ks * cfg.lqr.Q[1, 1], rel=1e-12)
    np.testing.assert_allclose(d.L, bandwidth_gain(cfg.axis, ko * cfg.observer.bandwidth), rtol=1e-12)
    # python-control on the loop test_frequency builds (scipy's ZOH, the CasADi step's Jacobians), at
    # every vertex: |S| <= -3 dB on a dense grid up to the bandwidth asked, its first rise through -3 dB
    # and |S| at the lines; the reported figures are the worst of the vertices.
    bws, at_lines = [], []
    for F in cfg.axis.vertices(nominal=True):
        S_db = _S_db(d, F)
        f = np.linspace(0.01, asked, 4000)
        assert S_db(f).max() <= -3.0, F
        g = np.geomspace(0.01, 0.4999 * STIFF.fs, 20_001)
        i = int(np.flatnonzero((S_db(g)[:-1] < -3.0) & (S_db(g)[1:] >= -3.0))[0])
        bws.append(brentq(lambda x, s=S_db: s(np.array([x]))[0] + 3.0, g[i], g[i + 1], xtol=1e-9))
        at_lines.append(S_db(np.array(lines)).max())
    assert max(at_lines) <= -12.0
    reached = d.weighting.reached
    assert reached["rejection_bandwidth_hz"] == pytest.approx(min(bws), rel=1e-6)
    assert reached["sensitivity_at"] == pytest.approx(max(at_lines), abs=1e-6)


def test_an_impossible_bandwidth_names_the_sample_rate_and_its_remedy_certifies(cli, tmp_path):
    m = Mirror(100.0, 0.1, 1e-3, 5e3, delay=1)
    text = config_text(m, targets={**TARGETS, "rejection_bandwidth_hz": 1000.0})  # fs/5: above fs/10
    path = tmp_path / "fast.toml"
    path.write_text(text)
    code, _, err0 = cli("design", path)
    err = err0
    assert code != 0 and "Traceback" not in err and "TargetsInfeasibleError" in err, err
    assert "The limit is the sample rate" in err and "fs / 10" in err, err
    rate = re.search(
        r"raise the loop rate to ([0-9.e+]+) Hz \(\[loop\] Ts = ([0-9.e+-]+), \[observer\] bandwidth = "
        r"([0-9.e+-]+) rad/s",
        err,
    )
    assert rate, err
    # Follow it as a user would: the two lines of the file.
    fixed = re.sub(r"(?m)^Ts = .*$", f"Ts = {rate.group(2)}", text)
    fixed = re.sub(r"(?m)^bandwidth = [0-9.e+-]+", f"bandwidth = {rate.group(3)}", fixed)
    assert float(rate.group(1)) * float(rate.group(2)) == pytest.approx(1.0, rel=1e-5)
    path.write_text(fixed)
    code, _, err = cli("design", path)
    assert code == 0, err
    d = design(parse(tomllib.loads(fixed)))
    assert d.certified and d.weighting.reached["rejection_bandwidth_hz"] >= 1000.0
    # The other remedy, the relaxed target, also certifies at the original rate.
    relax = re.search(r"relax \[lqr\] targets to rejection_bandwidth_hz = ([0-9.]+)", err0)
    assert relax, err0
    d = design(mirror_config(m, targets={**TARGETS, "rejection_bandwidth_hz": float(relax.group(1))}))
    assert d.certified


@pytest.fixture(scope="module")
def quick_rows():
    grid = load_script(GRID)
    return grid, [grid.outcome(p) for p in grid.points(quick=True)]


def test_the_quick_grid_reaches_its_bandwidth_or_names_the_limit(quick_rows):
    grid, rows = quick_rows
    assert len(rows) == 12 and {(r["fs"], r["delay"]) for r in rows} == {(5e3, 0), (5e3, 1), (10e3, 0), (10e3, 1)}
    named = ("the sample rate", "the delay", "the mode")
    for r in rows:
        assert r["status"] == "reached" or r["status"] in named, r
        if r["status"] == "reached":
            assert r["reached_hz"] >= (r["fs"] / 20 if r["delay"] == 0 else r["fs"] / 40), r
    assert math.isfinite(sum(r.get("reached_hz", 0.0) for r in rows))
    assert "all" in grid.table(rows)


def test_the_knobs_change_nothing_at_one_one():
    cfg = mirror_config(STIFF)
    assert reach.knobbed(cfg, 1.0, 1.0) is cfg
    k = reach.knobbed(cfg, 2.0, 0.5)
    assert k.observer.bandwidth == 2.0 * cfg.observer.bandwidth and k.lqr.Q[1, 1] == 0.5 * cfg.lqr.Q[1, 1]
    assert k.lqr.Q[0, 0] == cfg.lqr.Q[0, 0] and dataclasses.replace(k, name=cfg.name).loop == cfg.loop


def test_lqrdob_analyze_reports_the_loop_of_the_chosen_knobs(cli, tmp_path):
    # The analysis path reads the design's config: its loop, not the rule's fs/50 observer, is analysed.
    path = tmp_path / "stiff.toml"
    path.write_text(config_text(STIFF, targets={**TARGETS, "rejection_bandwidth_hz": STIFF.fs / 40}))
    code, out, err = cli("analyze", path, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["weighting"]["knobs"] != [1.0, 1.0]
    assert doc["rejection_bandwidth_hz"] >= STIFF.fs / 40
    assert doc["rejection_bandwidth_hz"] == pytest.approx(
        doc["weighting"]["reached"]["rejection_bandwidth_hz"], rel=1e-6
    )
