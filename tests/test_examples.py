"""The example measurements of docs/examples (issue 22, item 4): reproducible from their script,
and ``lqrdob fit`` finds in them the mirror the script made (its constants are the truth)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import load_script

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
FILES = ("fsm-frf.csv", "fsm-chirp.csv", "fsm2-frf.csv")


def _script():
    return load_script(EXAMPLES / "make_measurements.py")


def test_the_committed_files_are_what_the_script_writes(tmp_path):
    assert _script().main([str(tmp_path)]) == 0
    for name in FILES:
        assert (tmp_path / name).read_bytes() == (EXAMPLES / name).read_bytes(), name


@pytest.mark.parametrize("name", FILES[:2])
def test_fit_finds_the_mirror_the_script_made(cli, name, tmp_path):
    m = _script()
    truth = {"K": m.K, "a": m.A, "b": m.B, "T": m.T}
    code, out, err = cli("fit", EXAMPLES / name, "--json", "-o", tmp_path / "fsm.toml")
    assert code == 0, err
    s = json.loads(out)
    assert s["model"] == "tf3", s["model"]  # the lag at 796 Hz is inside both records' band
    for k, v in truth.items():
        lo, hi = s["ci95"][k]
        half = (hi - lo) / 2
        # Within 1.5 half-widths of the 95 % interval (about 3 standard errors): a fixed data set
        # may miss one 95 % interval by chance, not by this much.
        assert abs(s[k] - v) <= 1.5 * half, (k, s[k], v, (lo, hi))
        assert half < 0.02 * abs(v), (k, half)  # and the data pins it to 2 %
    assert (tmp_path / "fsm.toml").exists()


def test_the_jacobian_interval_of_b_is_the_bootstraps_not_zero(cli):
    # With K, a, b, T spanning 1e-4 .. 1e5, an unscaled pseudo-inverse dropped b's direction and
    # reported a zero-width interval; the residual bootstrap (no Jacobian at all) is the referee.
    code, out, err = cli("fit", EXAMPLES / "fsm-frf.csv", "--json", "--bootstrap", "200")
    assert code == 0, err
    s = json.loads(out)
    for k in ("K", "a", "b", "T"):
        jac = s["ci95_jacobian"][k][1] - s["ci95_jacobian"][k][0]
        boot = s["ci95"][k][1] - s["ci95"][k][0]
        assert 0.5 < jac / boot < 2.0, (k, s["ci95_jacobian"][k], s["ci95"][k])
