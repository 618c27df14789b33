#!/usr/bin/env python3
"""Cortex-M4F cycles of one controller step: its disassembly, the path it executes, the M4's timings.

    python3 codegen/m4cycles.py GEN_DIR [--prefix lqrdob] [--design-header DIR/design.h]
                                [--fp-contract off|fast] [--json]

Standard library only (the tests import it; a firmware engineer runs it without the package).

Method (codegen/PIL.md has the why):

1. Build the float step for the Cortex-M4F (``arm-none-eabi-gcc -mcpu=cortex-m4 -mfpu=fpv4-sp-d16
   -mfloat-abi=hard -mthumb -O2``) with ``pil/cycles_main.c``, which calls it once per case
   (:data:`CASES`), and link it with ``pil/startup.c`` and ``pil/pil.ld`` for QEMU's mps2-an386.
   With ``--design-header``, build ``benchmarks/c/hand_contract.c`` (the hand-written step with the
   same contract) the same way.
2. Run the ELF on ``qemu-system-arm -M mps2-an386 -singlestep -d exec,nochain``: one trace line per
   executed instruction, with its address. QEMU only says which instructions ran; it says nothing
   about time.
3. Cut the trace from each entry of ``<prefix>_step`` to the first address back in ``main``: the
   executed path of that call, callees (the reject path's helpers) included, the caller's ``BL`` not.
4. Price every instruction of the path with :data:`TIMINGS`, from ``arm-none-eabi-objdump -d``:
   a conditional branch costs the taken price when the next executed address is not the next
   instruction. Literal-pool words (``.word`` in the disassembly) are data: counted as bytes, never
   executed (the tool fails if the trace ever lands on one).

5. The worst case is not one of the cases: :func:`static_worst` follows every conditional branch of
   the step both ways (and every call into its callee) over the disassembly, prices each path at
   ``hi`` and reports the costliest, which bounds every executed path, fuzzed or not (the cases are
   kept as ``worst_traced``). :func:`isr_cycles` does the same for ``TIMx_IRQHandler`` of
   ``pil/cycles_main.c`` (the step called as a timer interrupt calls it: the call's set-up included)
   and adds exception entry and return with lazy FP stacking (:data:`ISR_ENTRY` ...). The handler is
   codegen/README.md's ISR recipe: the re-arm branch is priced with the rest. With ``--flash-wait W``
   the search itself adds W stall cycles per flash line entered, per word a load may read from flash
   (:func:`flash_loads`: literal pools, ``.rodata``, unknown bases) and for the vector read.
6. ``--rows N`` checks the bound against the trace: the step on the first N rows of ``vectors.csv``
   (``pil/rows_main.c``), every call priced (:func:`trace_rows`); none may cost more.

Every count is a range: ``lo`` with the pipeline refill P = 1 and neighbouring loads/stores
pipelined, ``hi`` with P = 3 and no pipelining. The step's figures assume zero-wait-state memory
(the M4's flash accelerator hitting, or a TCM); the interrupt figure's ``hi`` adds the wait states.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "CASES",
    "TIMINGS",
    "Insn",
    "M4CyclesError",
    "build_elf",
    "main",
    "measure",
    "parse_objdump",
    "price",
    "segments",
    "static_worst",
    "trace_pcs",
    "trace_rows",
]

HERE = Path(__file__).resolve().parent
PIL = HERE / "pil"
HAND_CONTRACT = HERE.parent / "benchmarks" / "c" / "hand_contract.c"
ARCH = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2"]
CASES = ("common", "saturated", "rejected_input", "rejected_result", "sum_overflow")
# The flags each case must return for its path to be the one named (saturated: only with a limit;
# sum_overflow: accepted and limited, so only with a limit too).
EXPECTED_FLAGS = {"common": 0, "saturated": 1, "rejected_input": 2, "rejected_result": 4, "sum_overflow": 1}

# Cortex-M4 instruction timings, cycles. Source: ARM Cortex-M4 Technical Reference Manual (ARM DDI 0439),
# section 3.3 "Instruction set summary" (Table 3-1, cycle counts of the integer instructions) and
# section 7.2 "FPU instruction set" (Table 7-1, the FPv4-SP instructions). P is the pipeline refill of
# a taken branch, 1 to 3 cycles by the target's alignment and width; N the number of registers moved.
# (lo, hi) where the manual gives a range or the count depends on the neighbours (see price()).
TIMINGS = {
    "alu": (1, 1),  # MOV, ADD, SUB, CMP, AND, ORR, shifts, MOVW/MOVT, UXT*, BFI, ...: 1
    "mul": (1, 1),  # MUL: 1
    "mla": (1, 2),  # MLA, MLS: 1 (M4 single-cycle MAC) .. 2
    "div": (2, 12),  # SDIV, UDIV: 2 to 12 by the operands
    "ldst": (
        1,
        2,
    ),  # LDR/STR (any width): 2; 1 when it pipelines behind a neighbouring load/store; +1 at hi PC-relative
    "ldst2": (3, 3),  # LDRD, STRD: 1 + N = 3 (+1 at hi when PC-relative, LITERAL_EXTRA)
    "multi": None,  # LDM, STM, PUSH, POP: 1 + N (+ P when POP/LDM loads PC)
    "branch": None,  # B<c>, CBZ, CBNZ: 1 not taken, 1 + P taken
    "call": None,  # BL, BLX, BX: 1 + P
    "it": (0, 1),  # IT: 1, or 0 when folded into the preceding 16-bit instruction
    "nop": (1, 1),
    "vfp1": (1, 1),  # VADD, VSUB, VMUL, VNMUL, VABS, VNEG, VCMP(E), VCVT, VMOV, VMRS, VMSR .F32: 1
    "vmov2": (2, 2),  # VMOV of two core registers to/from two singles: 2
    "vmac": (3, 3),  # VMLA, VMLS, VNMLA, VNMLS, VFMA, VFMS, VFNMA, VFNMS: 3
    "vdiv": (14, 14),  # VDIV, VSQRT: 14
    "vldst": (1, 2),  # VLDR, VSTR: 2; 1 taken as pipelined behind a neighbouring load/store (as LDR/STR)
    "vmulti": None,  # VLDM, VSTM, VPUSH, VPOP: 1 + N singles (1 + 2N for N doubles: d8 is s16, s17)
}
P_RANGE = (1, 3)
# TRM 3.3.2 (load/store timings): "LDR [PC, #imm] ... may add a cycle because of contention with the
# fetch unit". Charged at hi on every PC-relative load (LDR, LDRD, VLDR literal), never at lo.
LITERAL_EXTRA = 1
# Exception entry and return on the Cortex-M4 at zero wait states (ARM Cortex-M4 TRM DDI 0439 and
# Application Note 298, "Cortex-M4(F) Lazy Stacking and Context Switching"): 12 cycles to stack the
# 8-word integer frame and fetch the vector, 10 to return; when the interrupted code had an active FP
# context (EXC_RETURN 0xFFFFFFE9, a 26-word, 104 B frame) the 17 words S0-S15 and FPSCR are stacked
# lazily, when the handler's first FP instruction executes, and unstacked on return: 17 cycles each.
ISR_ENTRY, ISR_EXIT, LAZY_FP_STACK, LAZY_FP_UNSTACK = 12, 10, 17, 17
# The vector read of exception entry: one word of the vector table, in flash (the stacking writes go to
# RAM, in parallel with it: TRM 5.5 / Definitive Guide 8.9), W stall cycles with W wait states.
ISR_VECTOR_READS = 1
ISR_HANDLER = "TIMx_IRQHandler"  # pil/cycles_main.c: the step called as an interrupt calls it
FLASH_LINE = 16  # bytes of one flash read (128-bit lines: STM32F4's flash interface, for example)

_CLASS = {}
for _cls, _names in {
    "alu": "mov mvn add sub rsb adc sbc and orr eor bic orn lsl lsr asr ror rrx cmp cmn tst teq movw movt adr addw "
    "subw uxtb uxth sxtb sxth uxtab uxtah sxtab sxtah ubfx sbfx bfi bfc clz rbit rev rev16 revsh neg ssat usat "
    "sel uadd8 usub8",
    "mul": "mul smull umull smlal umlal smulbb smulbt smultb smultt smlabb smulwb smulwt smmul",
    "mla": "mla mls",
    "div": "sdiv udiv",
    "ldst": "ldr ldrb ldrh ldrsb ldrsh str strb strh",
    "ldst2": "ldrd strd",
    "multi": "ldm ldmia ldmfd ldmdb stm stmia stmea stmdb stmfd push pop",
    "branch": "b cbz cbnz",
    "call": "bl blx bx",
    "nop": "nop",
    "vfp1": "vadd vsub vmul vnmul vabs vneg vcmp vcmpe vcvt vcvtr vmov vmrs vmsr",
    "vmac": "vmla vmls vnmla vnmls vfma vfms vfnma vfnms",
    "vdiv": "vdiv vsqrt",
    "vldst": "vldr vstr",
    "vmulti": "vldm vldmia vldmdb vstm vstmia vstmdb vpush vpop",
}.items():
    for _n in _names.split():
        _CLASS[_n] = _cls
_CONDS = {"eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le", "al"}


class M4CyclesError(Exception):
    """A tool is missing, a build or run failed, or the disassembly holds what the table cannot price."""


@dataclass(frozen=True)
class Insn:
    """One line of ``objdump -d``: an instruction, or a literal-pool word (``data``)."""

    addr: int
    size: int
    mnemonic: str
    operands: str
    function: str
    data: bool = False


def _classify(mnemonic: str) -> tuple[str, str]:
    """(class, base mnemonic) of an objdump mnemonic such as ``bne.n``, ``movne``, ``vadd.f32``."""
    m = mnemonic.lower()
    if m.endswith((".n", ".w")):
        m = m[:-2]
    base, _, types = m.partition(".")
    if "f64" in types.split("."):
        raise M4CyclesError(
            f"{mnemonic}: double precision, which the M4F's FPv4-SP does not have (soft-float calls or a double build?)"
        )
    if base.startswith("it") and set(base[2:]) <= {"t", "e"}:
        return "it", "it"
    candidates = [base]
    if len(base) > 2 and base[-2:] in _CONDS:
        candidates.append(base[:-2])  # condition in an IT block or on a branch
    for c in list(candidates):
        if c.endswith("s") and len(c) > 2:
            candidates.append(c[:-1])  # flag-setting ALU op (movs, adds, ...)
            if len(c) > 3 and c[-3:-1] in _CONDS:
                candidates.append(c[:-3])
    for c in candidates:
        if c in _CLASS:
            return _CLASS[c], c
    raise M4CyclesError(f"no Cortex-M4 timing for the instruction {mnemonic!r}: add it to TIMINGS with its source")


_FUNC = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_LINE = re.compile(r"^\s*([0-9a-f]+):\t([0-9a-f ]+?)\s*\t(\S+)\s*(.*)$")


def parse_objdump(text: str) -> dict[int, Insn]:
    """Every instruction and data word of ``objdump -d`` output (with raw bytes), by address."""
    out, fn = {}, ""
    for line in text.splitlines():
        m = _FUNC.match(line)
        if m:
            fn = m.group(2)
            continue
        m = _LINE.match(line)
        if not m:
            continue
        addr, raw, mnem, ops = int(m.group(1), 16), m.group(2).split(), m.group(3), m.group(4)
        size = sum(len(h) for h in raw) // 2
        data = mnem.startswith(".")  # .word / .short: literal pool
        out[addr] = Insn(addr, size, mnem, ops.split(";")[0].split("@")[0].strip(), fn, data)
    return out


def _reglist(ops: str) -> list[str]:
    m = re.search(r"\{([^}]*)\}", ops)
    if not m:
        return []
    regs = []
    for part in m.group(1).split(","):
        part = part.strip()
        a, _, b = part.partition("-")
        if b:  # r4-r7, s16-s31
            prefix = a.rstrip("0123456789")
            regs += [f"{prefix}{i}" for i in range(int(a[len(prefix) :]), int(b[len(prefix) :]) + 1)]
        elif part:
            regs.append(part)
    return regs


def _words_moved(insn: Insn) -> int:
    """The 32-bit words an LDM/STM/PUSH/POP/VLDM/VSTM/VPUSH/VPOP moves: its N in the TRM's 1 + N.

    A double register (``vpush {d8-d13}``) is two words: the FPU moves one single a cycle (TRM Table
    7-1: VLDM/VSTM/VPUSH/VPOP 1 + N for N singles, 1 + 2N for N doubles)."""
    return sum(2 if r.lower().startswith("d") else 1 for r in _reglist(insn.operands))


def pc_relative_load(insn: Insn) -> bool:
    """A load from a literal pool: ``ldr r3, [pc, #48]``, ``vldr s15, [pc, #80]``, ``ldrd r0, r1, [pc, #8]``."""
    if insn.data:
        return False
    cls, base = _classify(insn.mnemonic)
    loads = (cls in ("ldst", "ldst2") and base.startswith("ldr")) or (cls == "vldst" and base == "vldr")
    return loads and "[pc" in insn.operands.replace(" ", "").lower()


def _dest(insn: Insn) -> str:
    return insn.operands.split(",")[0].strip().lower()


def _address_regs(insn: Insn) -> set[str]:
    m = re.search(r"\[([^\]]*)\]", insn.operands)
    return {r.strip().lower() for r in m.group(1).split(",")} if m else set()


def price(insn: Insn, *, taken: bool, prev: Insn | None) -> tuple[int, int]:
    """(lo, hi) cycles of one executed instruction (see TIMINGS), given whether control left it for
    anything but the next instruction and the instruction executed before it."""
    cls, base = _classify(insn.mnemonic)
    p_lo, p_hi = P_RANGE
    if cls == "branch":
        return (1 + p_lo, 1 + p_hi) if taken else (1, 1)
    if cls == "call":
        return 1 + p_lo, 1 + p_hi
    if cls in ("multi", "vmulti"):
        n = _words_moved(insn)
        if n == 0:
            raise M4CyclesError(f"{insn.mnemonic} {insn.operands}: no register list")
        refill = "pc" in _reglist(insn.operands)
        return 1 + n + (p_lo if refill else 0), 1 + n + (p_hi if refill else 0)
    # TRM 3.3.2: a PC-relative load (LDR/LDRD/VLDR literal) may add a cycle (contention with the fetch).
    literal = LITERAL_EXTRA if pc_relative_load(insn) else 0
    if cls == "ldst2":
        lo, hi = TIMINGS["ldst2"]
        return lo, hi + literal
    if cls in ("ldst", "vldst"):
        if cls == "ldst" and base.startswith("ldr") and _dest(insn) == "pc":
            return 2 + p_lo, 2 + p_hi
        pipelined = prev is not None and not prev.data and _classify(prev.mnemonic)[0] in ("ldst", "vldst")
        # A load whose address needs the previous load's result waits for it.
        if pipelined and _classify(prev.mnemonic)[1].startswith("ldr") and _dest(prev) in _address_regs(insn):
            pipelined = False
        return (1 if pipelined else 2), 2 + literal
    if cls == "vfp1" and base == "vmov" and insn.operands.count(",") >= 2 and re.match(r"\s*(r\d|s\d)", insn.operands):
        regs = [r.strip() for r in insn.operands.split(",")]
        if sum(r.startswith("r") for r in regs) == 2:
            return TIMINGS["vmov2"]
    return TIMINGS[cls]


def trace_pcs(log: str) -> list[int]:
    """The addresses in QEMU's ``-d exec`` log (``Trace N: host [flags/PC/...] func``), in order."""
    return [int(m.group(1), 16) for m in re.finditer(r"^Trace \d+: \S+ \[[0-9a-f]+/([0-9a-f]+)/", log, re.MULTILINE)]


def segments(pcs: list[int], entry: int, caller: tuple[int, int]) -> list[list[int]]:
    """The executed paths of the calls: from each ``entry`` to the first address in ``caller``."""
    out, cur = [], None
    lo, hi = caller
    for pc in pcs:
        if cur is None:
            if pc == entry:
                cur = [pc]
        elif lo <= pc < hi:
            out.append(cur)
            cur = None
        else:
            cur.append(pc)
    if cur is not None:
        raise M4CyclesError("the trace ends inside a call of the step")
    return out


@dataclass
class PathCount:
    """Cycles and instructions of one executed path."""

    lo: int = 0
    hi: int = 0
    instructions: int = 0
    by_class: dict = field(default_factory=dict)
    functions: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "cycles_lo": self.lo,
            "cycles_hi": self.hi,
            "instructions": self.instructions,
            "by_class": dict(sorted(self.by_class.items())),
            "functions": self.functions,
        }


def count_path(path: list[int], insns: dict[int, Insn]) -> PathCount:
    """Price the executed instructions of ``path`` (addresses in execution order)."""
    pc_count = PathCount()
    prev = None
    for i, a in enumerate(path):
        insn = insns.get(a)
        if insn is None:
            raise M4CyclesError(f"the trace executed 0x{a:x}, which is not an instruction of the disassembly")
        if insn.data:
            raise M4CyclesError(f"the trace executed 0x{a:x}, a literal-pool word of {insn.function}")
        nxt = path[i + 1] if i + 1 < len(path) else None
        taken = nxt is None or nxt != a + insn.size  # the last one returns
        lo, hi = price(insn, taken=taken, prev=prev)
        pc_count.lo += lo
        pc_count.hi += hi
        pc_count.instructions += 1
        cls = _classify(insn.mnemonic)[0]
        pc_count.by_class[cls] = pc_count.by_class.get(cls, 0) + lo
        if insn.function not in pc_count.functions:
            pc_count.functions.append(insn.function)
        prev = insn
    return pc_count


_TARGET = re.compile(r"^(?:\w+,\s*)?([0-9a-f]+)\s+<([^>+]+)(?:\+0x([0-9a-f]+))?>")


def _branch_target(insn: Insn) -> tuple[int, str]:
    """(address, function) a direct branch or call goes to: ``bne.n 1a <f+0x1a>``, ``cbz r0, 3e <f+0x3e>``."""
    m = _TARGET.match(insn.operands)
    if not m:
        raise M4CyclesError(
            f"0x{insn.addr:x}: {insn.mnemonic} {insn.operands}: an indirect branch has no static target"
        )
    return int(m.group(1), 16), m.group(2)


def _returns(insn: Insn) -> bool:
    cls, base = _classify(insn.mnemonic)
    if cls == "call" and base == "bx":
        if insn.operands.strip().lower() != "lr":
            raise M4CyclesError(f"0x{insn.addr:x}: bx {insn.operands}: only bx lr (a return) is understood")
        return True
    if cls == "multi" and "pc" in _reglist(insn.operands):
        return True
    return cls == "ldst" and base.startswith("ldr") and _dest(insn) == "pc"


def _conditional(insn: Insn) -> bool:
    """Whether an instruction carries a condition (in an IT block, or a conditional branch)."""
    m = insn.mnemonic.lower()
    if m.endswith((".n", ".w")):
        m = m[:-2]
    base = m.partition(".")[0]
    if base in ("cbz", "cbnz"):
        return True
    for stem in ("bx", "bl", "b", "pop", "ldr", "ldm"):
        if base.startswith(stem) and base[len(stem) :] in _CONDS - {"al"}:
            return True
    return False


def static_worst(insns: dict[int, Insn], function: str, *, flash_wait: int = 0) -> dict:
    """The costliest path through ``function`` and its callees over every combination of its branches.

    Every conditional branch is followed both ways, every ``bl`` into its callee (and a ``b`` to
    another function as a tail call), from the entry to a return; each instruction is priced at its
    ``hi`` (:func:`price`; ``hi`` does not depend on the neighbours). Paths the data can never take
    are priced too, so the result bounds every executed path: no input, however it is fuzzed, can
    cost more (to the timing table's accuracy). A loop is refused: its trip count would be needed.
    Returns the path's addresses in execution order, its cycles (``lo`` re-priced along it with
    :func:`count_path`) and the branches enumerated.

    With ``flash_wait`` W > 0 the search prices, on top of ``hi``, W stall cycles per flash line the
    fetch enters and per word read from flash (:func:`flash_loads`: literal pools, ``.rodata``, and
    any load whose base the analysis cannot place in RAM), so the path kept is the costliest with its
    wait states, not the zero-wait one with wait states added; ``flash`` gives them along it.
    """
    by_fn: dict[str, list[int]] = {}
    for a, insn in insns.items():
        if not insn.data:
            by_fn.setdefault(insn.function, []).append(a)
    for v in by_fn.values():
        v.sort()
    if function not in by_fn:
        raise M4CyclesError(f"no function {function!r} in the disassembly")
    entry = {fn: addrs[0] for fn, addrs in by_fn.items()}
    nxt_of: dict[int, int | None] = {}
    for addrs in by_fn.values():
        for i, a in enumerate(addrs):
            nxt_of[a] = addrs[i + 1] if i + 1 < len(addrs) else None
    branches = 0

    def options_of(a: int) -> list[tuple[int, tuple[int, ...]]]:
        """The ways on from instruction ``a``: (its hi price, the instructions whose costliest ways to
        their function's return follow it, in order: a callee's entry then the return address)."""
        nonlocal branches
        insn = insns[a]
        cls, base = _classify(insn.mnemonic)
        fall = nxt_of[a]
        out: list[tuple[int, tuple[int, ...]]] = []

        def on(at: int | None) -> int:
            if at is None:
                raise M4CyclesError(f"0x{a:x}: {insn.function} runs off its end")
            return at

        if _returns(insn):
            out.append((price(insn, taken=True, prev=None)[1], ()))
            if _conditional(insn):  # a conditional return (in an IT block) may also fall through
                branches += 1
                out.append((price(insn, taken=False, prev=None)[1], (on(fall),)))
        elif cls == "branch":
            target, fn = _branch_target(insn)
            taken = price(insn, taken=True, prev=None)[1]
            if fn != insn.function:  # a tail call: the callee returns for us
                if fn not in entry:
                    raise M4CyclesError(f"0x{a:x}: tail call to {fn}, which is not in the disassembly")
                out.append((taken, (entry[fn],)))
            else:
                out.append((taken, (on(target),)))
            if _conditional(insn):
                branches += 1
                out.append((price(insn, taken=False, prev=None)[1], (on(fall),)))
        elif cls == "call":
            if base != "bl":
                raise M4CyclesError(f"0x{a:x}: {insn.mnemonic} {insn.operands}: an indirect call has no static target")
            _, fn = _branch_target(insn)
            if fn not in entry:
                raise M4CyclesError(f"0x{a:x}: call to {fn}, which is not in the disassembly (a library call?)")
            out.append((price(insn, taken=True, prev=None)[1], (entry[fn], on(fall))))
        else:
            out.append((price(insn, taken=False, prev=None)[1], (on(fall),)))
        return out

    # The costliest way from each instruction to its function's return, memoised over the graph of
    # instructions (a DAG once loops are refused), by an explicit depth-first stack: no recursion, so
    # a step of thousands of instructions (tip-tilt-spectrum) is searched like a small one.
    words = flash_loads(insns, function) if flash_wait else {}

    def enter(a: int | None, x: int) -> int:
        """Wait states of fetching ``x`` after ``a`` (None: the entry) and of the flash words it reads."""
        if not flash_wait:
            return 0
        return flash_wait * (_lines_entered(insns[a] if a is not None else None, insns[x]) + words.get(x, 0))

    best: dict[int, tuple[int, tuple[int, ...]]] = {}  # addr -> (hi cycles to the return, the way chosen)
    opts: dict[int, list[tuple[int, tuple[int, ...]]]] = {}
    stack = [entry[function]]
    active: set[int] = set()  # on the depth-first chain: met again, it closes a loop
    while stack:
        a = stack[-1]
        if a not in opts:
            opts[a] = options_of(a)
            active.add(a)
        pending = next((x for _, way in opts[a] for x in way if x not in best), None)
        if pending is not None:
            if pending in active:
                raise M4CyclesError(
                    f"0x{pending:x} in {insns[pending].function}: a loop; the static bound needs its trip count"
                )
            stack.append(pending)
            continue
        stack.pop()
        active.discard(a)
        # max() keeps the first of equal costs: the taken way before the fall-through, as before.
        # Each instruction of a way is entered from the one before it: the first from a, a return
        # address from a return (never sequential).
        best[a] = max(
            (
                (c + sum(best[x][0] + enter(a if i == 0 else None, x) for i, x in enumerate(way)), way)
                for c, way in opts[a]
            ),
            key=lambda o: o[0],
        )
        del opts[a]

    hi = best[entry[function]][0] + enter(None, entry[function])
    path: list[int] = []
    todo = [entry[function]]  # the chosen ways expanded in execution order, again without recursion
    while todo:
        a = todo.pop()
        path.append(a)
        todo.extend(reversed(best[a][1]))
    count = count_path(list(path), insns)
    fl = flash_fetches(path, insns, words)
    stalls = flash_wait * (fl["lines"] + fl["flash_load_words"])
    if count.hi + stalls != hi:  # the path re-priced in order must agree with the search
        raise M4CyclesError(f"static path of {function}: {hi} cycles by the search, {count.hi} + {stalls} re-priced")
    out = {**count.as_dict(), "path": list(path), "branches_enumerated": branches}
    out["reachable"] = sorted({insns[a].function for a in best})
    if flash_wait:
        out["flash"] = fl
        out["flash_cycles_hi"] = stalls
    return out


def _lines_entered(prev: Insn | None, insn: Insn) -> int:
    """Flash lines the fetch of ``insn`` enters after ``prev``: every line it spans, less its first when
    it follows ``prev`` in sequence in the same line (a branch target, a callee's entry, a return
    address and the first instruction are fetched anew)."""
    first, end = insn.addr // FLASH_LINE, (insn.addr + insn.size - 1) // FLASH_LINE
    n = end - first + 1
    if prev is not None and prev.addr + prev.size == insn.addr and (insn.addr - 1) // FLASH_LINE == first:
        n -= 1
    return n


_IMM = re.compile(r"#(-?(?:0x[0-9a-f]+|\d+))", re.IGNORECASE)
_GPR = {f"r{i}" for i in range(13)} | {"sl", "fp", "ip", "lr", "sp"}
_NODEST = {"cmp", "cmn", "tst", "teq", "str", "strb", "strh", "strd", "b", "cbz", "cbnz", "it", "nop", "vstr"}


def _literal_word(insn: Insn, insns: dict[int, Insn]) -> int | None:
    """The word a PC-relative ``ldr`` reads, from the disassembly's literal pool (Thumb: Align(PC, 4) + imm)."""
    m = _IMM.search(insn.operands.split("[", 1)[1]) if "[" in insn.operands else None
    imm = int(m.group(1), 0) if m else 0
    w = insns.get(((insn.addr + 4) & ~3) + imm)
    if w is None or not w.data or not w.mnemonic.startswith(".word"):
        return None
    try:
        return int(w.operands.split()[0], 16)
    except (ValueError, IndexError):
        return None


def _in_it(insn: Insn, base: str) -> bool:
    """Whether an instruction carries a condition suffix (``movne``, ``ldrlt``: in an IT block)."""
    m = insn.mnemonic.lower().split(".")[0]
    return _conditional(insn) or (m != base and m.rstrip("s")[len(base) :][-2:] in _CONDS - {"al"})


def flash_loads(insns: dict[int, Insn], function: str) -> dict[int, int]:
    """The words each load reachable from ``function`` may read from flash (the code region below
    0x20000000, where ``pil.ld`` and every Cortex-M part put ``.text``, ``.rodata`` and the literal pools).

    A forward analysis over the instruction graph (every branch both ways, into callees and back to
    every return address): each core register is known to point into flash (``F``: an address from a
    literal pool, ``movw``/``movt`` or ``adr`` below 0x20000000, or arithmetic on one), into RAM (``R``:
    ``sp``, or such an address at or above 0x20000000), or not known; registers meeting with different
    kinds are not known. A PC-relative load reads flash; so does a load through an ``F`` base and, for
    the bound, one through a base not known (a pointer argument from outside the analysed code); a load
    through an ``R`` base does not. Words: 1 per LDR/VLDR, 2 per LDRD, N per LDM/VLDM/POP (doubles 2).
    AAPCS: ``r4``-``r11`` and ``sp`` hold across a call, what the callee leaves in ``r0``-``r3`` is
    taken from its returns.
    """
    by_fn: dict[str, list[int]] = {}
    for a, insn in insns.items():
        if not insn.data:
            by_fn.setdefault(insn.function, []).append(a)
    for v in by_fn.values():
        v.sort()
    entry = {fn: addrs[0] for fn, addrs in by_fn.items()}
    nxt = {a: (v[i + 1] if i + 1 < len(v) else None) for v in by_fn.values() for i, a in enumerate(v)}

    def kind(v: int) -> str:
        return "F" if v < 0x20000000 else "R"

    def _region(v):
        return kind(v) if isinstance(v, int) else v

    def join(a: dict, b: dict | None) -> dict:
        if b is None:
            return dict(a)
        out = {}
        for r in a.keys() & b.keys():
            if a[r] == b[r]:
                out[r] = a[r]
            elif _region(a[r]) == _region(b[r]):
                out[r] = _region(a[r])
        return out

    state_in: dict[int, dict] = {entry[function]: {"sp": "R"}}
    ret_state: dict[str, dict] = {}
    callers: dict[str, set[tuple[int, str]]] = {}  # fn -> {(call address, caller)}: where its returns go
    tails: dict[str, set[str]] = {}  # fn -> the functions that tail-call it (its returns are theirs)
    loads: dict[int, int] = {}

    def flow(x: int | None, st: dict) -> bool:
        if x is None:
            return False
        new = join(st, state_in.get(x)) if x in state_in else dict(st)
        if state_in.get(x) != new:
            state_in[x] = new
            return True
        return False

    changed = True
    while changed:
        changed = False
        for a in sorted(state_in):
            insn = insns[a]
            st = dict(state_in[a])
            cls, base = _classify(insn.mnemonic)
            ops = [o.strip().lower() for o in re.split(r",(?![^{]*\})(?![^\[]*\])", insn.operands)]
            cond = _in_it(insn, base)
            breg = ""
            if "[" in insn.operands:
                breg = insn.operands.split("[", 1)[1].split(",")[0].strip(" ]!").lower()
            out = dict(st)
            dests: list[str] = []
            if cls in ("ldst", "ldst2", "vldst") and base.startswith(("ldr", "vldr")):
                n = 2 if cls == "ldst2" else 1
                if breg == "pc":
                    loads[a] = n
                else:
                    loads[a] = 0 if _region(st.get(breg)) == "R" else n
                if base.startswith("ldr"):
                    dests = ops[: 2 if cls == "ldst2" else 1]
                    lit = _literal_word(insn, insns) if breg == "pc" and cls == "ldst" else None
                    for d in dests:
                        out.pop(d, None)
                    if lit is not None:
                        out[dests[0]] = lit
                    dests = []
            elif cls in ("multi", "vmulti") and base.startswith(("ldm", "pop", "vldm", "vpop")):
                b = "sp" if base in ("pop", "vpop") else ops[0].rstrip("!")
                loads[a] = 0 if _region(st.get(b)) == "R" else _words_moved(insn)
                dests = [r for r in _reglist(insn.operands) if r in _GPR]
            elif base in ("movw",) and (m := _IMM.search(insn.operands)):
                out[ops[0]] = int(m.group(1), 0) & 0xFFFF
            elif base == "movt" and (m := _IMM.search(insn.operands)):
                lo = st.get(ops[0])
                out[ops[0]] = (int(m.group(1), 0) << 16 | (lo & 0xFFFF)) if isinstance(lo, int) else None
                if out[ops[0]] is None:
                    out.pop(ops[0])
            elif base == "adr":
                out[ops[0]] = "F"
            elif base == "mov" and len(ops) == 2 and ops[1] in _GPR:
                if ops[1] in st:
                    out[ops[0]] = st[ops[1]]
                else:
                    out.pop(ops[0], None)
            elif base in ("add", "sub", "addw", "subw") and len(ops) >= 2 and ops[0] in _GPR:
                src = [o for o in (ops[1:] if len(ops) == 3 else ops[:2]) if o in _GPR]
                known = {_region(st.get(o)) for o in src} - {None}
                if len(known) == 1:
                    out[ops[0]] = known.pop()
                else:
                    out.pop(ops[0], None)
            elif cls == "call":
                pass
            elif base not in _NODEST and not base.startswith(("str", "vst", "push", "stm", "vpush", "b")):
                if ops and ops[0] in _GPR:
                    dests = [ops[0]]
            for d in dests:
                out.pop(d, None)
            if cond:  # may not execute: the old value or the new one
                out = join(out, st)
            out["sp"] = "R"
            fall = nxt[a]
            if _returns(insn):
                old = ret_state.get(insn.function)
                nw = join(out, old) if old is not None else dict(out)
                if nw != old:
                    ret_state[insn.function] = nw
                    changed = True
                if cond:
                    changed |= flow(fall, out)
            elif cls == "branch":
                target, fn = _branch_target(insn)
                if fn != insn.function:
                    tails.setdefault(fn, set()).add(insn.function)
                    changed |= flow(entry.get(fn), out)
                else:
                    changed |= flow(target, out)
                if _conditional(insn):
                    changed |= flow(fall, out)
            elif cls == "call" and base == "bl":
                _, fn = _branch_target(insn)
                callers.setdefault(fn, set()).add((a, insn.function))
                changed |= flow(entry.get(fn), out)
            elif cls != "call":
                changed |= flow(fall, out)
        # Returns: to every call site of the function (and of the functions that tail-called it).
        for fn, rs in list(ret_state.items()):
            todo, seen = [fn], set()
            while todo:
                f = todo.pop()
                if f in seen:
                    continue
                seen.add(f)
                todo.extend(tails.get(f, ()))
                for site, _caller in callers.get(f, ()):
                    pre = state_in.get(site, {})
                    st = {r: v for r, v in rs.items() if r in ("r0", "r1", "r2", "r3")}
                    st |= {r: v for r, v in pre.items() if r not in ("r0", "r1", "r2", "r3", "ip", "r12", "lr")}
                    changed |= flow(nxt[site], st)
    return loads


def flash_fetches(path: list[int], insns: dict[int, Insn], loads: dict[int, int] | None = None) -> dict:
    """What a path reads from flash: the 16-byte lines its fetch enters (:func:`_lines_entered`), its
    PC-relative loads and, with ``loads`` (:func:`flash_loads`), every word its loads may read from flash.

    With W wait states and no cache, each costs up to W stall cycles (the prefetch buffer hides some
    of the sequential ones: this is the bound, the cache-hit case is 0).
    """
    lines, prev = 0, None
    pc_loads = words = 0
    for a in path:
        insn = insns[a]
        lines += _lines_entered(prev, insn)
        prev = insn
        if pc_relative_load(insn):
            pc_loads += 1
        words += (loads or {}).get(a, 0)
    return {"lines": lines, "pc_relative_loads": pc_loads, "flash_load_words": words}


def isr_cycles(insns: dict[int, Insn], *, flash_wait: int = 0, handler: str = ISR_HANDLER) -> dict:
    """The step called from a timer interrupt, worst case: handler path + exception entry and return.

    ``lo``: no FP context to stack, the handler's costliest path at its ``lo`` price, zero wait states
    (or a flash cache that always hits). ``hi``: lazy FP stacking and unstacking, and the handler's
    costliest path searched with ``flash_wait`` stall cycles for every flash line its fetch enters and
    every word it may read from flash (:func:`static_worst`), plus the vector fetch of the entry
    (:data:`ISR_VECTOR_READS` words from the vector table in flash).
    """
    path = static_worst(insns, handler)
    worst = static_worst(insns, handler, flash_wait=flash_wait) if flash_wait else path
    vector = flash_wait * ISR_VECTOR_READS
    flash = (worst.get("flash_cycles_hi", 0) if flash_wait else 0) + vector
    lo = ISR_ENTRY + path["cycles_lo"] + ISR_EXIT
    hi = ISR_ENTRY + LAZY_FP_STACK + worst["cycles_hi"] + ISR_EXIT + LAZY_FP_UNSTACK + flash
    fl = dict(worst.get("flash", {"lines": 0, "pc_relative_loads": 0, "flash_load_words": 0}))
    if not flash_wait:
        fl = flash_fetches(path["path"], insns, flash_loads(insns, handler))
    fl["vector_reads"] = ISR_VECTOR_READS
    return {
        "handler": handler,
        "handler_cycles_lo": path["cycles_lo"],
        "handler_cycles_hi": path["cycles_hi"],
        "handler_instructions": path["instructions"],
        "functions": worst["functions"],
        "reachable": path["reachable"],
        "entry_exit": [ISR_ENTRY + ISR_EXIT, ISR_ENTRY + LAZY_FP_STACK + ISR_EXIT + LAZY_FP_UNSTACK],
        "flash_wait_states": flash_wait,
        "flash": fl,
        "flash_cycles_hi": flash,
        "cycles_lo": lo,
        "cycles_hi": hi,
    }


def _tool(name: str, env: str) -> str:
    path = shutil.which(os.environ.get(env, name))
    if path is None:
        raise M4CyclesError(
            f"{name} is not installed ({env} names another): apt-get install "
            + ("gcc-arm-none-eabi libnewlib-arm-none-eabi" if "gcc" in name or "objdump" in name else "qemu-system-arm")
        )
    return path


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, check=False, **kw)
    if proc.returncode != 0:
        raise M4CyclesError(
            f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}"
        )
    return proc


def build_elf(
    sources, includes, prefix: str, out: Path, *, fp_contract: str = "off", defines=(), driver: Path | None = None
) -> Path:
    """Link ``sources`` with the cycles driver (or ``driver``) and the mps2-an386 start-up into ``out``."""
    cc = _tool("arm-none-eabi-gcc", "M4_CC")
    _run(
        [
            cc,
            *CFLAGS,
            *ARCH,
            f"-ffp-contract={fp_contract}",
            *(f"-I{i}" for i in includes),
            f"-DPIL_PREFIX={prefix}",
            f"-DPIL_PREFIX_UC={prefix.upper()}",
            *defines,
            "--specs=rdimon.specs",
            "-nostartfiles",
            f"-T{PIL / 'pil.ld'}",
            PIL / "startup.c",
            driver or PIL / "cycles_main.c",
            *sources,
            "-o",
            out,
        ]
    )
    return out


def _symbols(elf: Path) -> dict[str, tuple[int, int]]:
    nm = _tool("arm-none-eabi-nm", "M4_NM")
    syms = {}
    for line in _run([nm, "-S", "--defined-only", elf]).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tT":
            start = int(parts[0], 16) & ~1
            syms[parts[3]] = (start, start + int(parts[1], 16))
    return syms


def trace_elf(elf: Path, prefix: str, timeout: float = 60.0, *, flash_wait: int = 0) -> dict:
    """Run ``elf`` under QEMU with the exec trace; the path and cycles of each case.

    ``worst`` is :func:`static_worst` of the step (every path, the bound), ``worst_traced`` the
    costliest of the cases run; ``isr`` the step called from an interrupt (:func:`isr_cycles`) at 0
    and at ``flash_wait`` wait states.
    """
    qemu = _tool("qemu-system-arm", "QEMU")
    objdump = _tool("arm-none-eabi-objdump", "M4_OBJDUMP")
    insns = parse_objdump(_run([objdump, "-d", elf]).stdout)
    syms = _symbols(elf)
    step = f"{prefix}_step"
    if step not in syms or "main" not in syms:
        raise M4CyclesError(f"{elf}: no {step} or main in the symbol table")
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "exec.log"
        proc = _run(
            [
                qemu,
                "-M",
                "mps2-an386",
                "-nographic",
                "-monitor",
                "none",
                "-semihosting",
                "-singlestep",
                "-d",
                "exec,nochain",
                "-D",
                log,
                "-kernel",
                elf,
            ],
            timeout=timeout,
        )
        pcs = trace_pcs(log.read_text(encoding="utf-8", errors="replace"))
    flags = dict(re.findall(r"^case (\w+) flags (-?\d+)$", proc.stdout, re.MULTILINE))
    paths = segments(pcs, syms[step][0], syms["main"])
    if len(paths) != len(CASES) or set(flags) != set(CASES):
        raise M4CyclesError(
            f"{elf}: expected {len(CASES)} calls and their flags; traced {len(paths)}, printed {sorted(flags)}"
        )
    cases = {}
    for name, path in zip(CASES, paths):
        c = count_path(path, insns).as_dict()
        c["flags"] = int(flags[name])
        c["path_as_named"] = c["flags"] == EXPECTED_FLAGS[name]
        cases[name] = c
    executed = sorted({fn for c in cases.values() for fn in c["functions"]})
    code = {"text_bytes": 0, "literal_pool_bytes": 0, "instructions_static": 0, "literal_pool_words": 0}
    for insn in insns.values():
        if insn.function in executed:
            if insn.data:
                code["literal_pool_bytes"] += insn.size
                code["literal_pool_words"] += insn.size // 4
            else:
                code["text_bytes"] += insn.size
                code["instructions_static"] += 1
    # The worst case: the longest of the paths that were the ones named (each bound on its own).
    valid = {k: c for k, c in cases.items() if c["path_as_named"]}
    if not valid:
        raise M4CyclesError(f"{elf}: no case returned the flags of its path: {flags}")
    worst = {
        "cycles_lo": max(c["cycles_lo"] for c in valid.values()),
        "cycles_hi": max(c["cycles_hi"] for c in valid.values()),
    }
    worst["case"] = max(valid, key=lambda k: (valid[k]["cycles_hi"], valid[k]["cycles_lo"]))
    # The bound: every combination of the step's branches, not only the cases that were run.
    static = static_worst(insns, step)
    static.pop("path")
    static["case"] = "every path (static)"
    out = {"cases": cases, "functions": executed, "code": code, "worst_traced": worst, "worst": static}
    # A --params build: the retuning steps, each copying the set in force up to <PREFIX>_BANK_TRIES times.
    bank = [f"{prefix}_step_bank", f"{prefix}_rearm_bank"]
    if bank[0] in syms:
        out["bank"] = {}
        for fn in (f for f in bank if f in syms):
            b = static_worst(insns, fn, flash_wait=flash_wait)
            out["bank"][fn] = {k: b[k] for k in ("cycles_lo", "cycles_hi", "instructions", "reachable")}
            out["bank"][fn] |= {"flash_wait_states": flash_wait, "flash_cycles_hi": b.get("flash_cycles_hi", 0)}
    if ISR_HANDLER in syms:
        out["isr"] = {w: isr_cycles(insns, flash_wait=w) for w in sorted({0, flash_wait})}
    return out


def _qemu_trace(elf: Path, ranges: list[tuple[int, int]] | None, timeout: float) -> tuple[str, list[int]]:
    """Run ``elf`` on QEMU's mps2-an386 with the exec trace (only ``ranges``, if given): stdout, addresses."""
    qemu = _tool("qemu-system-arm", "QEMU")
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "exec.log"
        dfilter = ["-dfilter", ",".join(f"0x{a:x}+0x{b - a:x}" for a, b in ranges)] if ranges else []
        proc = _run(
            [
                *(qemu, "-M", "mps2-an386", "-nographic", "-monitor", "none", "-semihosting", "-singlestep"),
                *("-d", "exec,nochain", *dfilter, "-D", log, "-kernel", elf),
            ],
            timeout=timeout,
        )
        return proc.stdout, trace_pcs(log.read_text(encoding="utf-8", errors="replace"))


def trace_rows(
    gen_dir: Path,
    vectors: Path,
    rows: int,
    *,
    prefix: str = "lqrdob",
    fp_contract: str = "off",
    timeout: float = 600.0,
    out: Path | None = None,
) -> dict:
    """The step on the first ``rows`` rows of ``vectors`` (its golden trajectory) under QEMU's exec
    trace, every call priced (:func:`count_path`), against the static bound of the same ELF.

    The independent check of :func:`static_worst`: QEMU says which instructions each call executed,
    the prices are the same table's, so a traced ``hi`` above the bound is a path the search missed.
    ``pil/rows_main.c`` drives it; only the step's functions are traced (``-dfilter``), the trace is
    cut at each entry of ``<prefix>_step``.
    """
    gen_dir = Path(gen_dir).resolve()
    spec = importlib.util.spec_from_file_location("m4cycles_pil", PIL / "pil.py")
    pil = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pil)  # type: ignore[union-attr]
    header = gen_dir / f"{prefix}.h"
    nu = re.search(rf"#define {prefix.upper()}_NU (\d+)", header.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(out).resolve() if out else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        table = pil.write_table(Path(vectors), header, work / "pil_table.c", rows=rows, prefix=prefix)
        elf = build_elf(
            [gen_dir / f"{prefix}.c", table],
            [gen_dir],
            prefix,
            work / "rows.elf",
            fp_contract=fp_contract,
            defines=[f"-DPIL_NU={nu.group(1)}"] if nu else [],
            driver=PIL / "rows_main.c",
        )
        objdump = _tool("arm-none-eabi-objdump", "M4_OBJDUMP")
        insns = parse_objdump(_run([objdump, "-d", elf]).stdout)
        syms = _symbols(elf)
        step = f"{prefix}_step"
        bound = static_worst(insns, step)
        stdout, pcs = _qemu_trace(elf, [syms[f] for f in bound["reachable"]], timeout)
    m = re.search(r"^rows (\d+) flags (\d+)$", stdout, re.MULTILINE)
    entry = syms[step][0]
    calls: list[list[int]] = []
    for pc in pcs:
        if pc == entry:
            calls.append([])
        if calls:
            calls[-1].append(pc)
    if m is None or int(m.group(1)) != rows or len(calls) != rows:
        raise M4CyclesError(
            f"{elf}: {rows} rows asked for; the run printed {stdout[-200:]!r}, traced {len(calls)} calls"
        )
    priced: dict[tuple[int, ...], PathCount] = {}
    for c in calls:
        key = tuple(c)
        if key not in priced:
            priced[key] = count_path(c, insns)
    his = [priced[tuple(c)].hi for c in calls]
    worst = max(range(rows), key=his.__getitem__)
    return {
        "rows": rows,
        "flags_or": int(m.group(2)),
        "distinct_paths": len(priced),
        "traced_hi_max": his[worst],
        "traced_lo_max": max(p.lo for p in priced.values()),
        "traced_worst_row": worst,
        "bound_lo": bound["cycles_lo"],
        "bound_hi": bound["cycles_hi"],
        "reachable": bound["reachable"],
    }


def measure(
    gen_dir: Path,
    *,
    prefix: str = "lqrdob",
    design_header: Path | None = None,
    fp_contract: str = "off",
    out: Path | None = None,
    flash_wait: int = 0,
) -> dict:
    """Cycles of the generated step in ``gen_dir`` and, with ``design_header``, of the hand-written
    same-contract step; their ratios."""
    gen_dir = Path(gen_dir).resolve()
    for f in (f"{prefix}.c", f"{prefix}.h"):
        if not (gen_dir / f).is_file():
            raise M4CyclesError(f"{gen_dir}: no {f} (write it with `lqrdob codegen ... --real float -o {gen_dir}`)")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(out).resolve() if out else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        res = {
            "flags": " ".join([*CFLAGS, *ARCH, f"-ffp-contract={fp_contract}"]),
            "model": "ARM Cortex-M4 TRM (DDI 0439) Tables 3-1 and 7-1; lo: P=1, loads/stores pipelined; "
            "hi: P=3, none pipelined; zero wait states",
        }
        # A two-axis step (``<PREFIX>_NU 2`` in its header) takes r[2] and u[2]: the driver is told so.
        nu = re.search(rf"#define {prefix.upper()}_NU (\d+)", (gen_dir / f"{prefix}.h").read_text())
        res["nu"] = int(nu.group(1)) if nu else 1
        # The interrupt figure is the README's ISR recipe, re-arm included, where the step has one.
        header = (gen_dir / f"{prefix}.h").read_text()
        rearm = f"int {prefix}_rearm(" in header and f"int {prefix}_faulted(" in header
        res["isr_recipe"] = (
            "read x, re-arm if faulted and the sensor is back, step, write u, count flags"
            if rearm
            else ("read x, step, write u (no rearm in the header)")
        )
        elf = build_elf(
            [gen_dir / f"{prefix}.c"],
            [gen_dir],
            prefix,
            work / "cycles_generated.elf",
            fp_contract=fp_contract,
            defines=[*([f"-DPIL_NU={res['nu']}"] if nu else []), *(["-DPIL_REARM"] if rearm else [])],
        )
        res["generated"] = trace_elf(elf, prefix, flash_wait=flash_wait)
        if design_header is not None:
            design_header = Path(design_header).resolve()
            if not design_header.is_file():
                raise M4CyclesError(
                    f"--design-header {design_header}: no such file (benchmarks/design_header.py writes it)"
                )
            inc = work / "hand_contract_include"  # hand_contract.c includes "design.h", whatever the file's name
            inc.mkdir(exist_ok=True)
            shutil.copyfile(design_header, inc / "design.h")
            elf = build_elf(
                [HAND_CONTRACT],
                [inc, HAND_CONTRACT.parent],
                "hand_contract",
                work / "cycles_hand_contract.elf",
                fp_contract=fp_contract,
                defines=["-DREAL=float"],
            )
            res["hand_contract"] = trace_elf(elf, "hand_contract", flash_wait=flash_wait)
            g, h = res["generated"], res["hand_contract"]
            res["ratio"] = {}
            for case in ("common", "worst"):
                gc = g["cases"]["common"] if case == "common" else g["worst"]
                hc = h["cases"]["common"] if case == "common" else h["worst"]
                res["ratio"][case] = {"lo": gc["cycles_lo"] / hc["cycles_lo"], "hi": gc["cycles_hi"] / hc["cycles_hi"]}
    return res


def _format(res: dict) -> str:
    lines = [f"Cortex-M4F cycles of one step ({res['flags']})", f"  timings: {res['model']}"]
    for who in ("generated", "hand_contract"):
        if who not in res:
            continue
        r = res[who]
        c = r["code"]
        lines.append(
            f"  {who}: functions {', '.join(r['functions'])}; {c['instructions_static']} instructions, "
            f"{c['text_bytes']} B code + {c['literal_pool_words']} literal-pool words "
            f"({c['literal_pool_bytes']} B data)"
        )
        for name, e in r["cases"].items():
            note = "" if e["path_as_named"] else f"  (returned {e['flags']}: not this path; left out of the worst case)"
            lines.append(
                f"    {name:<16} {e['cycles_lo']:>4}-{e['cycles_hi']:<4} cycles  {e['instructions']:>4} instructions"
                f"  flags {e['flags']}{note}"
            )
        t, w = r["worst_traced"], r["worst"]
        lines.append(f"    worst of the cases run: {t['cycles_lo']}-{t['cycles_hi']} cycles ({t['case']})")
        lines.append(
            f"    worst over every path (static, {w['branches_enumerated']} branches both ways): "
            f"{w['cycles_lo']}-{w['cycles_hi']} cycles, {w['instructions']} instructions"
        )
        for fn, b in r.get("bank", {}).items():
            lines.append(
                f"    {fn} (retuning: up to <PREFIX>_BANK_TRIES copies of the set in force, then the step), "
                f"every path (static, {b['flash_wait_states']} flash wait states): "
                f"{b['cycles_lo']}-{b['cycles_hi'] + b['flash_cycles_hi']} cycles"
            )
        for ws, isr in r.get("isr", {}).items():
            fl = isr["flash"]
            lines.append(
                f"    as a timer interrupt ({isr['handler']}, the ISR recipe: {res.get('isr_recipe', 'step')}; "
                f"worst path through {', '.join(isr['functions'])}), entry/exit "
                f"{isr['entry_exit'][0]}-{isr['entry_exit'][1]} incl. lazy FP stacking, {ws} flash wait states "
                f"(+{isr['flash_cycles_hi']} hi: {fl['lines']} lines, {fl['flash_load_words']} flash words of which "
                f"{fl['pc_relative_loads']} literal, {fl['vector_reads']} vector): "
                f"{isr['cycles_lo']}-{isr['cycles_hi']} cycles"
            )
    if "rows" in res:
        w = res["rows"]
        lines.append(
            f"  traced on the first {w['rows']} rows of vectors.csv: {w['distinct_paths']} distinct paths, costliest "
            f"{w['traced_lo_max']}-{w['traced_hi_max']} (row {w['traced_worst_row']}) against the static bound "
            f"{w['bound_lo']}-{w['bound_hi']}"
        )
    if "ratio" in res:
        for case, q in res["ratio"].items():
            lines.append(f"  generated / hand-written same contract, {case}: {q['lo']:.2f} (lo) .. {q['hi']:.2f} (hi)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="m4cycles.py", description=__doc__.splitlines()[0])
    p.add_argument("gen", type=Path, help="folder `lqrdob codegen --real float -o` wrote")
    p.add_argument("--prefix", default="lqrdob", help="the --prefix of the generated code (default: lqrdob)")
    p.add_argument(
        "--design-header",
        type=Path,
        help="design.h from benchmarks/design_header.py: also count benchmarks/c/hand_contract.c",
    )
    p.add_argument("--fp-contract", choices=("off", "fast"), default="off")
    p.add_argument("--out", type=Path, help="keep the ELFs here")
    p.add_argument(
        "--flash-wait",
        type=int,
        default=0,
        metavar="W",
        help="flash wait states for the interrupt figure's upper bound (e.g. 5 at 168 MHz on an STM32F4; default 0)",
    )
    p.add_argument(
        "--rows",
        type=int,
        metavar="N",
        help="also run the step on the first N rows of GEN/vectors.csv under the exec trace and check every "
        "call's traced count against the static bound",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    args = p.parse_args(argv)
    try:
        res = measure(
            args.gen,
            prefix=args.prefix,
            design_header=args.design_header,
            fp_contract=args.fp_contract,
            out=args.out,
            flash_wait=args.flash_wait,
        )
        if args.rows:
            res["rows"] = trace_rows(
                args.gen, args.gen / "vectors.csv", args.rows, prefix=args.prefix, fp_contract=args.fp_contract
            )
    except (M4CyclesError, subprocess.TimeoutExpired) as e:
        print(f"m4cycles.py: {e}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=1) if args.json else _format(res))
    if "rows" in res and res["rows"]["traced_hi_max"] > res["rows"]["bound_hi"]:
        print("m4cycles.py: a traced call costs more than the static bound: the search missed a path", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
