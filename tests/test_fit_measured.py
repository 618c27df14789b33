"""Reading measured data: the three CSV layouts, and bad files refused with the line and column named."""

import numpy as np
import pytest

from lqrdob_casadi.cli import EXIT_INPUT, main
from lqrdob_casadi.errors import ConfigError, DataError
from lqrdob_casadi.model.fit.core import fit
from lqrdob_casadi.model.fit.measured import MeasuredResponse, TimeRecord, read_csv


def write(tmp_path, text, name="data.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def freq_lines(n=12):
    f = np.logspace(0, 2, n)
    G = 207.0 / ((2j * np.pi * f) ** 2 + 25.78 * 2j * np.pi * f + 1151.2)
    return f, G


def test_magnitude_phase_and_real_imag_give_the_same_response(tmp_path):
    f, G = freq_lines()
    mp = "frequency_hz,magnitude,phase_deg\n" + "".join(
        f"{x:.17g},{abs(g):.17g},{np.degrees(np.angle(g)):.17g}\n" for x, g in zip(f, G)
    )
    ri = "# exported by an analyser\nfrequency_hz,real,imag\n\n" + "".join(
        f"{x:.17g},{g.real:.17g},{g.imag:.17g}\n" for x, g in zip(f, G)
    )
    a, b = read_csv(write(tmp_path, mp, "a.csv")), read_csv(write(tmp_path, ri, "b.csv"))
    assert isinstance(a, MeasuredResponse) and a.n_points == 12
    np.testing.assert_allclose(a.H, G, rtol=1e-12)
    np.testing.assert_allclose(b.H, G, rtol=1e-12)


def test_wrapped_phase_is_unwrapped(tmp_path):
    # The phase of K/(s^2 + a s + b)/(T s + 1) passes -180 deg; an analyser prints it wrapped to (-180, 180].
    f = np.logspace(0, 2.5, 40)
    s = 2j * np.pi * f
    G = 207.0 / ((s * s + 25.78 * s + 1151.2) * (2e-3 * s + 1))
    true = np.degrees(np.unwrap(np.angle(G)))
    assert true.min() < -200
    wrapped = (true + 180) % 360 - 180
    text = "frequency_hz,magnitude,phase_deg\n" + "".join(
        f"{x:.17g},{abs(g):.17g},{p:.17g}\n" for x, g, p in zip(f, G, wrapped)
    )
    d = read_csv(write(tmp_path, text))
    np.testing.assert_allclose(d.phase_deg, true, atol=1e-9)


def test_columns_in_any_order_and_time_record(tmp_path):
    t = np.arange(50) * 2e-4
    text = "y,t,u\n" + "".join(f"{0.1 * k},{x:.17g},{1.0}\n" for k, x in enumerate(t))
    d = read_csv(write(tmp_path, text))
    assert isinstance(d, TimeRecord)
    assert d.Ts == pytest.approx(2e-4, rel=1e-12)
    np.testing.assert_allclose(d.y, 0.1 * np.arange(50))


GOOD = "frequency_hz,magnitude,phase_deg\n1,0.2,-1\n2,0.2,-2\n3,0.2,-3\n4,0.2,-4\n"


@pytest.mark.parametrize(
    "text, where, what",
    [
        ("freq,mag,ph\n1,2,3\n", "line 1", "unknown header"),
        (GOOD.replace("2,0.2,-2", "2,,-2"), "line 3, column 2 ('magnitude')", "empty cell"),
        (GOOD.replace("3,0.2,-3", "3,0.2,nan"), "line 4, column 3 ('phase_deg')", "finite"),
        (GOOD.replace("3,0.2,-3", "3,0.2,abc"), "line 4, column 3 ('phase_deg')", "not a number"),
        (GOOD.replace("3,0.2,-3", "2,0.2,-3"), "line 4, column 1 ('frequency_hz')", "repeats"),
        (GOOD.replace("3,0.2,-3", "1.5,0.2,-3"), "line 4, column 1 ('frequency_hz')", "strictly increasing"),
        (GOOD.replace("1,0.2,-1", "0,0.2,-1"), "line 2, column 1 ('frequency_hz')", "must be > 0"),
        (GOOD.replace("4,0.2,-4", "4,-0.2,-4"), "line 5, column 2 ('magnitude')", "must be > 0"),
        (GOOD.replace("4,0.2,-4", "4,0.2"), "line 5", "2 cells"),
        ("t,u,y\n0,1,0\n0.001,1,0\n0.002,1,0\n0.0035,1,0\n0.004,1,0\n", "line 5, column 1 ('t')", "uniform"),
        ("t,u,y\n0,1,0\n0.001,1,0\n", "", "2 data line(s)"),
        ("", "", "empty"),
    ],
)
def test_bad_data_is_refused_naming_line_and_column(tmp_path, text, where, what):
    with pytest.raises(DataError) as exc:
        read_csv(write(tmp_path, text))
    msg = str(exc.value)
    assert where in msg and what in msg, msg
    assert isinstance(exc.value, ConfigError)  # an input error: exit code 2


def test_too_few_points_for_the_model(tmp_path):
    f, G = freq_lines(10)
    d = MeasuredResponse(f, G, "ten.csv")
    with pytest.raises(DataError, match=r"10 data points; model 'tf3' has 4 parameters and needs at least 12"):
        fit(d, model="tf3")
    r = fit(d)  # auto: tf2 only, and it says why
    assert r.best.model == "tf2" and "tf3 not fitted" in r.notes[0]
    with pytest.raises(DataError, match="needs at least 9"):
        fit(MeasuredResponse(f[:8], G[:8], "eight.csv"))


def test_cli_bad_file_exits_2_with_the_line(tmp_path, capsys):
    p = write(tmp_path, GOOD.replace("2,0.2,-2", "2,,-2"))
    code = main(["fit", str(p)])
    err = " ".join(capsys.readouterr().err.split())  # the CLI wraps its message at 100 columns
    assert code == EXIT_INPUT
    assert "DataError" in err and "line 3, column 2" in err and "Traceback" not in err
    assert main(["fit", str(tmp_path / "missing.csv")]) == EXIT_INPUT
    assert "cannot read data file" in capsys.readouterr().err


def test_cli_unwritable_output_exits_2(tmp_path, capsys):
    f, G = freq_lines(12)
    p = write(
        tmp_path, "frequency_hz,real,imag\n" + "".join(f"{x:.17g},{g.real:.17g},{g.imag:.17g}\n" for x, g in zip(f, G))
    )
    code = main(["fit", str(p), "-o", str(tmp_path / "no" / "such" / "dir" / "axis.toml")])
    err = " ".join(capsys.readouterr().err.split())
    assert code == EXIT_INPUT and "cannot write" in err and "Traceback" not in err
