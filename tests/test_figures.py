"""The figures of issue 22 (item 7): no legend entry for a curve hidden under another, |T| on the
range of its data, the robustness regions with units and the legend off the points."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from test_bad_input import WARNING_TEXT

from lqrdob_casadi.analysis.plots.loop import _db_limits, _groups
from lqrdob_casadi.analysis.plots.robust import _axis_label
from lqrdob_casadi.analysis.plots.time import _curves

DOC = Path(__file__).resolve().parents[1] / "docs" / "config.md"


def _run(z, z_r):
    return SimpleNamespace(t=np.linspace(0.0, 10.0, z.size), z=z, z_r=z_r)


def test_a_run_on_another_runs_curve_is_named_with_it_not_drawn_apart():
    t = np.linspace(0.0, 10.0, 2001)
    ref = 0.25 * (1 - np.exp(-t))
    a = ref + 1e-4 * np.sin(t)
    runs = {
        "first": _run(a, ref),
        "copy": _run(a.copy(), ref),  # the same trajectory: would be invisible under "first"
        "apart": _run(ref + 1e-3 * np.sin(t), ref),  # ten times the error: its own curve
    }
    got = _curves(runs, lambda r: r.z, lambda r: r.z_r)
    assert got == {"first": ["first", "copy"], "apart": ["apart"]}


def test_a_run_differing_by_a_tenth_of_its_error_keeps_its_own_curve():
    t = np.linspace(0.0, 10.0, 2001)
    ref = 0.25 * (1 - np.exp(-t))
    err = 1e-4 * (1.5 + np.sin(t))
    runs = {"first": _run(ref + err, ref), "near": _run(ref + 1.1 * err, ref)}  # 10 %: a log axis shows it
    assert set(_curves(runs, lambda r: r.z, lambda r: r.z_r)) == {"first", "near"}


def _loop(S, T):
    f = np.logspace(-1, 3, 200)
    return SimpleNamespace(response=SimpleNamespace(f=f, S=S * np.ones_like(f), T=T * np.ones_like(f)))


def test_sensitivity_loops_with_the_same_S_and_T_are_one_entry():
    loops = {"a": _loop(0.5, 1.0), "b": _loop(0.5, 1.0), "c": _loop(0.25, 1.0)}
    assert _groups(loops) == {"a": ["a", "b"], "c": ["c"]}


def test_a_flat_T_gets_a_range_around_its_data_not_minus_80_to_20_dB():
    f = np.logspace(-1, 3, 500)
    T = 1.0 * np.sin(np.log(f))  # a ripple of +-1 dB about 0 dB
    lo, hi = _db_limits([T], f > 0, floor=-160.0)
    assert -10.0 <= lo <= -3.0 - 1.0 and 1.0 < hi <= 10.0  # the -3 dB line and the ripple in view
    assert hi - lo <= 20.0


def _doc_unit(key: str) -> str:
    for line in DOC.read_text().splitlines():
        m = re.match(rf"\|\s*\[axis\]\s*\|\s*`{key}`\s*\|[^|]*\|([^|]*)\|", line)
        if m:
            return m.group(1).strip()
    raise AssertionError(f"docs/config.md has no [axis] {key} row")


@pytest.mark.parametrize("key", ["K", "a", "b", "T"])
def test_the_regions_axes_carry_the_units_of_docs_config_md(key):
    assert _axis_label(key) == f"{key} ({_doc_unit(key)})"


def test_every_figure_command_writes_its_figures_cleanly(cli, tmp_path):
    robust = ("robust", "--samples", "60", "--no-simulate", "--workers", "1", "--plot", tmp_path / "rob")
    for argv, names in (
        (("analyze", "--compare", "--plot", tmp_path / "an"), ("sensitivity.png", "bode_L.png", "nyquist_L.png")),
        (robust, ("robust_regions.png",)),
    ):
        code, _, err = cli(*argv)
        assert code == 0, err
        assert not WARNING_TEXT.search(err), err
        for n in names:
            assert (Path(argv[-1]) / n).stat().st_size > 10_000, n
