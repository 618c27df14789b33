"""The two-axis (tip-tilt) fit, on data generated here from a known coupled mirror.

The truth: ``y_i = G_i(s) (u_i + m_ij u_j)``, the paper's axis as tip and a stiffer, lagged axis as
tilt, ``m12 = 0.05``, ``m21 = -0.03``. The frequency response is written analytically with seeded
noise of known size; the time record is the exact ZOH of the two-input state space by
``scipy.signal.cont2discrete`` and ``dlsim`` (not the package's sampling), driven by a chirp on
input 1 and an independent multisine on input 2.
"""

import json
import tomllib

import numpy as np
import pytest
from scipy import signal
from scipy.linalg import block_diag

from lqrdob_casadi.cli import EXIT_INPUT, main
from lqrdob_casadi.errors import DataError
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.model.fit.coupled import fit_coupled
from lqrdob_casadi.model.fit.measured2 import MeasuredResponse2, TimeRecord2, read_any
from lqrdob_casadi.synthesis.pipeline import design

TIP = (207.0, 25.78, 1151.2, None)  # the paper's axis, eq. (38)
TILT = (300.0, 40.0, 2500.0, 2e-4)  # a stiffer axis with a 0.2 ms driver lag
TILT_NO_LAG = (300.0, 40.0, 2500.0, None)
M12, M21 = 0.05, -0.03
TS = 2e-4


def G(axis, s):
    K, a, b, T = axis
    g = K / (s * s + a * s + b)
    return g if T is None else g / (T * s + 1)


def response2(tilt, f, sigma, seed, cross=None):
    """The 2x2 response with noise relative to each output's direct response: ``H_ii = G_ii exp(sigma e)``,
    ``H_ij = G_ij + cross |G_ii| e`` (``cross`` default ``sigma``), ``e`` complex with independent standard
    normal parts."""
    cross = sigma if cross is None else cross
    rng = np.random.default_rng(seed)
    s = 2j * np.pi * f
    M = np.array([[1.0, M12], [M21, 1.0]])
    D = np.stack([G(TIP, s), G(tilt, s)], axis=1)
    H = D[:, :, None] * M[None, :, :]

    def e():
        return rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)

    for i in range(2):
        H[:, i, i] *= np.exp(sigma * e())
        H[:, i, 1 - i] += cross * np.abs(D[:, i]) * e()
    return H


def record2(tilt, n, sigma, seed, collinear=None):
    """Chirp 0.5-150 Hz on u1, a 60-tone multisine 0.5-200 Hz on u2, the exact ZOH, output noise sigma rms y.

    ``collinear = (c, eps)``: u2 replaced by ``c u1 + eps u2`` (one signal on both inputs, plus ``eps`` of
    an independent one)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TS
    u1 = signal.chirp(t, 0.5, t[-1], 150.0, method="logarithmic")
    tones = np.linspace(0.5, 200.0, 60)
    u2 = np.sum(np.sin(2 * np.pi * tones[:, None] * t + rng.uniform(0, 2 * np.pi, 60)[:, None]), axis=0)
    u2 /= np.sqrt(2) * np.std(u2)
    if collinear is not None:
        u2 = collinear[0] * u1 + collinear[1] * u2
    ss = []
    for K, a, b, T in (TIP, tilt):
        ss.append(signal.tf2ss([K], [1.0, a, b] if T is None else np.polymul([1.0, a, b], [T, 1.0])))
    A = block_diag(ss[0][0], ss[1][0])
    B = block_diag(ss[0][1], ss[1][1]) @ np.array([[1.0, M12], [M21, 1.0]])
    C = block_diag(ss[0][2], ss[1][2])
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, np.zeros((2, 2))), TS, method="zoh")
    U = np.column_stack([u1, u2])
    _, Y, _ = signal.dlsim((Ad, Bd, Cd, Dd, TS), U)
    Y = Y + sigma * np.sqrt(np.mean(Y**2, axis=0)) * rng.standard_normal(Y.shape)
    return t, U, Y


def write_pairs(path, f, H, form="magnitude_phase", seed=0):
    """The long CSV, rows shuffled (any order is allowed), the phase wrapped as an analyser prints it."""
    rows = []
    for i in range(2):
        for j in range(2):
            for x, h in zip(f, H[:, i, j]):
                if form == "magnitude_phase":
                    rows.append(f"{x:.12g},{j + 1},{i + 1},{abs(h):.12g},{np.degrees(np.angle(h)):.12g}\n")
                else:
                    rows.append(f"{x:.12g},{j + 1},{i + 1},{h.real:.12g},{h.imag:.12g}\n")
    np.random.default_rng(seed).shuffle(rows)
    cols = "magnitude,phase_deg" if form == "magnitude_phase" else "real,imag"
    path.write_text(f"frequency_hz,input,output,{cols}\n" + "".join(rows))
    return path


def write_record(path, t, U, Y):
    rows = (f"{a:.10g},{b:.10g},{c:.10g},{d:.10g},{e:.10g}\n" for a, (b, c), (d, e) in zip(t, U, Y))
    path.write_text("t,u1,u2,y1,y2\n" + "".join(rows))
    return path


F = np.logspace(np.log10(0.3), np.log10(300.0), 150)


def truth(tilt):
    out = {f"tip.{k}": v for k, v in zip("Kab", TIP)}
    out.update({f"tilt.{k}": v for k, v in zip("KabT", tilt) if v is not None})
    return {**out, "m12": M12, "m21": M21}


def check_recovery(r, tilt):
    assert r.models == ("tf2", "tf2" if tilt[3] is None else "tf3")
    assert r.names == tuple(truth(tilt))
    for k, v in truth(tilt).items():
        lo, hi = r.ci95[k]
        assert lo <= v <= hi, (k, v, (lo, hi))
        assert (hi - lo) / 2 < 0.2 * abs(v), (k, (lo, hi))  # not absurdly wide


@pytest.mark.parametrize("form", ["magnitude_phase", "real_imag"])
def test_frequency_response_recovers_both_axes_and_the_coupling(tmp_path, form):
    data = read_any(write_pairs(tmp_path / "frf.csv", F, response2(TILT, F, 0.01, seed=1), form))
    assert isinstance(data, MeasuredResponse2) and data.n_points == 150
    r = fit_coupled(data)
    check_recovery(r, TILT)
    s = r.summary()
    assert s.coupling.m12 == pytest.approx(M12, rel=0.05) and s.coupling.m21 == pytest.approx(M21, rel=0.05)
    # fit_rms is the noise put in: 0.01 in each real part, relative to the direct response
    for a in (s.tip, s.tilt):
        assert a.fit_rms["log_magnitude"] == pytest.approx(0.01, rel=0.2)
        assert a.fit_rms["cross"] == pytest.approx(0.01, rel=0.2)


def test_95_percent_intervals_of_the_joint_frequency_fit_cover_the_truth():
    """Over 40 noise draws each interval holds the truth in 85-100 % of them (95 % expected: the
    intervals are calibrated, not just wide)."""
    hits = np.zeros(len(truth(TILT)))
    for k in range(40):
        r = fit_coupled(MeasuredResponse2(F, response2(TILT, F, 0.02, seed=100 + k), "draw"))
        hits += [r.ci95[n][0] <= v <= r.ci95[n][1] for n, v in truth(TILT).items()]
    assert np.all(hits >= 34), dict(zip(truth(TILT), hits))


def test_95_percent_intervals_cover_at_95_percent_when_the_responses_differ_in_noise():
    """A Monte Carlo over 200 fresh responses whose cross terms are measured ten times better than the
    direct ones (relative to the direct response): each interval holds the truth in 88-99 % of them, and
    its half-width / 1.96 is the spread of the estimates over the draws (within 20 %). One pooled residual
    variance per axis gave, over 1000 draws, 82-84 % for K, a, b and 100 % for m12, m21, whose intervals
    were 6.4 times too wide."""
    true = truth(TILT_NO_LAG)
    hits, se, est = np.zeros(len(true)), np.zeros(len(true)), []
    for k in range(200):
        r = fit_coupled(
            MeasuredResponse2(F, response2(TILT_NO_LAG, F, 0.02, 5000 + k, cross=0.002), "draw"), model="tf2"
        )
        hits += [r.ci95[n][0] <= v <= r.ci95[n][1] for n, v in true.items()]
        se += [(r.ci95[n][1] - r.ci95[n][0]) / (2 * 1.96) for n in true]
        est.append([(r.ci95[n][1] + r.ci95[n][0]) / 2 for n in true])
    coverage = dict(zip(true, hits / 200))
    assert all(0.88 <= c <= 0.99 for c in coverage.values()), coverage
    ratio = dict(zip(true, se / 200 / np.std(est, axis=0, ddof=1)))
    assert all(0.8 <= q <= 1.25 for q in ratio.values()), ratio


def test_95_percent_intervals_of_a_time_record_cover_when_the_outputs_differ_in_noise():
    """The same over 60 two-input records whose outputs carry 0.2 % and 5 % noise: each interval holds
    the truth in at least 50 of the 60 (95 % expected; 50 is 4 standard deviations below)."""
    true = truth(TILT_NO_LAG)
    hits = np.zeros(len(true))
    for k in range(60):
        t, U, Y = record2(TILT_NO_LAG, 2000, 0.0, 7000 + k)
        noise = np.random.default_rng(8000 + k).standard_normal(Y.shape)
        Y = Y + np.array([0.002, 0.05]) * np.sqrt(np.mean(Y**2, axis=0)) * noise
        r = fit_coupled(TimeRecord2(t, U, Y, TS, "draw"), model="tf2")
        hits += [r.ci95[n][0] <= v <= r.ci95[n][1] for n, v in true.items()]
    assert np.all(hits >= 50), dict(zip(true, hits))


def test_a_nearly_collinear_record_still_fits_within_its_intervals():
    """u2 = u1 + 1 % of an independent multisine: m_ij is barely told apart from the axis's gain, so its
    interval is wide, but it holds the truth (in 25 or more of 30 records; 95 % expected). The joint
    fit's finite-difference step on m was relative to |m|, and so vanished at the start m = 0 that such
    a record gives: the fit stayed at m = 0, K took the coupling (217 against 207), and every interval
    excluded the truth."""
    true = truth(TILT_NO_LAG)
    hits = np.zeros(len(true))
    for k in range(30):
        t, U, Y = record2(TILT_NO_LAG, 2000, 0.005, 300 + k, collinear=(1.0, 0.01))
        r = fit_coupled(TimeRecord2(t, U, Y, TS, "draw"), model="tf2")
        hits += [r.ci95[n][0] <= v <= r.ci95[n][1] for n, v in true.items()]
    assert np.all(hits >= 25), dict(zip(true, hits))


def test_collinear_inputs_are_refused_naming_the_couplings():
    """One signal on both inputs: each axis's gain and its m_ij move the fit alike, and the record cannot
    tell them apart (the fit used to return m = 0 with a narrow interval and K 5 % off)."""
    t, U, Y = record2(TILT_NO_LAG, 2000, 0.005, seed=6, collinear=(1.0, 0.0))
    with pytest.raises(DataError) as exc:
        fit_coupled(TimeRecord2(t, U, Y, TS, "rec"), model="tf2")
    msg = str(exc.value)
    assert msg.startswith("rec: the inputs u1 and u2 are (nearly) collinear"), msg
    assert "m12 (how much of u2 the tip axis feels) cannot be told apart" in msg, msg
    assert "m21 (how much of u1 the tilt axis feels) cannot be told apart" in msg, msg
    assert "at least 0.001" in msg and "independent signals" in msg, msg


def test_nearly_collinear_inputs_are_refused_by_the_cli(capsys, tmp_path):
    """u2 = -2 u1 + 1e-4 of an independent signal, through ``lqrdob fit``: an input error naming the file."""
    t, U, Y = record2(TILT_NO_LAG, 2000, 0.005, seed=7, collinear=(-2.0, 1e-4))
    csv = write_record(tmp_path / "rec.csv", t, U, Y)
    code, out, err = run(capsys, "fit", csv, "--model", "tf2")
    assert code == EXIT_INPUT and out == "", (code, out)
    assert f"{csv}: the inputs u1 and u2 are (nearly) collinear" in err and "m12 (how much of u2" in err, err


def test_a_noise_free_cross_response_does_not_collapse_the_intervals():
    """The cross responses exact, the direct ones noisy (1 %): the cross block fits exactly, and a block
    weight re-estimated at each solve without a floor on the block's rms grows until every interval has
    zero width and excludes the truth (K 206.83 +- 0). The model's shape is then known exactly, its scale
    only from the direct magnitude: K's half-width ~ 1.96 * 207 * 0.01 / sqrt(150) = 0.33."""
    r = fit_coupled(MeasuredResponse2(F, response2(TILT_NO_LAG, F, 0.01, 1, cross=0.0), "draw"), model="tf2")
    for n, v in truth(TILT_NO_LAG).items():
        lo, hi = r.ci95[n]
        assert lo <= v <= hi, (n, v, (lo, hi))
    lo, hi = r.ci95["tip.K"]
    assert 0.1 < (hi - lo) / 2 < 0.5, (lo, hi)


def test_two_input_time_record_recovers_both_axes_and_the_coupling(tmp_path):
    t, U, Y = record2(TILT, 10_000, 0.005, seed=2)
    data = read_any(write_record(tmp_path / "rec.csv", t, U, Y))
    assert isinstance(data, TimeRecord2) and data.Ts == pytest.approx(TS, rel=1e-9)
    r = fit_coupled(data)
    check_recovery(r, TILT)
    for a in ("tip", "tilt"):
        assert r.axes[a].fit_rms["relative"] == pytest.approx(0.005, rel=0.1)


GOOD = "frequency_hz,input,output,real,imag\n" + "".join(
    f"{f},{i},{o},0.1,-0.1\n" for f in (1, 2, 3) for i in (1, 2) for o in (1, 2)
)


@pytest.mark.parametrize(
    "text, what",
    [
        (GOOD.replace("2,1,2,0.1", "2,3,2,0.1"), "line 7, column 2 ('input'): 3.0; input must be 1 or 2"),
        (GOOD.replace("3,2,1,0.1", "3,2,0,0.1"), "column 3 ('output'): 0.0; output must be 1 or 2"),
        ("\n".join(ln for ln in GOOD.splitlines() if ",2,1," not in ln) + "\n", "no line for input 2, output 1"),
        (GOOD.replace("3,2,2,0.1", "3.5,2,2,0.1"), "frequency 3.5 Hz of input 2, output 2 is not measured for input 1"),
        (GOOD.replace("3,2,2,0.1", "2,2,2,0.1"), "frequency 2.0 Hz of input 2, output 2 repeats line"),
        (GOOD.replace("1,1,1,0.1,-0.1", "1,1,1,0,0"), "real = imag = 0"),
        (GOOD.replace("2,1,1,0.1", "-2,1,1,0.1"), "column 1 ('frequency_hz'): frequency -2.0 Hz; frequencies must"),
        (GOOD.replace("2,1,1,0.1,-0.1", "2,1,1,,-0.1"), "column 4 ('real'): empty cell"),
        ("frequency_hz,input,output,gain\n1,1,1,2\n", "expected one of: frequency_hz,magnitude,phase_deg"),
        ("t,u1,u2,y1,y2\n0,0,0,0,0\n1,0,0,0,0\n2.5,0,0,0,0\n3,0,0,0,0\n", "line 4, column 1 ('t')"),
    ],
)  # fmt: skip
def test_bad_two_axis_files_are_refused_naming_the_problem(tmp_path, text, what):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(DataError) as exc:
        read_any(p)
    assert what in str(exc.value), str(exc.value)
    assert str(p) in str(exc.value)


def test_unknown_header_names_the_two_axis_layouts_too(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t,u,y1,y2\n0,1,2,3\n")
    with pytest.raises(DataError, match=r"t,u1,u2,y1,y2") as exc:
        read_any(p)
    assert "frequency_hz,input,output,real,imag" in str(exc.value)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, " ".join(out.err.split())


def test_cli_json_on_a_lagged_mirror_and_the_config_it_cannot_share(capsys, tmp_path):
    csv = write_pairs(tmp_path / "frf.csv", F, response2(TILT, F, 0.01, seed=3))
    code, out, err = run(capsys, "fit", csv, "--json", "--plot", tmp_path / "figs")
    assert code == 0, err
    s = json.loads(out)
    assert s["data"] == "frequency" and s["n_points"] == 150 and "static input coupling only" in s["identified"]
    assert s["tip"]["model"] == "tf2" and s["tip"]["T"] is None and s["tilt"]["model"] == "tf3"
    assert set(s["tip"]["candidates"]) == {"tf2", "tf3"}
    assert set(s["coupling"]) == {"m12", "m21", "ci95"} and set(s["coupling"]["ci95"]) == {"m12", "m21"}
    for k, v in (("m12", M12), ("m21", M21)):
        lo, hi = s["coupling"]["ci95"][k]
        assert lo <= v <= hi and lo < s["coupling"][k] < hi
    for axis, true in (("tip", TIP), ("tilt", TILT)):
        for k, v in zip("KabT", true):
            if v is not None:
                assert s[axis]["ci95"][k][0] <= v <= s[axis]["ci95"][k][1], (axis, k)
    assert (tmp_path / "figs" / "fit_bode_2x2.png").stat().st_size > 10_000
    # A tf3 tilt needs its own [reference] and Q: written as [reference.tilt] and [lqr.tilt] overrides.
    cfg = tmp_path / "tt.toml"
    code, out, err = run(capsys, "fit", csv, "-o", cfg)
    assert code == 0, err
    assert "tilt: model tf3" in out and "m12 =" in out
    data = tomllib.loads(cfg.read_text())
    assert data["axis"]["model"] == "tip_tilt" and np.shape(data["lqr"]["tilt"]["Q"]) == (3, 3)
    assert np.shape(data["reference"]["tilt"]["Ar"]) == (3, 3) and np.shape(data["reference"]["Ar"]) == (2, 2)
    from lqrdob_casadi.model.tiptilt_config import load_any
    from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

    tt = load_any(cfg)
    assert (tt.tip.axis.nx, tt.tilt.axis.nx) == (2, 3)
    assert design_tip_tilt(tt).certified  # the fitted mirror, lag and all, designs as one two-axis controller


def single_axis(data, axis):
    """As the tip-tilt parser reads it: [axis] replaced by [axis.<axis>], the tip-tilt-only keys gone."""
    out = {k: v for k, v in data.items() if k != "axis"}
    out["axis"] = data["axis"][axis]
    return out


def test_cli_config_of_two_axes_designs_axis_by_axis(capsys, tmp_path):
    csv = write_pairs(tmp_path / "frf.csv", F, response2(TILT_NO_LAG, F, 0.01, seed=4), "real_imag")
    cfg = tmp_path / "fitted-tip-tilt.toml"
    # --model tf2: at this seed the single-axis BIC rule keeps a 4 us lag on the lag-free tilt (T's interval
    # [1.1, 7.3] us excludes 0), and a tf3 axis cannot share the tip's sections; the test is about the config.
    code, out, err = run(capsys, "fit", csv, "--json", "--model", "tf2", "-o", cfg)
    assert code == 0, err
    s = json.loads(out)
    assert s["config"] == str(cfg)
    c = tomllib.loads(cfg.read_text())
    assert c["name"] == "fitted-tip-tilt"
    ax = c["axis"]
    assert set(ax) == {"model", "coupling", "coupling_uncertainty", "tip", "tilt"} and ax["model"] == "tip_tilt"
    m12, m21 = s["coupling"]["m12"], s["coupling"]["m21"]
    assert ax["coupling"] == [[1.0, m12], [m21, 1.0]]
    ci = s["coupling"]["ci95"]
    h = max(max(hi - m, m - lo) for m, (lo, hi) in ((m12, ci["m12"]), (m21, ci["m21"])))
    assert ax["coupling_uncertainty"] == pytest.approx(h, rel=1e-12)
    assert {"reference", "loop", "lqr", "observer", "scenario"} <= set(c)
    for axis, true in (("tip", TIP), ("tilt", TILT_NO_LAG)):
        t = ax[axis]
        assert t["model"] == "transfer_function" and {"K", "a", "b", "D2", "E1", "Dw"} <= set(t)
        assert [t["K"], t["a"], t["b"]] == [s[axis]["K"], s[axis]["a"], s[axis]["b"]]
        assert t["K"] == pytest.approx(true[0], rel=0.01) and t["b"] == pytest.approx(true[2], rel=0.01)
        config = parse(single_axis(c, axis), name=f"tt-{axis}")
        np.testing.assert_allclose(config.axis.A1, [[0, 1], [-t["b"], -t["a"]]], rtol=1e-15)
        d = design(config)
        assert d.certified, axis
    code, out, err = run(capsys, "fit", csv, "--model", "tf2")  # the human report: short
    assert code == 0 and "tip: model tf2" in out and "tilt: model tf2" in out and "m21 =" in out
    assert len(out.splitlines()) < 20


def test_cli_two_input_time_record(capsys, tmp_path):
    t, U, Y = record2(TILT, 5_000, 0.005, seed=5)
    csv = write_record(tmp_path / "rec.csv", t, U, Y)
    code, out, err = run(capsys, "fit", csv, "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["data"] == "time" and s["tilt"]["model"] == "tf3" and set(s["tip"]["fit_rms"]) == {"output", "relative"}
    assert s["coupling"]["ci95"]["m12"][0] <= M12 <= s["coupling"]["ci95"]["m12"][1]
    code, out, err = run(capsys, "fit", csv, "--bootstrap", "5")
    assert code == EXIT_INPUT and "--bootstrap is for single-axis data" in err
