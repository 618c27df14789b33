"""The width of the spectrum DOB-LQR's line models against line drift: ``python docs/examples/line_settling.py``.

For each ``[observer] line_settling`` (the resonators' decay time ``tau``; half-power width
``1 / (pi tau)`` Hz) the spectrum DOB-LQR is co-designed on the nominal lines and its residual
predicted with the lines moved by -5 % .. +5 % (:mod:`lqrdob_casadi.spectral.drift`), on the
paper-jitter preset (speed differenced from the position) and on docs/examples/jitter-gyro.toml.
"""

from __future__ import annotations

from pathlib import Path

from lqrdob_casadi.model.config import load, load_preset
from lqrdob_casadi.selection.jitter import jitter_scenario
from lqrdob_casadi.spectral.drift import drift_study
from lqrdob_casadi.spectral.search import design_spectrum_dob

DRIFTS = (-0.05, -0.02, 0.0, 0.02, 0.05)
SETTLINGS = (0.1, 0.25, 0.5, 1.0, 2.0)


def main() -> None:
    here = Path(__file__).resolve().parent
    for label, cfg in (("paper-jitter", load_preset("paper-jitter")), ("jitter-gyro", load(here / "jitter-gyro.toml"))):
        sc = jitter_scenario(cfg)
        print(f"{label}: predicted residual (urad) of the spectrum DOB-LQR, lines moved by")
        print(f"{'line_settling (s)':>18} " + " ".join(f"{d * 100:+7.0f}%" for d in DRIFTS) + "   worst/nominal")
        for tau in SETTLINGS:
            c = design_spectrum_dob(cfg, sc, line_settling=tau).controller
            study = drift_study(cfg.axis, {"c": c}, sc, drifts=DRIFTS)
            res = study.residuals["c"]
            print(f"{tau:>18g} " + " ".join(f"{v * 1e6:8.3f}" for v in res) + f"   {study.degradation('c'):.2f}")
        print()


if __name__ == "__main__":
    main()
