"""A comparison row that fails is "not compared: reason", never the command's failure (issue 19, item 4).

Through the installed ``lqrdob`` command in a subprocess, as a user runs it: ``lqrdob simulate`` and
``lqrdob analyze --compare`` on configs of one's own whose proposed design certifies while one
baseline row cannot be built. The expected reason comes from a second route: the same row's config
(``[lqr] method = "given"``, ``K = 0``) given to ``lqrdob design`` on its own, whose message the row
must carry word for word, and the axis' open-loop poles, which say why ``K = 0`` cannot be certified.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi import errors
from lqrdob_casadi.model.config import preset_text

LQRDOB = shutil.which("lqrdob", path=str(Path(sys.executable).parent)) or shutil.which("lqrdob")
pytestmark = pytest.mark.skipif(LQRDOB is None, reason="the lqrdob script is not installed")

K0_ROW = "DOB L2-Linf, K = 0"


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("cache"))


def lqrdob(*argv, cache=None, timeout=600):
    env = dict(os.environ)
    if cache:
        env["LQRDOB_CACHE_DIR"] = cache
    proc = subprocess.run([LQRDOB, *map(str, argv)], capture_output=True, text=True, timeout=timeout, env=env)
    return proc.returncode, proc.stdout, proc.stderr


def mirror_config(path: Path, *, b: str, k_zero: bool = False) -> Path:
    """The paper preset with the issue's 100 Hz mirror: ``K = 3e5``, ``a = 60``, ``b``, ``Ts = 1e-4``.

    The scenario is shortened to 0.5 s (the comparison simulates five methods). ``k_zero`` gives the
    ``K = 0`` row's own config: ``method = "given"`` with ``K = [0, 0]`` and no targets (they need
    ``method = "sampled"``), which is what the row designs.
    """
    text = preset_text("paper")
    swaps = [
        ("K = 207.0", "K = 3e5"),
        ("a = 25.78", "a = 60.0"),
        ("b = 1151.2", f"b = {b}"),
        ("Ts = 2e-4", "Ts = 1e-4"),
        ("duration = 40.0", "duration = 0.5"),
    ]
    if k_zero:
        swaps += [('method = "sampled"', 'method = "given"\nK = [0.0, 0.0]')]
    for old, new in swaps:
        assert old in text, old
        text = text.replace(old, new)
    if k_zero:
        text = re.sub(r"(?m)^targets = .*\n", "", text)
    path.write_text(text)
    return path


def rows_by_name(rows):
    return {r["name"]: r for r in rows}


def assert_clean(code, out, err):
    assert code == 0, (code, err)
    assert "Traceback" not in out + err


@pytest.mark.parametrize("b", ["4e5", "-4e4"], ids=["issue-100Hz-mirror", "negative-stiffness"])
def test_simulate_reports_a_failing_row_and_succeeds(cli, tmp_path, cache, b):
    # b = 4e5 is the config (simulate exited 3 on the K = 0 row); b = -4e4 is a mirror with
    # net negative stiffness (a magnetic preload), where K = 0 cannot be certified whatever the
    # numerics: the open loop has a pole at s = +172 rad/s and K = 0 leaves the error system as it.
    cfg = mirror_config(tmp_path / "mirror.toml", b=b)
    code, out, err = cli("simulate", cfg, "--json", cache=cache)
    assert_clean(code, out, err)
    rows = json.loads(out)["comparison"]
    assert rows[0]["compared"] is True and rows[0]["simulated"] is True  # the config's own design runs
    failed = [r for r in rows if not r["compared"]]
    for r in rows:
        assert ("reason" in r) and ((r["reason"] is None) == r["compared"]), r
    for r in failed:
        assert r["simulated"] is False and "tracking_rms" not in r and r["K"] is None
        assert re.match(r"^[A-Za-z]+Error: ", r["reason"]), r["reason"]
    code, text, err = cli("simulate", cfg, cache=cache)
    assert_clean(code, text, err)
    for r in failed:
        assert f"{r['name']:26s} not compared: {r['reason']}" in text.splitlines()
    if b == "-4e4":
        assert [r["name"] for r in failed] == [K0_ROW]


@pytest.fixture(scope="module")
def unstable_axis(tmp_path_factory):
    """The negative-stiffness mirror, its K = 0 row's own config, and what ``lqrdob design`` says of that."""
    d = tmp_path_factory.mktemp("unstable")
    cfg = mirror_config(d / "mirror.toml", b="-4e4")
    k0 = mirror_config(d / "k0.toml", b="-4e4", k_zero=True)
    code, _, err = lqrdob("design", k0)
    return cfg, code, err


def test_the_failing_row_is_one_that_must_fail_and_says_what_design_says(cli, unstable_axis, cache):
    cfg, code, err = unstable_axis
    # Why K = 0 must fail here (independent of the solver): s^2 + 60 s - 4e4 has a root in the right
    # half plane, and with K = 0 the error system is the open-loop axis.
    assert max(np.roots([1.0, 60.0, -4e4]).real) > 100
    assert code == errors.DesignInfeasibleError.exit_code, err  # lqrdob design on the row's own config fails
    expected = err.strip().removeprefix("lqrdob design: ")
    out = json.loads(cli("simulate", cfg, "--json", cache=cache)[1])
    assert rows_by_name(out["comparison"])[K0_ROW]["reason"] == expected


def test_analyze_compare_reports_the_failing_row_and_succeeds(cli, unstable_axis):
    cfg, _, err = unstable_axis
    expected = err.strip().removeprefix("lqrdob design: ")
    code, out, err = cli("analyze", cfg, "--compare", "--json")
    assert_clean(code, out, err)
    base = rows_by_name(json.loads(out)["baselines"])
    assert base[K0_ROW]["compared"] is False and base[K0_ROW]["reason"] == expected
    assert base[K0_ROW]["stable"] is False and "crossover_hz" not in base[K0_ROW]
    others = [r for n, r in base.items() if n != K0_ROW]
    assert all(r["compared"] is True and r["reason"] is None for r in others)
    assert any("crossover_hz" in r for r in others)  # the rows that could be built are still analysed
    code, text, err = cli("analyze", cfg, "--compare")
    assert_clean(code, text, err)
    assert f"  {K0_ROW:28s} not compared: {expected}" in text.splitlines()
