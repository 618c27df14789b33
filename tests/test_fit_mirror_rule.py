"""``lqrdob fit DATA -o FILE``: the fitted axis as a mirror, weighted by the mirror rule, to certified C.

Independent checks: the config's axis against scipy's ``tf2ss`` of the fitted transfer function
(frequency responses compared), its uncertainty against the printed 95 % intervals, its loop rate
against the rule worked by hand, and the generated C against the Python step's vectors.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from codegen_support import compile_and_replay
from scipy import signal

from lqrdob_casadi.model.config import load, preset_text

from conftest import requires_cc

FRF = Path(__file__).resolve().parents[1] / "docs" / "examples" / "fsm-frf.csv"


def _response(A, B, C, w):
    return np.array([(C @ np.linalg.solve(1j * x * np.eye(A.shape[0]) - A, B)).item() for x in w])


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """``lqrdob fit fsm-frf.csv -o fsm.toml --json``, as a user runs it: (summary, config path, stderr)."""
    from lqrdob_casadi.cli import main

    cfg = tmp_path_factory.mktemp("fit") / "fsm.toml"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["fit", str(FRF), "-o", str(cfg), "--json"])
    assert code == 0, err.getvalue()
    return json.loads(out.getvalue()), cfg, err.getvalue()


def test_the_config_is_the_fitted_transfer_function(fitted):
    s, cfg, _ = fitted
    assert s["model"] == "tf3"  # the example's 0.2 ms lag is in the data (docs/examples/make_measurements.py)
    c = load(cfg)
    num, den = [s["K"]], np.polymul([1.0, s["a"], s["b"]], [s["T"], 1.0])
    A, B, C, _ = signal.tf2ss(num, den)
    w = 2 * np.pi * np.logspace(0, np.log10(2000), 25)
    np.testing.assert_allclose(_response(c.axis.A1, c.axis.B1, c.axis.C1, w), _response(A, B, C, w), rtol=1e-10)


def test_the_uncertainty_spans_the_printed_intervals_of_a_and_b(fitted):
    s, cfg, _ = fitted
    c = load(cfg)
    for F in (-1.0, 1.0):  # the second row of A1 + F D2 E1 is -(b, a) at the two ends of the intervals
        row = (c.axis.A1 + F * c.axis.D2 @ c.axis.E1)[1, :2]
        b_end, a_end = -row
        assert np.isclose(b_end, s["ci95"]["b"], rtol=1e-9).any(), (b_end, s["ci95"]["b"])
        assert np.isclose(a_end, s["ci95"]["a"], rtol=1e-9).any(), (a_end, s["ci95"]["a"])


def test_the_loop_rate_u_max_and_weights_follow_the_rule(fitted):
    s, cfg, err = fitted
    f0 = math.sqrt(s["b"]) / (2 * math.pi)  # 50.0 Hz
    corner = 1 / (2 * math.pi * s["T"])  # 793 Hz
    # By hand: 40 f0 = 2000 Hz, 5 corners = 3967 Hz; rounded up to 1, 2 or 5 x 10^k: 5 kHz.
    assert 40 * f0 < 5 * corner < 5000.0
    c = load(cfg)
    assert c.loop.Ts == pytest.approx(1 / 5000.0, rel=1e-15)
    assert c.loop.u_max == 10.0 and "PLACEHOLDER" in cfg.read_text()
    assert "note: [loop] u_max = 10 V" in err and "--u-max" in err
    rng = s["K"] / s["b"] * 10.0  # Bryson's range: the static gain times u_max
    assert c.lqr.Q[0, 0] == pytest.approx(1 / rng**2, rel=1e-12) and c.lqr.R[0, 0] == pytest.approx(1 / 100.0)
    text = cfg.read_text()
    assert "paper" not in text.lower()  # the file's comments are its own, not the paper preset's


@requires_cc
def test_fit_design_codegen_all_succeed_certified_and_without_warnings(fitted, cli, tmp_path):
    _, cfg, _ = fitted
    code, out, err = cli("design", cfg, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["certified"] is True and d["warnings"] == [], d["warnings"]
    code, out, err = cli("codegen", cfg, "-o", tmp_path / "c")
    assert code == 0, err
    assert "WARNING" not in err, err
    compile_and_replay(tmp_path / "c", tmp_path)


def test_u_max_and_fs_given_are_written_without_a_note(cli, tmp_path):
    cfg = tmp_path / "fsm.toml"
    code, _, err = cli("fit", FRF, "-o", cfg, "--u-max", 4, "--fs", 1e4)
    assert code == 0, err
    assert "note:" not in err and "PLACEHOLDER" not in cfg.read_text()
    c = load(cfg)
    assert c.loop.u_max == 4.0 and c.loop.Ts == pytest.approx(1e-4, rel=1e-15)


def test_preset_paper_keeps_the_papers_sections_around_the_fitted_axis(cli, tmp_path):
    cfg = tmp_path / "paper.toml"
    code, _, err = cli("fit", FRF, "-o", cfg, "--preset", "paper")
    assert code == 0, err
    paper = tomllib.loads(preset_text("paper"))
    got = tomllib.loads(cfg.read_text())
    assert got["lqr"]["R"] == paper["lqr"]["R"] and got["loop"] == paper["loop"]
    assert got["scenario"] == paper["scenario"]


@pytest.mark.parametrize(
    "extra, flag",
    [
        (["--fs", 20], "--fs"),  # below twice the 50 Hz resonance
        (["--u-max", -1], "--u-max"),
        (["--preset", "paper", "--u-max", 3], "--preset"),
        (["--preset", "nope"], "--preset"),
    ],
)
def test_bad_config_options_are_refused_naming_the_flag(cli, tmp_path, extra, flag):
    cfg = tmp_path / "x.toml"
    code, _, err = cli("fit", FRF, "-o", cfg, *extra)
    assert code == 2 and flag in err and "Traceback" not in err, err
    assert not cfg.exists()


def test_an_option_of_the_config_without_o_is_refused(cli):
    code, _, err = cli("fit", FRF, "--u-max", 3)
    assert code == 2 and "-o FILE" in err, err
