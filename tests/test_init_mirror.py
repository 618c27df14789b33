"""``lqrdob init --mirror``: a data sheet's numbers to a config that designs, certifies and compiles.

The expected values are the mirror's own: its response at ``s = 0`` is the DC gain and at the
resonance ``dc_gain / (2 j zeta)`` (a second-order system evaluated by hand), and the generated C
replays the Python step's vectors (the C against the second implementation).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from codegen_support import compile_and_replay

from lqrdob_casadi.model.config import load

from conftest import requires_cc

F0, ZETA, GAIN, FS, U_MAX = 300.0, 0.05, 1e-3, 10e3, 10.0
FLAGS = ["--f0", F0, "--zeta", ZETA, "--dc-gain", GAIN, "--fs", FS, "--u-max", U_MAX]


def _response(cfg, s: complex) -> complex:
    ax = cfg.axis
    return complex((ax.C1 @ np.linalg.solve(s * np.eye(ax.nx) - ax.A1, ax.B1))[0, 0])


@requires_cc
def test_three_commands_from_a_data_sheet_to_certified_c(cli, tmp_path):
    cfg, gen = tmp_path / "fsm.toml", tmp_path / "c"
    code, out, err = cli("init", "--mirror", *FLAGS, "-o", cfg, "--json")
    assert code == 0, err
    assert json.loads(out)["config"] == str(cfg)
    c = load(cfg)
    assert _response(c, 0.0).real == pytest.approx(GAIN, rel=1e-12)
    assert _response(c, 2j * math.pi * F0) == pytest.approx(GAIN / (2j * ZETA), rel=1e-9)
    assert c.loop.Ts == pytest.approx(1 / FS, rel=1e-15) and c.loop.u_max == U_MAX
    # The reference model stays well below the loop: at most 2 pi fs / 40 and no faster than the mirror.
    assert np.max(np.abs(np.linalg.eigvals(c.ref.Ar))) <= min(2 * math.pi * F0, 2 * math.pi * FS / 40) * (1 + 1e-9)

    code, out, err = cli("design", cfg, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["certified"] is True and d["warnings"] == [], d["warnings"]
    code, out, err = cli("codegen", cfg, "-o", gen)
    assert code == 0, err
    assert "WARNING" not in err and "warning" not in out.lower(), (out, err)
    compile_and_replay(gen, tmp_path)


@pytest.mark.parametrize(
    "change, flag",
    [
        (("--zeta", 0), "--zeta"),
        (("--zeta", -0.05), "--zeta"),
        (("--f0", 6000), "--f0"),  # above the Nyquist frequency of 10 kHz
        (("--u-max", -1), "--u-max"),
        (("--dc-gain", "nan"), "--dc-gain"),
        (("--fs", "inf"), "--fs"),
        (("--lag-s", -1e-4), "--lag-s"),
        (("--delay", 2.5), "--delay"),
        (("--name", "no spaces"), "--name"),
    ],
)
def test_bad_numbers_are_refused_naming_the_flag(cli, tmp_path, change, flag):
    args = [str(a) for a in FLAGS]
    if change[0] in args:
        args[args.index(change[0]) + 1] = str(change[1])
    else:
        args += [str(x) for x in change]
    cfg = tmp_path / "x.toml"
    code, _, err = cli("init", "--mirror", *args, "-o", cfg)
    assert code == 2 and "ConfigError" in err and flag in err and "Traceback" not in err, err
    assert not cfg.exists()


@pytest.mark.parametrize("drop", ["--u-max", "--f0", "--mirror", "-o"])
def test_a_missing_flag_is_named(cli, tmp_path, drop):
    args = ["--mirror", *[str(a) for a in FLAGS], "-o", str(tmp_path / "x.toml")]
    i = args.index(drop)
    del args[i : i + (1 if drop == "--mirror" else 2)]
    code, _, err = cli("init", *args)
    assert code == 2 and f"{drop}" in err and "Traceback" not in err, err


def test_an_existing_file_is_kept_without_force(cli, tmp_path):
    cfg = tmp_path / "fsm.toml"
    cfg.write_text("# mine\n")
    code, _, err = cli("init", "--mirror", *FLAGS, "-o", cfg)
    assert code == 2 and "--force" in err
    assert cfg.read_text() == "# mine\n"
    code, _, err = cli("init", "--mirror", *FLAGS, "-o", cfg, "--force", "--lag-s", 1e-4, "--delay", 1)
    assert code == 0, err
    c = load(cfg)
    assert c.axis.nx == 3 and c.loop.delay == 1
    # The lag's pole -1/T is the axis's, and the static gain stays the mirror's through it.
    assert np.any(np.isclose(np.linalg.eigvals(c.axis.A1), -1e4, rtol=1e-12))
    assert _response(c, 0.0).real == pytest.approx(GAIN, rel=1e-12)
