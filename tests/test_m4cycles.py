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
#   vldr 2 | vldr 1..2 (pipelined) | vadd 1 | vmul 1 | vdiv 14 | vldr (literal) 2 | vstr 1..2 (after vldr)
#   movs 1 | cmp 1 | beq not taken 1 | b taken 1+P | bx lr 1+P
#   lo = 2+1+1+1+14+2+1+1+1+1+2+2 = 29, hi = 2+2+1+1+14+2+2+1+1+1+4+4 = 35; 12 instructions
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
typedef struct { tst_real s[1]; } tst_state; /* cycles_main writes s[0] for its overflow case */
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
    assert (common["cycles_lo"], common["cycles_hi"], common["instructions"]) == (29, 35, 12)
    assert common["flags"] == 0 and common["path_as_named"]
    # It always returns 0: the other cases did not take their paths and are not the worst case.
    assert not any(res["cases"][c]["path_as_named"] for c in ("saturated", "rejected_input", "rejected_result"))
    assert res["worst"] == {"case": "common", "cycles_lo": 29, "cycles_hi": 35}
    assert (
        res["code"]["literal_pool_words"] == 1 and res["code"]["instructions_static"] == 13
    )  # tst_step only (executed)


@needs_tools
def test_generated_and_same_contract_steps(tmp_path):
    from benchmarks.design_header import design_header
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.design import design
    from lqrdob_casadi.model.config import load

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
    assert res["ratio"]["common"]["lo"] > 0
