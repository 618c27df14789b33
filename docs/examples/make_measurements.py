"""Write the example measurements of a fast steering mirror: frequency responses and a chirp record.

``python docs/examples/make_measurements.py [FOLDER]`` (default: this folder) writes

- ``fsm-frf.csv``: ``frequency_hz,magnitude,phase_deg``, 160 frequencies from 1 Hz to 2 kHz, as a
  dynamic signal analyser prints it (phase wrapped to (-180, 180] deg, a few comment lines on top);
- ``fsm-chirp.csv``: ``t,u,y``, 1 s at 5 kHz, a logarithmic chirp of 0.2 V from 2 Hz to 800 Hz held
  by a DAC (zero-order hold), the position read by a sensor with white noise and 0.05 urad steps;
- ``fsm2-frf.csv``: the same format, 200 frequencies from 10 Hz to 5 kHz, of a second mirror with a
  structural mode (below).

Both come from one axis, a voice-coil mirror with its driver's current loop as a first-order lag
(eq. (3) of the paper, ``lqrdob fit --model tf3``)::

    G(s) = K / ((s^2 + a s + b) (T s + 1)),
    K = 200 rad/s^2/V, a = 63 1/s, b = 98,700 1/s^2, T = 0.2 ms

i.e. a 50.0 Hz suspension mode (``sqrt(b) / 2 pi``) damped at ``zeta = a / (2 sqrt(b)) = 0.10``, a DC
gain of ``K / b = 2.03 mrad/V`` and the lag's corner at ``1 / (2 pi T) = 796 Hz``. The noise is what
makes the files look measured and what the fit's intervals are for: 1.5 % complex multiplicative
noise on the response (``H = G exp(e)``, the model ``model/fit/freq.py`` is the maximum-likelihood fit of),
2 urad rms on the position of the chirp. The seeds are fixed, so the files are reproducible to
the byte; ``tests/test_examples.py`` regenerates them and fits both.

``fsm2-frf.csv`` is a stiffer mirror with a structural mode, the modal sum of two modes
(``lqrdob fit --model modes2``, ``[axis] model = "modes"``)::

    G(s) = sum_i g_i w_i^2 / (s^2 + 2 zeta_i w_i s + w_i^2),
    mode 1: f = 300 Hz, zeta = 0.05, g = 2 mrad/V (the suspension),
    mode 2: f = 2.2 kHz, zeta = 0.02, g = 10 urad/V (a structural mode, 17 dB above the suspension's
    roll-off at its frequency),

with the same 1.5 % noise (``tests/test_fit_modes.py`` fits it and checks the intervals).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy import signal

K, A, B, T = 200.0, 63.0, 98_700.0, 2.0e-4  # the mirror: rad/s^2/V, 1/s, 1/s^2, s
FRF_NOISE = 0.015  # rms of each of the real and imaginary parts of e in H = G exp(e)
FS, DURATION = 5000.0, 1.0  # Hz, s: the chirp record
U_AMPLITUDE, F0, F1 = 0.2, 2.0, 800.0  # V, Hz, Hz
Y_NOISE, Y_STEP = 2e-6, 5e-8  # rad: white sensor noise rms, sensor resolution
# The two-mode mirror: (f0 Hz, zeta, static gain rad/V) of each mode.
MODES2 = ((300.0, 0.05, 2e-3), (2200.0, 0.02, 1e-5))
FRF2_BAND, FRF2_POINTS = (10.0, 5000.0), 200  # Hz


def modal_response(f_hz: np.ndarray, modes=MODES2) -> np.ndarray:
    """The modal sum ``sum g w^2 / (s^2 + 2 zeta w s + w^2)`` at ``s = j 2 pi f``."""
    s = 2j * np.pi * f_hz
    return sum(
        g * (2 * np.pi * f0) ** 2 / (s**2 + 2 * z * 2 * np.pi * f0 * s + (2 * np.pi * f0) ** 2) for f0, z, g in modes
    )


def modal_frequency_response(folder: Path, seed: int = 2200, name: str = "fsm2-frf.csv") -> Path:
    """``fsm2-frf.csv``: the two-mode mirror, 1.5 % complex multiplicative noise (``seed`` makes others)."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(*FRF2_BAND, FRF2_POINTS)
    e = FRF_NOISE * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    h = modal_response(f) * np.exp(e)
    out = folder / name
    lines = [
        "# fast steering mirror with a structural mode: swept sine, drive voltage in, position sensor out",
        f"# {FRF2_POINTS} frequencies 10 Hz - 5 kHz, magnitude in rad/V (linear), phase in degrees",
        "# synthetic: written by docs/examples/make_measurements.py (the true axis is in its docstring)",
        "frequency_hz,magnitude,phase_deg",
        *(f"{fi:.6g},{abs(hi):.6g},{pi:.4f}" for fi, hi, pi in zip(f, h, np.angle(h, deg=True))),
    ]
    out.write_text("\n".join(lines) + "\n")
    return out


def response(f_hz: np.ndarray) -> np.ndarray:
    s = 2j * np.pi * f_hz
    return K / ((s**2 + A * s + B) * (T * s + 1.0))


def frequency_response(folder: Path) -> Path:
    rng = np.random.default_rng(22)
    f = np.logspace(0.0, np.log10(2000.0), 160)
    e = FRF_NOISE * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    h = response(f) * np.exp(e)
    phase = np.angle(h, deg=True)  # wrapped, as an analyser prints it; the reader unwraps
    out = folder / "fsm-frf.csv"
    lines = [
        "# fast steering mirror, tip axis: swept sine, drive voltage in, position sensor out",
        "# 160 frequencies 1 Hz - 2 kHz, magnitude in rad/V (linear), phase in degrees",
        "# synthetic: written by docs/examples/make_measurements.py (the true axis is in its docstring)",
        "frequency_hz,magnitude,phase_deg",
        *(f"{fi:.6g},{abs(hi):.6g},{pi:.4f}" for fi, hi, pi in zip(f, h, phase)),
    ]
    out.write_text("\n".join(lines) + "\n")
    return out


def chirp_record(folder: Path) -> Path:
    rng = np.random.default_rng(2022)
    Ts = 1.0 / FS
    t = np.arange(round(DURATION * FS)) * Ts
    u = U_AMPLITUDE * signal.chirp(t, F0, DURATION, F1, method="logarithmic", phi=-90.0)
    # The axis sampled exactly by ZOH (u held over each period), from rest, as fit_time.py reads a record.
    num, den = [K], np.polymul([1.0, A, B], [T, 1.0])
    numd, dend, _ = signal.cont2discrete((num, den), Ts, method="zoh")
    y = signal.lfilter(np.ravel(numd), dend, u)
    y = y + Y_NOISE * rng.standard_normal(t.size)
    y = Y_STEP * np.round(y / Y_STEP)
    out = folder / "fsm-chirp.csv"
    lines = [
        "# fast steering mirror, tip axis: log chirp 2-800 Hz, 0.2 V, DAC held; position in rad",
        "# synthetic: written by docs/examples/make_measurements.py (the true axis is in its docstring)",
        "t,u,y",
        *(f"{ti:.4f},{ui:.6f},{yi:.8e}" for ti, ui, yi in zip(t, u, y)),
    ]
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv: list[str]) -> int:
    folder = Path(argv[0]) if argv else Path(__file__).resolve().parent
    folder.mkdir(parents=True, exist_ok=True)
    for path in (frequency_response(folder), chirp_record(folder), modal_frequency_response(folder)):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
