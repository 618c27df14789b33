"""codegen/m4cycles.py: the Cortex-M4 prices it charges, and the paths it follows on QEMU.

The expected cycle counts are worked out by hand from the ARM Cortex-M4 Technical Reference Manual's
tables (3-1: integer instructions, 7-1: FPU), not read from the tool.
"""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _load():
    spec = importlib.util.spec_from_file_location("m4cycles", REPO / "codegen" / "m4cycles.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["m4cycles"] = mod
    spec.loader.exec_module(mod)
    return mod


m4 = _load()
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-objdump", "arm-none-eabi-nm", "qemu-system-arm")
_missing = [t for t in TOOLS if shutil.which(t) is None]
needs_tools = pytest.mark.skipif(bool(_missing), reason=f"not installed: {', '.join(_missing)}")


def insn(mnemonic, operands="", addr=0, size=4):
    return m4.Insn(addr, size, mnemonic, operands, "f")


@pytest.mark.parametrize(
    ("mnemonic", "operands", "cycles"),
    [
        ("vadd.f32", "s0, s1, s2", (1, 1)),  # TRM 7-1: VADD.F32 1
        ("vmul.f32", "s0, s1, s2", (1, 1)),
        ("vsub.f32", "s15, s15, s15", (1, 1)),
        ("vcmpe.f32", "s0, s1", (1, 1)),
        ("vmrs", "APSR_nzcv, fpscr", (1, 1)),
        ("vdiv.f32", "s0, s1, s2", (14, 14)),  # VDIV 14
        ("vsqrt.f32", "s0, s1", (14, 14)),
        ("vmla.f32", "s0, s1, s2", (3, 3)),  # VMLA 3
        ("vfma.f32", "s0, s1, s2", (3, 3)),  # VFMA 3
        ("vmov", "r0, r1, s0, s1", (2, 2)),  # two core registers: 2
        ("vmov", "s0, r1", (1, 1)),
        ("push", "{r4, r5, lr}", (4, 4)),  # 1 + N
        ("pop", "{r4, r5, pc}", (5, 7)),  # 1 + N + P, P = 1..3
        ("vpush", "{s16-s19}", (5, 5)),  # 1 + N
        ("vpush", "{d8-d13}", (13, 13)),  # 6 doubles are 12 singles: 1 + 12 (the +12 of tip-tilt's push and pop)
        ("vpop", "{d8}", (3, 3)),  # 1 + 2
        ("vldmia", "r0, {d0-d1}", (5, 5)),
        ("ldr", "r3, [pc, #48]", (2, 3)),  # PC-relative: 2, and "may add a cycle" (TRM 3.3.2) at hi
        ("vldr", "s15, [pc, #80]", (2, 3)),
        ("ldrd", "r0, r1, [pc, #8]", (3, 4)),
        ("ldrd", "r0, r1, [r2]", (3, 3)),
        ("strd", "r1, r0, [r3, #28]", (3, 3)),  # 1 + N
        ("bl", "1f0 <lqrdob_core>", (2, 4)),  # 1 + P
        ("bx", "lr", (2, 4)),
        ("movs", "r0, #2", (1, 1)),
        ("movne", "r0, #1", (1, 1)),  # in an IT block
        ("adds.w", "r1, r1, #1", (1, 1)),
        ("ite", "ne", (0, 1)),
        ("sdiv", "r0, r1, r2", (2, 12)),
    ],
)
def test_prices_are_the_manuals(mnemonic, operands, cycles):
    assert m4.price(insn(mnemonic, operands), taken=mnemonic in ("bl", "bx", "pop"), prev=None) == cycles


def test_branches_loads_and_pipelining():
    assert m4.price(insn("bne.n", "1a0"), taken=True, prev=None) == (2, 4)
    assert m4.price(insn("bne.n", "1a0"), taken=False, prev=None) == (1, 1)
    assert m4.price(insn("cbnz", "r0, 1a0"), taken=False, prev=None) == (1, 1)
    ld = insn("ldr", "r3, [r0, #28]")
    assert m4.price(ld, taken=False, prev=None) == (2, 2)
    assert m4.price(insn("vldr", "s14, [r4, #16]"), taken=False, prev=ld) == (1, 2)  # neighbours pipeline
    assert m4.price(insn("ldr", "r2, [r3, #4]"), taken=False, prev=ld) == (2, 2)  # needs r3 from ld
    assert m4.price(insn("ldr", "pc, [sp], #4"), taken=True, prev=None) == (3, 5)  # 2 + P


def test_double_precision_and_unknown_instructions_are_errors():
    with pytest.raises(m4.M4CyclesError, match="double precision"):
        m4.price(insn("vadd.f64", "d0, d1, d2"), taken=False, prev=None)
    with pytest.raises(m4.M4CyclesError, match="no Cortex-M4 timing"):
        m4.price(insn("wfi"), taken=False, prev=None)


def test_objdump_literal_pool_is_data():
    text = (
        "000000d8 <f>:\n"
        "      d8:\tedd1 7a00 \tvldr\ts15, [r1]\n"
        "      dc:\tb530      \tpush\t{r4, r5, lr}\n"
        "      de:\tbf00      \tnop\n"
        "      e0:\t3f800000 \t.word\t0x3f800000\n"
    )
    d = m4.parse_objdump(text)
    assert [(a, i.size, i.data) for a, i in sorted(d.items())] == [
        (0xD8, 4, False),
        (0xDC, 2, False),
        (0xDE, 2, False),
        (0xE0, 4, True),
    ]
    with pytest.raises(m4.M4CyclesError, match="literal-pool word"):
        m4.count_path([0xD8, 0xE0], d)


def test_segments_cut_at_entry_and_return():
    pcs = [0x10, 0x12, 0x100, 0x104, 0x200, 0x108, 0x14, 0x100, 0x104, 0x16]
    assert m4.segments(pcs, 0x100, (0x10, 0x20)) == [[0x100, 0x104, 0x200, 0x108], [0x100, 0x104]]


# A step in assembly whose path and price are worked out by hand (TRM, P = 1 .. 3):
#   vldr 2 | vldr 1..2 (pipelined) | vadd 1 | vmul 1 | vdiv 14 | vldr (literal) 2..3 | vstr 1..2 (after vldr)
#   movs 1 | cmp 1 | beq not taken 1 | b taken 1+P | bx lr 1+P
#   lo = 2+1+1+1+14+2+1+1+1+1+2+2 = 29, hi = 2+2+1+1+14+3+2+1+1+1+4+4 = 36; 12 instructions
ASM = r"""
    .syntax unified
    .thumb
    .text
    .global tst_step
    .type tst_step, %function
    .align 2
tst_step:
    vldr s1, [r1]
    vldr s2, [r1, #4]
    vadd.f32 s0, s0, s1
    vmul.f32 s0, s0, s2
    vdiv.f32 s0, s0, s1
    vldr s3, .Lone
    vstr s0, [r2]
    movs r0, #0
    cmp r0, #1
    beq 1f
    b 2f
1:  nop
2:  bx lr
    .align 2
.Lone:
    .word 0x3f800000
    .size tst_step, .-tst_step

    .global tst_init
    .type tst_init, %function
tst_init:
    bx lr
    .size tst_init, .-tst_init
"""
HEADER = """
typedef float tst_real;
#define TST_NX 2
typedef struct { tst_real s[3]; } tst_state; /* cycles_main writes s[0] and s[NX] for its overflow cases */
void tst_init(tst_state *s);
int tst_step(tst_state *s, const tst_real x[TST_NX], tst_real r, tst_real *u);
"""


@needs_tools
def test_hand_priced_assembly_step(tmp_path):
    (tmp_path / "tst.h").write_text(HEADER)
    (tmp_path / "tst_step.S").write_text(ASM)
    elf = m4.build_elf([tmp_path / "tst_step.S"], [tmp_path], "tst", tmp_path / "tst.elf")
    res = m4.trace_elf(elf, "tst")
    common = res["cases"]["common"]
    assert (common["cycles_lo"], common["cycles_hi"], common["instructions"]) == (29, 36, 12)
    assert common["flags"] == 0 and common["path_as_named"]
    # It always returns 0: the other cases did not take their paths and are not the worst case.
    others = ("saturated", "rejected_input", "rejected_result", "sum_overflow")
    assert not any(res["cases"][c]["path_as_named"] for c in others)
    assert res["worst_traced"] == {"case": "common", "cycles_lo": 29, "cycles_hi": 36}
    # Every path: beq taken -> nop -> bx costs the same 36 at hi as the path run (4 + 1 + 4 = 1 + 4 + 4).
    w = res["worst"]
    assert (w["cycles_hi"], w["branches_enumerated"]) == (36, 1) and w["cycles_lo"] == 29
    assert (
        res["code"]["literal_pool_words"] == 1 and res["code"]["instructions_static"] == 13
    )  # tst_step only (executed)


def _insns(rows):
    return {a: m4.Insn(a, size, mn, ops, fn) for a, size, mn, ops, fn in rows}


def test_the_static_worst_path_follows_every_branch_both_ways_and_into_callees():
    # Worked by hand (TRM, hi prices: taken branch 1 + 3, bx lr 1 + 3, vdiv 14, bl 1 + 3):
    #   f: cmp; beq skip; bl g; vdiv; bx lr  | skip: bx lr       g: vmul; bx lr
    #   not taken: 1 + 1 + (4 + 1 + 4) + 14 + 4 = 29, 7 instructions; taken: 1 + 4 + 4 = 9.
    insns = _insns(
        [
            (0x0, 2, "cmp", "r0, #0", "f"),
            (0x2, 2, "beq.n", "e <f+0xe>", "f"),
            (0x4, 4, "bl", "20 <g>", "f"),
            (0x8, 4, "vdiv.f32", "s0, s0, s1", "f"),
            (0xC, 2, "bx", "lr", "f"),
            (0xE, 2, "bx", "lr", "f"),
            (0x20, 4, "vmul.f32", "s0, s0, s0", "g"),
            (0x24, 2, "bx", "lr", "g"),
        ]
    )
    w = m4.static_worst(insns, "f")
    assert (w["cycles_hi"], w["instructions"], w["branches_enumerated"]) == (29, 7, 1)
    assert w["path"] == [0x0, 0x2, 0x4, 0x20, 0x24, 0x8, 0xC] and w["functions"] == ["f", "g"]
    # The same with the costly arm on the taken side: the search must take it there too.
    # Taken: 1 + 4 + 14 + 14 + 4 = 37 > 29.
    insns[0xE] = m4.Insn(0xE, 4, "vsqrt.f32", "s0, s0", "f")
    insns[0x12] = m4.Insn(0x12, 4, "vsqrt.f32", "s0, s0", "f")
    insns[0x16] = m4.Insn(0x16, 2, "bx", "lr", "f")
    w = m4.static_worst(insns, "f")
    assert w["cycles_hi"] == 37 and w["path"] == [0x0, 0x2, 0xE, 0x12, 0x16]
    # A loop needs a trip count: refused, not under-counted.
    loop = _insns([(0x0, 2, "subs", "r0, #1", "h"), (0x2, 2, "bne.n", "0 <h>", "h"), (0x4, 2, "bx", "lr", "h")])
    with pytest.raises(m4.M4CyclesError, match="a loop"):
        m4.static_worst(loop, "h")


def test_the_interrupt_figure_adds_entry_exit_lazy_fp_stacking_and_flash_wait_states():
    insns = _insns(
        [
            (0x0, 2, "push", "{r4, lr}", m4.ISR_HANDLER),
            (0x2, 4, "bl", "20 <s>", m4.ISR_HANDLER),
            (0x6, 2, "pop", "{r4, pc}", m4.ISR_HANDLER),
            (0x20, 4, "vldr", "s0, [pc, #8]", "s"),
            (0x24, 2, "bx", "lr", "s"),
        ]
    )
    # hi: push 1 + 2, bl 4, vldr (literal) 2 + 1, bx 4, pop 1 + 2 + 3 = 20; lines entered: 0x0, 0x20, the
    # return address 0x6 fetched anew: 3; 1 word read from flash (the PC-relative load); 1 vector read.
    zero = m4.isr_cycles(insns, flash_wait=0)
    assert zero["handler_cycles_hi"] == 20 and zero["cycles_hi"] == 12 + 17 + 20 + 10 + 17
    assert zero["cycles_lo"] == 12 + zero["handler_cycles_lo"] + 10
    five = m4.isr_cycles(insns, flash_wait=5)
    assert five["flash"] == {"lines": 3, "pc_relative_loads": 1, "flash_load_words": 1, "vector_reads": 1}
    assert five["cycles_hi"] == zero["cycles_hi"] + 5 * (3 + 1 + 1)


def test_flash_loads_place_rodata_ram_and_unknown_bases():
    # r3 <- a literal-pool address in .rodata (0x400: flash), r2 <- a RAM address (0x20000010), r0 an
    # argument nobody placed: the .rodata load and the unknown-base load are charged, the RAM one and
    # the stack one are not; the literal loads themselves read flash.
    insns = _insns(
        [
            (0x0, 2, "ldr", "r3, [pc, #8]", "f"),
            (0x2, 2, "ldr", "r2, [pc, #8]", "f"),
            (0x4, 4, "vldr", "s0, [r3, #4]", "f"),
            (0x8, 4, "vldr", "s1, [r2]", "f"),
            (0xC, 2, "ldr", "r1, [r0, #4]", "f"),
            (0xE, 2, "ldr", "r1, [sp, #4]", "f"),
            (0x10, 2, "bx", "lr", "f"),
        ]
    )
    insns[0x14] = m4.Insn(0x14, 4, ".word", "0x00000400", "f", True)
    insns[0x18] = m4.Insn(0x18, 4, ".word", "0x20000010", "f", True)
    # Thumb literal address: Align(address + 4, 4) + imm.
    insns[0x0] = m4.Insn(0x0, 2, "ldr", "r3, [pc, #16]", "f")  # (0 + 4) + 16 = 0x14
    insns[0x2] = m4.Insn(0x2, 2, "ldr", "r2, [pc, #20]", "f")  # align(2 + 4, 4) = 4, + 20 = 0x18
    loads = m4.flash_loads(insns, "f")
    assert loads == {0x0: 1, 0x2: 1, 0x4: 1, 0x8: 0, 0xC: 1, 0xE: 0}
    # In the search: W per line entered (0x0-0xF, 0x10: 2) and per flash word (4).
    w = m4.static_worst(insns, "f", flash_wait=2)
    assert w["flash"] == {"lines": 2, "pc_relative_loads": 2, "flash_load_words": 4}
    assert w["cycles_hi"] == m4.static_worst(insns, "f")["cycles_hi"] and w["flash_cycles_hi"] == 2 * (2 + 4)


def test_the_search_with_wait_states_keeps_the_path_that_is_costliest_with_them():
    # Zero wait states: the fall-through arm is the worst (1 + 1 + 14 + 4 x 1 + 4 = 24 against the taken
    # arm's 1 + 4 + 14 + 4 = 23), in 2 flash lines; the taken arm's vsqrt straddles a line: 3 lines. With
    # W = 5 the taken arm is the worst, 23 + 15 = 38 against 24 + 10: the search must price the wait
    # states itself, not add them to the zero-wait path.
    insns = _insns(
        [
            (0x0, 2, "cmp", "r0, #0", "f"),
            (0x2, 2, "beq.n", "3e <f+0x3e>", "f"),
            (0x4, 4, "vsqrt.f32", "s0, s0", "f"),
            (0x8, 2, "nop", "", "f"),
            (0xA, 2, "nop", "", "f"),
            (0xC, 2, "nop", "", "f"),
            (0xE, 2, "nop", "", "f"),
            (0x10, 2, "bx", "lr", "f"),
            (0x3E, 4, "vsqrt.f32", "s0, s0", "f"),
            (0x42, 2, "bx", "lr", "f"),
        ]
    )
    zero = m4.static_worst(insns, "f")
    assert zero["cycles_hi"] == 24 and 0x3E not in zero["path"]
    w = m4.static_worst(insns, "f", flash_wait=5)
    assert w["path"] == [0x0, 0x2, 0x3E, 0x42] and w["flash"]["lines"] == 3
    assert (w["cycles_hi"], w["flash_cycles_hi"]) == (23, 15)


def test_the_static_search_is_not_recursive():
    # 20,000 instructions in a row: a recursive walk overflows Python's stack (tip-tilt-spectrum's RecursionError).
    n = 20000
    rows = [(2 * i, 2, "vadd.f32", "s0, s0, s1", "f") for i in range(n)] + [(2 * n, 2, "bx", "lr", "f")]
    w = m4.static_worst(_insns(rows), "f")
    assert w["cycles_hi"] == n + 4 and w["instructions"] == n + 1


@needs_tools
def test_generated_and_same_contract_steps(tmp_path):
    from benchmarks.design_header import design_header
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.model.config import load
    from lqrdob_casadi.synthesis.pipeline import design

    d = design(load(REPO / "codegen" / "paper-2V.toml"))
    generate(d, tmp_path / "gen", options=CodegenOptions(real="float"), vectors=False)
    (tmp_path / "d.h").write_text(design_header(d))
    res = m4.measure(tmp_path / "gen", design_header=tmp_path / "d.h")
    for who in ("generated", "hand_contract"):
        cases = res[who]["cases"]
        # The design has a limit: every case took the path it names.
        assert all(c["path_as_named"] for c in cases.values()), {k: c["flags"] for k, c in cases.items()}
        # A rejected input returns before any arithmetic; the overflow is found after all of it.
        assert cases["rejected_input"]["cycles_hi"] < cases["rejected_result"]["cycles_lo"]
        # Before the arithmetic: the fault test, two comparisons per input, the reject bookkeeping.
        assert cases["rejected_input"]["instructions"] < cases["common"]["instructions"] / 2
        assert res[who]["code"]["literal_pool_words"] > 0
        assert 0 < cases["common"]["cycles_lo"] <= cases["common"]["cycles_hi"] <= 3 * cases["common"]["instructions"]
    assert res["generated"]["functions"] == ["lqrdob_step"]  # the core is inlined: no call on any path
    for who in ("generated", "hand_contract"):
        r = res[who]
        # The reported worst bounds every path that was run, the overflow path included.
        assert all(c["cycles_hi"] <= r["worst"]["cycles_hi"] for c in r["cases"].values()), who
        assert r["worst"]["cycles_hi"] >= r["worst_traced"]["cycles_hi"] and r["worst"]["branches_enumerated"] > 5
        isr = r["isr"][0]
        assert isr["cycles_lo"] > r["worst"]["cycles_lo"] and isr["cycles_hi"] > r["worst"]["cycles_hi"] + 56
    assert res["ratio"]["common"]["lo"] > 0


@needs_tools
def test_the_two_axis_step_is_priced_on_every_path_and_calls_no_library(tmp_path):
    # The driver takes r[2], u[2] (PIL_NU from the header); the written-out rest leaves gcc no loop to
    # turn into memset, so the step calls nothing and the static bound covers every path.
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.model.tiptilt_config import load_preset_any
    from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

    d = design_tip_tilt(load_preset_any("tip-tilt"))
    generate(d, tmp_path / "gen", options=CodegenOptions(real="float"), vectors=False)
    res = m4.measure(tmp_path / "gen")
    g = res["generated"]
    assert res["nu"] == 2 and g["functions"] == ["lqrdob_step"]
    assert all(c["path_as_named"] for c in g["cases"].values()), {k: c["flags"] for k, c in g["cases"].items()}
    assert all(c["cycles_hi"] <= g["worst"]["cycles_hi"] for c in g["cases"].values())
    assert g["cases"]["rejected_input"]["cycles_hi"] < g["cases"]["common"]["cycles_lo"]
