"""What a new user reads when the input is wrong (issue 35 B): plain numbers, the real fault named.

Each case runs the CLI in-process (``main(argv)``) or the loader, and checks the message against
what the input says (the numbers typed into the file), never against the code's own output.
"""

from __future__ import annotations

import json
import tomllib

import pytest

from lqrdob_casadi.cli import main
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import load_preset, parse, preset_text
from lqrdob_casadi.model.tiptilt_config import load_preset_any

PAPER_Q = "Q = [[100000.0, 0.0], [0.0, 10000.0]]"


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _config(tmp_path, old, new):
    text = preset_text("paper")
    assert old in text, old
    p = tmp_path / "case.toml"
    p.write_text(text.replace(old, new))
    return p


def test_a_negative_R_is_printed_as_the_number_written(tmp_path, capsys):
    code, out, err = _run(capsys, "design", _config(tmp_path, "R = 0.1", "R = -0.1"))
    assert code == 2 and out == ""
    assert "[lqr] R must be positive; got -0.1" in err
    assert "np." not in err


def test_a_negative_frequency_is_printed_as_the_number_written(tmp_path, capsys):
    data = tmp_path / "frf.csv"
    data.write_text("frequency_hz,magnitude,phase_deg\n-5.0,1.0,0\n10,1,0\n20,1,0\n")
    code, _, err = _run(capsys, "fit", data)
    assert code == 2
    assert "frequency -5.0 Hz" in err and "np." not in err, err


def test_an_asymmetric_Q_is_said_to_be_asymmetric_not_indefinite(tmp_path, capsys):
    # [[1, 5], [0, 1]] has the eigenvalues 1 and 1 (triangular): only its asymmetry is wrong.
    code, _, err = _run(capsys, "design", _config(tmp_path, PAPER_Q, "Q = [[1.0, 5.0], [0.0, 1.0]]"))
    assert code == 2
    assert "[lqr] Q must be symmetric" in err and "5.0" in err and "eigenvalues" not in err, err


def test_an_indefinite_Q_names_its_eigenvalues_as_plain_numbers(tmp_path, capsys):
    # [[1, 2], [2, 1]] has the eigenvalues -1 and 3.
    code, _, err = _run(capsys, "design", _config(tmp_path, PAPER_Q, "Q = [[1.0, 2.0], [2.0, 1.0]]"))
    assert code == 2
    assert "[lqr] Q must be positive semidefinite; got eigenvalues -1, 3" in err, err


def test_an_unknown_preset_lists_every_preset_and_every_listed_one_loads(capsys):
    code, _, err = _run(capsys, "design", "--preset", "nope")
    assert code == 2
    listed = err.split("the built-in presets are ")[1].strip()
    names = [n.strip(" '[]") for n in listed.split(",")]
    # The presets the README names: the paper's two, the jitter study's and the two-axis mirror.
    assert set(names) == {"paper", "paper-printed", "paper-jitter", "tip-tilt"}, err
    for name in names:
        assert load_preset_any(name) is not None
        assert preset_text(name).lstrip().startswith("#")


def test_the_tip_tilt_preset_text_is_the_two_axis_config():
    data = tomllib.loads(preset_text("tip-tilt"))
    assert data["axis"]["model"] == "tip_tilt"
    with pytest.raises(ConfigError, match="two axes"):
        load_preset("tip-tilt")


def test_an_infinite_u_max_is_refused_with_how_to_say_no_limit():
    data = tomllib.loads(preset_text("paper"))
    data["loop"]["u_max"] = float("inf")
    with pytest.raises(ConfigError, match=r"\[loop\] u_max .*got inf: omit the key for no limit"):
        parse(data)
    del data["loop"]["u_max"]
    assert parse(data).loop.u_max == float("inf")  # no key: no limit, as before


def test_an_unmet_observer_level_is_a_warning_not_a_line_beside_certified(tmp_path, capsys):
    # The bound gamma*sqrt(mu) does not depend on [observer] gamma (test_design): 0.2106 on the paper's
    # axis (docs/reproduction.md), so the preset's gamma = 10 is met and gamma = 0.1 cannot be.
    code, out, _ = _run(capsys, "design", "--no-cross-check")
    head, _, rest = out.partition("certified: yes")
    assert code == 0 and "L2-Linf bound" in head and ": met" in head and "warnings" not in rest, out
    text = preset_text("paper")
    observer = text.index("[observer]")
    p = tmp_path / "tight.toml"
    p.write_text(text[:observer] + text[observer:].replace("gamma = 10.0", "gamma = 0.1", 1))
    code, out, _ = _run(capsys, "design", p, "--no-cross-check")
    assert code == 0
    head, _, warnings = out.partition("certified: yes")
    assert "L2-Linf" not in head, out
    assert "warnings (1" in warnings and "exceeds [observer] gamma = 0.1" in warnings, out


def test_the_continuous_rows_say_which_R_they_run_at(capsys):
    # The preset's [lqr] R = 0.1 (its text); its targets choose R = 5.962 (README) for the design,
    # and the cross-checks run at the design's R while the "continuous LMI K" row runs at the config's.
    assert "R = 0.1 " in preset_text("paper")
    code, out, _ = _run(capsys, "design")
    assert code == 0
    assert "continuous Riccati gain (R = 5.962) run at Ts" in out, out
    code, out, _ = _run(capsys, "analyze", "--compare")
    assert code == 0
    row = next(line for line in out.splitlines() if line.strip().startswith("continuous LMI K"))
    assert "R = 0.1," in row, row


def test_analyze_refuses_lines_above_nyquist_naming_the_option_the_limit_and_the_value(capsys):
    code, out, err = _run(capsys, "analyze", "--lines", "10,1e6")
    assert code == 2 and out == ""
    # The paper's Ts = 2e-4 s: the Nyquist frequency is 1 / (2 Ts) = 2500 Hz.
    assert "--lines" in err and "Nyquist frequency 2500 Hz" in err and "1e+06 Hz" in err, err


def test_analyze_says_which_targets_a_knob_misses(capsys):
    # The preset's R = 5.962 is the smallest meeting delay margin >= 1 sample (README); a 12x smaller
    # R = 0.5 (knob 5 x the config's 0.1) is a faster loop with less delay margin.
    code, out, _ = _run(capsys, "analyze", "--knob", "5")
    assert code == 0
    missed = [line for line in out.splitlines() if "targets missed" in line]
    assert len(missed) == 1 and "delay margin" in missed[0] and "< 1 samples" in missed[0], out
    code, out, _ = _run(capsys, "analyze", "--knob", "5", "--json")
    assert code == 0
    assert any(m.startswith("delay margin ") for m in json.loads(out)["targets_missed"]), out
    code, out, _ = _run(capsys, "analyze")
    assert code == 0 and "targets missed" not in out  # as designed, the design meets them


def test_a_binding_target_says_where_it_fails_when_its_figure_jumps(tmp_path, capsys):
    # With delay = 1 the reached delay margin is 2 samples against a target of 1, yet it binds: 2 %
    # less R and one more sample of delay destabilise the loop (tests/test_targets.py, by
    # python-control), so no whole sample can be added just below, a margin of 0 there.
    text = preset_text("paper")
    p = tmp_path / "delay1.toml"
    p.write_text(text.replace("[loop]\n", "[loop]\ndelay = 1\n", 1))
    code, out, _ = _run(capsys, "design", p, "--no-cross-check", "--json")
    assert code == 0
    w = json.loads(out)["weighting"]
    assert w["binding"] == ["delay_margin_samples"]
    assert w["reached"]["delay_margin_samples"] > 1.5 and w["below"]["delay_margin_samples"] < 1, w
    assert "binding: delay_margin_samples (0 just below this R: one more sample of delay destabilises" in w["text"]
