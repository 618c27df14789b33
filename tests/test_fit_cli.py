"""``lqrdob fit``: the JSON contract, and the config it writes designs and certifies as it is."""

import json

import numpy as np
import pytest
from scipy import signal

from lqrdob_casadi.cli import main
from lqrdob_casadi.model.axis import from_transfer_function
from lqrdob_casadi.model.config import load

K, A, B = 207.0, 25.78, 1151.2  # the paper's axis, eq. (38)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def freq_csv(tmp_path_factory):
    """200 points, 0.3-300 Hz, 1 % noise, the phase wrapped to (-180, 180] as an analyser prints it."""
    rng = np.random.default_rng(8)
    f = np.logspace(np.log10(0.3), np.log10(300), 200)
    s = 2j * np.pi * f
    H = K / (s**2 + A * s + B) * np.exp(0.01 * (rng.standard_normal(200) + 1j * rng.standard_normal(200)))
    p = tmp_path_factory.mktemp("fit") / "bode.csv"
    rows = "".join(f"{x:.9g},{abs(h):.9g},{np.degrees(np.angle(h)):.9g}\n" for x, h in zip(f, H))
    p.write_text("frequency_hz,magnitude,phase_deg\n" + rows)
    return p


@pytest.fixture(scope="module")
def chirp_csv(tmp_path_factory):
    """A 2 s chirp through the axis with a 1 ms driver lag (eq. 3), 0.5 % output noise."""
    Ts, n = 2e-4, 10_000
    t = np.arange(n) * Ts
    u = signal.chirp(t, 0.5, t[-1], 150, method="logarithmic")
    num, den, _ = signal.cont2discrete(([K], np.polymul([1, A, B], [1e-3, 1])), Ts, method="zoh")
    y = signal.lfilter(num.ravel(), den, u)
    y += 0.005 * np.std(y) * np.random.default_rng(3).standard_normal(n)
    p = tmp_path_factory.mktemp("fit") / "chirp.csv"
    p.write_text("t,u,y\n" + "".join(f"{a:.10g},{b:.10g},{c:.10g}\n" for a, b, c in zip(t, u, y)))
    return p


def test_json_contract_and_the_config_it_writes(capsys, freq_csv, tmp_path):
    cfg, figs = tmp_path / "axis.toml", tmp_path / "figs"
    code, out, err = run(capsys, "fit", freq_csv, "--json", "-o", cfg, "--plot", figs)
    assert code == 0, err
    s = json.loads(out)
    assert {"model", "K", "a", "b", "T", "ci95", "fit_rms", "n_points"} <= set(s)
    assert s["model"] == "tf2" and s["T"] is None and s["n_points"] == 200
    assert set(s["ci95"]) == {"K", "a", "b"} and set(s["fit_rms"]) == {"log_magnitude", "phase_deg"}
    for k, v in (("K", K), ("a", A), ("b", B)):
        assert s[k] == pytest.approx(v, rel=0.01)
        lo, hi = s["ci95"][k]
        assert lo < s[k] < hi
    assert s["fit_rms"]["log_magnitude"] == pytest.approx(0.01, rel=0.15)  # the noise put in
    assert s["fit_rms"]["phase_deg"] == pytest.approx(np.degrees(0.01), rel=0.15)
    assert (figs / "fit_bode.png").stat().st_size > 10_000
    c = load(cfg)
    np.testing.assert_allclose(c.axis.A1, from_transfer_function(s["K"], s["a"], s["b"]).A1, rtol=1e-15)
    code, out, err = run(capsys, "design", cfg, "--json")  # exactly as a user runs it, cross-checks included
    assert code == 0, err
    d = json.loads(out)
    assert d["certified"] is True and 0 < d["sampled_spectral_radius"] < 1


def test_chirp_with_a_lag_gives_a_three_state_config_that_designs(capsys, chirp_csv, tmp_path):
    cfg = tmp_path / "lag.toml"
    # The paper's sections around the fitted axis (--preset paper): the reproduction's path.
    code, out, err = run(capsys, "fit", chirp_csv, "--json", "-o", cfg, "--preset", "paper")
    assert code == 0, err
    s = json.loads(out)
    assert s["model"] == "tf3" and s["T"] == pytest.approx(1e-3, rel=0.02)
    assert set(s["fit_rms"]) == {"output", "relative"} and s["n_points"] == 10_000
    c = load(cfg)
    assert c.axis.nx == 3 and c.ref.Ar.shape == (3, 3)
    # The reference keeps the preset's poles -1.414 +- 1.414j and adds the lag's own -1/T.
    want = np.sort_complex(np.r_[np.roots([1, 2.828, 4]), -1 / s["T"]])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(c.ref.Ar)), want, rtol=1e-9)
    # With the cross-checks, as a user runs it: the report's nominal sampled LQR LMI (no uncertainty),
    # a second method only, is at Clarabel's numerical edge for three states with a 1 ms lag at 5 kHz
    # (docs/fit.md, limits); where it gives up the report says so and the design still stands.
    code, out, err = run(capsys, "design", cfg, "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["certified"] is True
    for check in (s["cross_checks"]["continuous"], s["cross_checks"]["sampled"]):
        assert (check["failed"] is None) == (check["relative_error"] is not None), check


def test_human_report_and_bootstrap(capsys, freq_csv):
    code, out, _ = run(capsys, "fit", freq_csv, "--bootstrap", "30", "--seed", "1")
    assert code == 0
    assert "model tf2" in out and "bootstrap" in out and "candidate tf3: BIC" in out


@pytest.mark.parametrize("a, b", [(A, -100.0), (2 * 0.01 * np.sqrt(B), B)], ids=["unstable", "zeta_0.01"])
def test_configs_of_unstable_and_lightly_damped_axes_design(capsys, tmp_path, a, b):
    rng = np.random.default_rng(5)
    f = np.logspace(-1, 2.5, 150)
    s = 2j * np.pi * f
    H = K / (s**2 + a * s + b) * np.exp(0.02 * (rng.standard_normal(150) + 1j * rng.standard_normal(150)))
    data, cfg = tmp_path / "h.csv", tmp_path / "axis.toml"
    data.write_text("frequency_hz,real,imag\n" + "".join(f"{x:.9g},{h.real:.9g},{h.imag:.9g}\n" for x, h in zip(f, H)))
    options = ["--preset", "paper"] if b < 0 else []  # an unstable axis has no resonance for the mirror rule
    code, out, err = run(capsys, "fit", data, "--json", "-o", cfg, *options)
    assert code == 0, err
    fitted = json.loads(out)
    assert fitted["model"] == "tf2" and fitted["ci95"]["b"][0] < b < fitted["ci95"]["b"][1]
    code, out, err = run(capsys, "design", cfg, "--json")
    assert code == 0, err
    assert json.loads(out)["certified"] is True


def test_an_unstable_fit_is_printed_and_its_mirror_config_refused_with_the_remedy(capsys, tmp_path):
    f = np.logspace(-1, 2.5, 60)
    s = 2j * np.pi * f
    H = K / (s**2 + A * s - 100.0)  # a real pole in the right half-plane: no resonance, no mirror
    data, cfg = tmp_path / "h.csv", tmp_path / "axis.toml"
    data.write_text("frequency_hz,real,imag\n" + "".join(f"{x:.9g},{h.real:.9g},{h.imag:.9g}\n" for x, h in zip(f, H)))
    code, out, err = run(capsys, "fit", data, "-o", cfg)
    assert code == 2 and not cfg.exists()
    assert "b = -100" in err and "--preset paper" in err, err
    assert "model tf2" in out  # the fit stands and is printed
    code, _, err = run(capsys, "fit", data, "-o", cfg, "--preset", "paper")  # the remedy the message names
    assert code == 0 and load(cfg).axis.A1[1, 0] == pytest.approx(100.0, rel=1e-6), err
