"""One config, one controller: every path runs what its ``[observer] method`` names (issue 30).

For the spectrum config (``docs/examples/jitter-spectrum.toml``) and the tip-tilt spectrum config
(``docs/examples/tip-tilt-spectrum.toml``), ``lq.design``, ``lq.generate``, ``lq.simulate``,
``lq.analyze`` and ``lqrdob design/codegen/simulate/analyze`` (in this process) must all run the
spectrum DOB-LQR co-designed on the scenario, not the paper's design. Each test checks one path
against another: the design hash written into the generated header (``<PREFIX>_DESIGN_SHA256``), the
family in the JSON, and the loop's figures computed a second way from the API's controller. Every
expected value comes from the other path or the other method, none is a literal; and each test also
checks that the paper's design would have given something else, so it can fail.

The co-design takes ~25 s for the mirror; it runs once per config here (``co_design_once``): the
first path's spectrum DOB-LQR is what later calls get. That does not hide a path that runs the
paper's design or builds its controller some other way: what is under test is which controller
each path takes, not whether the co-design is repeatable (``tests/test_spectrum_paths.py``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import lqrdob_casadi as lq
from lqrdob_casadi.cli import main
from lqrdob_casadi.controllers.spectrum import SpectrumDobLqr

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
ONE_AXIS, TIP_TILT = EXAMPLES / "jitter-spectrum.toml", EXAMPLES / "tip-tilt-spectrum.toml"
CONFIGS = [pytest.param(ONE_AXIS, id="spectrum"), pytest.param(TIP_TILT, id="tip-tilt-spectrum")]


@pytest.fixture(scope="module", autouse=True)
def co_design_once():
    """Each config's spectrum DOB-LQR co-designed once for the module (see the module's docstring)."""
    from lqrdob_casadi.spectral import search as spectrum
    from lqrdob_casadi.spectral import tiptilt as tiptilt_spectrum

    made: dict = {}

    def once(module, name):
        real = getattr(module, name)

        def co_design(config, *args, **kwargs):
            key = (name, config.name)
            if key not in made:
                made[key] = real(config, *args, **kwargs)
            return made[key]

        return co_design

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(spectrum, "design_spectrum_dob", once(spectrum, "design_spectrum_dob"))
        mp.setattr(tiptilt_spectrum, "design_tip_tilt_spectrum", once(tiptilt_spectrum, "design_tip_tilt_spectrum"))
        yield


@pytest.fixture(scope="module")
def designs():
    """``lq.design`` of each config, made once."""
    return {path: lq.design(lq.load(path)) for path in (ONE_AXIS, TIP_TILT)}


def command_json(capsys, *argv) -> dict:
    capsys.readouterr()
    code = main([*map(str, argv), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def header_hash(directory: Path, prefix: str = "lqrdob") -> str:
    """The design hash the generated header defines, read from the file."""
    text = (Path(directory) / f"{prefix}.h").read_text(encoding="utf-8")
    found = re.findall(r'#define \w+_DESIGN_SHA256 "([0-9a-f]{64})"', text)
    assert len(found) == 1, found
    return found[0]


def paper_hash(d, directory: Path) -> str:
    """The hash of the paper's design of the same config, the controller that must not run."""
    from lqrdob_casadi.ccode.generate import generate
    from lqrdob_casadi.ccode.target import as_target

    generate(as_target(d.design), directory, vectors=False)  # one axis or a mirror: as_target knows which
    return header_hash(directory)


@pytest.mark.parametrize("path", CONFIGS)
def test_the_api_design_carries_the_spectrum_dob_lqr_the_command_reports(path, designs, capsys):
    d = designs[path]
    assert isinstance(d.spectrum.controller, SpectrumDobLqr)
    cli = command_json(capsys, "design", path, "--no-cross-check")
    api = json.loads(d.to_json())
    assert "spectrum" in cli and api["spectrum"] == cli["spectrum"]
    # The report's weights are those of the controller the API holds (a second reading of the same numbers).
    assert cli["spectrum"]["rho"] == pytest.approx(d.spectrum.controller.rho, rel=1e-12)


@pytest.mark.parametrize("path", CONFIGS)
def test_lq_generate_of_lq_design_and_lqrdob_codegen_write_one_controller(path, designs, capsys, tmp_path):
    d = designs[path]
    code = lq.generate(d, tmp_path / "api", vectors=False)
    cli = command_json(capsys, "codegen", path, "--no-vectors", "-o", tmp_path / "cli")
    assert header_hash(tmp_path / "cli") == header_hash(tmp_path / "api") == code.design_sha256
    assert cli["design_sha256"] == header_hash(tmp_path / "cli")
    assert cli["controller"] == json.loads(code.to_json())["controller"] == d.spectrum.controller.family.label
    assert header_hash(tmp_path / "api") != paper_hash(d, tmp_path / "paper")
    # The certificate of the spectrum controller that runs, on one axis as on a mirror (its own
    # Lyapunov certificate's worst corner), from either path.
    cert = d.spectrum.certificate
    assert cli["certified"] is True and cert.holds
    assert cli["spectral_radius"] == json.loads(code.to_json())["spectral_radius"] == max(cert.spectral_radius.values())


@pytest.mark.parametrize("path", CONFIGS)
def test_lq_analyze_and_lqrdob_analyze_analyse_one_controller(path, designs, capsys):
    d = designs[path]
    a = lq.analyze(d)
    cli = command_json(capsys, "analyze", path)
    api = json.loads(a.to_json())
    assert api["controller"] == cli["controller"]
    if path == ONE_AXIS:
        from lqrdob_casadi.loop.margins import loop_margins

        assert cli["knob"] == api["knob"]
        # The second method: the loop of the API's spectrum controller, analysed here.
        own = loop_margins(d.config.axis, d.spectrum.controller)
        paper = loop_margins(d.config.axis, d.design.controller)
        key = "peak_sensitivity_db"
    else:
        from lqrdob_casadi.analysis.tiptilt import analyze_tip_tilt

        assert cli["controller"] == d.spectrum.controller.name
        own = analyze_tip_tilt(d.config.plant, d.spectrum.controller)
        paper = analyze_tip_tilt(d.config.plant, d.design.controller)
        key = "peak_sigma_sensitivity_db"
    assert cli[key] == pytest.approx(getattr(own, key), rel=1e-9) and api[key] == cli[key]
    assert not np.isclose(getattr(paper, key), getattr(own, key), rtol=1e-6)


def test_lq_simulate_and_lqrdob_simulate_run_one_controller(designs, capsys):
    d = designs[ONE_AXIS]
    run = lq.simulate(d, compiled=False)
    cli = command_json(capsys, "simulate", ONE_AXIS, "--no-compare")
    api = json.loads(run.to_json())
    assert api["controller"] == cli["controller"] and api["knob"] == cli["knob"]
    assert cli["tracking_rms"] == pytest.approx(api["tracking_rms"], rel=1e-6)
    # The second method: the scenario run here with the API's spectrum controller, and the paper's.
    from lqrdob_casadi.analysis.simulate import simulate

    cfg = d.config
    own = simulate(cfg.axis, d.spectrum.controller, cfg.scenario, compiled=False)
    paper = simulate(cfg.axis, d.design.controller, cfg.scenario, compiled=False)
    assert np.allclose(run.result.u, own.u, rtol=1e-9, atol=1e-12)
    assert not np.allclose(paper.u, own.u, rtol=1e-6, atol=1e-9)


def test_lqrdob_simulate_of_a_tip_tilt_spectrum_config_steps_the_api_designs_controller(designs, capsys):
    # The command's step cross-talk row of the two-axis controller must be that of the API design's
    # spectrum controller (lq.simulate of the mirror: tests/test_simulate_nu.py).
    from lqrdob_casadi.analysis.tiptilt import cross_talk_of, step_runs

    d = designs[TIP_TILT]
    cli = command_json(capsys, "simulate", TIP_TILT)
    name = d.spectrum.controller.name
    assert name in cli["step_cross_talk"]
    own = cross_talk_of(step_runs(d.config.plant, d.spectrum.controller))
    got = cli["step_cross_talk"][name]
    assert [r["cross_talk"] for r in got] == pytest.approx([r["cross_talk"] for r in own], rel=1e-9)
    paper = cross_talk_of(step_runs(d.config.plant, d.design.controller))
    assert [r["cross_talk"] for r in paper] != pytest.approx([r["cross_talk"] for r in own], rel=1e-6)
