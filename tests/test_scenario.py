"""The [scenario] table: signals evaluate as documented, bad input names its key."""

import math
import tomllib

import numpy as np
import pytest

from lqrdob_casadi.errors import ConfigError, ScenarioError
from lqrdob_casadi.model.config import load_preset, parse, preset_text
from lqrdob_casadi.model.scenario import Exp, Sine, Step, Switching, Zero, paper_scenario, parse_scenario


def test_empty_scenario_is_a_unit_step_without_disturbances():
    s = parse_scenario({}, nx=2)
    assert s.duration == 10.0 and s.r == Step(1.0, 0.0)
    assert s.d == Zero() and s.w == (Zero(),) and s.F == Zero()
    assert s.x0 == (0.0, 0.0) and s.delay == 0 and not s.has_noise


def test_presets_carry_the_papers_scenario():
    expected = paper_scenario()
    for name in ("paper", "paper-printed"):
        s = load_preset(name).scenario
        assert s == expected
    t = np.array([0.0, 0.5, 2.0])
    assert np.allclose(expected.d(t), np.sin(t)) and np.allclose(expected.F(t), np.sin(t))
    assert np.allclose(expected.w[0](t), np.exp(-5 * t)) and expected.duration == 40.0


def test_signals_evaluate_to_their_closed_forms():
    t = np.linspace(0.0, 3.0, 31)
    s = parse_scenario(
        {
            "r": {"kind": "ramp", "slope": 2.0, "time": 1.0},
            "d": {"kind": "sine", "amplitude": 0.5, "omega": 3.0, "phase": 0.25},
            "w": {"kind": "table", "t": [0.0, 1.0, 2.0], "value": [0.0, 2.0, -2.0]},
            "F": {"kind": "constant", "value": -0.5},
        },
        nx=2,
    )
    assert np.allclose(s.r(t), 2.0 * np.maximum(t - 1.0, 0.0))
    assert np.allclose(s.d(t), 0.5 * np.sin(3.0 * t + 0.25))
    # linear between the samples, the end values held outside them
    assert np.allclose(s.w[0](np.array([0.5, 1.5, 2.0, 3.0])), [1.0, 0.0, -2.0, -2.0])
    assert np.allclose(s.F(t), -0.5)
    assert np.allclose(Step(3.0, 1.0)(np.array([0.999, 1.0, 2.0])), [0.0, 3.0, 3.0])
    assert np.allclose(Exp(2.0, 4.0)(t), 2.0 * np.exp(-4.0 * t))


def test_switching_uncertainty_flips_sign_every_half_period():
    F = parse_scenario({"F": {"kind": "switching", "period": 2.0, "sign": -1}}, nx=2).F
    assert F == Switching(2.0, -1.0)
    assert list(F(np.array([0.0, 0.99, 1.0, 1.99, 2.0]))) == [-1.0, -1.0, 1.0, 1.0, -1.0]


def test_noise_delay_and_initial_state_are_read():
    s = parse_scenario({"noise": {"std": [1e-6, 1e-4], "seed": 7}, "delay": 1, "x0": [0.1, 0]}, nx=2)
    assert s.noise_std == (1e-6, 1e-4) and s.noise_seed == 7 and s.has_noise
    assert s.delay == 1 and s.x0 == (0.1, 0.0)
    assert parse_scenario({"noise": {"std": 1e-5}}, nx=3).noise_std == (1e-5,) * 3


def test_one_w_table_drives_every_channel_or_a_list_gives_one_each():
    assert parse_scenario({"w": {"kind": "exp", "rate": 5.0}}, nx=2, nw=2).w == (Exp(1.0, 5.0),) * 2
    s = parse_scenario({"w": [{"kind": "zero"}, {"kind": "sine"}]}, nx=2, nw=2)
    assert s.w == (Zero(), Sine())


@pytest.mark.parametrize(
    "data, match",
    [
        (
            {"r": {"kind": "square"}},
            r"\[scenario\] r\.kind must be one of \['step', 'sine', 'ramp', 'table'\]; got 'square'",
        ),
        ({"d": {"kind": "chirp"}}, r"\[scenario\] d\.kind must be one of .*; got 'chirp'"),
        ({"r": {"kind": "exp"}}, r"r\.kind must be one of"),  # exp is a disturbance, not a reference
        ({"F": {"kind": "sine"}}, r"F\.kind must be one of \['sin', 'constant', 'switching', 'zero'\]; got 'sine'"),
        ({"duration": -1.0}, r"\[scenario\] duration must be a positive number; got -1\.0"),
        ({"duration": 0}, r"duration must be a positive number; got 0\.0"),
        ({"duration": math.nan}, r"\[scenario\] duration must be a finite number; got nan"),
        ({"duration": "40"}, r"duration must be a number; got '40'"),
        ({"r": {"kind": "step", "amplitude": math.nan}}, r"\[scenario\] r\.amplitude must be a finite number; got nan"),
        ({"d": {"kind": "sine", "freq": 1.0}}, r"unknown key\(s\) \['freq'\] in d of kind 'sine'"),
        ({"r": 1.0}, r"\[scenario\] r must be a table like \{ kind = \"step\", amplitude = 1\.0 \}; got 1\.0"),
        ({"F": {"kind": "constant", "value": 1.5}}, r"F\.value must be a number in \[-1, 1\]"),
        ({"F": {"kind": "sin", "amplitude": 2.0}}, r"F\.amplitude must be a number in \[-1, 1\]"),
        ({"F": {"kind": "switching"}}, r"F of kind 'switching' needs \['period'\]"),
        ({"w": {"kind": "table", "t": [0.0, 0.0], "value": [1.0, 2.0]}}, r"w\.t must be strictly increasing times"),
        ({"w": {"kind": "table", "t": [0.0, 1.0], "value": [1.0]}}, r"w\.value must be a list of 2 numbers"),
        ({"x0": [0.0]}, r"\[scenario\] x0 must be a list of 2 numbers; got \[0\.0\]"),
        ({"noise": {"std": [1e-6, -1e-4]}}, r"noise\.std\[1\] must be a number >= 0"),
        ({"noise": {"std": [0.0, 0.0], "seed": -1}}, r"noise\.seed must be an integer >= 0"),
        ({"delay": 2.5}, r"\[scenario\] delay must be a latency in samples, a number in \[0, 2\] .*; got 2\.5"),
        ({"u_max": 5.0}, r"unknown key\(s\) \['u_max'\] in \[scenario\]"),
        (
            {"r": {"kind": "step", "amplitude": 1e300}},
            r"\[scenario\] r\.amplitude = 1e\+300 is beyond the usable range",
        ),
        ({"x0": [1e13, 0.0]}, r"\[scenario\] x0\[0\] = 1e\+13 is beyond the usable range \|value\| <= 1e\+12"),
    ],
)
def test_bad_scenario_names_the_key_expected_and_got(data, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(data, nx=2)


def test_config_rejects_a_bad_scenario_as_a_config_error():
    data = tomllib.loads(preset_text("paper"))
    data["scenario"]["duration"] = -40.0
    with pytest.raises(ConfigError, match=r"\[scenario\] duration must be a positive number"):
        parse(data)
    data["scenario"] = {"r": {"kind": "step"}, "typo": 1}
    with pytest.raises(ScenarioError, match=r"unknown key\(s\) \['typo'\] in \[scenario\]"):
        parse(data)
