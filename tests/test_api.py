"""The one-import Python API (issue 22, item 5): docs/api.md runs as written, and each result is
what it says: frozen, a short repr, ``to_json()`` equal to the command's ``--json``."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lqrdob_casadi as lq

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_the_example_of_docs_api_md_runs_as_written(tmp_path):
    blocks = _python_blocks(DOC.read_text())
    assert blocks, "docs/api.md has no python example"
    proc = subprocess.run([sys.executable, "-c", blocks[0]], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout.splitlines()
    assert out[0].startswith("DesignResult(name='paper', K=[") and "certified=True" in out[0], out
    # Every file the example says it wrote is in out/, and nothing else is.
    listed = set(eval(out[3]))  # the printed tuple of file names
    assert listed == {p.name for p in (tmp_path / "out").iterdir()} and "vectors.csv" in listed


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    cfg = lq.load_preset("paper")
    d = lq.design(cfg)
    return cfg, d, tmp_path_factory.mktemp("api")


def test_one_import_gives_the_whole_pipeline_and_the_subpackage_stays_reachable():
    import lqrdob_casadi.synthesis.pipeline as sub  # the subpackage shares the name of the API's function

    assert sub.Design.__module__ == "lqrdob_casadi.synthesis.pipeline" and callable(lq.design)
    from lqrdob_casadi.synthesis.pipeline import design as inner

    assert inner is not lq.design and inner.__module__ == "lqrdob_casadi.synthesis.pipeline"
    for name in ("load", "load_preset", "design", "analyze", "simulate", "generate", "competitor"):
        assert callable(getattr(lq, name)), name


def test_design_result_is_frozen_flat_and_agrees_with_the_command(cli, made):
    cfg, d, _ = made
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.K = (0.0, 0.0)
    assert isinstance(d.K, tuple) and len(d.K) == cfg.axis.nx  # not a 1 x 2 array
    assert np.array_equal(np.ravel(d.design.K), d.K)
    assert "array(" not in repr(d) and len(repr(d)) < 300
    code, out, err = cli("design", "--json", "--no-cross-check")
    assert code == 0, err
    cmd = json.loads(out)
    assert np.allclose(np.ravel(cmd["K"]), d.K, rtol=1e-9) and np.allclose(np.ravel(cmd["L"]), d.L, rtol=1e-9)
    assert d.R == pytest.approx((cmd["weighting"]["R"],), rel=1e-9)
    assert json.loads(d.to_json())["certified"] is True


def test_analysis_to_json_is_what_lqrdob_analyze_prints(cli, made):
    _, d, _ = made
    a = lq.analyze(d)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.peak_sensitivity_db = 0.0
    code, out, err = cli("analyze", "--json")
    assert code == 0, err
    cmd, api = json.loads(out), json.loads(a.to_json())
    for key in ("crossover_hz", "phase_margin_deg", "delay_margin_samples", "peak_sensitivity_db", "lines"):
        assert api[key] == pytest.approx(cmd[key], rel=1e-9) if not isinstance(cmd[key], list) else api[key] == cmd[key]
    assert a.peak_sensitivity_db == api["peak_sensitivity_db"]


def test_run_has_step_metrics_and_a_pid_has_no_observer_error(made):
    cfg, d, _ = made
    run = lq.simulate(d)
    # The step metrics, measured here from the run's own signal: the first time |z - z_final|
    # stays within 2 % of z_final (the definition of docs/simulation.md).
    z, t = run.result.z, run.result.t
    z_final = z[-1]
    outside = np.flatnonzero(np.abs(z - z_final) > 0.02 * abs(z_final))
    assert run.settling_time == pytest.approx(t[outside[-1] + 1], abs=2 * (t[1] - t[0]))
    assert run.overshoot == pytest.approx(100 * (z.max() - z_final) / z_final, rel=1e-2)
    assert run.dob_error_rms is not None and run.dob_error_rms > 0
    pid = lq.competitor(cfg, "pid", knob=50.0, design=d)
    assert pid.family == "PID" and pid.knob == 50.0 and pid.tuned_by == ""
    assert lq.simulate(pid).dob_error_rms is None


def test_generate_lists_every_file_it_writes(made):
    _, d, tmp = made
    with pytest.warns(UserWarning, match="UNBOUNDED"):  # the paper preset has no u_max
        code = lq.generate(d, tmp / "c")
    assert set(code.files) == {p.name for p in (tmp / "c").iterdir()}
    assert "vectors.csv" in code.files and any("UNBOUNDED" in w for w in code.warnings)
    assert json.loads(code.to_json())["files"] == list(code.files)


def test_a_wrong_argument_names_what_was_expected():
    # A preset's name is a config now (tests/test_api_names.py); a number is not.
    with pytest.raises(TypeError, match=r"controller: expected a DesignResult, a Competitor, a Config .*; got int"):
        lq.analyze(42)
    with pytest.raises(lq.ConfigError, match="lines_hz"):
        lq.analyze(lq.load_preset("paper"), lines_hz=(-1.0,))
