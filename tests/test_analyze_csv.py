"""``lqrdob analyze --csv DIR``: L, S, T and the controller as CSV, checked by algebra and by scipy.

``S + T = 1`` and ``L = T / S`` are read back from the files (the complex values rebuilt from dB and
degrees), and the magnitudes are scipy's ``signal.dfreqresp`` of the loop built apart (scipy's ZOH of
the plant, the controller from the Jacobians of its CasADi step: tests/test_frequency.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from test_frequency import independent_loop

from lqrdob_casadi.model.config import load
from lqrdob_casadi.synthesis.pipeline import design

FILES = ("loop.csv", "sensitivity.csv", "complementary.csv", "controller.csv")


def _read(path):
    head = path.read_text().splitlines()[0]
    assert head == "frequency_hz,magnitude_db,phase_deg"
    f, db, deg = np.loadtxt(path, delimiter=",", skiprows=1, unpack=True)
    return f, 10 ** (db / 20) * np.exp(1j * np.radians(deg))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    from lqrdob_casadi.cli import main

    tmp = tmp_path_factory.mktemp("csv")
    cfg = tmp / "m.toml"
    argv = ["--mirror", "--f0", "300", "--zeta", "0.05", "--dc-gain", "1e-3", "--fs", "1e4", "--u-max", "10"]
    assert main(["init", *argv, "-o", str(cfg)]) == 0
    assert main(["analyze", str(cfg), "--csv", str(tmp / "csv")]) == 0
    return cfg, {name: _read(tmp / "csv" / name) for name in FILES}


def test_the_files_obey_the_loops_algebra(written):
    _, got = written
    f, L = got["loop.csv"]
    (_, S), (_, T) = (got[n] for n in ("sensitivity.csv", "complementary.csv"))
    assert all(np.array_equal(f, got[n][0]) for n in FILES) and f.size > 100
    np.testing.assert_allclose(S + T, 1.0, atol=1e-9)
    np.testing.assert_allclose(T / S, L, rtol=1e-9)
    assert np.all(np.diff(f) > 0)


# dfreqresp goes through the loop's transfer function, whose numerator of degree 6 scipy calls badly
# conditioned; at the two frequencies it still agrees with the files to 1e-8, which is what is asserted.
@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_the_magnitudes_are_scipys_of_the_loop_built_apart(written):
    cfg, got = written
    P, C = independent_loop(design(load(cfg)))
    loop = -(C * P)
    A, B, Cm, D = (np.asarray(m) for m in (loop.A, loop.B, loop.C, loop.D))
    f, L = got["loop.csv"]
    idx = [np.argmin(np.abs(f - x)) for x in (10.0, 1000.0)]  # below and near the crossover
    w = 2 * np.pi * f[idx] * loop.dt  # rad/sample
    _, want = signal.dfreqresp((A, B, Cm, D, loop.dt), w=w)
    np.testing.assert_allclose(np.abs(L[idx]), np.abs(want), rtol=1e-8)
    np.testing.assert_allclose(np.abs(got["sensitivity.csv"][1][idx]), np.abs(1 / (1 + want)), rtol=1e-8)
    np.testing.assert_allclose(np.abs(got["complementary.csv"][1][idx]), np.abs(want / (1 + want)), rtol=1e-8)
    # The controller as the position sees it closes the same loop on the plant's position response P1.
    _, P1 = signal.dfreqresp((np.asarray(P.A), np.asarray(P.B), np.asarray(P.C)[:1], np.asarray(P.D)[:1], P.dt), w=w)
    np.testing.assert_allclose(np.abs(got["controller.csv"][1][idx]), np.abs(want / P1), rtol=1e-8)


def test_a_tip_tilt_config_is_refused_by_name(cli, tmp_path):
    code, _, err = cli("analyze", "--preset", "tip-tilt", "--csv", tmp_path / "c")
    assert code == 2 and "--csv" in err and "tip-tilt" in err, err
