"""The API takes a config the way the command does: a Config, a preset's name or a TOML file's path.

``lqrdob design --preset paper`` and ``lqrdob design axis.toml`` have their one-line API forms,
``lq.design("paper")`` and ``lq.design("axis.toml")``; each must give the design of the loaded config
(the expected values are those of ``lq.load_preset``, the documented long form), and anything else
is refused naming the parameter, what it takes and what came.
"""

from __future__ import annotations

import pytest

import lqrdob_casadi as lq
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import preset_text


@pytest.fixture(scope="module")
def paper():
    return lq.design(lq.load_preset("paper"))


def test_a_presets_name_designs_the_preset(paper):
    d = lq.design("paper")
    assert d.name == "paper"
    assert d.K == paper.K and d.L == paper.L and d.K1 == paper.K1 and d.R == paper.R
    assert d.certified


def test_a_toml_path_designs_the_file(tmp_path, paper):
    f = tmp_path / "axis.toml"
    f.write_text(preset_text("paper"), encoding="utf-8")
    for given in (f, str(f)):
        d = lq.design(given)
        assert d.K == paper.K and d.L == paper.L


def test_analyze_and_generate_take_a_name_as_the_command_takes_preset(tmp_path, paper):
    a = lq.analyze("paper")
    assert a.to_json() == lq.analyze(paper).to_json()
    code = lq.generate("paper", tmp_path / "c", vectors=False)
    assert code.design_sha256 == lq.generate(paper, tmp_path / "d", vectors=False).design_sha256


def test_a_tip_tilt_name_runs_both_axes():
    d = lq.design("tip-tilt")
    assert isinstance(d, lq.DesignResult) and len(d.K) == 2  # one result type: a row per input


def test_competitor_takes_a_name():
    assert lq.competitor("paper", "pid", knob=300.0).knob == 300.0


def test_an_unknown_name_lists_the_presets():
    with pytest.raises(ConfigError, match=r"config: 'nope' is neither a built-in preset \(paper, .*tip-tilt\)"):
        lq.design("nope")
    with pytest.raises(ConfigError, match="controller: 'nope'"):
        lq.simulate("nope")


def test_a_missing_file_says_it_cannot_be_read(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        lq.design(tmp_path / "absent.toml")


@pytest.mark.parametrize("bad", [42, 1.5, None, ["paper"]])
def test_anything_else_is_refused_naming_the_parameter(bad):
    with pytest.raises(TypeError, match=rf"config: expected a Config .*; got {type(bad).__name__}"):
        lq.design(bad)
    with pytest.raises(TypeError, match=rf"controller: expected a DesignResult, .*; got {type(bad).__name__}"):
        lq.analyze(bad)
