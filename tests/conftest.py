"""Shared fixtures and helpers: the paper's numbers, one design of each preset, the loop matrix by a
second method, the compiler marker, and the command two ways: ``cli`` (in this process, the default)
and :func:`run_cli` (the installed script in a subprocess, where the process is what is tested).

Test modules import the helpers with ``from conftest import ...`` (pytest puts ``tests/`` on the path).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi.model import axis as axis_mod
from lqrdob_casadi.model.config import load_preset


def pytest_configure(config):
    """One BLAS thread for each pytest-xdist worker (and each command a test starts).

    addopts runs one worker per core; a BLAS thread pool in each would oversubscribe the cores, and
    the tests' matrices are small, where a pool only costs. Set here, before the workers start, they
    inherit it and load numpy with it. A value already in the environment is kept.
    """
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


# The paper's tip-tilt axis, eq. (38)-(40), and its printed results (41)-(44).
PAPER = dict(K=207.0, a=25.78, b=1151.2)
PAPER_AR = np.array([[0.0, 1.0], [-4.0, -2.828]])
PAPER_BR = np.array([[0.0], [1.0]])
PAPER_Q = np.diag([10.0, 1e4])
PAPER_R = np.array([[0.1]])
PAPER_K = np.array([[-0.0596, -0.003]])
PAPER_L = np.array([[0.0072, 0.2924]])
PAPER_P1 = np.array([[30.2459, 0.5843], [0.5843, 0.0377]])
PAPER_P2 = np.array([[31.1002]])
PAPER_P3 = np.array([[17.3446, 1.1595], [1.1595, 3.7649]])
TS = 2e-4  # s, the 5 kHz loop

requires_cc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "gcc")) is None, reason="needs a C compiler ($CC, default gcc)"
)
"""Marker for a test that compiles C: skipped, with the reason, where there is no compiler."""


def paper_weights():
    """The ``paper`` preset with its ``[lqr] targets`` removed: the weights as written (R = 0.1).

    Tests whose premise is the design at the paper's weights (the continuous design unstable at
    5 kHz, one sample of delay breaking the loop) use this; the preset itself scales R for its
    frequency-domain targets (docs/analysis.md, tests/test_targets.py).
    """
    import dataclasses

    cfg = load_preset("paper")
    return dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, targets=None))


@pytest.fixture(scope="session")
def paper_axis():
    u = [0.01, 0.01]
    return axis_mod.from_transfer_function(**PAPER, D2=u, E1=u, Dw=u)


@pytest.fixture(scope="session")
def nominal_axis():
    return axis_mod.from_transfer_function(**PAPER)


@pytest.fixture(scope="session")
def paper_ref():
    return axis_mod.ReferenceModel(PAPER_AR, PAPER_BR)


@pytest.fixture(scope="session")
def paper_design():
    """``design`` of the paper preset, cross-checks included: the one design the tests share."""
    from lqrdob_casadi.synthesis.pipeline import design

    return design(load_preset("paper"), cross_check=True)


@pytest.fixture(scope="session")
def printed_design():
    """``design`` of the paper-printed preset (the paper's own gains, certified)."""
    from lqrdob_casadi.synthesis.pipeline import design

    return design(load_preset("paper-printed"))


@pytest.fixture(scope="session")
def delayed_design():
    """``design`` of the paper preset with ``[loop] delay = 1`` (and the scenario's delay with it)."""
    from lqrdob_casadi.synthesis.pipeline import design

    return design(with_loop(load_preset("paper"), delay=1))


@pytest.fixture(scope="session")
def paper_weights_design():
    """``design`` at the paper's weights as written (:func:`paper_weights`, R = 0.1), cross-checks included."""
    from lqrdob_casadi.synthesis.pipeline import design

    return design(paper_weights(), cross_check=True)


@pytest.fixture(scope="session")
def paper_weights_delayed_design():
    """:func:`paper_weights` with ``[loop] delay = 1``: the same gains as ``paper_weights_design``, delayed."""
    from lqrdob_casadi.synthesis.pipeline import design

    return design(with_loop(paper_weights(), delay=1))


def with_loop(config, *, duration: float | None = None, **loop):
    """``config`` with ``[loop]`` settings changed, as a config file with them would parse.

    The scenario's ``delay`` follows ``[loop] delay`` (its default in a config); ``duration``
    shortens the scenario.
    """
    cfg = dataclasses.replace(config, loop=dataclasses.replace(config.loop, **loop))
    sc = {"delay": loop["delay"]} if "delay" in loop else {}
    if duration is not None:
        sc["duration"] = duration
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, **sc)) if sc else cfg


def loop_matrix_via_casadi(axis, ctrl, F: float = 0.0) -> np.ndarray:
    """The sampled loop ``z+ = M z``, ``z = (x, s)``, from the CasADi step's Jacobian and scipy's ZOH.

    A second derivation of :func:`lqrdob_casadi.loop.closed.closed_loop` (and of
    ``oracles.closed_loop_matrix``): the whole loop, the step reading the plant's first ``ny`` states,
    is linearised at rest (``r = 0``, no actuator limit) by CasADi in one Jacobian, the plant
    ``A1 + F D2 E1`` is sampled by ``expm`` of the augmented matrix, and the plant is driven by ``u``
    (no delay) or by ``u_prev``, the last entry of ``s`` (one sample of delay).
    """
    import casadi as ca
    import scipy.linalg as sla

    nx, ns = axis.nx, ctrl.ns
    x, s = ca.SX.sym("x", nx), ca.SX.sym("s", ns)
    out = ctrl.step_function(saturated=False)(x=x[: ctrl.ny], r=0, s=s)
    J = ca.Function("J", [x, s], [ca.jacobian(ca.vertcat(out["u"], out["s_next"]), ca.vertcat(x, s))])
    Ju = np.array(J(np.zeros(nx), np.zeros(ns)))
    A = axis.A1 + F * axis.D2 @ axis.E1
    E = sla.expm(np.block([[A, axis.B1], [np.zeros((1, nx + 1))]]) * ctrl.Ts)
    Phi, Gam = E[:nx, :nx], E[:nx, nx:]
    u_applied = Ju[:1] if ctrl.delay == 0 else np.eye(1, nx + ns, nx + ns - 1)
    return np.vstack([np.hstack([Phi, np.zeros((nx, ns))]) + Gam @ u_applied, Ju[1:]])


def load_script(path: Path):
    """A script of the repository (``docs/examples/make_measurements.py``, ``codegen/latch.py``) as a module.

    Registered in ``sys.modules`` under its stem (a dataclass of the script looks its module up there),
    and loaded once a process.
    """
    path = Path(path).resolve()
    have = sys.modules.get(path.stem)
    if have is not None and getattr(have, "__file__", None) == str(path):
        return have
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[path.stem]
        raise
    return mod


def lqrdob_script() -> Path:
    """The ``lqrdob`` console script that ``pip install`` put next to this Python."""
    return Path(sys.executable).with_name("lqrdob.exe" if os.name == "nt" else "lqrdob")


@pytest.fixture
def cli(capfd):
    """``lqrdob ARGV`` run in this process: a function ``(*argv, cache=None, **env) -> (code, stdout, stderr)``.

    What the installed script does, without its 8 s cold start (the imports, and every design and
    compiled loop a fresh process builds again): :func:`lqrdob_casadi.cli.main` called with
    ``argv`` (paths and numbers as ``str``), its exit code (``SystemExit``'s, for argparse's errors,
    ``--help`` and ``--version``), and what it wrote to file descriptors 1 and 2, C libraries' output
    included (``capfd``). ``cache`` is ``$LQRDOB_CACHE_DIR`` and ``env`` more environment variables,
    set for the call and restored after it; warnings filters are main's own (it records and restores
    them). Use :func:`run_cli` (a real process) where the process is what a test checks: signals, the
    entry point's exit code, a fresh interpreter.
    """
    from lqrdob_casadi.cli import main

    def run(*argv, cache=None, **env) -> tuple[int, str, str]:
        capfd.readouterr()  # what the test printed before the command is not the command's
        with pytest.MonkeyPatch.context() as mp:
            if cache is not None:
                mp.setenv("LQRDOB_CACHE_DIR", str(cache))
            for k, v in env.items():
                mp.setenv(k, str(v))
            try:
                code = main([str(a) for a in argv])
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            sys.stdout.flush()
            sys.stderr.flush()
        out, err = capfd.readouterr()
        return code, out, err

    return run


def run_cli(*argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the installed ``lqrdob`` script with ``argv`` in a subprocess; output captured as text.

    Fails (does not skip) when the script is missing: the package is then not installed the way a
    user installs it (``pip install -e .``), and that is what these tests are for.
    """
    exe = lqrdob_script()
    if not exe.is_file():
        pytest.fail(f"the lqrdob script is not installed next to {sys.executable}: run pip install -e .")
    return subprocess.run([str(exe), *argv], capture_output=True, text=True, check=False, timeout=timeout)


@pytest.fixture
def drawn(monkeypatch):
    """``{file name: Figure}`` of every figure saved while the test runs (saved as usual too)."""
    from matplotlib.figure import Figure

    figures: dict = {}
    save = Figure.savefig

    def keep(self, fname, *args, **kwargs):
        figures[Path(fname).name] = self
        return save(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return figures
