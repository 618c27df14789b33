"""Two-axis robustness draws each axis from its own ``[robustness]`` as well as the coupling.

Expected values come from the one-axis study (``run_robust`` on the tip axis's own config, which
records each sample's drawn ``K, a, b``): the tip axis of a drawn mirror is that
study's plant, sample for sample; the tilt axis is drawn apart. With a zero spread the drawn study
is the nominal one, row for row; and a spread on the axes changes what the targets meet.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from lqrdob_casadi.analysis.robust.study import make_job, run_robust
from lqrdob_casadi.analysis.robust.tiptilt import coupling_study, drawn_mirror
from lqrdob_casadi.cli import main
from lqrdob_casadi.model.tiptilt_config import load_preset_any, parse_tip_tilt, tip_tilt_preset_text
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt


def _tf(axis) -> tuple[float, float, float]:
    """``K, a, b`` of a two-state axis ``K / (s^2 + a s + b)`` (position the first state), whatever its
    realisation: ``a, b`` from the characteristic polynomial, ``K`` from the DC gain ``K / b``."""
    A, B = axis.A1, axis.B1
    a, b = float(-np.trace(A)), float(np.linalg.det(A))
    return b * float(-np.linalg.solve(A, B)[0, 0]), a, b


@pytest.fixture(scope="module")
def cfg():
    return load_preset_any("tip-tilt")


def test_the_tip_axis_is_the_one_axis_studys_plant_and_the_tilt_is_drawn_apart(cfg):
    n = 6
    _, rows = run_robust(make_job(cfg.tip, design(cfg.tip).controller, simulate=False), samples=n)
    tilts = []
    for i, row in enumerate(sorted(rows, key=lambda r: int(r["sample"]))):
        m = drawn_mirror(cfg, i)
        # The study's rows hold the drawn values themselves (its CSV's K, a, b columns).
        assert _tf(m.tip) == pytest.approx([float(row[k]) for k in ("K", "a", "b")], rel=1e-12)
        tilts.append(_tf(m.tilt))
        assert np.array_equal(m.coupling, cfg.plant.coupling)
    # The tilt axis: within the same +-20 % of its nominal, and not the tip's draws again.
    Kt, at, bt = _tf(cfg.plant.tilt)
    dev = np.array(tilts) / np.array([Kt, at, bt]) - 1
    assert np.all(np.abs(dev) <= 0.2) and np.ptp(dev, axis=0).min() > 0.01
    tip_dev = np.array([_tf(drawn_mirror(cfg, i).tip) for i in range(n)]) / np.array(_tf(cfg.plant.tip)) - 1
    assert not np.allclose(dev, tip_dev)


def _with_axis_spread(rel: float):
    text = tip_tilt_preset_text("tip-tilt").replace(
        "[robustness]\n", f"[robustness]\nK = {{ rel = {rel} }}\na = {{ rel = {rel} }}\nb = {{ rel = {rel} }}\n", 1
    )
    return parse_tip_tilt(tomllib.loads(text), name=f"tip-tilt-axes-{rel}")


def test_a_zero_axis_spread_is_the_coupling_alone_row_for_row(cfg):
    zero = _with_axis_spread(0.0)
    d = design_tip_tilt(zero)
    drawn = coupling_study(zero, d, samples=40, seed=3)
    nominal = coupling_study(zero, d, samples=40, seed=3, axes=False)
    assert drawn.axes_drawn and not nominal.axes_drawn
    assert drawn.rows == nominal.rows


def test_the_axes_spread_reaches_the_study_and_the_command_says_so(cfg, capsys):
    d = design_tip_tilt(cfg)
    drawn = coupling_study(cfg, d, samples=60, seed=0)
    coupling_only = coupling_study(cfg, d, samples=60, seed=0, axes=False)
    # +-20 % on K, a, b of each axis moves the margins: the targets are met less often than on the
    # coupling alone (the design holds them on every drawn coupling with the axes nominal).
    two_axis = next(r for r in coupling_only.rows if "two-axis" in r.name)
    assert two_axis.targets_met_fraction == 1.0
    assert [r.targets_met_fraction for r in drawn.rows] != [r.targets_met_fraction for r in coupling_only.rows]
    assert main(["robust", "--preset", "tip-tilt", "--samples", "20"]) == 0
    out = capsys.readouterr().out
    assert "tip axis drawn from its [robustness]: K +-20 % uniform" in out and "tilt axis drawn" in out
    assert main(["robust", "--preset", "tip-tilt", "--samples", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["axes_drawn"] is True
