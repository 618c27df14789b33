"""``[observer] method = "spectrum"`` reaches every path: design, analyze, simulate, robust, codegen.

One config (``docs/examples/jitter-spectrum.toml``, the paper-jitter preset with the spectrum
observer) through each command. Expected values come from a second computation of the same
quantity: the margins of ``analyze`` against the co-design's own (another frequency grid), the
design's residual against the augmented-LQG limit (another controller structure), the simulated
residual against the spectral prediction, the generated C against the CasADi step.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from codegen_support import fresh_sil_cache  # noqa: F401  (an autouse fixture, by import)

from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.spectrum import SpectrumDobLqr
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import load, parse, preset_text
from lqrdob_casadi.modes import ObserverMethod
from lqrdob_casadi.selection.jitter import jitter_scenario
from lqrdob_casadi.selection.select import choose
from lqrdob_casadi.spectral.search import design_spectrum_dob
from lqrdob_casadi.tuning.limit import jitter_limit

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "jitter-spectrum.toml"


@pytest.fixture(scope="module")
def spectrum():
    cfg = load(EXAMPLE)
    return cfg, design_spectrum_dob(cfg, jitter_scenario(cfg), line_settling=cfg.observer.line_settling)


def _json(cli, *argv):
    code, out, err = cli(*argv, "--json")
    assert code == 0, err
    return json.loads(out)


def test_the_config_parses_the_method_and_refuses_line_settling_without_it():
    cfg = load(EXAMPLE)
    assert cfg.observer.method is ObserverMethod.SPECTRUM and cfg.observer.line_settling == 0.5
    text = preset_text("paper-jitter").replace("[observer]\n", "[observer]\nline_settling = 0.3\n")
    import tomllib

    with pytest.raises(ConfigError, match=r"\[observer\] line_settling is for method = 'spectrum'; got method = 'band"):
        parse(tomllib.loads(text))


def test_design_reports_the_spectrum_dob_lqr_within_the_limit(cli, spectrum):
    cfg, spec = spectrum
    out = _json(cli, "design", str(EXAMPLE), "--no-cross-check")
    s = out["spectrum"]
    assert s["certificate_holds"] and s["meets_targets"] and out["observer_method"] == "spectrum"
    assert s["predicted_residual_rms"] == pytest.approx(spec.tuned.prediction.residual_rms, rel=1e-9)
    limit = jitter_limit(cfg, jitter_scenario(cfg))  # the augmented LQG: no structural constraint
    assert limit.residual_rms * (1 - 1e-6) <= s["predicted_residual_rms"] <= 1.25 * limit.residual_rms


def test_analyze_margins_are_the_co_designs(cli, spectrum):
    _, spec = spectrum
    out = _json(cli, "analyze", str(EXAMPLE))
    assert out["knob"] == pytest.approx(spec.controller.rho, rel=1e-12)
    # The co-design's margins on its search grid (250 points), the report's on the full one.
    assert out["peak_sensitivity_db"] == pytest.approx(spec.tuned.analysis.peak_sensitivity_db, abs=0.05)
    assert out["delay_margin_samples"] == pytest.approx(spec.tuned.analysis.delay_margin_samples, abs=0.05)


def test_simulate_runs_the_spectrum_dob_lqr_and_leaves_the_predicted_residual(cli, spectrum):
    cfg, spec = spectrum
    c = choose(cfg).controller
    assert isinstance(c, SpectrumDobLqr)
    res = simulate(cfg.axis, c, jitter_scenario(cfg))
    keep = res.t >= 2.0
    rms = float(np.sqrt(np.mean(res.z[keep] ** 2)))
    # 10 s of a 3 Hz line and a 1/f^2 floor: the record's own scatter is a few per cent.
    assert rms == pytest.approx(spec.tuned.prediction.residual_rms, rel=0.1)
    out = _json(cli, "simulate", str(EXAMPLE), "--no-compare")
    assert out["knob"] == pytest.approx(spec.controller.rho, rel=1e-12)


def test_robust_sweeps_the_spectrum_dob_lqr(cli, tmp_path):
    out = _json(cli, "robust", str(EXAMPLE), "--samples", "4", "--workers", "1", "--no-simulate")
    assert out["controller"] == "DOB-LQR" and math.isfinite(out["knob"])
    assert out["samples"] == 4


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the generated C")
def test_codegen_writes_the_spectrum_dob_lqr_and_its_c_replays_the_step(cli, tmp_path):
    from lqrdob_casadi.ccode import sil
    from lqrdob_casadi.ccode.target import as_target

    out = _json(cli, "codegen", str(EXAMPLE), "-o", str(tmp_path / "gen"))
    assert (tmp_path / "gen" / "lqrdob.c").is_file() and "rho" in out["knob_name"]
    cfg = load(EXAMPLE)
    choice = choose(cfg)
    f, f_c = choice.controller.step_function(), sil.compiled_step(as_target(choice))
    rng = np.random.default_rng(3)
    s = np.zeros(choice.controller.ns)
    for _ in range(200):
        x = rng.normal(size=2) * [1e-5, 1e-2]
        u, s_next, _, _ = f(x, 0.0, s)
        u_c, s_next_c, _, _ = f_c(x, 0.0, s)
        assert float(u_c) == pytest.approx(float(u), rel=1e-12, abs=1e-15)
        want = np.array(s_next, dtype=float).ravel()
        np.testing.assert_allclose(np.array(s_next_c, dtype=float).ravel(), want, rtol=1e-12, atol=1e-15)
        s = want


def test_line_settling_reaches_every_path_through_the_one_constructor(cli, tmp_path):
    # [observer] line_settling = 0.2: the co-design, the controller every command runs (choose) and the
    # report all carry it; a narrower or wider model is another controller.
    text = EXAMPLE.read_text().replace("line_settling = 0.5", "line_settling = 0.2")
    path = tmp_path / "settling.toml"
    path.write_text(text)
    cfg = load(path)
    assert cfg.observer.line_settling == 0.2
    chosen = choose(cfg).controller
    spec = design_spectrum_dob(cfg, jitter_scenario(cfg), line_settling=0.2)
    np.testing.assert_array_equal(chosen.Phi, spec.controller.Phi)
    nominal = choose(load(EXAMPLE)).controller
    assert not np.array_equal(chosen.Phi, nominal.Phi)  # the resonators' damping is 1 / (w tau)
    assert spec.summary().line_settling == 0.2
    out = _json(cli, "design", str(path), "--no-cross-check")
    assert out["spectrum"]["line_settling"] == 0.2


@pytest.mark.slow  # the line-width search with its drift check: several 9-resonator co-designs
def test_the_searched_line_width_beats_the_default_and_the_narrowest_over_a_drift():
    # With the lines drifting +-5 % the search must give up the narrow models that win at the
    # nominal lines: judged by the prediction over 61 drifts (not the search's own grid of 41, nor
    # its simulated cost), its design leaves less at the worst drift than the one-resonator
    # models of the default 0.5 s and of 1e5 s.
    from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
    from lqrdob_casadi.spectral.drift import drifted
    from lqrdob_casadi.spectral.search import search_line_settling

    cfg = load(EXAMPLE)
    sc = jitter_scenario(cfg, duration=4.0)
    found, costs = search_line_settling(cfg, sc, settle=2.0, drift=0.05)

    def worst(c):
        loop = shared_input_loop(cfg.axis, c)
        return max(predict_jitter(loop, drifted(sc, f)).residual_rms for f in np.linspace(-0.05, 0.05, 61))

    mine = worst(found.controller)
    for tau in (0.5, 1e5):
        assert mine < worst(design_spectrum_dob(cfg, sc, line_settling=tau).controller), tau
    # With a drift the knob is kappa, each resonator's width in units of its line's drift.
    kappa = min(costs, key=costs.__getitem__)
    assert found.model.damping == pytest.approx(kappa * 0.05 / 2)


class _Seen(Exception):
    pass


def test_the_line_width_search_judges_the_record_of_the_scenario_it_is_given(monkeypatch):
    # --duration (and any scenario the caller passes) reaches the search's protocol: without a drift
    # each candidate is judged by the exact record of the given scenario (its duration, its settle),
    # not the config's 12 s.
    import lqrdob_casadi.spectral.search as spectrum
    import lqrdob_casadi.tuning.rule as rule

    seen = []

    def spy(loop, scenario, settle):
        seen.append((scenario, settle))
        raise _Seen

    monkeypatch.setattr(rule, "record_residual", spy)
    cfg = load(EXAMPLE)
    sc = jitter_scenario(cfg, duration=3.5)
    with pytest.raises(_Seen):
        spectrum.search_line_settling(cfg, sc, settle=1.0)
    assert seen[0][0] is sc and seen[0][1] == 1.0 and cfg.scenario.duration != 3.5


@pytest.mark.slow  # a drift search with its simulations
def test_the_drift_search_simulates_the_scenario_it_is_given(monkeypatch):
    # With a drift the record is simulated: the given scenario's duration on a realization of its own.
    import lqrdob_casadi.spectral.search as spectrum

    seen = []

    def spy(config, controller, scenario, settle):
        seen.append(scenario)
        raise _Seen

    monkeypatch.setattr(spectrum, "simulate_record", spy)
    cfg = load(EXAMPLE)
    sc = jitter_scenario(cfg, duration=3.5)
    with pytest.raises(_Seen):
        spectrum.search_line_settling(cfg, sc, settle=1.0, drift=0.05)
    assert seen[0].duration == 3.5 and cfg.scenario.duration != 3.5
    assert seen[0].noise_seed != sc.noise_seed  # its own realization
