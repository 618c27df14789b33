"""``lqrdob analyze``: the JSON contract, the human report, the figures and bad input."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from lqrdob_casadi.cli import main

CONTRACT = {
    "crossover_hz",
    "phase_margin_deg",
    "gain_margin_db",
    "phase_crossover_hz",
    "delay_margin_s",
    "delay_margin_samples",
    "disk_margin",
    "peak_sensitivity_db",
    "peak_sensitivity_hz",
    "peak_complementary_db",
    "rejection_bandwidth_hz",
    "crossovers_hz",
    "crossovers",
    "delay_margin_hz",
    "lines",
    "poles",
}


def run_json(capsys, *argv):
    assert main(["analyze", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_contract_of_the_printed_gains_with_the_issue_figures(capsys):
    s = run_json(capsys, "--preset", "paper-printed", "--lines", "10,29")
    assert CONTRACT <= set(s)
    assert set(s["disk_margin"]) == {"alpha", "gain_margin_db", "phase_margin_deg"}
    assert [set(r) for r in s["lines"]] == [{"frequency_hz", "sensitivity_db", "w_to_error_db"}] * 2
    assert all(set(p) == {"z_abs", "freq_hz", "zeta", "tau_s"} for p in s["poles"])
    # the issue's independent measurement of the printed gains
    assert s["crossover_hz"] == pytest.approx(9.8, abs=0.05)
    assert s["phase_margin_deg"] == pytest.approx(89.1, abs=0.05)
    assert s["lines"][0]["sensitivity_db"] == pytest.approx(-2.8, abs=0.05)
    assert s["disk_margin"]["alpha"] == pytest.approx(1.97, abs=0.005)
    assert s["delay_margin_s"] == pytest.approx(s["delay_margin_samples"] * 2e-4)


def test_json_of_a_config_of_ones_own(tmp_path, capsys):
    from lqrdob_casadi.model.config import preset_text

    text = preset_text("paper").replace('name = "paper"', 'name = "mine"')
    text = "\n".join(line for line in text.splitlines() if not line.startswith("targets"))
    text = text.replace("R = 0.1", "R = 100.0")
    cfg = tmp_path / "mine.toml"
    cfg.write_text(text)
    s = run_json(capsys, str(cfg))
    assert s["name"] == "mine"
    # the issue's independent measurement of the paper axis with R = 100
    assert s["crossover_hz"] == pytest.approx(362, abs=0.5)
    assert s["delay_margin_samples"] == pytest.approx(2.5, abs=0.05)
    assert s["peak_sensitivity_db"] == pytest.approx(2.2, abs=0.05)


def test_report_compare_and_figures(tmp_path, capsys):
    from lqrdob_casadi.analysis.plots.loop import FREQUENCY_FIGURES

    assert main(["analyze", "--preset", "paper-printed", "--compare", "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "phase margin" in out and "DOB L2-Linf, K = 0" in out and "unstable at Ts" in out
    for name in FREQUENCY_FIGURES:
        assert (tmp_path / name).stat().st_size > 10_000


@pytest.mark.parametrize("lines", ["a,b", "0,10", "-5"])
def test_bad_lines_are_refused_with_the_parameter_named(lines, capsys):
    assert main(["analyze", "--preset", "paper-printed", "--lines", lines]) == 2
    assert "--lines" in capsys.readouterr().err


@pytest.mark.parametrize("delay", [0, 1])
def test_a_competitor_is_analysed_on_the_same_loop_with_the_configs_delay(tmp_path, capsys, delay):
    # The PID's Kp puts |C P| = 1 at its knob on the sampled loop, delay included (its tuning rule),
    # and the loop broken at the plant input has L = C P: the analysis must find the crossover there.
    from lqrdob_casadi.model.config import preset_text

    text = preset_text("paper-jitter").replace("u_max = 5.0", f"u_max = 5.0\ndelay = {delay}", 1)
    cfg = tmp_path / "mine.toml"
    cfg.write_text(text)
    s = run_json(capsys, str(cfg), "--controller", "pid", "--knob", "300")
    assert (s["controller"], s["knob"], s["delay"]) == ("PID", 300.0, delay)
    assert s["crossover_hz"] == pytest.approx(300.0, rel=1e-6)


def test_json_and_report_list_every_crossover_of_a_stiff_mirror(tmp_path, capsys):
    # The stiff mirror of test_frequency.py as a config (its gains given): python-control's
    # stability_margins(returnall=True) on the loop built there from the CasADi step is the reference.
    from types import SimpleNamespace

    from test_frequency import independent_crossings, independent_loop, stiff_mirror, stiff_mirror_toml

    cfg = tmp_path / "stiff.toml"
    cfg.write_text(stiff_mirror_toml())
    ax, ctrl = stiff_mirror()
    P, C = independent_loop(SimpleNamespace(axis=ax, controller=ctrl))
    fc, pm = independent_crossings(-(C * P))
    s = run_json(capsys, str(cfg))
    assert s["crossovers_hz"] == pytest.approx(list(fc), rel=1e-8)
    assert [c["phase_margin_deg"] for c in s["crossovers"]] == pytest.approx(list(pm), abs=1e-6)
    worst = int(np.argmin(np.abs(pm)))
    assert s["crossover_hz"] == pytest.approx(fc[worst], rel=1e-8)
    assert s["phase_margin_deg"] == pytest.approx(pm[worst], abs=1e-6)
    assert min(c["delay_margin_samples"] for c in s["crossovers"]) == pytest.approx(
        s["delay_margin_phase_samples"], rel=1e-9
    )
    assert s["rejection_bandwidth_hz"] < fc[0]
    assert main(["analyze", str(cfg)]) == 0
    text = capsys.readouterr().out
    # Each crossover with its own phase margin (python-control's), in order; the margins that cover all lead.
    listed = re.findall(r"([0-9.]+) Hz \(phase margin (-?[0-9.]+) deg", text.split("gain crossovers:")[1])
    assert [float(f) for f, _ in listed] == pytest.approx(list(fc), rel=1e-3)
    assert [float(m) for _, m in listed] == pytest.approx(list(pm), abs=0.06)
    assert text.index("delay margin") < text.index("gain crossovers:")
