"""What ``lqrdob COMMAND --help`` promises is what the command does (issue 35, help).

Each expectation comes from the docs or a preset's text, not from the help strings themselves.
"""

from __future__ import annotations

import pytest

from lqrdob_casadi.cli import main
from lqrdob_casadi.model.config import preset_text


def _help(capsys, monkeypatch, command: str) -> str:
    monkeypatch.setenv("COLUMNS", "1000")  # argparse wraps at the terminal's width, breaking at hyphens
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_jitter_help_names_the_preset_it_runs_without_a_config(capsys, monkeypatch):
    # docs/jitter.md: "Without a config it runs the `paper-jitter` preset".
    text = _help(capsys, monkeypatch, "jitter")
    assert "default: the built-in 'paper-jitter' preset" in text, text
    assert "'paper' preset" not in text, text


def test_the_other_commands_still_default_to_the_paper_preset(capsys, monkeypatch):
    for command in ("design", "analyze", "robust"):
        assert "default: the built-in 'paper' preset" in _help(capsys, monkeypatch, command), command


def test_robust_help_does_not_promise_a_40_s_run_for_every_scenario(capsys, monkeypatch):
    # The paper preset runs 40 s and paper-jitter 12 s (their [scenario] duration): no one length holds.
    assert "duration = 40.0" in preset_text("paper") and "duration = 12.0" in preset_text("paper-jitter")
    text = _help(capsys, monkeypatch, "robust")
    assert "40 s" not in text and "[scenario]" in text, text


def test_analyze_help_says_what_a_tip_tilt_plot_holds(capsys, monkeypatch):
    # docs/analysis.md: a tip-tilt config writes the loop figures of each input (tip_*, tilt_*) and
    # tiptilt_coupling.png (issue 35 item 5); the help says so, not "its coupling figure only".
    text = _help(capsys, monkeypatch, "analyze")
    assert "Bode" in text and "tip_*, tilt_*" in text and "tiptilt_coupling.png" in text, text
    assert "coupling figure only" not in text, text
    # docs/tip-tilt.md, "The jitter figure": under a d spectrum, tiptilt_jitter.png too.
    assert "tiptilt_jitter.png" in text, text


def test_simulate_help_names_the_tip_tilt_figure(capsys, monkeypatch):
    # docs/simulation.md: a tip-tilt config's --plot writes tiptilt_steps.png.
    text = _help(capsys, monkeypatch, "simulate")
    assert "tiptilt_steps.png" in text, text
