"""The [robustness] section refuses what it cannot mean, naming the key; the CLI reports and exits cleanly."""

from __future__ import annotations

import copy
import json
import tomllib

import pytest

from lqrdob_casadi.cli import main
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import parse, preset_text

PAPER = tomllib.loads(preset_text("paper"))


def parsed(robustness):
    d = copy.deepcopy(PAPER)
    d["robustness"] = robustness
    return parse(d)


@pytest.mark.parametrize(
    ("section", "match"),
    [
        ({"K": {"rel": -0.1}}, r"K\.rel must be a relative spread >= 0; got -0\.1"),
        ({"K": {"rel": 1.0}}, r"K\.rel must be below 1: a draw of K .* flip the gain's sign"),
        ({"b": {"rel": 0.2, "dist": "lognormal"}}, r"b\.dist must be one of \['uniform', 'normal'\]"),
        ({"Kp": {"rel": 0.2}}, r"unknown key\(s\) \['Kp'\] in \[robustness\]"),
        ({"a": {"rel": 0.2, "sigma": 1}}, r"unknown key\(s\) \['sigma'\] in a"),
        ({"a": 0.2}, r"\[robustness\] a must be a table like \{ rel = 0.2 \}"),
        ({"delay": [0, 2.5]}, r"\[robustness\] delay\[1\] must be a latency in samples, a number in \[0, 2\]"),
        ({"delay": []}, r"delay must be a list of plant latencies"),
        ({"T": [0.0, 1e-3]}, r"T must be a range of positive time constants"),
        ({"F": [1.0, -1.0]}, r"F must be a range \[lo, hi\] with lo <= hi"),
        ({"A1": {"rel": 0.1}}, r"A1 does not apply to \[axis\] model = 'transfer_function'"),
        ({"spec": {"settling": 3.0}}, r"unknown key\(s\) \['settling'\] in spec"),
        ({"samples": 0}, r"samples must be an integer >= 1"),
        # an integer beyond every double (TOML allows it; hypothesis found it as an OverflowError)
        ({"K": {"rel": 10**400}}, r"K\.rel must be a finite number"),
    ],
)
def test_bad_spread_is_refused_with_its_key(section, match):
    with pytest.raises(ConfigError, match=match):
        parsed(section)


def test_large_relative_spread_of_a_damping_is_allowed():
    # a and b may change sign (unstable axes are axes); only a gain through zero is refused.
    spread = parsed({"a": {"rel": 1.5}}).robustness
    assert dict(spread.tf)["a"].rel == 1.5


def test_defaults_spread_K_a_b_by_twenty_percent_at_the_designs_latency():
    spread = parse(copy.deepcopy(PAPER)).robustness
    assert [(k, s.rel, s.dist) for k, s in spread.tf] == [
        ("K", 0.2, "uniform"),
        ("a", 0.2, "uniform"),
        ("b", 0.2, "uniform"),
    ]
    assert spread.delay == (0,) and spread.samples == 1000 and spread.seed == 0


def test_normal_spread_is_three_sigma_truncated_at_rel():
    import numpy as np

    spread = parsed({"K": {"rel": 0.3, "dist": "normal"}}).robustness
    e = np.array([spread.draw(i)["K"] for i in range(4000)])
    assert np.abs(e).max() <= 0.3
    assert e.std() == pytest.approx(0.1, rel=0.05)  # sigma = rel / 3 (truncation at 3 sigma: -1.4 %)


def test_cli_robust_json_reports_yields(capsys):
    assert main(["robust", "--preset", "paper", "--samples", "50", "--no-simulate", "--workers", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == 50 and out["stable_fraction"] == 1.0
    assert set(out["percentiles"]) == {"rho", "rho_feedback", "peak_sensitivity_db", "delay_margin_samples"}
    assert set(out["percentiles"]["rho"]) == {"p50", "p95", "p99", "worst", "nan"}
    assert set(out["worst"]["delay_margin_samples"]["parameters"]) == {"K", "a", "b", "delay", "F"}


def test_cli_robust_bad_spread_exits_2_with_the_key(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(preset_text("paper") + "\n[robustness]\nK = { rel = 1.2 }\n")
    assert main(["robust", str(cfg), "--samples", "3", "--no-simulate"]) == 2
    assert "K.rel must be below 1" in capsys.readouterr().err


def test_cli_resume_needs_out(capsys):
    assert main(["robust", "--preset", "paper", "--resume", "--no-simulate"]) == 2
    assert "--resume needs --out" in capsys.readouterr().err
