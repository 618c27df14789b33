"""Retuning under any interleaving on one core (issue 32, item 5): the bank's seqlock and busy flag.

``tests/c/retune_interleave.c`` runs a ``--params`` build under a SIGALRM interval timer in four modes
(the step in the handler with main publishing; the step in main with the handler publishing twice per
interrupt; main and the handler both publishing and stepping; the unprotected ``lqrdob_params_set``).
Every step is judged by its whole result, the output and every field of the next state, against the
step run on each whole set alone (two structs no one writes), or against the documented hold. The
checks can fail: the unprotected path tears under the same timer, and so does the bank with its seq
check or its busy test taken out of the generated C.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
from pathlib import Path

import pytest
from codegen_support import STRICT, U_MAX, design_of, fresh_sil_cache, run  # noqa: F401  (autouse fixture)

from lqrdob_casadi._build import build_library
from lqrdob_casadi.ccode import CodegenOptions, generate, render
from lqrdob_casadi.symbolic import controller_parameters

HARNESS = Path(__file__).parent / "c" / "retune_interleave.c"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed")
FLAG_PARAMS_BUSY, FAULT = 32, 16
PARAMS_BUSY, REARM_BUSY = -4, -2
SEQ_CHECK = "if (*seq == before) {"
BUSY_TEST = "(status == LQRDOB_PARAMS_OK) && (*busy != 0u)"


def _harness(tmp_path, real="double", cc="gcc", defines=(), mutate=None):
    gen = tmp_path / f"gen-{real}"
    if not (gen / "lqrdob.c").exists():
        generate(design_of(U_MAX, 0), gen, options=CodegenOptions(real=real, params=True), vectors=False)
    src = gen / "lqrdob.c"
    if mutate is not None:  # the generated C with one protection taken out (the check must then fail)
        old, new = mutate
        text = src.read_text()
        assert text.count(old) == 1, old
        src = tmp_path / f"mutated-{len(list(tmp_path.glob('mutated-*')))}.c"
        src.write_text(text.replace(old, new))
    exe = tmp_path / f"interleave-{real}-{cc}-{len(list(tmp_path.glob('interleave-*')))}"
    flags = ["-std=c99", "-D_POSIX_C_SOURCE=200809L", *STRICT, "-Wstrict-prototypes", "-Wmissing-prototypes", "-O2"]
    run([cc, *flags, *defines, "-I", gen, HARNESS, src, "-o", exe])
    return exe


def _counts(exe, mode, seconds=1.5, period_us=100):
    out = run([exe, mode, seconds, period_us], timeout=60).stdout
    keys = ("steps", "torn", "a", "b", "held", "publishes", "busy", "preempted")
    m = re.fullmatch(" ".join(f"{k} (\\d+)" for k in keys) + "\n", out)
    assert m, out
    return dict(zip(keys, map(int, m.groups())))


@pytest.mark.parametrize(
    "cc, real",
    [("gcc", "double"), ("clang", "double"), ("gcc", "float")],
    ids=["gcc-double", "clang-double", "gcc-float"],
)
def test_no_step_is_torn_in_any_of_the_three_interleavings(tmp_path, cc, real):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")
    exe = _harness(tmp_path, real, cc)
    # (1) the step in the handler, main publishing: the step preempts publishes.
    c = _counts(exe, "step-irq")
    assert c["steps"] > 2000 and c["publishes"] > 100 * c["steps"] and c["a"] > 0 and c["b"] > 0, c
    assert c["torn"] == 0 and c["busy"] == 0, c
    # (2) the step in main, two publishes per interrupt: publishes preempt the step.
    c = _counts(exe, "publish-irq")
    assert c["preempted"] > 2000 and c["a"] > 0 and c["b"] > 0, c
    assert c["torn"] == 0 and c["busy"] == 0, c
    # (3) main and the handler both publish (and step): the handler's publish finds main's under way.
    c = _counts(exe, "two-publishers")
    assert c["preempted"] > 2000 and c["busy"] > 0 and c["a"] > 0 and c["b"] > 0, c
    assert c["torn"] == 0, c


def test_the_unprotected_path_tears_under_the_same_timer(tmp_path):
    # (4) lqrdob_params_set on the struct the step reads, two writes per interrupt: what the bank prevents.
    c = _counts(_harness(tmp_path), "direct", seconds=2)
    assert c["torn"] > 0 and c["held"] == 0, c


def test_with_one_copy_allowed_a_step_preempted_mid_copy_holds_and_says_so(tmp_path):
    # LQRDOB_BANK_TRIES=1: no second copy, so a publish amid the copy shows as a hold, never as a tear.
    c = _counts(_harness(tmp_path, defines=["-DLQRDOB_BANK_TRIES=1"]), "publish-irq", seconds=2)
    assert c["held"] > 0 and c["torn"] == 0, c


def test_without_the_seq_check_publishes_preempting_the_step_tear_it(tmp_path):
    c = _counts(_harness(tmp_path, mutate=(SEQ_CHECK, "(void)before; {")), "publish-irq", seconds=2)
    assert c["torn"] > 0, c


def test_without_the_busy_test_two_publishers_tear_the_set(tmp_path):
    c = _counts(_harness(tmp_path, mutate=(BUSY_TEST, "0")), "two-publishers", seconds=2)
    assert c["torn"] > 0 and c["busy"] == 0, c


def _lib(tries=None, *, every_copy_torn=False):
    code = render(design_of(U_MAX, 0), CodegenOptions(params=True))
    files = dict(code.files)
    if every_copy_torn:  # as if a publish ran amid every copy: seq is never the one read before it
        torn = files["lqrdob.c"].replace("if (*seq == before) {", "if (*seq == (before + 1u)) {")
        assert torn != files["lqrdob.c"]
        files["lqrdob.c"] = torn
    extra = () if tries is None else (f"-DLQRDOB_BANK_TRIES={tries}",)
    name = f"interleave_{tries}{'_torn' if every_copy_torn else ''}"
    lib, _ = build_library(files, name=name, cflags=("-std=c99", "-O2", "-fPIC", *extra))
    np_ = int(re.search(r"#define LQRDOB_NP (\d+)", code.files["lqrdob.h"]).group(1))
    params = ctypes.c_double * np_

    class Bank(ctypes.Structure):
        _fields_ = [
            ("set", params * 2),
            ("active", ctypes.c_uint32),
            ("seq", ctypes.c_uint32),
            ("busy", ctypes.c_uint32),
        ]

    lib = ctypes.CDLL(str(lib))
    lib.lqrdob_step_bank.restype = ctypes.c_uint32
    return lib, params, Bank


def test_a_publish_that_finds_another_under_way_returns_busy_and_changes_nothing():
    lib, params, Bank = _lib()
    bank = Bank()
    lib.lqrdob_params_bank_init(ctypes.byref(bank))
    assert (bank.active, bank.seq, bank.busy) == (0, 0, 0)
    p = controller_parameters(design_of(U_MAX, 0).controller)
    cand = params(*(p * 1.1))
    cand[len(p) - 1] = p[-1]
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(cand)) == 0
    assert (bank.active, bank.seq, bank.busy) == (1, 2, 0)  # +2 per completed publish, the flag cleared
    before = bytes(bank)
    bank.busy = 1  # as a preempted publish leaves it
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(params(*p))) == PARAMS_BUSY
    bank.busy = 0
    assert bytes(bank) == before
    bad = params(*p)
    bad[0] = math.nan  # the parameter check still comes first
    bank.busy = 1
    assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(bad)) == -1


def test_a_step_that_cannot_copy_a_whole_set_holds_the_output_and_the_state():
    # Every copy torn (the seq test mutated), after the most copies the macro allows: the hold path,
    # deterministically.
    from lqrdob_casadi.ccode.generate import MAX_BANK_TRIES

    lib, _, Bank = _lib(tries=MAX_BANK_TRIES, every_copy_torn=True)
    ns = int(
        re.search(
            r"#define LQRDOB_NS (\d+)", render(design_of(U_MAX, 0), CodegenOptions(params=True)).files["lqrdob.h"]
        ).group(1)
    )
    flags_at = 8 * (ns + 3) + 8  # s[NS], u, d_hat, u_raw (doubles), then n_rejected, fault_level, flags, armed

    class State(ctypes.Structure):
        _fields_ = [("real", ctypes.c_double * (ns + 3)), ("word", ctypes.c_uint32 * 4)]

    bank, s, u = Bank(), State(), ctypes.c_double()
    lib.lqrdob_params_bank_init(ctypes.byref(bank))
    lib.lqrdob_init(ctypes.byref(s))
    s.real[ns] = 0.7  # a last output to hold
    x, r = (ctypes.c_double * 2)(0.01, 0.0), ctypes.c_double(0.2)
    before = bytes(s)
    assert lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), x, r, ctypes.byref(u)) == FLAG_PARAMS_BUSY
    assert u.value == 0.7 and s.word[2] == FLAG_PARAMS_BUSY
    after = bytes(s)
    assert after[:flags_at] == before[:flags_at] and after[flags_at + 4 :] == before[flags_at + 4 :]  # not counted
    s.word[3] = 0  # latched: the hold says so too
    assert lib.lqrdob_step_bank(ctypes.byref(s), ctypes.byref(bank), x, r, ctypes.byref(u)) == FLAG_PARAMS_BUSY | FAULT
    assert lib.lqrdob_rearm_bank(ctypes.byref(s), ctypes.byref(bank), x, ctypes.c_double(0.0)) == REARM_BUSY
    assert lib.lqrdob_faulted(ctypes.byref(s)) == 1
