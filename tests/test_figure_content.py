"""What the figures of issue 35 item 5 hold, read from the matplotlib Figure each command saves.

``Figure.savefig`` is wrapped so every test sees the Figure object a command wrote (its lines, their
labels, titles, axis limits) as well as the PNG on disk. The expectations come from the data the
figure is of (the command's JSON, or synthetic runs whose statistics the test computes), not from
the plotting code.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from lqrdob_casadi.cli import main
from lqrdob_casadi.model.tiptilt_config import tip_tilt_preset_text

PNG = b"\x89PNG\r\n\x1a\n"


def _png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000, path


def _labels(ax) -> list[str]:
    return [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]


def _line(ax, label: str):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


# --- tip-tilt: simulate and analyze ------------------------------------------------------------


def test_tip_tilt_simulate_plot_draws_both_axes_positions_and_controls(tmp_path, capsys, drawn):
    out = tmp_path / "figs"
    assert main(["simulate", "--preset", "tip-tilt", "--plot", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [Path(p).name for p in doc["figures"]] == ["tiptilt_steps.png"]
    _png(out / "tiptilt_steps.png")
    fig = drawn["tiptilt_steps.png"]
    axes = np.array(fig.axes).reshape(3, 2)
    for name, rows in doc["step_cross_talk"].items():
        for col, axis in enumerate(("tip", "tilt")):
            top, mid, bottom = axes[:, col]
            for a in ("tip", "tilt"):
                assert f"{name}: z_{a}" in _labels(top) and f"{name}: u_{a}" in _labels(bottom)
            assert f"reference model z_r,{axis}" in _labels(top)
            # The driven axis ends where the command's report says, and the other's peak is its cross-talk.
            row = rows[col]
            assert _line(top, f"{name}: z_{axis}").get_ydata()[-1] == pytest.approx(row["final"], rel=1e-9)
            other = ("tip", "tilt")[1 - col]
            leak = _line(mid, f"{name}: |z_{other}|").get_ydata()
            assert np.max(leak) == pytest.approx(row["peak_other"], rel=1e-9)
            assert mid.get_ylim()[0] <= np.median(leak)  # the cross-talk is in view on its log axis
    # The reference model, not the raw unit step: the positions follow it to a small fraction of its final value.
    top = axes[0, 0]
    ref = _line(top, "reference model z_r,tip").get_ydata()
    first = next(iter(doc["step_cross_talk"]))
    z = _line(top, f"{first}: z_tip").get_ydata()
    assert np.max(np.abs(z - ref)) < 0.01 * abs(ref[-1])


def test_tip_tilt_analyze_plot_draws_each_inputs_loop_with_the_margins_it_reports(tmp_path, capsys, drawn, monkeypatch):
    import lqrdob_casadi.cli.tiptilt as tiptilt

    monkeypatch.setattr(tiptilt, "SWEEP", (0.0, 0.5))  # the coupling figure's sweep: two designs, not 22
    out = tmp_path / "figs"
    assert main(["analyze", "--preset", "tip-tilt", "--compare", "--plot", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    names = {Path(p).name for p in doc["figures"]}
    loop_figures = {f"{a}_{n}" for a in ("tip", "tilt") for n in ("bode_L.png", "sensitivity.png", "nyquist_L.png")}
    assert names == loop_figures | {"tiptilt_coupling.png", "tiptilt_jitter.png"}  # the preset has a d spectrum
    for n in names:
        _png(out / n)
    rows = {r["name"]: r for r in doc["comparison"]["rows"]}
    for i, axis in enumerate(("tip", "tilt")):
        where = f"input {i + 1} ({axis}), the other loop closed"
        bode = drawn[f"{axis}_bode_L.png"]
        assert where in bode.get_suptitle()
        legend = " | ".join(t.get_text() for t in bode.axes[0].get_legend().get_texts())
        for name, row in rows.items():
            lm = row["loop_at_a_time"][i]
            assert lm["input"] == i + 1
            # The margins the report prints for this input, with the other loop closed.
            assert f"{name}: PM {lm['phase_margin_deg']:.1f}°" in legend, legend
        sens = drawn[f"{axis}_sensitivity.png"]
        assert where in sens.get_suptitle()
        assert all(any(t.startswith(name) for t in _labels(sens.axes[0])) for name in rows)
        nyq = drawn[f"{axis}_nyquist_L.png"].axes[0]
        assert where in nyq.get_title()
        alpha = doc["loop_at_a_time"][i]["disk_alpha"]  # the two-axis design's: the first controller
        texts = [t.get_text() for t in nyq.get_legend().get_texts()]
        assert f"disk-margin exclusion region (alpha = {alpha:.2f})" in texts, texts
    assert len(drawn["tiptilt_coupling.png"].axes) == 2
    _check_tip_tilt_jitter(doc, drawn["tiptilt_jitter.png"], tomllib.loads(tip_tilt_preset_text("tip-tilt")))


def _check_tip_tilt_jitter(doc: dict, fig: Figure, config: dict) -> None:
    """Each axis's PSD and cumulative rms, of the controller that runs and of the one it is compared with,
    hold the jitter ``analyze --json`` reports for that axis; the spectrum's lines are marked.

    Also run on the spectrum example, by ``tests/test_tiptilt_spectrum.py``, on the co-design it makes once."""
    jitters = {doc["controller"]: doc["jitter"]["per_axis_rad"]}
    jitters |= {r["name"]: r["jitter"]["per_axis_rad"] for r in doc["comparison"]["rows"]}
    assert len(jitters) == 2  # the two-axis design and the pair of one-axis ones
    nyquist = 0.5 / config["loop"]["Ts"]
    lines_hz = sorted(f for f, _ in config["scenario"]["d"]["lines"])
    axes = np.array(fig.axes).reshape(2, 2)
    for col, axis in enumerate(("tip", "tilt")):
        psd_ax, cum_ax = axes[:, col]
        assert axis in psd_ax.get_title()
        for name, per_axis in jitters.items():
            rms = per_axis[col]
            label = f"{name}: {rms * 1e6:.4g} urad rms"  # the legend's total is the report's
            f, P = (np.asarray(v) for v in (_line(psd_ax, label).get_xdata(), _line(psd_ax, label).get_ydata()))
            df = f[1] - f[0]
            np.testing.assert_allclose(np.diff(f), df, rtol=1e-9)  # bins of one width, tiling 0 to Nyquist
            assert f[0] == pytest.approx(df / 2) and f[-1] + df / 2 == pytest.approx(nyquist)
            # The PSD's integral, by the bins it is drawn on, is the reported variance; and so is where
            # the cumulative rms ends.
            assert np.sqrt(np.sum(P * 1e-12) * df) == pytest.approx(rms, rel=1e-6), (axis, name)
            assert _line(cum_ax, label).get_ydata()[-1] * 1e-6 == pytest.approx(rms, rel=1e-6), (axis, name)
            assert np.all(np.diff(_line(cum_ax, label).get_ydata()) >= 0)
        verticals = sorted(
            ln.get_xdata()[0] for ln in psd_ax.get_lines() if len(ln.get_xdata()) == 2 and np.ptp(ln.get_xdata()) == 0
        )
        assert verticals == pytest.approx(lines_hz)


def test_tip_tilt_analyze_plot_without_a_spectrum_writes_no_jitter_figure(tmp_path, capsys, drawn, monkeypatch):
    import lqrdob_casadi.cli.tiptilt as tiptilt

    monkeypatch.setattr(tiptilt, "SWEEP", (0.0,))
    text = tip_tilt_preset_text("tip-tilt")
    (d_line,) = [ln for ln in text.splitlines() if ln.startswith("d = ")]
    config = tmp_path / "no-spectrum.toml"
    config.write_text(text.replace(d_line, 'd = { kind = "step", amplitude = 0.1 }'))
    out = tmp_path / "figs"
    assert main(["analyze", str(config), "--plot", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["jitter"] is None  # nothing to show
    names = {Path(p).name for p in doc["figures"]}
    assert "tiptilt_coupling.png" in names and "tiptilt_jitter.png" not in names
    assert not (out / "tiptilt_jitter.png").exists() and "tiptilt_jitter.png" not in drawn


# --- robust: the settling-time histogram ---------------------------------------------------------


def _job(duration=40.0):
    spread = SimpleNamespace(spec=SimpleNamespace(bounds=()), parameter_names=lambda: [])
    return SimpleNamespace(spread=spread, config=SimpleNamespace(scenario=SimpleNamespace(duration=duration)))


def _row(settling, *, stable=True, diverged=np.nan):
    return {
        "stable": stable,
        "passes_spec": stable,
        "settling_time": settling,
        "tracking_rms": 1e-5 if np.isnan(diverged) else np.nan,
        "delay_margin_samples": 2.0 if stable else np.nan,
        "diverged_at": diverged,
    }


def test_a_histogram_of_no_settled_sample_says_none_settled_not_diverged(tmp_path, drawn):
    from lqrdob_casadi.analysis.plots.robust import plot_study

    rows = [_row(np.nan) for _ in range(200)]  # every loop stable and bounded, none inside 2 % by the end
    plot_study(_job(), rows, tmp_path)
    _png(tmp_path / "robust_settling_time.png")
    ax = drawn["robust_settling_time.png"].axes[0]
    assert "200 not settled within the 40 s run" in ax.get_title(), ax.get_title()
    assert "diverged" not in ax.get_title()
    assert not ax.patches  # no bar: nothing settled
    inside = " ".join(t.get_text() for t in ax.texts)
    assert "no sample" in inside and "200 not settled" in inside, inside


def test_a_histogram_counts_diverged_unstable_and_unsettled_apart(tmp_path, drawn):
    from lqrdob_casadi.analysis.plots.robust import plot_study

    settled = list(np.linspace(2.9, 3.1, 20))
    rows = [_row(s) for s in settled] + [_row(np.nan) for _ in range(5)]
    rows += [_row(np.nan, stable=False, diverged=7.5) for _ in range(3)]
    plot_study(_job(), rows, tmp_path)
    ax = drawn["robust_settling_time.png"].axes[0]
    title = ax.get_title()
    assert "28 samples" in title and "5 not settled within the 40 s run" in title and "3 diverged" in title, title
    assert sum(p.get_height() for p in ax.patches) == len(settled)  # the bars count the settled samples
    assert not ax.texts  # not empty: nothing to explain in the axes


# --- jitter: the residual PSD --------------------------------------------------------------------

TS = 1e-4


def _jitter_comparison(rng, sigmas):
    """Rows whose residual is white noise of the given rms (2 s after settling), and a limit below them."""
    n = round(2.0 / TS)

    def tuned():
        loop = SimpleNamespace(response=lambda f: SimpleNamespace(S=0.5 * np.ones_like(f)))
        return SimpleNamespace(controller=SimpleNamespace(Ts=TS), analysis=SimpleNamespace(loop=loop))

    runs = []
    for i, s in enumerate(sigmas):
        z = s * rng.standard_normal(n)
        runs.append(SimpleNamespace(name=f"row {i}", z=z, residual_rms=float(np.sqrt(np.mean(z**2))), tuned=tuned()))
    z = 0.5 * min(sigmas) * rng.standard_normal(n)
    limit = SimpleNamespace(simulated_z=z, simulated_residual_rms=float(np.sqrt(np.mean(z**2))))
    return SimpleNamespace(
        runs=runs,
        limit=limit,
        targets=SimpleNamespace(peak_sensitivity_db=6.0),
        scenario=SimpleNamespace(d=None, w=()),
    )


def test_the_psd_draws_the_limit_and_the_three_best_rows_welch_averaged(tmp_path, drawn):
    from lqrdob_casadi.analysis.plots.jitter import plot_jitter

    rng = np.random.default_rng(35)
    sigmas = [3e-6, 1e-6, 5e-6, 2e-6, 8e-6, 1.5e-6, 6e-6, 4e-6]
    cmp = _jitter_comparison(rng, sigmas)
    least = min(cmp.runs, key=lambda r: r.residual_rms)
    # A row on the least one's curve (the same controller under two names): named with it, drawn once.
    cmp.runs.append(
        SimpleNamespace(name="its copy", z=least.z.copy(), residual_rms=least.residual_rms, tuned=least.tuned)
    )
    plot_jitter(cmp, tmp_path)
    _png(tmp_path / "jitter_psd.png")
    ax = drawn["jitter_psd.png"].axes[0]
    best = sorted(cmp.runs[:-1], key=lambda r: r.residual_rms)[:3]
    names = {r.name: r.name for r in best} | {least.name: f"{least.name}; its copy (curves coincide)"}
    want = {"limit (convex, any controller)"} | set(names.values())
    got = {label.split(":")[0] for label in _labels(ax)}
    assert got == want, got
    # The others are named as left out, so a reader knows they exist.
    left = {r.name for r in cmp.runs} - {r.name for r in best} - {"its copy"}
    assert left and all(name in ax.get_title() for name in left), ax.get_title()
    for r in best:
        P = _line(ax, f"{names[r.name]}: {r.residual_rms * 1e6:.2f} urad rms").get_ydata() * 1e-12
        # White noise: flat at 2 sigma^2 Ts (one-sided). A raw periodogram scatters by its own size
        # about it (std / mean = 1); an average of K segments by about 1 / sqrt(K).
        level = 2 * r.residual_rms**2 * TS
        assert np.mean(P) == pytest.approx(level, rel=0.15)
        assert np.std(P) / np.mean(P) < 0.4
    # The axis starts near the drawn PSDs' lowest values, not at a stray bin some decades below.
    floor = min(np.percentile(line.get_ydata(), 1) for line in ax.get_lines())
    assert 0.05 * floor <= ax.get_ylim()[0] <= floor
    # The cumulative rms keeps every row (and the limit), each ending at its residual rms.
    cum = drawn["jitter_cumulative.png"].axes[0]
    assert len(_labels(cum)) == len(cmp.runs)  # the copy shares its row's curve; the limit has its own
    for r in cmp.runs[:-1]:
        line = _line(cum, names.get(r.name, r.name))
        assert line.get_ydata()[-1] * 1e-6 == pytest.approx(r.residual_rms, rel=0.05)


# --- fig5: the disturbance estimate's error axis -------------------------------------------------


def _run(t, d, d_hat):
    z_r = 0.25 * (1 - np.exp(-2 * t))
    z = z_r + 1e-4 * np.sin(3 * t)
    x = np.column_stack([z, np.gradient(z, t)])
    xr = np.column_stack([z_r, np.gradient(z_r, t)])
    return SimpleNamespace(t=t, z=z, z_r=z_r, x=x, xr=xr, d=d, d_hat=d_hat, u_applied=np.sin(t))


def test_fig5_error_axis_stops_a_few_decades_below_the_error_not_at_round_off(tmp_path, drawn):
    from lqrdob_casadi.analysis.plots.time import plot_runs

    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 10.0, 10_001)
    d = np.where(t >= 5.0, 1.0, 0.0)  # a disturbance that starts mid-run
    # Before it starts the estimate is round-off (1e-16, one sample exactly 0); after, an error of 1e-3.
    err = np.where(t >= 5.0, 1e-3 * (1.5 + np.sin(7 * t)), 1e-16 * np.abs(rng.standard_normal(t.size)))
    err[1000] = 0.0
    runs = {"DOB-LQR": _run(t, d, d - err), "other": _run(t, d, d - 3 * err)}
    plot_runs(runs, tmp_path)
    _png(tmp_path / "fig5_disturbance.png")
    fig = drawn["fig5_disturbance.png"]
    late = t >= 0.1
    rms = np.sqrt(np.mean(err[late] ** 2))
    after = err[t >= 5.0]
    error_axes = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    assert error_axes
    for ax in error_axes:
        lo, hi = ax.get_ylim()
        assert lo >= 1e-5 * rms, (lo, rms)  # a few decades below the rms (of either panel's span), not at round-off
        assert lo <= np.percentile(after, 1) and hi >= 3 * after.max()  # the errors that matter are in view


# --- the default preset's simulate and analyze figures, against the command's own --json -----------


def _saved_run(argv: list[str]) -> tuple[dict, dict[str, Figure]]:
    """``(--json document, {file name: Figure})`` of one in-process run of ``lqrdob ARGV --json``."""
    import contextlib
    import io

    figures: dict[str, Figure] = {}
    save = Figure.savefig

    def keep(self, fname, *args, **kwargs):
        figures[Path(fname).name] = self
        return save(self, fname, *args, **kwargs)

    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out):
        mp.setattr(Figure, "savefig", keep)
        assert main([*argv, "--json"]) == 0
    return json.loads(out.getvalue()), figures


def _names(label: str) -> list[str]:
    """The rows a legend entry names: one, or several drawn once (``a; b (curves coincide)``)."""
    return label.removesuffix(" (curves coincide)").split("; ")


def _drawn_rows(ax) -> dict[str, object]:
    """``{row name: its line}`` of every named curve of ``ax``."""
    return {
        n: line for line in ax.get_lines() if not line.get_label().startswith("_") for n in _names(line.get_label())
    }


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    doc, figures = _saved_run(["simulate", "--plot", str(out)])
    return doc, figures, out


def test_simulate_figures_hold_every_rows_position_as_the_report_measures_it(simulated):
    doc, figures, out = simulated
    assert [Path(p).name for p in doc["figures"]] == [
        "fig3_position.png",
        "fig4_speed.png",
        "fig5_disturbance.png",
        "fig6_control.png",
    ]
    for name in figures:
        _png(out / name)
    rows = {r["name"]: r for r in doc["comparison"] if r["simulated"]}
    fig = figures["fig3_position.png"]
    top_transient, top_whole, err_transient, err_whole = fig.axes
    assert set(_drawn_rows(err_transient)) == set(rows)
    # Every simulated row is named once, and nothing else but the reference model.
    for ax in (top_transient, top_whole, err_whole):
        assert set(_drawn_rows(ax)) - {"reference model z_r"} == set(rows), _labels(ax)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert sorted(n for label in legend for n in _names(label)) == sorted([*rows, "reference model z_r"])
    # The transient column: the reference model's settling time three times over (the title's span).
    window = 3 * doc["reference_model"]["position"]["settling_time"]
    assert _line(top_transient, "reference model z_r").get_xdata()[-1] == pytest.approx(window, abs=2 * doc["Ts"] * 10)
    assert f"0 to {window:.3g} s" in top_transient.get_title()
    curves, errors = _drawn_rows(top_whole), _drawn_rows(err_whole)
    final = _line(top_whole, "reference model z_r").get_ydata()[-1]  # the step the runs are measured against
    for name, row in rows.items():
        t, z = curves[name].get_xdata(), curves[name].get_ydata()
        assert t[-1] == pytest.approx(doc["duration"])
        # The position the report measured: its overshoot over the step and its 2 % settling time.
        assert 100 * (z.max() / final - 1) == pytest.approx(row["position"]["overshoot"], abs=0.02), name
        outside = t[np.abs(z - final) > 0.02 * abs(final)]
        if row["position"]["settling_time"] is None:  # reported as not settled: outside the band at the end
            assert outside[-1] >= doc["duration"] - 1.0, name
        else:
            assert outside[-1] == pytest.approx(row["position"]["settling_time"], abs=0.01), name
        # The error panel is |z - z_r| of the same run: its worst and rms after tracking_t_start are the report's.
        te, e = errors[name].get_xdata(), errors[name].get_ydata()
        late = te >= doc["tracking_t_start"]
        assert e[late].max() == pytest.approx(row["tracking_max"], rel=0.03), name
        assert np.sqrt(np.mean(e[late] ** 2)) == pytest.approx(row["tracking_rms"], rel=0.05), name
    assert err_whole.get_yscale() == "log"


def test_simulate_speed_disturbance_and_control_figures_are_the_same_runs(simulated):
    doc, figures, _ = simulated
    rows = {r["name"]: r for r in doc["comparison"] if r["simulated"]}
    for col in (0, 1):
        speed = _drawn_rows(figures["fig4_speed.png"].axes[col])
        assert set(speed) - {"reference speed"} == set(rows)
    dist = figures["fig5_disturbance.png"]
    d_whole, e_whole = dist.axes[1], dist.axes[3]
    estimates, errors = _drawn_rows(d_whole), _drawn_rows(e_whole)
    d = _line(d_whole, "disturbance d").get_ydata()
    assert set(estimates) - {"disturbance d"} == set(rows)
    for name, row in rows.items():
        te, e = errors[name].get_xdata(), errors[name].get_ydata()
        d_hat = estimates[name].get_ydata()
        np.testing.assert_allclose(e, np.abs(d - d_hat), atol=1e-12)  # the error panel is |d - d_hat|
        if row["dob_error_rms"] is None:  # no observer: no estimate
            assert not np.any(d_hat)
        else:
            assert np.sqrt(np.mean(e[te >= 0.1] ** 2)) == pytest.approx(row["dob_error_rms"], rel=0.05), name
    control = figures["fig6_control.png"]
    u_lines = _drawn_rows(control.axes[1])
    assert set(u_lines) == set(rows)
    assert not any("u_max" in t.get_text() for t in control.legends[0].get_texts())  # the paper sets no limit
    for name, row in rows.items():
        u = u_lines[name].get_ydata()
        assert np.max(np.abs(u)) == pytest.approx(row["u_peak"], rel=1e-3), name
        assert np.sqrt(np.mean(u**2)) == pytest.approx(row["u_rms"], rel=1e-2), name


def _cumtrapz(y, t):
    return np.concatenate([[0.0], np.cumsum((y[1:] + y[:-1]) / 2 * np.diff(t))])


def test_fig4_speed_integrates_to_fig3_position_once_w_and_f_in_the_position_row_are_added(simulated):
    """The drawn speed is the speed state, not dz/dt: the paper's axis has w and D2 F E1 in its position row.

    ``dz/dt = speed + Dw[0] w + D2[0] F (E1 x)``, with the preset's Dw = D2 = E1 = 0.01 [1 1], w = exp(-5 t)
    and F = sin t; ``Dw[0]`` integrates to 0.01 / 5 = 2 mrad, the 0.8 % of the 0.25 rad step by which the
    drawn speed alone falls short of the drawn position. The sum, on the drawn (thinned) samples, closes it.
    """
    import tomllib

    import lqrdob_casadi

    doc, figures, _ = simulated
    preset = tomllib.loads((Path(lqrdob_casadi.__file__).parent / "model/presets/paper.toml").read_text())
    axis, scen = preset["axis"], preset["scenario"]
    assert scen["w"]["kind"] == "exp" and scen["F"]["kind"] == "sin"  # the signals integrated below
    rate, amp = scen["w"]["rate"], scen["w"]["amplitude"]
    positions = _drawn_rows(figures["fig3_position.png"].axes[1])
    speeds = _drawn_rows(figures["fig4_speed.png"].axes[1])
    for name in (r["name"] for r in doc["comparison"] if r["simulated"]):
        t, z = positions[name].get_xdata(), positions[name].get_ydata()
        tv, v = speeds[name].get_xdata(), speeds[name].get_ydata()
        np.testing.assert_array_equal(tv, t)  # the same samples, neither thinned apart nor shifted
        w_part = axis["Dw"][0] * amp * (1 - np.exp(-rate * t)) / rate
        f_part = _cumtrapz(axis["D2"][0] * np.sin(t) * (axis["E1"][0] * z + axis["E1"][1] * v), t)
        rise = z - z[0]
        assert rise[-1] - _cumtrapz(v, t)[-1] == pytest.approx(w_part[-1], rel=0.05), name  # the colleague's gap
        np.testing.assert_allclose(_cumtrapz(v, t) + w_part + f_part, rise, rtol=0, atol=2e-5 * abs(rise[-1]))


@pytest.fixture(scope="module")
def analyzed(tmp_path_factory):
    out = tmp_path_factory.mktemp("an")
    doc, figures = _saved_run(["analyze", "--compare", "--plot", str(out)])
    return doc, figures, out


def _loop_rows(doc) -> dict[str, dict]:
    """The drawn loops' numbers by their figure names: the design's (the document itself), the baselines'."""
    first = f"{doc['controller']} ({doc['name']})"
    rows = {first: doc}
    rows |= {b["name"]: b for b in doc["baselines"][1:] if b["stable"] and "crossover_hz" in b}
    return rows


def _at(line, f: float) -> float:
    x, y = line.get_xdata(), line.get_ydata()
    return float(np.interp(np.log(f), np.log(x), y))


def test_the_bode_plot_crosses_0_db_where_the_report_says_with_its_phase_margin(analyzed):
    doc, figures, out = analyzed
    assert [Path(p).name for p in doc["figures"]] == ["bode_L.png", "sensitivity.png", "nyquist_L.png"]
    for name in figures:
        _png(out / name)
    rows = _loop_rows(doc)
    mag, ph = figures["bode_L.png"].axes
    drawn = [ln for ln in mag.get_lines() if not ln.get_label().startswith("_")]
    phases = [ln for ln in ph.get_lines() if len(ln.get_xdata()) > 2]
    assert len(phases) == len(drawn)
    assert {n for ln in drawn for n in _names(ln.get_label().split(": PM")[0])} == set(rows)
    for line, phase in zip(drawn, phases, strict=True):
        who = _names(line.get_label().split(": PM")[0])
        for name in who:
            r = rows[name]
            assert f"PM {r['phase_margin_deg']:.1f}°" in line.get_label() or len(who) > 1
            assert _at(line, r["crossover_hz"]) == pytest.approx(0.0, abs=0.1), name
            assert (_at(phase, r["crossover_hz"]) + 180) % 360 == pytest.approx(r["phase_margin_deg"], abs=0.5), name
            if r["gain_margin_db"] is not None:
                assert _at(line, r["phase_crossover_hz"]) == pytest.approx(-r["gain_margin_db"], abs=0.1), name


def test_the_sensitivity_plot_peaks_at_the_reported_peaks_and_marks_the_lines(analyzed):
    doc, figures, _ = analyzed
    rows = _loop_rows(doc)
    sa, ta = figures["sensitivity.png"].axes
    drawn = [ln for ln in sa.get_lines() if not ln.get_label().startswith("_")]
    t_curves = [ln for ln in ta.get_lines() if len(ln.get_xdata()) > 2]
    assert len(t_curves) == len(drawn)
    assert {n for ln in drawn for n in _names(ln.get_label().split(": peak")[0])} == set(rows)
    for s_line, t_line in zip(drawn, t_curves, strict=True):
        r = rows[_names(s_line.get_label().split(": peak")[0])[0]]
        S, T = s_line.get_ydata(), t_line.get_ydata()
        assert S.max() == pytest.approx(r["peak_sensitivity_db"], abs=0.05)
        assert S.max() <= r["peak_sensitivity_db"] + 1e-6  # the report's peak is refined between grid points
        assert T.max() == pytest.approx(r["peak_complementary_db"], abs=0.05)
    design = next(ln for ln in drawn if doc["controller"] in ln.get_label())
    verticals = sorted(
        ln.get_xdata()[0] for ln in sa.get_lines() if np.ptp(ln.get_xdata()) == 0 and len(ln.get_xdata()) == 2
    )
    assert verticals == pytest.approx([row["frequency_hz"] for row in doc["lines"]])
    for row in doc["lines"]:
        assert _at(design, row["frequency_hz"]) == pytest.approx(row["sensitivity_db"], abs=0.5)


def test_the_nyquist_curve_keeps_its_distance_from_minus_one_and_out_of_the_disk(analyzed):
    doc, figures, _ = analyzed
    ax = figures["nyquist_L.png"].axes[0]
    L = _line(ax, f"L, 0 < f <= Nyquist ({doc['controller']} ({doc['name']}))")
    re, im = L.get_xdata(), L.get_ydata()
    # min |1 + L| = 1 / max |S|: the closest the curve comes to -1.
    closest = float(np.min(np.hypot(re + 1, im)))
    assert closest == pytest.approx(10 ** (-doc["peak_sensitivity_db"] / 20), rel=0.02)
    mirror = _line(ax, "L, negative frequencies")
    np.testing.assert_array_equal(mirror.get_ydata(), -im)
    # The crossover marker is on the unit circle at -180 deg + the phase margin.
    (pm,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("crossover")]
    Lc = complex(pm.get_xdata()[0], pm.get_ydata()[0])
    assert abs(Lc) == pytest.approx(1.0, abs=1e-6)
    assert (np.degrees(np.angle(Lc)) + 180) % 360 == pytest.approx(doc["phase_margin_deg"], abs=0.05)
    # The exclusion disk of the reported disk margin, which the curve stays out of.
    alpha = doc["disk_margin"]["alpha"]
    lo, hi = (2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)
    (disk,) = [p for p in ax.patches if p.get_label().startswith("disk-margin")]
    assert disk.center == pytest.approx((-(lo + hi) / 2, 0.0)) and disk.radius == pytest.approx((hi - lo) / 2)
    assert np.min(np.hypot(re - disk.center[0], im)) >= disk.radius * (1 - 1e-3)
