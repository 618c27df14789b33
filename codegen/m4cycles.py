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
   and adds exception entry and return with lazy FP stacking (:data:`ISR_ENTRY` ...) and, with
   ``--flash-wait W``, W stall cycles per flash line entered and per PC-relative load.

Every count is a range: ``lo`` with the pipeline refill P = 1 and neighbouring loads/stores
pipelined, ``hi`` with P = 3 and no pipelining. The step's figures assume zero-wait-state memory
(the M4's flash accelerator hitting, or a TCM); the interrupt figure's ``hi`` adds the wait states.
"""

from __future__ import annotations

import argparse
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
    "ldst": (1, 2),  # LDR/STR (any width): 2; 1 when it pipelines behind a neighbouring load/store
    "ldst2": (3, 3),  # LDRD, STRD: 1 + N = 3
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
    "vmulti": None,  # VLDM, VSTM, VPUSH, VPOP: 1 + N
}
P_RANGE = (1, 3)
# Exception entry and return on the Cortex-M4 at zero wait states (ARM Cortex-M4 TRM DDI 0439 and
# Application Note 298, "Cortex-M4(F) Lazy Stacking and Context Switching"): 12 cycles to stack the
# 8-word integer frame and fetch the vector, 10 to return; when the interrupted code had an active FP
# context (EXC_RETURN 0xFFFFFFE9, a 26-word, 104 B frame) the 17 words S0-S15 and FPSCR are stacked
# lazily, when the handler's first FP instruction executes, and unstacked on return: 17 cycles each.
ISR_ENTRY, ISR_EXIT, LAZY_FP_STACK, LAZY_FP_UNSTACK = 12, 10, 17, 17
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
        n = len(_reglist(insn.operands))
        if n == 0:
            raise M4CyclesError(f"{insn.mnemonic} {insn.operands}: no register list")
        refill = "pc" in _reglist(insn.operands)
        return 1 + n + (p_lo if refill else 0), 1 + n + (p_hi if refill else 0)
    if cls in ("ldst", "vldst"):
        if cls == "ldst" and base.startswith("ldr") and _dest(insn) == "pc":
            return 2 + p_lo, 2 + p_hi
        pipelined = prev is not None and not prev.data and _classify(prev.mnemonic)[0] in ("ldst", "vldst")
        # A load whose address needs the previous load's result waits for it.
        if pipelined and _classify(prev.mnemonic)[1].startswith("ldr") and _dest(prev) in _address_regs(insn):
            pipelined = False
        return (1 if pipelined else 2), 2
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


def static_worst(insns: dict[int, Insn], function: str) -> dict:
    """The costliest path through ``function`` and its callees over every combination of its branches.

    Every conditional branch is followed both ways, every ``bl`` into its callee (and a ``b`` to
    another function as a tail call), from the entry to a return; each instruction is priced at its
    ``hi`` (:func:`price`; ``hi`` does not depend on the neighbours). Paths the data can never take
    are priced too, so the result bounds every executed path: no input, however it is fuzzed, can
    cost more (to the timing table's accuracy). A loop is refused: its trip count would be needed.
    Returns the path's addresses in execution order, its cycles (``lo`` re-priced along it with
    :func:`count_path`) and the branches enumerated.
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
    memo: dict[int, tuple[int, tuple[int, ...]]] = {}
    active: set[int] = set()
    branches = 0

    def walk(a: int) -> tuple[int, tuple[int, ...]]:
        """(hi cycles, path) of the costliest way from instruction ``a`` to the return of its function."""
        nonlocal branches
        if a in memo:
            return memo[a]
        if a in active:
            raise M4CyclesError(f"0x{a:x} in {insns[a].function}: a loop; the static bound needs its trip count")
        active.add(a)
        insn = insns[a]
        cls, base = _classify(insn.mnemonic)
        fall = nxt_of[a]
        options: list[tuple[int, tuple[int, ...]]] = []

        def then(cost: int, head: tuple[int, ...], at: int | None) -> None:
            if at is None:
                raise M4CyclesError(f"0x{a:x}: {insn.function} runs off its end")
            c, p = walk(at)
            options.append((cost + c, head + p))

        if _returns(insn):
            options.append((price(insn, taken=True, prev=None)[1], (a,)))
            if _conditional(insn):  # a conditional return (in an IT block) may also fall through
                branches += 1
                then(price(insn, taken=False, prev=None)[1], (a,), fall)
        elif cls == "branch":
            target, fn = _branch_target(insn)
            taken = price(insn, taken=True, prev=None)[1]
            if fn != insn.function:  # a tail call: the callee returns for us
                if fn not in entry:
                    raise M4CyclesError(f"0x{a:x}: tail call to {fn}, which is not in the disassembly")
                c, p = walk(entry[fn])
                options.append((taken + c, (a, *p)))
            else:
                then(taken, (a,), target)
            if _conditional(insn):
                branches += 1
                then(price(insn, taken=False, prev=None)[1], (a,), fall)
        elif cls == "call":
            if base != "bl":
                raise M4CyclesError(f"0x{a:x}: {insn.mnemonic} {insn.operands}: an indirect call has no static target")
            _, fn = _branch_target(insn)
            if fn not in entry:
                raise M4CyclesError(f"0x{a:x}: call to {fn}, which is not in the disassembly (a library call?)")
            c, p = walk(entry[fn])
            then(price(insn, taken=True, prev=None)[1] + c, (a, *p), fall)
        else:
            then(price(insn, taken=False, prev=None)[1], (a,), fall)
        active.discard(a)
        memo[a] = max(options, key=lambda o: o[0])
        return memo[a]

    hi, path = walk(entry[function])
    count = count_path(list(path), insns)
    if count.hi != hi:  # the path re-priced in order must agree with the search
        raise M4CyclesError(f"static path of {function}: {hi} cycles by the search, {count.hi} re-priced")
    return {**count.as_dict(), "path": list(path), "branches_enumerated": branches}


def flash_fetches(path: list[int], insns: dict[int, Insn]) -> dict:
    """What a path reads from flash: the 16-byte lines its fetch enters, and its PC-relative loads.

    With W wait states and no cache, each costs up to W stall cycles (the prefetch buffer hides some
    of the sequential ones: this is the bound, the cache-hit case is 0).
    """
    lines, last = 0, None
    pc_loads = 0
    for a in path:
        insn = insns[a]
        first, end = a // FLASH_LINE, (a + insn.size - 1) // FLASH_LINE
        for line in range(first, end + 1):
            if line != last:
                lines += 1
                last = line
        if _classify(insn.mnemonic)[0] in ("ldst", "vldst", "ldst2") and "[pc" in insn.operands.replace(" ", ""):
            pc_loads += 1
    return {"lines": lines, "pc_relative_loads": pc_loads}


def isr_cycles(insns: dict[int, Insn], *, flash_wait: int = 0, handler: str = ISR_HANDLER) -> dict:
    """The step called from a timer interrupt, worst case: handler path + exception entry and return.

    ``lo``: no FP context to stack, the handler's costliest path at its ``lo`` price, zero wait states
    (or a flash cache that always hits). ``hi``: lazy FP stacking and unstacking, the path's ``hi``,
    and ``flash_wait`` stall cycles for every flash line entered and every PC-relative load.
    """
    path = static_worst(insns, handler)
    fl = flash_fetches(path["path"], insns)
    flash = flash_wait * (fl["lines"] + fl["pc_relative_loads"])
    lo = ISR_ENTRY + path["cycles_lo"] + ISR_EXIT
    hi = ISR_ENTRY + LAZY_FP_STACK + path["cycles_hi"] + ISR_EXIT + LAZY_FP_UNSTACK + flash
    return {
        "handler": handler,
        "handler_cycles_lo": path["cycles_lo"],
        "handler_cycles_hi": path["cycles_hi"],
        "handler_instructions": path["instructions"],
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


def build_elf(sources, includes, prefix: str, out: Path, *, fp_contract: str = "off", defines=()) -> Path:
    """Link ``sources`` with the cycles driver and the mps2-an386 start-up into ``out``."""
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
            PIL / "cycles_main.c",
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
    if ISR_HANDLER in syms:
        out["isr"] = {w: isr_cycles(insns, flash_wait=w) for w in sorted({0, flash_wait})}
    return out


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
        elf = build_elf(
            [gen_dir / f"{prefix}.c"],
            [gen_dir],
            prefix,
            work / "cycles_generated.elf",
            fp_contract=fp_contract,
            defines=[f"-DPIL_NU={res['nu']}"] if nu else [],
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
        for ws, isr in r.get("isr", {}).items():
            lines.append(
                f"    as a timer interrupt ({isr['handler']}: call set-up, step, store), entry/exit "
                f"{isr['entry_exit'][0]}-{isr['entry_exit'][1]} incl. lazy FP stacking, {ws} flash wait states "
                f"(+{isr['flash_cycles_hi']} hi): {isr['cycles_lo']}-{isr['cycles_hi']} cycles"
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
    except (M4CyclesError, subprocess.TimeoutExpired) as e:
        print(f"m4cycles.py: {e}", file=sys.stderr)
        return 2
    print(json.dumps(res, indent=1) if args.json else _format(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
