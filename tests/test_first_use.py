"""What a new user hit on a first day (issue 22, item 2), through the ``lqrdob`` command.

The command runs in this process (conftest.py's ``cli``: ``main(argv)``, its exit code and what
reached file descriptors 1 and 2); test_bad_input.py and test_cli.py run the installed script itself.

Expected values come from an independent source each: the competitor's margin rule is checked by
analysing the explicit ``--knob`` a little past the chosen one; the DOB-LQR ``R`` that every command
prints is compared with ``lqrdob design --json``'s; codegen's JSON warnings with its stderr.
"""

from __future__ import annotations

import json
import re

import pytest
from test_bad_input import WARNING_TEXT, assert_clean_failure

from lqrdob_casadi import errors
from lqrdob_casadi.model.config import preset_text


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("cache"))


def _json(cli, *argv, cache):
    code, out, err = cli(*argv, "--json", cache=cache)
    assert code == 0, err
    assert "Traceback" not in err and not WARNING_TEXT.search(err), err
    return json.loads(out), err


@pytest.mark.parametrize("controller", ["pid", "adrc"])
def test_a_competitor_on_the_default_preset_runs_at_the_most_aggressive_knob_the_margins_allow(cli, cache, controller):
    # The paper's scenario has no spectrum (d = sin t): the knob is the margin rule's (docs/analysis.md).
    chosen, _ = _json(cli, "analyze", "--controller", controller, cache=cache)
    knob = chosen["knob"]
    assert knob is not None and knob > 0
    assert chosen["peak_sensitivity_db"] <= 6.0 + 1e-9 and chosen["delay_margin_samples"] >= 1.0 - 1e-9
    # Independently, through the explicit --knob path: 3 % faster breaks a margin.
    past, _ = _json(cli, "analyze", "--controller", controller, "--knob", f"{knob * 1.03!r}", cache=cache)
    assert past["peak_sensitivity_db"] > 6.0 or past["delay_margin_samples"] < 1.0, past
    code, out, err = cli("simulate", "--controller", controller, cache=cache)
    assert code == 0, err
    assert "no spectrum" in out.splitlines()[0], out  # the header says how the knob was chosen


def test_lqg_on_the_default_preset_runs_with_the_documented_sensor_noise(cli, cache):
    s, _ = _json(cli, "analyze", "--controller", "lqg", cache=cache)
    assert s["controller"] == "LQG" and s["peak_sensitivity_db"] <= 6.0 + 1e-9


def test_a_pid_report_lists_no_observer_error_and_an_adrc_report_does(cli, cache):
    code, out, err = cli("simulate", "--controller", "pid", "--knob", "50", cache=cache)
    assert code == 0, err
    assert "dob_error_rms" not in out and "tracking_rms" in out, out
    s, _ = _json(cli, "simulate", "--controller", "pid", "--knob", "50", cache=cache)
    assert s["dob_error_rms"] is None and s["tracking_rms"] > 0
    code, out, err = cli("simulate", "--controller", "adrc", "--knob", "300", cache=cache)
    assert code == 0, err
    assert "dob_error_rms" in out and "extended state observer" in out, out
    code, out, err = cli(
        "robust", "--controller", "pid", "--knob", "50", "--samples", "4", "--workers", "1", cache=cache
    )
    assert code == 0, err
    assert "dob_error_rms" not in out and "tracking_rms" in out, out


def test_the_dob_lqr_knob_is_the_same_R_in_every_command(cli, cache):
    # `lqrdob jitter`'s row of the design is checked on the one comparison of the default preset
    # (test_figure_content_more.py: its R and its progress lines); here the commands that take --knob.
    d, _ = _json(cli, "design", "--no-cross-check", cache=cache)
    R, scale = d["weighting"]["R"], d["weighting"]["R_scale"]
    code, out, err = cli("jitter", "--preset", "paper", "--duration", "3", cache=cache)
    # The paper preset has no spectrum for the jitter rule: that is a clean refusal.
    assert code == errors.ScenarioError.exit_code, err
    for command in ("analyze", "simulate"):
        code, out, err = cli(command, "--controller", "dob-lqr", "--knob", repr(scale), cache=cache)
        assert code == 0, err
        assert f"R = {R:.4g}" in out.splitlines()[0], out


def test_codegen_warns_the_same_in_json_and_on_stderr(cli, tmp_path, cache):
    s, err = _json(cli, "codegen", "-o", tmp_path / "c", "--unbounded", cache=cache)
    said = [line.removeprefix("lqrdob codegen: WARNING: ") for line in err.splitlines() if "WARNING:" in line]
    assert s["warnings"], "the paper preset has no u_max: the generator warns that the output is unbounded"
    assert s["warnings"] == said, (s["warnings"], err)
    assert any("UNBOUNDED" in w for w in said)


def test_fit_to_an_output_path_that_cannot_exist_is_an_output_path_error(cli, tmp_path, cache):
    data = tmp_path / "frf.csv"
    data.write_text("frequency_hz,magnitude,phase_deg\n1,0.18,-2\n10,0.2,-20\n100,0.02,-170\n")
    code, out, err = cli("fit", data, "-o", "/proc/x/axis.toml", cache=cache)
    assert_clean_failure(code, out, err, exit_code=errors.OutputPathError.exit_code, names=["OutputPathError", "-o"])
    assert "/proc/x/axis.toml" in err


def test_analyze_a_config_without_Dw_reports_no_w_rejection(cli, tmp_path, cache):
    text = preset_text("paper")
    cfg = tmp_path / "own.toml"
    cfg.write_text(re.sub(r"^Dw = .*$", "", text, flags=re.M))
    code, out, err = cli("analyze", cfg, cache=cache)
    assert code == 0, err
    lines = next(line for line in out.splitlines() if "rejection at the lines" in line)
    assert "|S|" in lines and "w->e" not in lines, lines
    s, _ = _json(cli, "analyze", cfg, cache=cache)
    assert all(r["w_to_error_db"] is None for r in s["lines"])


def test_human_output_has_no_contradiction_and_no_1_samples(cli, cache):
    code, out, err = cli("design", "--no-cross-check", cache=cache)
    assert code == 0, err
    cost = next(line for line in out.splitlines() if "LQR cost bound" in line)
    assert "not met" not in cost and "stability is certified apart" in cost, cost
    code, out, err = cli("analyze", cache=cache)
    assert code == 0, err
    assert not re.search(r"\b1 (whole )?samples\b", out), out
    assert "u_in = -L u_in" not in out


def _paper_with(tmp_path, d_table: str, name: str):
    text = preset_text("paper")
    old = next(line for line in text.splitlines() if line.startswith("d = "))
    p = tmp_path / name
    p.write_text(text.replace(old, f"d = {d_table}"))
    return p


def test_a_sine_written_with_the_old_frequency_key_says_so_with_both_new_spellings(cli, tmp_path, cache):
    old = _paper_with(tmp_path, '{ kind = "sine", amplitude = 1.0, frequency = 10.0 }', "old.toml")
    new = _paper_with(tmp_path, '{ kind = "sine", amplitude = 1.0, omega = 10.0 }', "new.toml")
    code, out, err = cli("simulate", old, "--no-compare", "--json", cache=cache)
    assert code == 0, err
    # 10 rad/s is 10 / (2 pi) = 1.59155 Hz; the note is a line of the command's, not a Python warning.
    note = next(line for line in err.splitlines() if "d.frequency" in line)
    assert note.startswith("lqrdob simulate: note: ") and "read as rad/s" in note, err
    assert "omega = 10 (rad/s)" in note and "frequency_hz = 1.59155 (Hz)" in note, note
    assert not WARNING_TEXT.search(err), err
    s_new, err_new = _json(cli, "simulate", new, "--no-compare", cache=cache)
    assert "d.frequency" not in err_new
    assert json.loads(out)["dob_error_rms"] == pytest.approx(s_new["dob_error_rms"], rel=1e-12)
    both = _paper_with(tmp_path, '{ kind = "sine", frequency_hz = 1.0, omega = 1.0 }', "both.toml")
    code, out, err = cli("simulate", both, "--no-compare", cache=cache)
    assert_clean_failure(
        code, out, err, exit_code=errors.ScenarioError.exit_code, names=["frequency_hz", "omega", "not both"]
    )


def test_frequency_hz_and_omega_are_the_same_sine(cli, tmp_path, cache):
    import math

    runs = {}
    for name, table in (
        ("hz", f'{{ kind = "sine", amplitude = 1.0, frequency_hz = {1 / (2 * math.pi)!r} }}'),
        ("omega", '{ kind = "sine", amplitude = 1.0, omega = 1.0 }'),
    ):
        cfg = _paper_with(tmp_path, table, f"{name}.toml")
        runs[name], _ = _json(cli, "simulate", cfg, "--no-compare", cache=cache)
    assert runs["hz"]["dob_error_rms"] == pytest.approx(runs["omega"]["dob_error_rms"], rel=1e-12)
    cfg = _paper_with(tmp_path, '{ kind = "sine", amplitude = 1.0, frequency_hz = 2.0 }', "two.toml")
    code, out, err = cli("simulate", cfg, "--no-compare", cache=cache)
    assert code == 0, err
    assert "d = sine(amplitude=1, frequency_hz=2, phase=0)" in out, out
    # The signal itself, from the API: sin(2 pi 2 t) at the samples.
    import numpy as np

    import lqrdob_casadi as lq

    run = lq.simulate(lq.design(lq.load(cfg)))
    t = run.result.t
    assert np.allclose(run.result.d, np.sin(2 * np.pi * 2.0 * t), atol=1e-12)
