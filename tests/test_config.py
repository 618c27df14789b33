import math
import tomllib

import numpy as np
import pytest

from lqrdob_casadi.errors import ConfigError, ModelError
from lqrdob_casadi.model.config import ONE_AXIS_PRESETS, load, load_preset, parse, preset_text


def paper_dict():
    return tomllib.loads(preset_text("paper"))


def test_presets_load_with_the_papers_numbers():
    for name in ONE_AXIS_PRESETS:
        cfg = load_preset(name)
        np.testing.assert_array_equal(cfg.axis.A1, [[0, 1], [-1151.2, -25.78]])
        assert cfg.loop.Ts == 2e-4 and cfg.lqr.gamma == 10 and cfg.lqr.R[0, 0] == 0.1
    # paper-printed keeps the paper's Q; paper raises the position weight (docs/reproduction.md)
    np.testing.assert_array_equal(load_preset("paper-printed").lqr.Q, np.diag([10.0, 1e4]))
    np.testing.assert_array_equal(load_preset("paper").lqr.Q, np.diag([1e5, 1e4]))
    assert load_preset("paper-printed").lqr.K.tolist() == [[-0.0596, -0.003]]


def test_default_observer_bandwidth_is_a_fiftieth_of_the_sampling_frequency():
    assert load_preset("paper").observer.bandwidth == pytest.approx(2 * math.pi * 5000 / 50)


def test_a_config_file_loads(tmp_path):
    p = tmp_path / "axis.toml"
    p.write_text(preset_text("paper").replace('name = "paper"', 'name = "mine"'))
    assert load(p).name == "mine"


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        load(tmp_path / "nope.toml")


def test_invalid_toml_is_a_config_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[axis\nK = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load(p)


def _with(section, key, value):
    d = paper_dict()
    if value is None:
        d[section].pop(key)
    else:
        d[section][key] = value
    return d


@pytest.mark.parametrize(
    "section, key, value, match",
    [
        ("loop", "Ts", -1e-4, r"\[loop\] Ts must be a positive sample period in seconds; got -0.0001"),
        ("loop", "Ts", "2e-4", r"\[loop\] Ts must be a number; got '2e-4'"),
        ("loop", "Ts", None, r"\[loop\] Ts is missing"),
        ("loop", "u_max", 0.0, r"\[loop\] u_max must be a positive actuator limit"),
        ("lqr", "Q", [[1.0, 0.0], [0.0, -1.0]], r"\[lqr\] Q must be positive semidefinite; got eigenvalues -1, 1"),
        ("lqr", "Q", [[1.0, 2.0, 3.0]], r"\[lqr\] Q must have shape 2x2; got 1x3"),
        ("lqr", "R", 0.0, r"\[lqr\] R must be positive"),
        (
            "lqr",
            "method",
            "riccati",
            r"\[lqr\] method must be one of \['sampled', 'continuous', 'given'\]; got 'riccati'",
        ),
        ("lqr", "Qq", 1.0, r"unknown key\(s\) \['Qq'\] in \[lqr\]"),
        ("lqr", "initial_error", [0.0, 0.0], r"initial_error must not be zero"),
        ("lqr", "K", [1.0, 2.0], r"\[lqr\] K is given but method = 'sampled'"),
        ("observer", "bandwidth", -5.0, r"\[observer\] bandwidth must be a positive number of rad/s"),
        ("observer", "method", "given", r"\[observer\] L is missing"),
        ("axis", "model", "bode", r"\[axis\] model must be one of"),
        ("axis", "K", float("nan"), r"\[axis\] K must be a number; got nan"),
        ("axis", "Dw", [0.01, "x"], r"\[axis\] Dw must be a matrix of numbers"),
        ("axis", "Ra", 1.0, r"unknown key\(s\) \['Ra'\] in \[axis\] for model = 'transfer_function'"),
        ("reference", "Ar", [[0.0, 1.0]], r"\[reference\] Ar must have shape 2x2; got 1x2"),
    ],
)
def test_bad_values_name_the_key_what_was_expected_and_what_came(section, key, value, match):
    # Malformed axis matrices surface as ModelError from the axis constructor, prefixed with the section.
    with pytest.raises((ConfigError, ModelError), match=match):
        parse(_with(section, key, value))


def test_non_hurwitz_reference_names_the_section():
    with pytest.raises(ModelError, match=r"\[reference\] Ar has eigenvalue .* must be Hurwitz"):
        parse(_with("reference", "Ar", [[0.0, 1.0], [4.0, -2.828]]))


def test_unknown_section_is_named():
    d = paper_dict()
    d["desing"] = {}
    with pytest.raises(ConfigError, match=r"unknown section\(s\) \['desing'\]"):
        parse(d)


def test_unknown_preset_lists_the_presets():
    with pytest.raises(
        ConfigError,
        match=r"unknown preset 'paper2'; the built-in presets are "
        r"\['paper', 'paper-printed', 'paper-jitter', 'tip-tilt'\]",
    ):
        load_preset("paper2")


def test_text_is_never_evaluated():
    # A number written as an expression is a string to TOML and is refused, not computed.
    with pytest.raises(ConfigError, match=r"\[axis\] K must be a number; got \"__import__"):
        parse(_with("axis", "K", "__import__('os').getcwd()"))


def test_motor_axis_config():
    d = paper_dict()
    d["axis"] = dict(model="motor", Ra=2.0, La=1e-3, Kb=0.05, Cm=0.05, fm=1e-4, Km=0.5, JL=1e-3)
    cfg = parse(d)
    assert cfg.axis.nx == 2


def test_state_space_axis_config():
    d = paper_dict()
    d["axis"] = dict(model="state_space", A1=[[0, 1], [-1151.2, -25.78]], B1=[0, 207])
    cfg = parse(d)
    np.testing.assert_array_equal(cfg.axis.B1, [[0], [207]])


def test_reference_from_wn_zeta_is_the_papers_eq_40_model():
    # Eq. (40): zeta = 0.707, wn = 2 gives Ar = [[0, 1], [-4, -2.828]]; the paper's Br = [0, 1] is dc_gain 1/4.
    d = paper_dict()
    d["reference"] = {"wn": 2.0, "zeta": 0.707, "dc_gain": 0.25}
    ref = parse(d).ref
    np.testing.assert_allclose(ref.Ar, [[0.0, 1.0], [-4.0, -2.828]], rtol=1e-15)
    np.testing.assert_allclose(ref.Br, [[0.0], [1.0]], rtol=1e-15)
    # Position at rest per unit r: -C1 Ar^-1 Br.
    assert (-np.linalg.solve(ref.Ar, ref.Br))[0, 0] == pytest.approx(0.25)
    d["reference"] = {"wn": 2.0, "zeta": 0.707}
    assert (-np.linalg.solve(parse(d).ref.Ar, parse(d).ref.Br))[0, 0] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "reference, match",
    [
        ({"wn": 2.0, "zeta": 0.707, "Ar": [[0.0, 1.0], [-4.0, -2.828]]}, r"gives both \['Ar'\] and \['wn', 'zeta'\]"),
        ({"wn": 2.0}, r"\[reference\] zeta is missing"),
        ({"wn": -2.0, "zeta": 0.7}, r"\[reference\] wn must be a positive number"),
        ({}, r"\[reference\] Ar is missing"),
    ],
)
def test_reference_takes_exactly_one_form(reference, match):
    d = paper_dict()
    d["reference"] = reference
    with pytest.raises(ConfigError, match=match):
        parse(d)


def test_a_name_with_c_comment_characters_is_refused_and_a_file_stem_is_made_safe(tmp_path):
    d = paper_dict()
    d["name"] = 'x"; */ #error injected /*'
    with pytest.raises(ConfigError, match=r"name must be 1 to 64 characters from A-Z"):
        parse(d)
    p = tmp_path / "my axis*.toml"
    p.write_text(preset_text("paper").replace('name = "paper"\n', ""))
    assert load(p).name == "my_axis_"
