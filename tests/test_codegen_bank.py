"""Retuning a running loop (issue 21, item 1): the parameter bank of a ``--params`` build.

The expected values come from the step run on each whole parameter set (``<prefix>_step_params``
on a set no one writes, and the CasADi step ``symbolic.controller_step`` with those numbers), not
from the bank's own output. The torn-step test runs the step from a POSIX interval timer while the
main loop publishes (``tests/c/retune_signal.c``); the same harness on the old ``params_set`` path
shows the tearing the bank removes, so the check is able to fail.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from codegen_support import (  # noqa: F401  (fresh_sil_cache: an autouse fixture, by import)
    REJECTED_INPUT,
    SATURATED,
    STRICT,
    U_MAX,
    design_of,
    fresh_sil_cache,
    run,
)

from lqrdob_casadi._build import build_library
from lqrdob_casadi.ccode import CodegenOptions, generate, render
from lqrdob_casadi.symbolic import controller_parameters, controller_step

HARNESS = Path(__file__).parent / "c" / "retune_signal.c"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed")


def _lib(real):
    """The ``--params`` build as a shared library, with its parameter count and real type for ctypes."""
    d = design_of(U_MAX, 0)
    code = render(d, CodegenOptions(real=real, params=True))
    lib, _ = build_library(code.files, name=f"bank_{real}", cflags=("-std=c99", "-O2", "-fPIC"))
    np_ = int(re.search(r"#define LQRDOB_NP (\d+)", code.files["lqrdob.h"]).group(1))
    rt = ctypes.c_float if real == "float" else ctypes.c_double
    return ctypes.CDLL(str(lib)), np_, rt, d


class Bank(ctypes.Structure):
    pass


def _types(np_, rt):
    # lqrdob_params is NP reals in parameter_layout order (scalars and arrays of the one real type:
    # no padding); the bank is two of them, the uint32_t index, publish count and busy flag.
    params = rt * np_

    class B(ctypes.Structure):
        _fields_ = [
            ("set", params * 2),
            ("active", ctypes.c_uint32),
            ("seq", ctypes.c_uint32),
            ("busy", ctypes.c_uint32),
        ]

    state = ctypes.c_double * 32  # larger than any lqrdob_state, 8-byte aligned
    return params, B, state


@pytest.mark.parametrize("real", ["double", "float"])
def test_publish_validates_writes_the_idle_set_and_switches(real):
    lib, np_, rt, d = _lib(real)
    params, B, _ = _types(np_, rt)
    default = np.array(params.in_dll(lib, "lqrdob_params_default")[:])
    np.testing.assert_allclose(default, controller_parameters(d.controller), rtol=1e-7 if real == "float" else 0)
    bank = B()
    lib.lqrdob_params_bank_init(ctypes.byref(bank))
    assert bank.active == 0 and list(bank.set[0]) == list(bank.set[1]) == list(default)
    cand = default * 1.25
    cand[-1] = default[-1] * 0.8  # u_max: publish refuses one above the design's LQRDOB_U_MAX_HARD
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*cand))) == 0
    assert bank.active == 1
    np.testing.assert_array_equal(
        np.array(bank.set[1][:]), np.asarray(cand, dtype=np.float32 if real == "float" else float)
    )
    assert list(bank.set[0]) == list(default)  # the set a step may still be reading is not touched
    for bad, code in ((math.nan, -1), (math.inf, -1)):
        v = cand.copy()
        v[0] = bad
        assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*v))) == code
    for bad_u_max in (0.0, -1.0, math.nan):
        v = cand.copy()
        v[-1] = bad_u_max
        assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*v))) == -2
    assert bank.active == 1 and list(bank.set[0]) == list(default)  # refused: nothing changed
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*default))) == 0
    assert bank.active == 0


@pytest.mark.parametrize("real", ["double", "float"])
def test_step_bank_runs_the_published_set_and_a_lowered_u_max_limits_the_held_output_at_once(real):
    lib, np_, rt, d = _lib(real)
    params, B, state = _types(np_, rt)
    bank, s = B(), state()
    lib.lqrdob_params_bank_init(ctypes.byref(bank))
    lib.lqrdob_init(ctypes.byref(s))
    lib.lqrdob_step_bank.restype = ctypes.c_uint32
    x, r, u = (rt * 2)(0.3, 0.0), rt(1.0), rt()
    p = controller_parameters(d.controller)
    raw = float(controller_step(d.controller)([0.3, 0.0], 1.0, np.zeros(4))[3])
    assert raw < -U_MAX  # unlimited, u would be -18.2 V here
    assert lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), x, r, ctypes.byref(u)) == SATURATED
    assert u.value == -U_MAX
    # A set whose u_max is 0.5 V: published, the very next sample (rejected: x is NaN) holds -0.5, not -2.
    low = p.copy()
    low[-1] = 0.5
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*low))) == 0
    nan = (rt * 2)(math.nan, 0.0)
    assert lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), nan, r, ctypes.byref(u)) == REJECTED_INPUT
    assert u.value == -0.5
    # Accepted again: the CasADi step with the published numbers, from the same state (rest: the
    # saturated sample advanced it, so start both from init).
    lib.lqrdob_init(ctypes.byref(s))
    other = p * 1.1
    other[-1] = p[-1]  # u_max stays within the design's hard limit
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*other))) == 0
    x1 = (rt * 2)(0.01, 0.02)
    lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), x1, rt(0.2), ctypes.byref(u))
    want = float(controller_step(d.controller, parametric=True)([0.01, 0.02], 0.2, np.zeros(4), other)[0])
    assert u.value == pytest.approx(want, rel=1e-5 if real == "float" else 1e-13)


def _bank_at(lib, params, B, state, rt, p):
    """A bank initialised to the default set, ``p`` published (must be accepted), and a state at rest."""
    bank, s = B(), state()
    lib.lqrdob_params_bank_init(ctypes.byref(bank))
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*p))) == 0
    lib.lqrdob_init(ctypes.byref(s))
    return bank, s


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize(
    "what, value, code",
    [
        ("u_max", math.inf, -3),  # LQRDOB_PARAMS_U_MAX_ABOVE_HARD: the -121 V of issue 32
        ("u_max", 2.5, -3),  # above the design's 2 V
        ("u_max", math.nan, -2),  # LQRDOB_PARAMS_BAD_U_MAX
        ("u_max", -1.0, -2),
        ("K", math.inf, -1),  # LQRDOB_PARAMS_NOT_FINITE
        ("K", math.nan, -1),
        ("L", -math.inf, -1),
    ],
)
def test_a_refused_publish_returns_its_code_and_the_active_set_stays_in_force(real, what, value, code):
    # The active set is a retuned one (K 10 % larger, u_max 1.5 V); each bad candidate must be refused
    # with its documented code, and the next sample must be the one the active set gives: the CasADi step
    # with the active numbers, from rest, limited to the active 1.5 V.
    from lqrdob_casadi.symbolic import parameter_layout

    lib, np_, rt, d = _lib(real)
    params, B, state = _types(np_, rt)
    lib.lqrdob_step_bank.restype = ctypes.c_uint32
    h = render(d, CodegenOptions(real=real, params=True)).files["lqrdob.h"]
    assert re.search(r"#define LQRDOB_U_MAX_HARD 2\.0f? ", h)  # the design's [loop] u_max, compile-time
    assert "#define LQRDOB_PARAMS_U_MAX_ABOVE_HARD (-3)" in h
    p = controller_parameters(d.controller)
    offsets, k = {}, 0
    for name, (rows, cols) in parameter_layout(d.controller.nx):
        offsets[name], k = k, k + rows * cols
    active = p.copy()
    active[offsets["K"] : offsets["K"] + 2] *= 1.1
    active[-1] = 1.5
    bad = active.copy()
    bad[offsets[what]] = value
    for x0, r in (([0.3, 0.0], 1.0), ([0.001, 0.002], 0.01)):  # saturated, and within the limit
        bank, s = _bank_at(lib, params, B, state, rt, active)
        before = (bank.active, list(bank.set[0]), list(bank.set[1]))
        assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*bad))) == code
        assert (bank.active, list(bank.set[0]), list(bank.set[1])) == before  # nothing written, no switch
        u = rt()
        flags = lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), (rt * 2)(*x0), rt(r), ctypes.byref(u))
        raw = float(controller_step(d.controller, parametric=True)(x0, r, np.zeros(4), active)[3])
        want = min(max(raw, -1.5), 1.5)
        assert flags == (SATURATED if abs(raw) > 1.5 else 0)
        assert u.value == pytest.approx(want, rel=1e-5 if real == "float" else 1e-13), (x0, raw)
        # params_set, the same check: refused, the destination untouched.
        dst = params(*active)
        assert lib.lqrdob_params_set(ctypes.byref(dst), ctypes.byref(params(*bad))) == code
        assert list(dst) == list(params(*active))


@pytest.mark.parametrize("real", ["double", "float"])
def test_step_params_rejects_a_u_max_above_the_hard_limit_that_bypassed_the_checks(real):
    # A struct written directly (not through params_set or publish): the step refuses it as it refuses NaN.
    from codegen_support import REJECTED_PARAMS

    lib, np_, rt, d = _lib(real)
    params, _, state = _types(np_, rt)
    lib.lqrdob_step_params.restype = ctypes.c_uint32
    p = controller_parameters(d.controller).copy()
    s, u = state(), rt()
    lib.lqrdob_init(ctypes.byref(s))
    for u_max in (math.inf, 2.5):
        p[-1] = u_max
        flags = lib.lqrdob_step_params(
            ctypes.byref(s), ctypes.byref(params(*p)), (rt * 2)(0.3, 0.0), rt(1.0), ctypes.byref(u)
        )
        assert flags == REJECTED_PARAMS and u.value == 0.0  # held: the output after init


def _harness(tmp_path, real, cc):
    gen = tmp_path / f"gen-{real}"
    generate(design_of(U_MAX, 0), gen, options=CodegenOptions(real=real, params=True), vectors=False)
    exe = tmp_path / f"retune-{real}-{cc}"
    run(
        [
            cc,
            "-std=c99",
            "-D_POSIX_C_SOURCE=200809L",
            *STRICT,
            "-Wstrict-prototypes",
            "-Wmissing-prototypes",
            "-O2",
            "-I",
            gen,
            HARNESS,
            gen / "lqrdob.c",
            "-o",
            exe,
        ]
    )
    return exe


def _counts(exe, mode, seconds=1.5, period_us=100):
    out = run([exe, mode, seconds, period_us], timeout=60).stdout
    m = re.fullmatch(r"steps (\d+) torn (\d+) a (\d+) b (\d+) publishes (\d+)\n", out)
    assert m, out
    return dict(zip(("steps", "torn", "a", "b", "publishes"), map(int, m.groups())))


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
def test_a_timer_signal_stepping_while_main_publishes_never_sees_a_torn_set(tmp_path, real, cc):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")
    c = _counts(_harness(tmp_path, real, cc), "bank")
    assert c["steps"] > 2000 and c["publishes"] > 100 * c["steps"]  # the step landed amid publishes
    assert c["a"] > 0 and c["b"] > 0  # both sets were in force
    assert c["torn"] == 0, c


def test_the_old_params_set_path_tears_under_the_same_timer(tmp_path):
    # What the bank fixes, measured by the same harness: the check above can fail.
    c = _counts(_harness(tmp_path, "double", "gcc"), "direct")
    assert c["torn"] > 0, c


IRQ_HARNESS = Path(__file__).parent / "c" / "retune_irq.c"
PIL = Path(__file__).resolve().parents[1] / "codegen" / "pil"
_QEMU_TOOLS = ("arm-none-eabi-gcc", "qemu-system-arm")


# Virtual time from the instruction count (8 ns each): SysTick fires at an exact instruction, anywhere in a
# publish or a step (without it QEMU took interrupts between its translated blocks only and never landed
# one amid main's publish: busy stayed 0 in two-publishers), and a run is the same every time.
ICOUNT = ("-icount", "shift=3")
QEMU_MODES = ("step-irq", "publish-irq", "two-publishers", "direct")  # RETUNE_MODE 0..3 of tests/c/retune_modes.h


def _qemu_counts(tmp_path, mode: str, mutate=None):
    """The counts of tests/c/retune_irq.c in ``mode`` (tests/c/retune_modes.h), the float M4F build on QEMU;
    ``mutate = (old, new)``: with one protection taken out of the generated C."""
    gen = tmp_path / "gen-m4f"
    if not (gen / "lqrdob.c").exists():
        generate(design_of(U_MAX, 0), gen, options=CodegenOptions(target="cortex-m4f", params=True), vectors=False)
    src = gen / "lqrdob.c"
    if mutate is not None:
        text = src.read_text()
        assert text.count(mutate[0]) == 1, mutate[0]
        src = tmp_path / "mutated.c"
        src.write_text(text.replace(*mutate))
    elf = tmp_path / f"retune-{mode}-{mutate is not None}.elf"
    run(
        [
            "arm-none-eabi-gcc",
            "-std=c99",
            *STRICT,
            "-O2",
            *(gen / "lqrdob.flags").read_text().split(),
            "-I",
            gen,
            f"-DRETUNE_MODE={QEMU_MODES.index(mode)}",
            "--specs=rdimon.specs",
            "-nostartfiles",
            f"-T{PIL / 'pil.ld'}",
            PIL / "startup.c",
            IRQ_HARNESS,
            src,
            "-o",
            elf,
        ]
    )
    cmd = [
        "qemu-system-arm",
        "-M",
        "mps2-an386",
        "-nographic",
        "-monitor",
        "none",
        "-semihosting",
        *ICOUNT,
        "-kernel",
        elf,
    ]
    out = run(cmd, timeout=120).stdout
    keys = ("steps", "torn", "a", "b", "held", "publishes", "busy", "preempted")
    m = re.search(" ".join(f"{k} (\\d+)" for k in keys), out)
    assert m, out
    counts = dict(zip(keys, map(int, m.groups())))
    print(mode, counts)
    return counts


@pytest.mark.skipif(any(shutil.which(t) is None for t in _QEMU_TOOLS), reason="arm-none-eabi-gcc and QEMU needed")
def test_in_qemu_no_step_is_torn_in_any_interleaving_and_the_unprotected_path_tears(tmp_path):
    # The Cortex-M4F float build under QEMU's mps2-an386, its SysTick interrupt the timer interrupt, in
    # the modes of the host harness (tests/test_codegen_interleave.py), judged by the same code.
    # (1) the step in the interrupt, main publishing: the step preempts publishes.
    c = _qemu_counts(tmp_path, "step-irq")
    assert c["steps"] >= 5000 and c["a"] > 0 and c["b"] > 0 and c["publishes"] > 10 * c["steps"], c
    assert c["torn"] == 0 and c["busy"] == 0, c
    # (2) the step in main, two publishes per interrupt: publishes preempt the step.
    c = _qemu_counts(tmp_path, "publish-irq")
    assert c["preempted"] > 1000 and c["a"] > 0 and c["b"] > 0, c
    assert c["torn"] == 0 and c["busy"] == 0, c
    # (3) main and the interrupt both publish (and step): the interrupt's publish finds main's under way.
    c = _qemu_counts(tmp_path, "two-publishers")
    assert c["preempted"] > 1000 and c["busy"] > 0 and c["a"] > 0 and c["b"] > 0, c
    assert c["torn"] == 0, c
    # (4) the unprotected lqrdob_params_set path under the same interrupt tears: the check can fail;
    # so do the bank without its seq check, and without its busy test (as on the host).
    c = _qemu_counts(tmp_path, "direct")
    assert c["torn"] > 0, c
    c = _qemu_counts(tmp_path, "publish-irq", mutate=("if (*seq == before) {", "(void)before; {"))
    assert c["torn"] > 0, c
    c = _qemu_counts(tmp_path, "two-publishers", mutate=("(status == LQRDOB_PARAMS_OK) && (*busy != 0u)", "0"))
    assert c["torn"] > 0 and c["busy"] == 0, c


@pytest.mark.parametrize("real", ["double", "float"])
def test_rearm_bank_clears_the_latch_with_the_set_in_force(real):
    lib, np_, rt, d = _lib(real)
    params, B, state = _types(np_, rt)
    bank, s = B(), state()
    lib.lqrdob_params_bank_init(ctypes.byref(bank))
    lib.lqrdob_init(ctypes.byref(s))
    lib.lqrdob_step_bank.restype = ctypes.c_uint32
    nan, u = (rt * 2)(math.nan, 0.0), rt()
    for _ in range(50):  # the default fault counter: 50 rejections in a row latch
        flags = lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), nan, rt(0.0), ctypes.byref(u))
    assert flags & 16 and lib.lqrdob_faulted(ctypes.byref(s)) == 1
    # Published: a set whose u_max is 0.5 V. Re-armed with an applied 1.5 V: held at the limit in force.
    low = controller_parameters(d.controller).copy()
    low[-1] = 0.5
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*low))) == 0
    x = (rt * 2)(0.01, 0.0)
    assert lib.lqrdob_rearm_bank(ctypes.byref(s), ctypes.byref(bank), x, rt(1.5)) == 0
    assert lib.lqrdob_faulted(ctypes.byref(s)) == 0
    assert (
        lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), (rt * 2)(math.nan, 0.0), rt(0.0), ctypes.byref(u))
        == 2
    )
    assert u.value == 0.5  # the held output after re-arm is the applied one, within the u_max in force
