"""What the robust, jitter and fit figures hold, from real runs of the commands (issue 35 item 5).

As in :mod:`tests.test_figure_content`, ``Figure.savefig`` is wrapped so each test reads the Figure a
command wrote. Every expected value comes from the command's own output (``--out`` CSV, ``--json``)
or from the data file it read, recomputed here; none from the plotting code.

The jitter comparison of the default preset runs once here (it takes minutes: every family tuned,
the limit, the line widths searched) and serves its other checks too: its JSON's rows and limit,
its progress lines, and the designed row's R against ``lqrdob design --json``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure

from lqrdob_casadi.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
PNG = b"\x89PNG\r\n\x1a\n"


def _saved_run(argv: list[str], err: io.StringIO | None = None) -> tuple[dict, dict[str, Figure]]:
    """``(--json document, {file name: Figure})`` of one in-process run of ``lqrdob ARGV --json``
    (its stderr into ``err`` when given)."""
    figures: dict[str, Figure] = {}
    save = Figure.savefig

    def keep(self, fname, *args, **kwargs):
        figures[Path(fname).name] = self
        return save(self, fname, *args, **kwargs)

    out = io.StringIO()
    with (
        pytest.MonkeyPatch.context() as mp,
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err or io.StringIO()),
    ):
        mp.setattr(Figure, "savefig", keep)
        assert main([*argv, "--json"]) == 0
    return json.loads(out.getvalue()), figures


def _png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000, path


def _named(ax) -> list:
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def _names(label: str) -> list[str]:
    """The rows a legend entry names: one, or several drawn once (``a; b (curves coincide)``)."""
    return label.removesuffix(" (curves coincide)").split("; ")


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


# --- robust --plot on the paper preset, against its --out CSV ------------------------------------

SAMPLES = 20


def _float(v: str) -> float:
    return {"true": 1.0, "false": 0.0}[v] if v in ("true", "false") else float(v)


@pytest.fixture(scope="module")
def robust_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust")
    argv = ["robust", "--preset", "paper", "--samples", str(SAMPLES), "--plot", str(out / "figs")]
    doc, figures = _saved_run([*argv, "--out", str(out / "rows.csv")])
    with open(out / "rows.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = {k: np.array([_float(r[k]) for r in rows]) for k in rows[0]}
    return doc, figures, table, out / "figs"


HISTOGRAMS = ("settling_time", "tracking_rms", "delay_margin_samples")


def test_robust_plot_writes_three_histograms_and_the_regions(robust_run):
    doc, figures, table, folder = robust_run
    names = [f"robust_{k}.png" for k in HISTOGRAMS] + ["robust_regions.png"]
    assert [Path(p).name for p in doc["figures"]] == names
    assert set(figures) == set(names)
    for n in names:
        _png(folder / n)
    assert len(table["sample"]) == SAMPLES == doc["samples"]


@pytest.mark.parametrize("key", HISTOGRAMS)
def test_each_robust_histogram_counts_the_csv_column_over_its_range(robust_run, key):
    _, figures, table, _ = robust_run
    ax = figures[f"robust_{key}.png"].axes[0]
    v = table[key]
    finite = v[np.isfinite(v)]
    assert finite.size > 0
    bars = ax.patches
    # Every sample with a value is in one bar, and no other.
    assert sum(p.get_height() for p in bars) == finite.size
    left = min(p.get_x() for p in bars)
    right = max(p.get_x() + p.get_width() for p in bars)
    span = finite.max() - finite.min()
    assert left == pytest.approx(finite.min(), abs=1e-9 * max(span, abs(finite.min())))
    assert right == pytest.approx(finite.max(), abs=1e-9 * max(span, abs(finite.max())))
    # Each bar holds the samples in its interval (the last one closed), recounted from the CSV.
    for p in bars:
        lo, hi = p.get_x(), p.get_x() + p.get_width()
        inside = (finite >= lo) & ((finite < hi) | (np.isclose(hi, right) & (finite <= hi)))
        assert p.get_height() == inside.sum(), (key, lo, hi)
    title = ax.get_title()
    assert f"{SAMPLES} samples" in title
    missing = v.size - finite.size
    if missing:
        assert str(missing) in title, title
    # A legend names only what is drawn.
    if ax.get_legend() is not None:
        drawn = {ln.get_label() for ln in ax.get_lines()} | {p.get_label() for p in bars} | {"samples"}
        assert set(_legend(ax)) <= drawn, _legend(ax)


def test_the_regions_plot_places_every_csv_sample_at_its_two_parameters(robust_run):
    _, figures, table, _ = robust_run
    fig = figures["robust_regions.png"]
    delays = sorted(set(table["delay"]))
    assert len(fig.axes) == len(delays)
    px = fig.axes[0].get_xlabel().split(" ")[0].rstrip(",")
    py = fig.axes[0].get_ylabel().split(" ")[0].rstrip(",")
    assert px != py and {px, py} <= set(table), (px, py)
    assert np.ptp(table[px]) > 0 and np.ptp(table[py]) > 0  # two parameters the spread moves
    stable, passes = table["stable"] == 1, table["passes_spec"] == 1
    for ax, dl in zip(fig.axes, delays, strict=True):
        assert f"delay = {dl:g}" in ax.get_title()
        sub = table["delay"] == dl
        groups = {
            "stable, passes spec": sub & passes,
            "stable, fails spec": sub & stable & ~passes,
            "unstable (rho >= 1)": sub & ~stable,
        }
        scatters = [c for c in ax.collections if isinstance(c, PathCollection)]
        drawn = {}
        for c in scatters:
            name, count = c.get_label().rsplit(": ", 1)
            drawn[name] = c.get_offsets()
            assert int(count) == len(drawn[name])
        # Exactly the groups that have samples are drawn, each at its samples' (px, py) from the CSV.
        assert set(drawn) == {g for g, m in groups.items() if m.any()}
        for name, pts in drawn.items():
            want = np.column_stack([table[px][groups[name]], table[py][groups[name]]])
            np.testing.assert_allclose(
                np.array(sorted(map(tuple, np.asarray(pts)))), np.array(sorted(map(tuple, want))), rtol=1e-12
            )
        assert sum(len(p) for p in drawn.values()) == sub.sum()


@pytest.mark.parametrize("option", [["--plot", "figs"], ["--out", "rows.csv"]])
def test_robust_on_a_tip_tilt_config_refuses_the_outputs_it_does_not_write(tmp_path, capsys, option):
    # The coupling study has no per-sample rows and no figure: --plot and --out used to end with
    # exit 0 and nothing where the user asked for it.
    where = tmp_path / option[1]
    assert main(["robust", "--preset", "tip-tilt", "--samples", "2", option[0], str(where)]) == 2
    assert f"{option[0]}: a tip-tilt config's robust study" in capsys.readouterr().err
    assert not where.exists()


# --- fit --plot on the example measurements -------------------------------------------------------


def _columns(path: Path) -> dict[str, np.ndarray]:
    """The columns of a measurement CSV (its ``#`` lines are comments), by header name."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _model(doc, s):
    """``G(s)`` of the fitted parameters the command printed: K / (s^2 + a s + b), with its lag if tf3."""
    G = doc["K"] / (s * s + doc["a"] * s + doc["b"])
    return G / (doc["T"] * s + 1) if doc["model"] == "tf3" else G


def test_the_fit_bode_draws_the_frf_csv_the_printed_model_and_their_difference(tmp_path):
    csv_path = EXAMPLES / "fsm-frf.csv"
    doc, figures = _saved_run(["fit", str(csv_path), "--plot", str(tmp_path)])
    assert [Path(p).name for p in doc["figures"]] == ["fit_bode.png"]
    _png(tmp_path / "fit_bode.png")
    top, dtop, bottom, dbottom = figures["fit_bode.png"].axes
    data = _columns(csv_path)
    fd, mag_db, phase = data["frequency_hz"], 20 * np.log10(data["magnitude"]), data["phase_deg"]
    # The data points are the file's, magnitude and phase (up to a whole turn).
    points = next(ln for ln in top.get_lines() if ln.get_label() == "data")
    np.testing.assert_array_equal(points.get_xdata(), fd)
    np.testing.assert_allclose(points.get_ydata(), mag_db, rtol=0, atol=1e-9)
    ph_points = bottom.get_lines()[0]
    np.testing.assert_array_equal(ph_points.get_xdata(), fd)
    turns = (ph_points.get_ydata() - phase) / 360
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    assert np.max(np.abs(np.diff(ph_points.get_ydata()))) < 180  # unwrapped: the file's wraps are gone
    # The model curve is the printed K, a, b, T's, and flat at K/b at its low end.
    curve = next(ln for ln in top.get_lines() if ln.get_label() == f"fit {doc['model']}")
    fg = curve.get_xdata()
    assert fg[0] == pytest.approx(fd[0]) and fg[-1] == pytest.approx(fd[-1])
    G = _model(doc, 2j * np.pi * fg)
    np.testing.assert_allclose(curve.get_ydata(), 20 * np.log10(np.abs(G)), atol=1e-6)
    assert curve.get_ydata()[0] == pytest.approx(20 * np.log10(doc["K"] / doc["b"]), abs=0.01)
    assert abs(curve.get_ydata()[1] - curve.get_ydata()[0]) < 0.01  # on its DC asymptote there
    # The residual panels: data minus the model at the data's frequencies.
    Gd = _model(doc, 2j * np.pi * fd)
    dm = next(ln for ln in dtop.get_lines() if ln.get_label() == "data - fit")
    np.testing.assert_array_equal(dm.get_xdata(), fd)
    np.testing.assert_allclose(dm.get_ydata(), mag_db - 20 * np.log10(np.abs(Gd)), atol=1e-6)
    dp = next(ln for ln in dbottom.get_lines() if len(ln.get_xdata()) == fd.size)
    want = (phase - np.degrees(np.angle(Gd)) + 180) % 360 - 180
    np.testing.assert_allclose(dp.get_ydata(), want, atol=1e-6)
    # Its rms is the one printed (natural-log magnitude).
    ln_err = dm.get_ydata() * np.log(10) / 20
    assert np.sqrt(np.mean(ln_err**2)) == pytest.approx(doc["fit_rms"]["log_magnitude"], rel=1e-3)
    assert set(_legend(dtop)) == {"95 % band of the fit", "data - fit"}
    assert set(_legend(top)) == {"data", f"fit {doc['model']}"}


def test_the_fit_time_figure_draws_the_chirp_csv_the_printed_model_and_the_residual(tmp_path):
    from scipy.signal import cont2discrete, dlsim

    csv_path = EXAMPLES / "fsm-chirp.csv"
    doc, figures = _saved_run(["fit", str(csv_path), "--plot", str(tmp_path)])
    assert [Path(p).name for p in doc["figures"]] == ["fit_time.png"]
    _png(tmp_path / "fit_time.png")
    top, bottom = figures["fit_time.png"].axes
    data = _columns(csv_path)
    t, u, y = data["t"], data["u"], data["y"]
    measured = next(ln for ln in top.get_lines() if ln.get_label() == "measured y")
    np.testing.assert_array_equal(measured.get_xdata(), t)
    np.testing.assert_array_equal(measured.get_ydata(), y)
    # The model's y: the printed K, a, b, T driven by the file's u, held (ZOH) as the DAC holds it.
    K, a, b, T = doc["K"], doc["a"], doc["b"], doc["T"]
    A = np.array([[0.0, 1.0, 0.0], [-b, -a, K], [0.0, 0.0, -1.0 / T]])
    B = np.array([[0.0], [0.0], [1.0 / T]])
    Ts = float(np.mean(np.diff(t)))
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 1))), Ts, method="zoh")
    _, y_model, _ = dlsim((Ad, Bd, Cd, Dd, Ts), u)
    y_model = y_model[:, 0]
    sim = next(ln for ln in top.get_lines() if ln.get_label() == "simulated y (tf3)")
    np.testing.assert_array_equal(sim.get_xdata(), t)
    np.testing.assert_allclose(sim.get_ydata(), y_model, rtol=0, atol=1e-6 * np.max(np.abs(y)))
    # Its DC gain is K/b: a held 1 V settles at K/b rad.
    _, step, _ = dlsim((Ad, Bd, Cd, Dd, Ts), np.ones(round(1.0 / Ts)))
    assert step[-1, 0] == pytest.approx(K / b, rel=1e-6)
    # The residual panel is measured minus simulated, with the rms the command printed.
    (res,) = bottom.get_lines()
    np.testing.assert_allclose(res.get_ydata(), y - sim.get_ydata(), rtol=0, atol=1e-15)
    assert np.sqrt(np.mean(res.get_ydata() ** 2)) == pytest.approx(doc["fit_rms"]["output"], rel=1e-3)
    assert set(_legend(top)) == {"measured y", "simulated y (tf3)"}


# --- jitter --plot: one short paper-jitter comparison shared by the tests -------------------------

LIMIT = "limit (convex, any controller)"


@pytest.fixture(scope="module")
def jitter_run(tmp_path_factory):
    # The tuning searches and the convex limit take the time (about 2 min), not the run's length:
    # --duration 4 keeps 2 s after the settling for the spectra. One whole comparison serves every
    # check of `lqrdob jitter` on the default preset: its figures, its JSON and its progress lines
    # (--progress: one line each 10 % on stderr even with --json).
    out, err = tmp_path_factory.mktemp("jitter"), io.StringIO()
    doc, figures = _saved_run(["jitter", "--duration", "4", "--plot", str(out), "--progress"], err)
    return doc, figures, out, err.getvalue()


@pytest.mark.slow
def test_jitter_plot_writes_the_psd_the_cumulative_rms_and_the_sensitivity(jitter_run):
    doc, figures, out, _ = jitter_run
    assert set(figures) >= {"jitter_psd.png", "jitter_cumulative.png", "jitter_sensitivity.png"}
    names = ["jitter_psd.png", "jitter_cumulative.png", "jitter_sensitivity.png"]
    assert [Path(p).name for p in doc["figures"]] == names
    for n in names:
        _png(out / n)


@pytest.mark.slow
def test_every_cumulative_rms_curve_ends_at_its_rows_residual(jitter_run):
    doc, figures, _, _ = jitter_run
    ax = figures["jitter_cumulative.png"].axes[0]
    rows = {r["name"]: r["residual_rms"] for r in doc["controllers"]} | {LIMIT: doc["limit"]["simulated_residual_rms"]}
    lines = _named(ax)
    assert sorted(n for ln in lines for n in _names(ln.get_label())) == sorted(rows)  # every row, each once
    assert sorted(_legend(ax)) == sorted(ln.get_label() for ln in lines)
    for ln in lines:
        cum = ln.get_ydata() * 1e-6
        assert np.all(np.diff(cum) >= 0)
        for name in _names(ln.get_label()):
            # sqrt of the integrated PSD at Nyquist: the residual's rms, up to the Hann window's leakage.
            assert cum[-1] == pytest.approx(rows[name], rel=0.03), name


@pytest.mark.slow
def test_the_psd_draws_the_limit_and_the_three_rows_of_least_residual(jitter_run):
    doc, figures, _, _ = jitter_run
    ax = figures["jitter_psd.png"].axes[0]
    residual = {r["name"]: r["residual_rms"] for r in doc["controllers"]}
    lines = {ln.get_label(): ln for ln in _named(ax)}
    limit = [k for k in lines if k.startswith(LIMIT)]
    assert limit == [f"{LIMIT}: {doc['limit']['simulated_residual_rms'] * 1e6:.2f} urad rms"]
    rows = {n: label for label in lines if label not in limit for n in _names(label.split(": ")[0])}
    drawn_first = {_names(label.split(": ")[0])[0] for label in lines if label not in limit}
    # The three curves are the least residuals (a row on one of them is named with it).
    least = sorted(residual, key=residual.get)
    assert len(drawn_first) == 3 and all(n in rows for n in least[:3])
    hidden = set(residual) - set(rows)
    assert all(n in ax.get_title() for n in hidden), ax.get_title()
    for label, ln in lines.items():
        f, P = ln.get_xdata(), ln.get_ydata() * 1e-12
        rms = float(label.rsplit(": ", 1)[1].split(" urad")[0]) * 1e-6
        who = _names(label.split(": ")[0])[0]
        printed = doc["limit"]["simulated_residual_rms"] if label in limit else residual[who]
        assert rms == pytest.approx(printed, abs=5e-9)  # the legend's rms, to its two decimals
        # The PSD integrates to the residual's variance (its DC bin, 0 after the detrend, left out).
        assert np.sqrt(np.sum(P) * (f[1] - f[0])) == pytest.approx(rms, rel=0.03), label
    assert set(_legend(ax)) == set(lines)


@pytest.mark.slow
def test_each_sensitivity_curve_peaks_at_its_rows_peak_and_the_target_is_drawn(jitter_run):
    doc, figures, _, _ = jitter_run
    ax = figures["jitter_sensitivity.png"].axes[0]
    rows = {r["name"]: r for r in doc["controllers"]}
    curves = {ln.get_label(): ln for ln in _named(ax) if len(ln.get_xdata()) > 2}
    assert set(curves) == set(rows)
    for name, ln in curves.items():
        S = ln.get_ydata()
        peak = rows[name]["peak_sensitivity_db"]
        assert S.max() == pytest.approx(peak, abs=0.05), name
        assert S.max() <= peak + 1e-6, name  # the report's peak is refined between grid points
    target = doc["targets"]["peak_sensitivity_db"]
    (line,) = [ln for ln in _named(ax) if ln.get_label() == f"target {target:g} dB"]
    assert np.all(np.asarray(line.get_ydata()) == target)
    drawn = {ln.get_label() for ln in _named(ax)} | {p.get_label() for p in ax.patches}
    assert set(_legend(ax)) <= drawn, _legend(ax)


@pytest.mark.slow
def test_jitter_json_lists_every_controller(jitter_run):
    out = jitter_run[0]
    names = [c["name"] for c in out["controllers"]]
    assert names[:5] == ["PID (tuned)", "PID-RESONANT (tuned)", "ADRC (tuned)", "LQG (tuned)", "DOB-LQR (tuned)"]
    for c in out["controllers"]:
        assert {"name", "knob", "residual_rms", "u_rms", "peak_sensitivity_db", "delay_margin_samples"} <= set(c)
    for c in out["controllers"][:5]:
        assert c["meets_targets"] and c["peak_sensitivity_db"] <= 6.0 and c["delay_margin_samples"] >= 1.0
    families = [c["family"] for c in out["controllers"]]
    # The spectrum DOB-LQR (issue 20) is a DOB-LQR: the paper's structure on the spectrum's observer;
    # the augmented LQG (the limit before issue 29) a row of its own.
    assert families == [
        *("pid", "pid-resonant", "adrc", "lqg", "dob-lqr", "dob-lqr", "printed", "dob-lqr", "dob-lqr"),
        "lqg-augmented",
    ]
    assert names[-3] == "DOB-LQR (spectrum)" and out["controllers"][-3]["meets_targets"]
    # The paper's law on line models whose width the protocol searched (issue 29 item 3).
    searched = out["controllers"][-2]
    assert names[-2].startswith("DOB-LQR (spectrum, line_settling ") and searched["meets_targets"]
    assert names[-1] == "LQG, augmented (lines settle in 0.5 s)" and out["controllers"][-1]["meets_targets"]
    lim = out["limit"]
    assert {"achieved", "lower_bound", "drift", "basis", "method", "residual_rms", "u_rms"} <= set(lim)
    assert lim["residual_rms"] == lim["achieved"] and lim["lower_bound"] <= lim["achieved"] and lim["drift"] == 0
    assert lim["simulated_residual_rms"] > 0
    assert lim["peak_sensitivity_db"] <= 6.0 and lim["delay_margin_samples"] >= 1.0 and 4 * lim["u_rms"] <= 5.0
    # No row beats the limit by more than a record's scatter (the limit's own 2 s record: its
    # simulated rms from 0.94 to 1.03 times its achieved over seeds 0-4, measured).
    for c in out["controllers"]:
        assert c["residual_rms"] >= 0.9 * lim["lower_bound"], c["name"]
    for c in out["controllers"]:
        assert c["ratio_to_limit"] == pytest.approx(c["residual_rms"] / lim["achieved"], rel=1e-12)
    assert searched["ratio_to_limit"] <= 1.25


@pytest.mark.slow
def test_the_progress_lines_rise_to_100_and_the_designed_rows_R_is_the_designs(jitter_run, capsys):
    doc, _, _, err = jitter_run
    # Not a terminal: one progress line each time another 10 % is passed (families tuned, runs, the
    # limit), increasing, ending at 100 % (issue 22 item 6).
    got = re.findall(r"^lqrdob jitter: (\d+) % \((\d+) of (\d+) steps, \d+ s\)$", err, re.M)
    percents = [int(p) for p, _, _ in got]
    assert len(got) == 10 and percents == sorted(percents) and percents[-1] == 100, err
    assert all(int(p) == 100 * int(k) // int(n) for p, k, n in got), err
    # The DOB-LQR knob is the design's R: the row's factor on the config's R is the weighting's.
    assert main(["design", "--no-cross-check", "--json"]) == 0
    w = json.loads(capsys.readouterr().out)["weighting"]
    row = next(r for r in doc["controllers"] if r["name"] == "DOB-LQR (as designed)")
    assert row["knob"] == pytest.approx(w["R_scale"], rel=1e-12), (row, w)
