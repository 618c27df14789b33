"""The spectrum-aware DOB-LQR on both axes of a tip-tilt mirror, against second methods.

- on a decoupled mirror the two-axis controller at given weights is the one-axis spectrum controller
  block by block (its gain ``K``, the estimator gain ``M`` after permuting the states, ``Gamma^+ G``),
  and its predicted jitter and control per axis are the one-axis ``predict_jitter``'s; the limit's
  controller (the LQR's feedforward for the cancellation) is the one-axis limit's ``LimitLqg``;
- the two-axis CasADi step is a numpy transcription of the law written here, with and without the
  sample of delay and with each input saturated on its own;
- on the coupled preset the co-designed controller meets the coupled loop's targets (checked again
  here on the full grid), its certificate holds (and fails for a loop made unstable), and its
  predicted line-of-sight residual is below the paper's two-axis observer's;
- a run of the coupled loop under sinusoids at the spectrum's lines and the sensor noise leaves the
  residual the prediction says;
- ``lqrdob design`` and ``analyze`` of docs/examples/tip-tilt-spectrum.toml report and analyse it.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_figure_content import _check_tip_tilt_jitter, _png

from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.analysis.tiptilt import analyze_tip_tilt, predict_tip_tilt, step_cross_talk
from lqrdob_casadi.analysis.tiptilt_compare import pair_of
from lqrdob_casadi.cli import main
from lqrdob_casadi.controllers.pair import AxisPair
from lqrdob_casadi.model.augmented import augmented_model, regulator_gain
from lqrdob_casadi.model.scenario import PerInput, Signal, Zero
from lqrdob_casadi.model.tiptilt_config import load_any, parse_any, tip_tilt_preset_text
from lqrdob_casadi.modes import ObserverMethod
from lqrdob_casadi.selection.select import choose
from lqrdob_casadi.spectral import tiptilt as tiptilt_spectrum
from lqrdob_casadi.spectral.design import certify_spectrum_loop, spectrum_dob_lqr
from lqrdob_casadi.spectral.tiptilt import design_tip_tilt_spectrum
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt
from lqrdob_casadi.synthesis.tiptilt_targets import loop_of, misses, targets_of
from lqrdob_casadi.tuning.limit import limit_controller

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "tip-tilt-spectrum.toml"
PRESET = tip_tilt_preset_text("tip-tilt").replace('method = "bandwidth"', 'method = "spectrum"')
RHO, SCALE = 1e-15, 20.0  # weights of the block-by-block comparison (the co-design's are near 3e-17, 17)


def _decoupled_text() -> str:
    text = PRESET.replace("coupling = [[1.0, 0.05], [0.05, 1.0]]", "coupling = [[1.0, 0.0], [0.0, 1.0]]")
    return text.replace("coupling_uncertainty = 0.01", "coupling_uncertainty = 0.0")


@pytest.fixture(scope="module")
def decoupled():
    cfg = parse_any(tomllib.loads(_decoupled_text()))
    Ts = cfg.loop.Ts
    two = spectrum_dob_lqr(cfg, augmented_model(cfg.plant, cfg.scenario, Ts), RHO, SCALE)
    one = spectrum_dob_lqr(cfg.tip, augmented_model(cfg.tip.axis, cfg.tip.scenario, Ts), RHO, SCALE)
    return cfg, two, one


@pytest.fixture(scope="module")
def coupled():
    cfg = parse_any(tomllib.loads(PRESET))
    return cfg, design_tip_tilt_spectrum(cfg), design_tip_tilt(cfg)


def _axis_states(nx1: int, nf: int, axis: int) -> np.ndarray:
    """Where axis ``axis``'s one-axis state ``(x, eta)`` sits in the two-axis ``(x_tip, x_tilt, eta_tip, eta_tilt)``."""
    return np.r_[axis * nx1 : (axis + 1) * nx1, 2 * nx1 + axis * nf : 2 * nx1 + (axis + 1) * nf]


def test_a_decoupled_mirror_gets_the_one_axis_controller_on_each_axis(decoupled):
    _, two, one = decoupled
    nx1, nf = one.nx, one.na - one.nx
    assert (two.nu, two.nx, two.na) == (2, 2 * nx1, 2 * one.na)
    scale = {k: np.abs(getattr(one, k)).max() for k in ("K", "M", "Dplus", "K1")}
    tol = 1e-6  # the 4-state Riccati equation rounds differently from the 2-state one (cheap control: K ~ 2e5)
    for i in range(2):
        xs = slice(i * nx1, (i + 1) * nx1)
        other = slice((1 - i) * nx1, (2 - i) * nx1)
        np.testing.assert_allclose(two.K[i, xs], one.K[0], rtol=0, atol=tol * scale["K"])
        np.testing.assert_allclose(two.K[i, other], 0, atol=tol * scale["K"])
        np.testing.assert_allclose(two.K1[i, xs], one.K1[0], rtol=0, atol=1e-12 * scale["K1"])
        np.testing.assert_allclose(two.K2[i, i], one.K2[0, 0], rtol=1e-12)
        idx = _axis_states(nx1, nf, i)
        np.testing.assert_allclose(two.Phi[np.ix_(idx, idx)], one.Phi, rtol=0, atol=1e-12)
        np.testing.assert_allclose(two.Gamma[idx, i], one.Gamma[:, 0], rtol=0, atol=1e-15)
        # The estimator gain: axis i's states from axis i's measurement, nothing from the other axis's.
        M = two.M[idx]
        np.testing.assert_allclose(M[:, [i]], one.M, rtol=0, atol=tol * scale["M"])
        np.testing.assert_allclose(M[:, [1 - i]], 0, atol=tol * scale["M"])
        eta, eta_other = slice(i * nf, (i + 1) * nf), slice((1 - i) * nf, (2 - i) * nf)
        np.testing.assert_allclose(two.Dplus[i, eta], one.Dplus[0], rtol=0, atol=1e-12 * scale["Dplus"])
        np.testing.assert_allclose(two.Dplus[i, eta_other], 0, atol=1e-12 * scale["Dplus"])


def test_a_decoupled_mirrors_prediction_is_the_one_axis_prediction_per_axis(decoupled):
    cfg, two, one = decoupled
    ref = predict_jitter(shared_input_loop(cfg.tip.axis, one), cfg.tip.scenario)
    p = predict_tip_tilt(loop_of(cfg.plant, two), cfg.plant, cfg.scenario)
    assert p.jitter.per_axis_rad == pytest.approx((ref.residual_rms, ref.residual_rms), rel=1e-6)
    assert p.u_rms == pytest.approx((ref.u_rms, ref.u_rms), rel=1e-6)
    assert p.jitter.vector_sum_rad == pytest.approx(np.sqrt(2) * ref.residual_rms, rel=1e-6)
    a = analyze_tip_tilt(cfg.plant, two, scenario=cfg.scenario)  # the analysis reports the same prediction
    assert a.jitter == p.jitter


def test_the_limits_controller_is_the_augmented_lqg(decoupled):
    # The two-axis limit (design_tip_tilt_spectrum(limit=True)) is the spectrum controller with the LQR's
    # feedforward Kd for Gamma^+ G. On one axis that is the limit's LimitLqg (a second implementation
    # of the law, u = K xf); on a decoupled mirror, that on each axis.
    cfg, two, one = decoupled
    Ts = cfg.loop.Ts
    m1, m2 = augmented_model(cfg.tip.axis, cfg.tip.scenario, Ts), augmented_model(cfg.plant, cfg.scenario, Ts)
    lqg = limit_controller(cfg.tip, m1, RHO, SCALE)
    ref = predict_jitter(shared_input_loop(cfg.tip.axis, lqg), cfg.tip.scenario)
    one_ff = dataclasses.replace(one, Dplus=-regulator_gain(m1, RHO)[:, one.nx :])
    assert predict_jitter(shared_input_loop(cfg.tip.axis, one_ff), cfg.tip.scenario).residual_rms == pytest.approx(
        ref.residual_rms, rel=1e-9
    )
    two_ff = dataclasses.replace(two, Dplus=-regulator_gain(m2, RHO)[:, two.nx :])
    p = predict_tip_tilt(loop_of(cfg.plant, two_ff), cfg.plant, cfg.scenario)
    assert p.jitter.per_axis_rad == pytest.approx((ref.residual_rms, ref.residual_rms), rel=1e-6)
    assert p.u_rms == pytest.approx((ref.u_rms, ref.u_rms), rel=1e-6)


def _law(c, x, r, s):
    """The module's equations (controllers/spectrum.py) in numpy, two inputs, each saturated on its own."""
    nx, na = c.nx, c.na
    xp, xr = s[:na], s[na : na + nx]
    xf = xp + c.M @ (c.select @ x - c.Cm @ xp)
    if c.delay:
        xa = c.Phi @ xf + c.Gamma @ s[na + nx :]
        xr_a = c.Phi_r @ xr + c.Gamma_r @ r
    else:
        xa, xr_a = xf, xr
    d_hat = c.Dplus @ xa[nx:]
    u_raw = c.K1 @ xr_a + c.K2 @ r + c.K @ (xa[:nx] - xr_a) - d_hat
    u = np.clip(u_raw, -c.u_max, c.u_max)
    if c.delay:
        s_next = np.concatenate([xa, xr_a, u])
    else:
        s_next = np.concatenate([c.Phi @ xf + c.Gamma @ u, c.Phi_r @ xr + c.Gamma_r @ r])
    return u, s_next, d_hat, u_raw


@pytest.mark.parametrize("delay", [0, 1])
def test_the_two_axis_step_is_the_law_in_numpy(coupled, delay):
    _, d, _ = coupled
    c = dataclasses.replace(d.controller, delay=delay)
    step = c.step_function()
    rng = np.random.default_rng(24)
    saturated = 0
    for _ in range(20):
        x = rng.normal(size=c.nx) * np.tile([1e-4, 1e-2], 2)
        r = rng.normal(size=2) * 1e-4
        s = rng.normal(size=c.ns) * 1e-5
        got = [np.ravel(np.asarray(v, float)) for v in step(x, r, s)]
        want = _law(c, x, r, s)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-10 * np.abs(w).max())
        saturated += int(np.sum(np.abs(want[3]) > c.u_max))
    assert 0 < saturated < 40  # some inputs saturate, one at a time too


def test_the_codesigned_controller_meets_the_coupled_targets_with_a_certificate(coupled):
    cfg, d, _ = coupled
    c = d.controller
    assert c.nu == 2 and d.tuned.feasible, d.tuned.violations
    loop = loop_of(cfg.plant, c)
    assert misses(loop, targets_of(cfg)) == []  # again here, on the full grid
    p = predict_tip_tilt(loop, cfg.plant, cfg.scenario)
    assert max(p.u_rms) * 4 <= cfg.loop.u_max
    assert d.certificate.holds
    assert len(d.certificate.spectral_radius) == len(cfg.plant.vertices(nominal=True)) == 17
    unstable = dataclasses.replace(c, K=-c.K)  # positive position feedback
    bad = certify_spectrum_loop(cfg.plant, unstable)
    assert not bad.holds and max(bad.spectral_radius.values()) > 1


def test_the_spectrum_observer_leaves_less_line_of_sight_residual_than_the_papers(coupled):
    cfg, d, paper = coupled
    spectrum = analyze_tip_tilt(cfg.plant, d.controller, scenario=cfg.scenario).jitter.vector_sum_rad
    papers = analyze_tip_tilt(cfg.plant, paper.controller, scenario=cfg.scenario).jitter.vector_sum_rad
    assert spectrum == pytest.approx(d.tuned.residual_rms, rel=1e-9)
    assert spectrum < papers


def test_a_run_of_the_coupled_loop_leaves_the_predicted_residual(coupled):
    # Second method: the time domain. Each axis's d is the spectrum's lines (the part the observer
    # models as resonators) with phases of its own, continuous between samples as the prediction's;
    # each axis's sensor noise is the model the config states (a differenced speed), as predicted.
    cfg, d, _ = coupled
    c, spec = d.controller, cfg.scenario.d
    lines = [(f, rms) for f, rms in spec.lines if rms > 0]
    Ts, n = cfg.loop.Ts, 60000
    rng = np.random.default_rng(7)
    dist = PerInput(
        tuple(_Lines(tuple((f, rms * np.sqrt(2), rng.uniform(0, 2 * np.pi)) for f, rms in lines)) for _ in range(2))
    )
    sc = dataclasses.replace(cfg.scenario, duration=(n - 1) * Ts, r=Zero(), d=dist)
    run = simulate(cfg.plant, c, sc, compiled=False)
    settled = run.z[n // 6 :]  # 2 s: the line estimates settle in a few line_settling = 0.5 s
    rms = np.sqrt(np.mean(settled**2, axis=0))
    lines_only = dataclasses.replace(cfg.scenario, d=dataclasses.replace(spec, floor=0.0))
    pred = predict_tip_tilt(loop_of(cfg.plant, c), cfg.plant, lines_only).jitter.per_axis_rad
    np.testing.assert_allclose(rms, pred, rtol=0.05)


@dataclasses.dataclass(frozen=True)
class _Lines(Signal):
    """``sum a sin(2 pi f t + phase)`` over ``(f, a, phase)``: the spectrum's lines at phases of their own."""

    lines: tuple

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return sum(a * np.sin(2 * np.pi * f * t + ph) for f, a, ph in self.lines) + np.zeros_like(t)


def test_the_example_is_the_preset_with_the_spectrum_observer():
    cfg, preset = load_any(EXAMPLE), parse_any(tomllib.loads(PRESET))
    assert [a.observer.method for a in cfg.axes] == [ObserverMethod.SPECTRUM] * 2
    np.testing.assert_array_equal(cfg.plant.coupling, preset.plant.coupling)
    assert cfg.plant.coupling_uncertainty == preset.plant.coupling_uncertainty
    assert cfg.scenario == preset.scenario


def test_design_and_analyze_of_the_example(coupled, capsys, monkeypatch, tmp_path, drawn):
    import lqrdob_casadi.cli.tiptilt as cli_tiptilt

    d = coupled[1]
    monkeypatch.setattr(tiptilt_spectrum, "design_tip_tilt_spectrum", lambda config: d)  # the fixture's co-design
    monkeypatch.setattr(cli_tiptilt, "SWEEP", (0.0,))  # the coupling figure's sweep: one design, not 11
    assert main(["design", str(EXAMPLE), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["certified"] is True  # the paper's two-axis design, reported beside
    s = out["spectrum"]
    assert s["meets_targets"] and s["certificate_holds"] and s["rho"] == d.controller.rho
    assert s["predicted_line_of_sight_rms"] == pytest.approx(np.hypot(*s["predicted_residual_rms"]))
    assert main(["design", str(EXAMPLE)]) == 0
    assert "spectrum DOB-LQR, two-axis" in capsys.readouterr().out
    assert main(["analyze", str(EXAMPLE), "--plot", str(tmp_path), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert a["controller"] == "DOB-LQR (spectrum, two-axis)"  # the controller that runs
    assert a["jitter"]["vector_sum_rad"] == pytest.approx(d.tuned.residual_rms, rel=1e-9)
    # Its jitter figure holds each axis's reported jitter, for it and for the spectrum pair beside it.
    assert "tiptilt_jitter.png" in {Path(f).name for f in a["figures"]}
    _png(tmp_path / "tiptilt_jitter.png")
    _check_tip_tilt_jitter(a, drawn["tiptilt_jitter.png"], tomllib.loads(EXAMPLE.read_text()))


def test_every_command_runs_the_spectrum_controller_and_its_c_replays_its_vectors(
    coupled, capsys, monkeypatch, tmp_path
):
    # [observer] method = "spectrum" reaches simulate, robust and codegen, not only design and analyze;
    # the generated two-axis spectrum step (double) replays the vectors of its own Function to 1e-12.
    import shutil

    from lqrdob_casadi.ccode.sil import CController, build
    from lqrdob_casadi.ccode.target import target_of_tip_tilt
    from lqrdob_casadi.ccode.vectors import read_vectors

    cfg, d = coupled[0], coupled[1]
    monkeypatch.setattr(tiptilt_spectrum, "design_tip_tilt_spectrum", lambda config: d)
    assert main(["simulate", str(EXAMPLE), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["step_cross_talk"]
    # beside the one-axis spectrum pair (like against like, as --compare), not the paper-observer pair
    assert list(rows) == ["DOB-LQR (spectrum, two-axis)", "two one-axis DOB-LQRs (spectrum)"]
    spectrum_pair = AxisPair.of(*(choose(c).controller for c in cfg.axes))
    assert [x["cross_talk"] for x in rows["two one-axis DOB-LQRs (spectrum)"]] == pytest.approx(
        [x["cross_talk"] for x in step_cross_talk(cfg.plant, spectrum_pair)], rel=1e-9
    )
    paper_pair = step_cross_talk(cfg.plant, pair_of(cfg))[0]["cross_talk"]
    assert abs(rows["two one-axis DOB-LQRs (spectrum)"][0]["cross_talk"] / paper_pair - 1) > 0.5
    assert main(["robust", str(EXAMPLE), "--samples", "4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"][0]["name"] == "DOB-LQR (spectrum, two-axis)"
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    assert main(["codegen", str(EXAMPLE), "-o", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["nu"] == 2 and out["certified"] is True
    assert f"#define LQRDOB_NS {d.controller.ns} " in (tmp_path / "lqrdob.h").read_text()
    r, x, u = read_vectors(tmp_path / "vectors.csv")
    c = CController(build(target_of_tip_tilt(cfg, d.controller)))
    got = np.array([c.step(x[k], r[k])[0] for k in range(2000)])
    assert np.max(np.abs(got - u[:2000])) <= 1e-12 * np.max(np.abs(u))
