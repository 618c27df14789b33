"""``lqrdob simulate``: what a user reads and what a script parses."""

import json
import sys

import pytest

from lqrdob_casadi._build import c_compiler
from lqrdob_casadi.cli import EXIT_INPUT, main
from lqrdob_casadi.model.config import preset_text


@pytest.fixture(autouse=True, scope="module")
def private_cache(tmp_path_factory):
    """Compiled loops go to a temporary cache, not the user's ~/.cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("LQRDOB_CACHE_DIR", str(tmp_path_factory.mktemp("sim-cache")))
    yield
    mp.undo()


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def short_paper(tmp_path, duration=4.0):
    """The paper preset with a shorter scenario, as a config file."""
    text = preset_text("paper").replace("duration = 40.0", f"duration = {duration}")
    p = tmp_path / "short.toml"
    p.write_text(text.replace('name = "paper"', 'name = "short"'))
    return str(p)


def test_json_has_the_measures_wall_time_and_the_comparison_rows(capsys, tmp_path):
    code, out, _ = run(capsys, "simulate", short_paper(tmp_path), "--json", "--no-compile")
    assert code == 0
    s = json.loads(out)
    for part in ("position", "speed"):
        assert set(s[part]) == {"rise_time", "settling_time", "overshoot"}
    assert s["tracking_rms"] > 0 and s["dob_error_rms"] > 0 and s["wall_s"] > 0
    assert s["samples"] == 20_001 and s["compiled"] is False and s["step"] == "casadi" and s["controller"] == "DOB-LQR"
    names = [r["name"] for r in s["comparison"]]
    assert names[0] == "LQR-DOB (short)" and "continuous LMI K" in names
    assert s["comparison"][0]["tracking_rms"] == s["tracking_rms"]


def test_the_paper_preset_prints_its_table_with_the_printed_gains_beside_it(capsys):
    code, out, _ = run(capsys, "simulate")
    assert code == 0
    for text in (
        "position: settling",
        "tracking_rms",
        "LQR-DOB (paper)",
        "LQR-DOB (paper-printed)",
        "LQR + DOB, H-inf",
        "DOB L2-Linf, K = 0",
        "no observer, L = 0",
        "UNSTABLE at Ts",
    ):
        assert text in out
    assert len(out.splitlines()) < 25


def test_plot_writes_the_four_figures(capsys, tmp_path):
    code, out, _ = run(capsys, "simulate", short_paper(tmp_path, 2.0), "--no-compile", "--plot", str(tmp_path / "fig"))
    assert code == 0
    for name in ("fig3_position.png", "fig4_speed.png", "fig5_disturbance.png", "fig6_control.png"):
        f = tmp_path / "fig" / name
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {f}" in out


def test_controller_c_without_the_c_generator_exits_2_and_says_why(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "lqrdob_casadi.ccode.sil", None)  # makes the import fail
    code, out, err = run(capsys, "simulate", "--step", "c", "--no-compare")
    assert code == EXIT_INPUT and out == ""
    assert "--step c needs the C generator" in err


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler")
def test_controller_c_puts_the_shipped_step_in_the_loop_with_the_same_result(capsys, tmp_path):
    path = short_paper(tmp_path, 1.0)
    _, out_c, _ = run(capsys, "simulate", path, "--json", "--step", "c", "--no-compare")
    _, out_ca, _ = run(capsys, "simulate", path, "--json", "--no-compare", "--no-compile")
    c, ca = json.loads(out_c), json.loads(out_ca)
    assert c["step"] == "c"
    assert c["dob_error_rms"] == pytest.approx(ca["dob_error_rms"], rel=1e-9)
    assert c["tracking_rms"] == pytest.approx(ca["tracking_rms"], rel=1e-6)


def test_a_bad_scenario_exits_2_naming_the_key(capsys, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(preset_text("paper").replace('d = { kind = "sine"', 'd = { kind = "sinus"'))
    code, _, err = run(capsys, "simulate", str(p))
    assert code == EXIT_INPUT and "d.kind must be one of" in err and "'sinus'" in err


def test_progress_updates_one_line_in_place_on_a_terminal_and_is_silent_otherwise():
    import io
    import time

    from lqrdob_casadi.cli._common import Progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    with Progress("simulate", after=0.0, stream=tty) as p:
        p.phase("compiling the loop")
        time.sleep(1.2)
    text = tty.getvalue()
    assert text.startswith("\rlqrdob simulate: compiling the loop ... ") and "\n" not in text
    assert text.endswith("\r")  # the line is cleared for the report that follows
    for stream, quiet in ((io.StringIO(), False), (Tty(), True)):  # not a terminal; --json
        with Progress("simulate", after=0.0, stream=stream, quiet=quiet) as p:
            p.phase("x")
            time.sleep(0.7)
        assert stream.getvalue() == ""


def test_plot_colours_belong_to_the_method_not_to_its_position():
    from lqrdob_casadi.analysis.plots.time import method_color

    assert method_color("LQR-DOB (mine)", first=True) == "tab:blue"
    assert method_color("LQR + DOB, H-inf") == "tab:orange" == method_color("LQR + DOB, H-inf")
    assert method_color("LQR-DOB (paper-printed)") == method_color("LQR-DOB (paper-printed)") != "tab:blue"


def test_a_competitor_runs_alone_on_the_scenario_and_its_c_step_gives_the_same_run(capsys, tmp_path):
    # The same PID, once as its CasADi step and once as its generated C in the loop (second method).
    argv = ["--preset", "paper-jitter", "--controller", "pid", "--knob", "300", "--json", "--no-compile"]
    code, out, _ = run(capsys, "simulate", *argv)
    assert code == 0
    s = json.loads(out)
    assert (s["controller"], s["knob"], s["step"]) == ("PID", 300.0, "casadi") and "comparison" not in s
    assert s["position"] is None  # r is a step of 0 (the axis held still): no step response to measure
    code, out, _ = run(capsys, "simulate", *argv, "--step", "c")
    assert code == 0
    c = json.loads(out)
    assert c["tracking_rms"] == pytest.approx(s["tracking_rms"], rel=1e-12)
    assert c["u_peak"] == pytest.approx(s["u_peak"], rel=1e-12)
