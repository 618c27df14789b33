"""The same config gives the same gains and the same generated C on every BLAS kernel and thread count.

The second method is the machine itself run another way: OpenBLAS picks its kernel (``Prescott``,
the generic SSE3 one; ``Haswell``, AVX2 with fused multiply-adds) and its thread count from the
environment, and their roundings differ in the last bits of every matrix product. Before the design
computed its optimum exactly and rounded the controller's numbers (lqrdob_casadi/_digits.py), the
gains of the ``paper`` preset moved by 1e-4 between these runs and the generated C with them.
Once the gains agreed, the C of ``tip-tilt``, ``tests/data/mirror-1khz-lag.toml`` and most grid
mirrors still differed under ``Prescott`` by the bumpless start's unrounded ``Gamma^+ (Phi - I)``,
exact zeros kept as round-off (``M_r``'s speed entry) and the plausibility bounds' last digits.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi._digits import (
    ZERO_BELOW,
    controller_digits,
    nearest_float,
    rational,
    rational_gram,
    rational_solve,
)
from lqrdob_casadi.model.mirror import Mirror, config_text
from lqrdob_casadi.model.presets import PRESETS

from conftest import lqrdob_script

DATA = Path(__file__).parent / "data"
REPO = Path(__file__).resolve().parents[1]


def _kernels() -> list[dict]:
    envs = [{}, {"OPENBLAS_NUM_THREADS": "1"}, {"OPENBLAS_NUM_THREADS": "2"}]
    if platform.machine() in ("x86_64", "AMD64"):
        envs.append({"OPENBLAS_CORETYPE": "Prescott"})
        flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
        if " avx2" in flags and " fma" in flags:  # the Haswell kernel needs both
            envs.append({"OPENBLAS_CORETYPE": "Haswell"})
    return envs


def _run(env: dict, *argv: str) -> subprocess.CompletedProcess:
    full = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")}
    full.update(env)
    return subprocess.run(
        [str(lqrdob_script()), *argv], capture_output=True, text=True, env=full, check=False, timeout=600
    )


@pytest.mark.parametrize("source", ["--preset=paper", str(DATA / "mirror-1khz-lag.toml")], ids=["paper", "mirror"])
def test_gains_are_the_same_on_every_kernel(source):
    runs = {}
    for env in _kernels():
        p = _run(env, "design", source, "--json")
        assert p.returncode == 0, p.stderr
        d = json.loads(p.stdout)
        assert d["certified"]
        runs[json.dumps(env)] = {k: d[k] for k in ("K1", "K2", "K", "L")}
    first = next(iter(runs.values()))
    assert len(runs) >= 3
    for name, gains in runs.items():
        for k, v in gains.items():
            a, b = first[k], v
            a, b = (a if isinstance(a, list) else [a]), (b if isinstance(b, list) else [b])
            for x, y in zip(a, b, strict=True):
                assert abs(x - y) <= 1e-10 * max(abs(x), 1e-300), f"{k} under {name}: {y!r} vs {x!r}"


def test_generated_c_is_byte_identical_on_every_kernel(tmp_path):
    outputs = []
    kernels = [env for env in _kernels() if not env or "OPENBLAS_CORETYPE" in env]
    for i, env in enumerate(kernels):
        out = tmp_path / f"gen{i}"
        p = _run(env, "codegen", str(REPO / "codegen" / "paper-2V.toml"), "-o", str(out))
        assert p.returncode == 0, p.stderr
        outputs.append({f.name: f.read_bytes() for f in sorted(out.iterdir())})
    assert len(outputs) >= 2
    for other in outputs[1:]:
        assert other.keys() == outputs[0].keys()
        for name in other:
            assert other[name] == outputs[0][name], f"{name} differs between kernels"


# Points of benchmarks/mirror_grid.py's grid whose generated C followed the kernel. The grid's mirrors
# span decades: the first two (without a lag at 10 kHz; a 0.5 ms lag and a sample of delay) have
# sampled matrices with entries that are zero only up to round-off; the third, a lightly damped
# 1 kHz mirror at 20 kHz, a plausibility bound summed over thousands of samples (ccode/plausible.py).
GRID_MIRRORS = {
    "grid-150Hz": Mirror(150.0, 0.5, 1e-2, 10e3),
    "grid-50Hz-lag-delay1": Mirror(50.0, 0.5, 1e-2, 5e3, T=5e-4, delay=1),
    "grid-1kHz-lag-delay1": Mirror(1000.0, 0.02, 1e-3, 20e3, T=5e-4, delay=1),
}


def _two_kernels() -> list[dict]:
    """The generic SSE3 kernel and the one OpenBLAS picks for this CPU (AVX2 or AVX-512 on a current x86)."""
    return [{"OPENBLAS_CORETYPE": "Prescott"}, {}]


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OPENBLAS_CORETYPE names x86 kernels")
@pytest.mark.parametrize("name", [*PRESETS, "mirror-1khz-lag", *GRID_MIRRORS])
def test_generated_c_and_design_hash_are_the_same_under_two_kernels(name, tmp_path):
    """Every built-in preset, the lagged mirror fixture and two grid mirrors: the same C, byte for byte.

    The expected output is the other kernel's: each run generates in its own process (the kernel is
    chosen when OpenBLAS loads), and neither is compared with anything this process computed.
    """
    if name in PRESETS:
        source = f"--preset={name}"
    elif name in GRID_MIRRORS:
        source = str(tmp_path / f"{name}.toml")
        Path(source).write_text(config_text(GRID_MIRRORS[name]), encoding="utf-8")
    else:
        source = str(DATA / f"{name}.toml")
    runs = []
    for i, env in enumerate(_two_kernels()):
        out = tmp_path / f"gen{i}"
        # --unbounded: paper and paper-printed have no [loop] u_max (the paper gives none).
        p = _run(env, "codegen", source, "-o", str(out), "--unbounded", "--no-vectors", "--json")
        assert p.returncode == 0, p.stderr
        files = {f.name: f.read_bytes() for f in sorted(out.iterdir())}
        assert {f"lqrdob.{ext}" for ext in "ch"} <= files.keys()
        runs.append((json.loads(p.stdout)["design_sha256"], files))
    (hash_a, files_a), (hash_b, files_b) = runs
    assert files_b.keys() == files_a.keys()
    differ = {}
    for f in files_a:
        if files_b[f] != files_a[f]:
            lines = zip(files_a[f].decode().splitlines(), files_b[f].decode().splitlines())
            # Each file's first difference other than the hash's own lines (None: the hash alone).
            differ[f] = next(((a, b) for a, b in lines if a != b and hash_a not in a), None)
    assert not differ, f"generated files differ between {_two_kernels()}: {differ}"
    assert hash_b == hash_a


def test_round_off_zeros_become_one_exact_zero_and_true_small_entries_stay():
    # M_r of tests/data/mirror-1khz-lag.toml as the two kernels computed it: its speed entry is zero
    # in exact arithmetic (the equilibrium is at rest), 2.6 eps of the largest entry on either.
    eps = float(np.finfo(float).eps)
    default, prescott = [1.0, -5.74276686286e-13, 1000.0], [1.0, -6.02519802005e-13, 1000.0]
    assert controller_digits(default).tolist() == controller_digits(prescott).tolist() == [1.0, 0.0, 1000.0]
    assert math.copysign(1.0, controller_digits([1.0, -0.0])[1]) == 1.0  # the sign of a zero is round-off too
    # The smallest true entry over the mirror grid is 8.8e6 eps of its matrix's largest; it is kept.
    assert controller_digits([1.0, 8.8e6 * eps])[1] == pytest.approx(8.8e6 * eps, rel=1e-11)
    assert ZERO_BELOW < 8.8e6 * eps / 1000
    # A non-finite entry is kept and measures no scale: the caller refuses it where it must.
    assert controller_digits([math.inf, 1e-20]).tolist() == [math.inf, 1e-20]


def test_the_exact_solve_and_gram_are_exact():
    # A unimodular matrix and its inverse, its adjugate worked by hand: the solve returns its columns.
    A = [[2.0, 3.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 1.0]]
    inverse = [[1, -2, 1], [0, 1, -1], [-1, 1, 1]]
    assert rational_solve(rational(A), rational(np.eye(3))).tolist() == inverse
    # A zero leading pivot, and a system of condition number 5e15 whose solution is (1, 1) exactly.
    assert rational_solve(rational([[0.0, 1.0], [1.0, 0.0]]), rational([[2.0], [3.0]])).tolist() == [[3], [2]]
    tiny = 2.0**-50  # 1 + tiny and 2 + tiny are doubles
    x = rational_solve(rational([[1.0, 1.0], [1.0, 1.0 + tiny]]), rational([[2.0], [2.0 + tiny]]))
    assert nearest_float(x).ravel().tolist() == [1.0, 1.0]
    with pytest.raises(np.linalg.LinAlgError):
        rational_solve(rational([[1.0, 2.0], [2.0, 4.0]]), rational([[1.0], [1.0]]))
    # The Gram matrix in integers equals it in Fractions, across 600 decades of scale.
    A = np.array([[0.1, 1e-300], [0.2, 3e300], [-0.3, 1.0]])
    G = rational_gram(A, A)
    assert G[0, 0] == Fraction(0.1) ** 2 + Fraction(0.2) ** 2 + Fraction(-0.3) ** 2
    assert G[0, 1] == Fraction(0.1) * Fraction(1e-300) + Fraction(0.2) * Fraction(3e300) - Fraction(0.3)


def _c_under_two_kernels(tmp_path, *argv: str) -> tuple[dict[str, bytes], dict[str, bytes]]:
    """The files ``lqrdob codegen ARGV`` writes under each of :func:`_two_kernels`, each in its own process."""
    runs = []
    for i, env in enumerate(_two_kernels()):
        out = tmp_path / f"gen{i}"
        p = _run(env, "codegen", *argv, "-o", str(out), "--no-vectors", "--json")
        assert p.returncode == 0, p.stderr
        runs.append({f.name: f.read_bytes() for f in sorted(out.iterdir())})
    return runs[0], runs[1]


def _first_differences(a: dict[str, bytes], b: dict[str, bytes]) -> dict[str, tuple[str, str] | None]:
    differ = {}
    for f in a:
        if b.get(f) != a[f]:
            lines = zip(a[f].decode().splitlines(), b.get(f, b"").decode().splitlines())
            differ[f] = next(((x, y) for x, y in lines if x != y and "sha256" not in x.lower()), None)
    return differ


# The competitors of the jitter comparison. Under Prescott their C differed in the 16th digit of
# Kp (PID and resonant PID: its unit-gain solve), of the ESO's ZOH (ADRC) and of the augmented ZOH,
# and in the 8th of the Kalman gain (LQG: the Schur solution of its Riccati equation). The knob is
# the tuning rule's own (not fixed with --knob): the rule chose the same knob under both kernels.
@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OPENBLAS_CORETYPE names x86 kernels")
@pytest.mark.parametrize("family", ["pid", "pid-resonant", "adrc", "lqg"])
def test_every_competitors_c_is_the_same_under_two_kernels(family, tmp_path):
    a, b = _c_under_two_kernels(tmp_path, "--preset=paper-jitter", "--controller", family)
    assert b.keys() == a.keys() and any(f.endswith(".c") for f in a)
    differ = _first_differences(a, b)
    assert not differ, f"{family}: generated files differ between {_two_kernels()}: {differ}"


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OPENBLAS_CORETYPE names x86 kernels")
def test_the_spectrum_steps_c_is_the_same_under_two_kernels(tmp_path):
    """The spectrum DOB-LQR of docs/examples/jitter-spectrum.toml: the same C, byte for byte.

    Before its filter gain M was Newton-refined on an exactly computed residual and the bumpless
    start's KKT system solved in exact arithmetic, M differed between these kernels in its 8th digit
    (the Schur solution of its Riccati equation, resonators a hair inside the unit circle, 1e-6 of P
    wrong) and the bumpless start's map in its 1st (its normal equations' condition number is 1e13).
    """
    a, b = _c_under_two_kernels(tmp_path, str(REPO / "docs" / "examples" / "jitter-spectrum.toml"))
    assert b.keys() == a.keys()
    differ = _first_differences(a, b)
    assert not differ, f"generated files differ between {_two_kernels()}: {differ}"


# The tracking DOB-LQR: under Prescott its schedule's common Lyapunov LMI (gamma from the worst radius,
# contraction 0.5) failed at the corner F = +1 where the default kernel's solve succeeded, so the step's
# slew limit was a slow-variation rate (8e-11 a sample) on one machine and none on the other: another
# controller, another C, and a schedule that never reached moved lines. The LMI's data are now rounded
# to 12 digits and a looser contraction is tried before the slow-variation bound.
@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OPENBLAS_CORETYPE names x86 kernels")
@pytest.mark.slow  # the tracking co-design in two processes, one a kernel
def test_the_tracking_steps_c_is_the_same_under_two_kernels(tmp_path):
    from codegen_support import _BANDWIDTH_OBSERVER

    from lqrdob_casadi.model.config import preset_text

    tracking = 'method = "spectrum"\nline_tracking = true\nline_drift = 0.03'
    config = tmp_path / "tracking.toml"
    config.write_text(preset_text("paper-jitter").replace(_BANDWIDTH_OBSERVER, tracking), encoding="utf-8")
    a, b = _c_under_two_kernels(tmp_path, str(config))
    assert b.keys() == a.keys()
    differ = _first_differences(a, b)
    assert not differ, f"generated files differ between {_two_kernels()}: {differ}"
