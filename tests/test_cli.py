import json
import subprocess
import sys

import pytest

from lqrdob_casadi.cli import EXIT_DESIGN, EXIT_INPUT, main
from lqrdob_casadi.model.config import preset_text


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_design_json_has_the_keys_and_the_papers_matching_gains(capsys):
    code, out, _ = run(capsys, "design", "--json")
    assert code == 0
    s = json.loads(out)
    assert s["K1"] == pytest.approx([5.54203, 0.110879], abs=1e-5)
    assert s["K2"] == pytest.approx(0.0048309, abs=1e-7)
    assert len(s["K"]) == 2 and len(s["L"]) == 2
    assert s["certified"] is True
    assert 0 < s["sampled_spectral_radius"] < 1
    assert s["Ts"] == 2e-4


def test_design_json_certifies_the_papers_printed_gains(capsys):
    code, out, _ = run(capsys, "design", "--preset", "paper-printed", "--json", "--no-cross-check")
    s = json.loads(out)
    assert code == 0 and s["certified"] is True
    assert s["K"] == [-0.0596, -0.003] and s["L"] == [0.0072, 0.2924]


def test_human_report_shows_gains_margins_radius_and_cross_checks(tmp_path, capsys):
    # at the paper's weights (no targets), where the continuous Riccati gain is unstable at Ts
    code, out, _ = run(capsys, "design", _config(tmp_path, TARGETS, ""))
    assert code == 0
    for text in (
        "K1 =",
        "L  =",
        "smallest relative margin",
        "spectral radius",
        "solve_discrete_are",
        "UNSTABLE",
        "certified: yes",
        "feedback loop alone",
    ):
        assert text in out
    assert "warnings" not in out  # the paper's design at 5 kHz is fit for its job
    assert len(out.splitlines()) < 25


TARGETS = "targets = { peak_sensitivity_db = 6.0, delay_margin_samples = 1.0 }"


def _config(tmp_path, old, new, *, drop_targets=False):
    text = preset_text("paper")
    if drop_targets:  # the paper's weights as written (targets need method = 'sampled')
        text = text.replace(TARGETS, "")
    assert old in text
    p = tmp_path / "axis.toml"
    p.write_text(text.replace(old, new))
    return str(p)


def test_non_hurwitz_reference_exits_2_with_one_paragraph(tmp_path, capsys):
    path = _config(tmp_path, "[-4.0, -2.828]", "[4.0, -2.828]")
    code, out, err = run(capsys, "design", path)
    assert code == EXIT_INPUT and out == ""
    assert "Hurwitz" in err and "Traceback" not in err
    assert "\n\n" not in err.strip()


def test_continuous_design_at_5kHz_exits_3_and_says_what_to_change(tmp_path, capsys):
    path = _config(tmp_path, 'method = "sampled"', 'method = "continuous"', drop_targets=True)
    code, _, err = run(capsys, "design", path, "--no-cross-check")
    assert code == EXIT_DESIGN
    assert "SampledLoopUnstableError" in err and "method = 'sampled'" in err


def test_config_and_preset_together_is_refused(tmp_path, capsys):
    path = _config(tmp_path, "name", "name")
    code, _, err = run(capsys, "design", path, "--preset", "paper")
    assert code == EXIT_INPUT and "not both" in err


def test_the_installed_command_runs():
    import shutil
    from pathlib import Path

    script = shutil.which("lqrdob", path=str(Path(sys.executable).parent))
    assert script is not None, "the lqrdob script is not installed beside this interpreter"
    proc = subprocess.run([script, "design", "--no-cross-check", "--json"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["certified"] is True


def test_design_json_reports_the_feedback_loops_own_radius_apart_from_the_reference_models(capsys):
    import numpy as np

    _code, out, _ = run(capsys, "design", "--json", "--no-cross-check")
    s = json.loads(out)
    fb = s["feedback_loop"]
    # The reference model's own pole at 5 kHz: exp(-zeta wn Ts) = exp(-1.414 * 2e-4) (eq. 40), which is the
    # whole loop's radius; the feedback's own radius is a different, smaller number.
    assert fb["reference_model_spectral_radius"] == pytest.approx(np.exp(-1.414 * 2e-4), rel=1e-12)
    assert s["sampled_spectral_radius"] == pytest.approx(fb["reference_model_spectral_radius"], rel=1e-12)
    assert fb["spectral_radius"] < fb["reference_model_spectral_radius"]
    assert fb["slowest_time_constant_s"] == pytest.approx(-2e-4 / np.log(fb["spectral_radius"]))
    assert s["warnings"] == []


def test_a_slow_sample_rate_is_certified_but_warned_with_the_rule_and_numbers(tmp_path, capsys):
    path = _config(tmp_path, "Ts = 2e-4", "Ts = 0.5")
    code, out, _ = run(capsys, "design", path, "--json", "--no-cross-check")
    s = json.loads(out)
    assert code == 0 and s["certified"] is True
    text = " ".join(s["warnings"])
    # Plant: wn = sqrt(1151.2) = 33.93 rad/s, Ts wn = 16.96 > 2 pi / 20; reference: 2 rad/s, Ts wn = 1.
    assert "33.93 rad/s" in text and "Ts * |lambda| = 17" in text and "Ts * |lambda| = 1 " in text
    assert "slower than the reference model" in text
