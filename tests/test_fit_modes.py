"""A several-mode axis (issue 31, item 2): the modal state space, its config, the matched reference,
and ``lqrdob fit`` choosing one to three modes by BIC, with intervals that hold the truth."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi.errors import ConfigError, DataError
from lqrdob_casadi.model.axis import from_transfer_function
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.model.fit.core import fit
from lqrdob_casadi.model.fit.measured import MeasuredResponse, read_csv
from lqrdob_casadi.model.fit.write import _lag_reference, uncertainty
from lqrdob_casadi.model.mirror import Mirror
from lqrdob_casadi.model.mirror import config_text as mirror_text
from lqrdob_casadi.model.modal import Mode, from_modes, matched_reference, modal_matrices

from conftest import load_script

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
# (K, a, b) of three modes: 300 Hz, 2.2 kHz and 4 kHz, zeta 0.05, 0.02, 0.01.
W = 2 * np.pi * np.array([300.0, 2200.0, 4000.0])
THREE = [(g * w**2, 2 * z * w, w**2) for g, z, w in zip((2e-3, 1e-5, -4e-6), (0.05, 0.02, 0.01), W)]


def _script():
    return load_script(EXAMPLES / "make_measurements.py")


def _fractions(modes, T, s):
    """The modal sum evaluated directly: ``sum K / polyval([1, a, b], s)``, over ``polyval([T, 1], s)``."""
    G = sum(K / np.polyval([1.0, a, b], s) for K, a, b in modes)
    return G / np.polyval([T, 1.0], s) if T is not None else G


def _ss_response(A, B, C, s):
    return np.array([(C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B))[0, 0] for x in s])


@pytest.mark.parametrize("T", [None, 5e-5])
@pytest.mark.parametrize("m", [1, 2, 3])
def test_the_modal_state_space_has_the_response_of_the_sum_of_fractions(m, T):
    s = 2j * np.pi * np.geomspace(1.0, 2e4, 300)
    modes = THREE[:m]
    A, B, C = modal_matrices(*zip(*modes), T=T)
    assert A.shape == (2 * m + (T is not None),) * 2
    np.testing.assert_allclose(_ss_response(A, B, C, s), _fractions(modes, T, s), rtol=1e-10)
    assert np.array_equal(C, np.eye(1, A.shape[0]))  # the measured position is the first state
    assert not np.any(A[2:, :2]) and np.array_equal(A[0], np.eye(1, A.shape[0], 1)[0])  # x0' = x1


def test_one_mode_is_the_transfer_function_axis():
    K, a, b = THREE[0]
    for T in (None, 2e-4):
        one, tf = from_modes([Mode(K / b, a, b)], T=T), from_transfer_function(K, a, b, T=T)
        for name in ("A1", "B1", "C1"):
            np.testing.assert_allclose(getattr(one, name), getattr(tf, name), rtol=1e-14, err_msg=name)


BASE = """
name = "two"
[axis]
model = "modes"
{modes}
[reference]
wn = 600.0
zeta = 0.707
[loop]
Ts = 5e-5
[lqr]
Q = [[1e6, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
R = 1.0
"""


def test_a_mode_is_given_by_f0_and_zeta_or_by_b_and_a_alike():
    f = parse(
        tomllib.loads(
            BASE.format(
                modes="modes = [{f0 = 300.0, zeta = 0.05, gain = 2e-3}, {f0 = 2200.0, zeta = 0.02, gain = 1e-5}]"
            )
        )
    )
    w1, w2 = 2 * np.pi * 300.0, 2 * np.pi * 2200.0
    g = parse(
        tomllib.loads(
            BASE.format(
                modes=f"modes = [{{b = {w2**2!r}, a = {0.04 * w2!r}, gain = 1e-5}}, "
                f"{{b = {w1**2!r}, a = {0.1 * w1!r}, gain = 2e-3}}]"
            )
        )
    )
    np.testing.assert_allclose(f.axis.A1, g.axis.A1, rtol=1e-13)  # and sorted by frequency
    assert f.axis.state_names == ("position", "speed", "mode2", "mode2_speed")


@pytest.mark.parametrize(
    "modes, match",
    [
        ("modes = [{f0 = 300.0, zeta = 0.05}]", r"modes\[0\] gain is missing"),
        ("modes = [{f0 = 300.0, b = 1.0, zeta = 0.05, gain = 1.0}]", r"modes\[0\] needs exactly one of f0 and b"),
        ("modes = [{f0 = 300.0, zeta = 0.05, gain = 1.0, q = 2}]", r"unknown key\(s\) \['q'\] in \[axis\] modes\[0\]"),
        ("modes = [{f0 = -3.0, zeta = 0.05, gain = 1.0}]", r"modes\[0\] f0 must be a positive number; got -3.0"),
        ("modes = [{f0 = 300.0, zeta = 0.05, gain = 0.0}]", r"modes\[0\] gain must be a nonzero"),
        ("modes = 3", r"\[axis\] modes must be a non-empty list of tables"),
        ("", r"\[axis\] modes is missing"),
        ("modes = [{f0 = 300.0, zeta = 0.05, gain = 1.0}]\nK = 3.0", r"unknown key\(s\) \['K'\] in \[axis\]"),
    ],
)
def test_a_bad_mode_is_refused_naming_the_entry_and_key(modes, match):
    with pytest.raises(ConfigError, match=match):
        parse(tomllib.loads(BASE.format(modes=modes)))


def test_two_modes_with_the_same_poles_are_not_controllable():
    with pytest.raises(Exception, match="not controllable"):
        parse(
            tomllib.loads(
                BASE.format(
                    modes="modes = [{f0 = 300.0, zeta = 0.05, gain = 1e-3}, {f0 = 300.0, zeta = 0.05, gain = 1e-5}]"
                )
            )
        )


@pytest.mark.parametrize("T", [None, 5e-5])
def test_the_matched_reference_keeps_the_other_modes_and_places_the_pair(T):
    ax = from_modes([Mode(K / b, a, b) for K, a, b in THREE[:2]], T=T)
    wn, zeta, dc = 900.0, 0.707, 0.5
    ref = matched_reference(ax.A1, ax.B1, ax.C1, wn, zeta, dc)
    # Assumption 2: Ar - A1 and Br lie in the range of B1.
    for M in (ref.Ar - ax.A1, ref.Br):
        assert np.linalg.matrix_rank(np.hstack([ax.B1, M]), tol=1e-9 * np.abs(M).max()) == 1
    pair = np.roots([1.0, 2 * zeta * wn, wn**2])
    want = np.r_[pair, np.roots([1.0, THREE[1][1], THREE[1][2]]), [-1 / T] if T else []]
    got = np.linalg.eigvals(ref.Ar)
    for p in want:
        assert np.min(np.abs(got - p)) < 1e-8 * abs(p), (p, got)
    assert -(ax.C1 @ np.linalg.solve(ref.Ar, ref.Br))[0, 0] == pytest.approx(dc, rel=1e-10)


def test_the_matched_reference_of_a_lag_axis_is_the_fits_closed_form():
    K, a, b, T = 200.0, 63.0, 98_700.0, 2e-4
    ax = from_transfer_function(K, a, b, T=T)
    ref = matched_reference(ax.A1, ax.B1, ax.C1, 2.0, 0.707, 0.25)
    Ar, Br = _lag_reference({"K": K, "a": a, "b": b, "T": T}, np.array([[0, 1], [-4.0, -2.828]]), np.array([0, 1.0]))
    np.testing.assert_allclose(ref.Ar, Ar, rtol=1e-9, atol=1e-9 * np.abs(Ar).max())
    np.testing.assert_allclose(ref.Br.ravel(), Br, rtol=1e-9)


def test_bic_picks_one_mode_with_its_lag_on_the_one_mode_example():
    r = fit(read_csv(EXAMPLES / "fsm-frf.csv"))
    assert r.best.model == "tf3", r.summary()
    assert {"modes2", "modes2-lag", "modes3", "modes3-lag"} <= set(r.candidates)


def _covers(best, truth) -> list[bool]:
    return [lo <= v <= hi for v, (lo, hi) in zip(truth, best.ci95.values())]


def test_bic_picks_two_modes_on_the_two_mode_example_and_the_intervals_hold_the_truth():
    m = _script()
    truth = [
        v for f0, z, g in m.MODES2 for v in (g * (2 * np.pi * f0) ** 2, 2 * z * 2 * np.pi * f0, (2 * np.pi * f0) ** 2)
    ]
    r = fit(read_csv(EXAMPLES / "fsm2-frf.csv"))
    assert r.best.model == "modes2", r.summary()
    assert all(_covers(r.best, truth)), (r.best.ci95, truth)


def test_the_intervals_of_two_modes_cover_the_truth_over_fresh_noisy_records(tmp_path):
    # 30 records from the script's generator with other seeds. A true 95 % interval misses in 1.5 of
    # 30 on average; 25 or more hits has probability 0.98 per parameter.
    m = _script()
    truth = [
        v for f0, z, g in m.MODES2 for v in (g * (2 * np.pi * f0) ** 2, 2 * z * 2 * np.pi * f0, (2 * np.pi * f0) ** 2)
    ]
    hits = np.zeros(6)
    for k in range(30):
        path = m.modal_frequency_response(tmp_path, seed=5000 + k, name=f"r{k}.csv")
        hits += _covers(fit(read_csv(path), model="modes2").best, truth)
    assert np.all(hits >= 25), hits


def test_bic_picks_three_modes_on_a_three_mode_record():
    f = np.geomspace(10.0, 8000.0, 300)
    rng = np.random.default_rng(3)
    H = _fractions(THREE, None, 2j * np.pi * f) * np.exp(
        0.01 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    )
    r = fit(MeasuredResponse(f, H, "three"))
    assert r.best.model == "modes3", r.summary()
    truth = [v for mode in THREE for v in mode]
    np.testing.assert_allclose(r.best.theta, truth, rtol=0.05)


def test_the_uncertainty_sweeps_the_lowest_modes_intervals():
    r = fit(read_csv(EXAMPLES / "fsm2-frf.csv"))
    f = r.best
    D2, E1 = uncertainty(f)
    th = f.theta.copy()
    hb = max(f.ci95["b1"][1] - th[2], th[2] - f.ci95["b1"][0])
    ha = max(f.ci95["a1"][1] - th[1], th[1] - f.ci95["a1"][0])
    sigma = np.sign(f.cov[1, 2])
    A0 = modal_matrices(th[0::3], th[1::3], th[2::3])[0]
    for F in (-1.0, 1.0):
        # D2 F E1 is db1 = -F h_b, da1 = -F sigma h_a; without a lag the numerators K_i are in B1
        # alone, so A1 of the modes with b1, a1 moved is the reference.
        want = modal_matrices(th[0::3], [th[1] - F * sigma * ha, th[4]], [th[2] - F * hb, th[5]])[0]
        np.testing.assert_allclose(A0 + F * D2 @ E1, want, rtol=1e-12, atol=1e-9 * np.abs(want).max())


def test_modes_are_fitted_to_frequency_data_only(cli, tmp_path):
    code, _, err = cli("fit", EXAMPLES / "fsm-chirp.csv", "--model", "modes2")
    assert code == 2 and "frequency data only" in err and "Traceback" not in err


def _axis_text(text: str) -> str:
    """The ``[axis]`` section of a written config, as written."""
    return "[axis]\n" + text.split("\n[axis]\n", 1)[1].split("\n[", 1)[0]


def _mirror_config(text: str) -> str:
    """The written ``[axis]`` with the mirror rule's other sections for its lowest mode, built by hand
    here from :class:`Mirror` (the rule's scale: the lowest mode's frequency and damping, the static
    gain of every mode): ``Q`` padded with zeros for the other modes."""
    ax = tomllib.loads(text)["axis"]
    low = ax["modes"][0]
    w0 = np.sqrt(low["b"])
    dc = sum(md["gain"] for md in ax["modes"])
    fs = 1.0 / tomllib.loads(text)["loop"]["Ts"]
    base = mirror_text(Mirror(f0=w0 / (2 * np.pi), zeta=low["a"] / (2 * w0), dc_gain=dc, fs=fs, u_max=5.0))
    q = tomllib.loads(base)["lqr"]["Q"]
    nx = 2 * len(ax["modes"])
    Q = np.zeros((nx, nx))
    Q[:2, :2] = q
    head, rest = base.split("\n[axis]\n", 1)
    rest = re.sub(r"^Q = .*$", "Q = " + json.dumps(Q.tolist()), "[" + rest.split("\n[", 1)[1], flags=re.M)
    return head + "\n" + _axis_text(text) + "\n" + rest


def test_the_fitted_two_mode_axis_goes_to_certified_c_in_three_commands(cli, tmp_path):
    # fit -o writes the modal axis weighted by the mirror rule on its lowest mode; design certifies
    # it, and simulate, analyze and codegen take it as written.
    out = tmp_path / "fsm2.toml"
    code, _, err = cli("fit", EXAMPLES / "fsm2-frf.csv", "-o", out, "--u-max", "5")
    assert code == 0, err
    text = out.read_text()
    written = tomllib.loads(text)
    assert written["axis"]["model"] == "modes" and len(written["axis"]["modes"]) == 2
    by_hand = tomllib.loads(_mirror_config(text))
    np.testing.assert_allclose(written["lqr"]["Q"], by_hand["lqr"]["Q"], rtol=1e-12)
    for key in ("R", "targets"):
        assert written["lqr"][key] == by_hand["lqr"][key]
    assert written["reference"]["wn"] == pytest.approx(by_hand["reference"]["wn"], rel=1e-12)
    assert written["loop"] == by_hand["loop"]
    code, o, err = cli("design", out)
    assert code == 0 and "certified: yes" in o, o + err
    for argv in (("simulate", out), ("analyze", out), ("codegen", out, "-o", tmp_path / "gen")):
        code, o, err = cli(*argv)
        assert code == 0, (argv, o, err)
    assert (tmp_path / "gen" / "lqrdob.c").exists()


def test_an_explicit_modal_model_reports_each_mode_and_plots_its_band(cli, tmp_path):
    code, out, err = cli("fit", EXAMPLES / "fsm2-frf.csv", "--model", "modes2-lag", "--json", "--plot", tmp_path)
    assert code == 0, err
    s = json.loads(out)
    assert s["model"] == "modes2-lag" and set(s["ci95"]) == {"K1", "a1", "b1", "K2", "a2", "b2", "T"}
    f0 = [md["f0_hz"] for md in s["modes"]]
    assert f0 == sorted(f0) and abs(f0[0] - 300.0) < 3 and abs(f0[1] - 2200.0) < 22  # the script's 300 Hz, 2.2 kHz
    assert (tmp_path / "fit_bode.png").stat().st_size > 0


def test_a_fit_limited_to_one_mode_refuses_a_modal_model_by_name():
    with pytest.raises(DataError, match="'modes2' has 2 modes; this fit takes at most 1"):
        fit(read_csv(EXAMPLES / "fsm2-frf.csv"), model="modes2", max_modes=1)
