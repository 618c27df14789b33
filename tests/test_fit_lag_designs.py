"""A config that ``lqrdob fit -o`` writes for a measured lag mirror designs and certifies.

The measurement is made here from a known fast steering mirror (80 Hz, 10 % damping, 5 mrad/V,
a 0.3 ms driver lag) with 2 % complex noise, as an analyser would record it; the fit must find the
lag, and its config (uncertainty from the intervals, the preset's weights and targets) must design.
Before the observer LMIs were solved in balanced coordinates this config was refused.
"""

from __future__ import annotations

import json

import numpy as np

F0, ZETA, GAIN, LAG = 80.0, 0.1, 5e-3, 3e-4


def _measurement(path):
    rng = np.random.default_rng(1)
    w0 = 2 * np.pi * F0
    f = np.logspace(0, np.log10(2000), 200)
    s = 2j * np.pi * f
    G = GAIN * w0**2 / ((s**2 + 2 * ZETA * w0 * s + w0**2) * (LAG * s + 1))
    G = G * (1 + 0.02 * rng.standard_normal(f.size) + 0.02j * rng.standard_normal(f.size))
    lines = ["frequency_hz,magnitude,phase_deg"]
    lines += [f"{fi:.6g},{abs(gi):.6g},{np.degrees(np.angle(gi)):.6g}" for fi, gi in zip(f, G, strict=True)]
    path.write_text("\n".join(lines) + "\n")


def test_the_fitted_config_of_a_lag_mirror_designs_and_certifies(cli, tmp_path):
    data, cfg = tmp_path / "fsm.csv", tmp_path / "fsm.toml"
    _measurement(data)
    code, out, err = cli("fit", data, "-o", cfg, "--json")
    assert code == 0, err
    model = json.loads(out)
    assert model["model"] == "tf3"  # the lag is found
    assert abs(model["T"] - LAG) < 0.05 * LAG
    code, out, err = cli("design", cfg, "--json")
    assert code == 0, err
    out = json.loads(out)
    assert out["certified"] is True
    assert out["lqr_source"] in ("nominal-certified", "lmi")  # the fitted axis carries its uncertainty
