"""The line-drift study (issue 20 item 6): every controller unchanged, the vibration lines moved.

Expected values from elsewhere: at zero drift the study is the prediction each row already has
(a second call path), a moved line is the spectrum with that line's frequency changed by hand, and
a controller with a model of each line degrades more, the narrower its model (the resonator's
half-power width is ``1 / (pi tau)`` Hz), while a PID, which models none, barely changes.
"""

from __future__ import annotations

import dataclasses

import pytest

from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.model.scenario.spectrum import Spectrum
from lqrdob_casadi.selection.jitter import jitter_scenario
from lqrdob_casadi.spectral.drift import drift_study, drifted
from lqrdob_casadi.spectral.search import design_spectrum_dob
from lqrdob_casadi.tuning.registry import build


@pytest.fixture(scope="module")
def case():
    cfg = load_preset("paper-jitter")
    return cfg, jitter_scenario(cfg)


def test_a_drift_moves_every_line_and_nothing_else(case):
    _, sc = case
    moved = drifted(sc, 0.02)
    assert isinstance(moved.d, Spectrum)
    assert moved.d.lines == tuple((f * 1.02, a) for f, a in sc.d.lines)
    assert dataclasses.replace(moved.d, lines=sc.d.lines) == sc.d  # floor, band, seed kept
    assert moved.noise_std == sc.noise_std
    with pytest.raises(ConfigError, match=r"line drift must lie in \(-1, 1\)"):
        drifted(sc, 1.5)


def test_zero_drift_is_the_rows_own_prediction_and_a_pid_barely_moves(case):
    cfg, sc = case
    pid = build("pid", cfg, 400.0)
    study = drift_study(cfg.axis, {"pid": pid}, sc, drifts=(-0.05, 0.0, 0.05))
    assert study.residuals["pid"][1] == predict_jitter(shared_input_loop(cfg.axis, pid), sc).residual_rms
    assert study.degradation("pid") < 1.1  # no line model: the lines meet a smooth |S|


def test_a_narrower_line_model_rejects_the_nominal_line_better_and_a_drifted_one_worse(case):
    cfg, sc = case
    study = {}
    for tau in (0.1, 2.0):
        c = design_spectrum_dob(cfg, sc, line_settling=tau).controller
        study[tau] = drift_study(cfg.axis, {"c": c}, sc, drifts=(0.0, 0.05)).residuals["c"]
    assert study[2.0][0] < study[0.1][0]  # nominal: the narrow model wins
    assert study[2.0][1] / study[2.0][0] > study[0.1][1] / study[0.1][0]  # drifted: it loses more
