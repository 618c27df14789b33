"""The same config gives the same gains and the same generated C on every BLAS kernel and thread count.

The second method is the machine itself run another way: OpenBLAS picks its kernel (``Prescott``,
the generic SSE3 one; ``Haswell``, AVX2 with fused multiply-adds) and its thread count from the
environment, and their roundings differ in the last bits of every matrix product. Before the design
computed its optimum exactly and rounded the controller's numbers (lqrdob_casadi/_digits.py), the
gains of the ``paper`` preset moved by 1e-4 between these runs and the generated C with them.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from pathlib import Path

import pytest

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
