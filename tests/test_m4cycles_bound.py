"""codegen/m4cycles.py's static figure is an upper bound: checked against QEMU's exec trace.

For every variant of the issue (issue 32, item 6) the generated float step is

- run on QEMU over the first rows of its own golden vectors and on the five adversarial cases of
  ``pil/cycles_main.c``, every call's executed path taken from the exec trace (an independent
  measurement of *which* instructions ran) and priced at ``hi``: none may cost more than the
  static bound of the same step;
- searched over every path (the search must finish: tip-tilt-spectrum used to die of RecursionError);
- free of library calls: nothing reachable from the step or from the ISR recipe's handler but the
  generated functions (memset/memcpy were, for spectrum, pid-resonant and tip-tilt-spectrum).

Rows: ``ROWS`` of each vectors.csv (its 200,001 rows at about 2.3 ms each on this machine's QEMU
would be some 8 minutes a variant; codegen/PIL.md gives a 20,000-row run).
"""

from __future__ import annotations

import contextlib
import io
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import load_script

REPO = Path(__file__).resolve().parents[1]


m4 = load_script(REPO / "codegen" / "m4cycles.py")
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-objdump", "arm-none-eabi-nm", "qemu-system-arm")
_missing = [t for t in TOOLS if shutil.which(t) is None]
needs_tools = pytest.mark.skipif(bool(_missing), reason=f"not installed: {', '.join(_missing)}")
ROWS = 2000
VARIANTS = {
    "paper-2V": (["codegen/paper-2V.toml"], "lqrdob"),
    "paper-2V-delay1": (["codegen/paper-2V-delay1.toml"], "lqrdob"),
    "params": (["codegen/paper-2V.toml", "--params"], "lqrdob"),
    "spectrum": (["docs/examples/jitter-spectrum.toml"], "lqrdob"),
    "pid-resonant": (["--preset", "paper-jitter", "--controller", "pid-resonant"], "pid_resonant"),
    "tip-tilt": (["--preset", "tip-tilt"], "lqrdob"),
    "tip-tilt-spectrum": (["docs/examples/tip-tilt-spectrum.toml"], "lqrdob"),
}


def _generate(args, out: Path) -> None:
    from lqrdob_casadi.cli import main

    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(["codegen", *(str(REPO / a) if a.endswith(".toml") else a for a in args), "--target", "cortex-m4f"])
    assert rc == 0


@pytest.fixture(scope="module", params=list(VARIANTS))
def variant(request, tmp_path_factory):
    args, prefix = VARIANTS[request.param]
    gen = tmp_path_factory.mktemp(request.param)
    _generate([*args, "-o", str(gen)], gen)
    return request.param, gen, prefix


@needs_tools
def test_the_static_bound_covers_every_traced_call(variant):
    name, gen, prefix = variant
    res = m4.measure(gen, prefix=prefix, flash_wait=5)
    g = res["generated"]
    bound = g["worst"]
    # The five adversarial cases, traced.
    for case, c in g["cases"].items():
        assert c["cycles_hi"] <= bound["cycles_hi"], (name, case, c["cycles_hi"], bound["cycles_hi"])
        assert c["cycles_lo"] <= c["cycles_hi"]
    # The golden trajectory, traced row by row (each call's own path, priced at hi).
    rows = m4.trace_rows(gen, gen / "vectors.csv", ROWS, prefix=prefix)
    assert rows["bound_hi"] == bound["cycles_hi"], "the rows driver's step is the same code"
    assert rows["traced_hi_max"] <= rows["bound_hi"], (name, rows)
    # No library call anywhere the step or the ISR recipe's handler can reach.
    generated = set(bound["reachable"])
    assert all(f.startswith(f"{prefix}_") for f in generated), (name, generated)
    for ws in (0, 5):
        isr = g["isr"][ws]
        assert all(f == m4.ISR_HANDLER or f.startswith(f"{prefix}_") for f in isr["reachable"]), isr["reachable"]
    # The ISR recipe re-arms: its worst path goes through the re-arm, and costs more than the step.
    isr0, isr5 = g["isr"][0], g["isr"][5]
    assert f"{prefix}_rearm" in isr0["reachable"] and f"{prefix}_faulted" in isr0["reachable"]
    assert isr0["handler_cycles_hi"] > bound["cycles_hi"]
    # With wait states: every line, flash word and the vector read are charged, 5 cycles each.
    fl = isr5["flash"]
    assert fl["flash_load_words"] >= fl["pc_relative_loads"] > 0 and fl["vector_reads"] == 1
    assert isr5["flash_cycles_hi"] == 5 * (fl["lines"] + fl["flash_load_words"] + fl["vector_reads"])
    # The search with wait states may keep another path than at zero: never a cheaper figure, and its
    # zero-wait part never above the zero-wait worst.
    assert isr5["cycles_hi"] > isr0["cycles_hi"] >= isr5["cycles_hi"] - isr5["flash_cycles_hi"]


@needs_tools
def test_no_step_calls_memset(variant):
    # In the C: no call of a library function (the templates write out what gcc turned into memset).
    name, gen, prefix = variant
    text = (gen / f"{prefix}.c").read_text()
    assert not re.search(r"\b(memset|memcpy|memmove)\s*\(", text), name
    # ... and in the M4F object: no relocation to them in any function (gcc makes them from loops too).
    obj = gen / "m4.o"
    subprocess.run(
        [
            "arm-none-eabi-gcc",
            *m4.CFLAGS,
            *m4.ARCH,
            "-ffp-contract=off",
            f"-I{gen}",
            "-c",
            gen / f"{prefix}.c",
            "-o",
            obj,
        ],
        check=True,
    )
    relocs = subprocess.run(["arm-none-eabi-objdump", "-dr", obj], capture_output=True, text=True, check=True).stdout
    callers, fn = set(), ""
    for line in relocs.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:$", line)
        if m:
            fn = m.group(1)
        elif re.search(r"R_ARM_THM_(CALL|JUMP24)\s+(memset|memcpy|memmove)\b", line):
            callers.add(fn)
    # What the step and the ISR recipe run (the first test checks what they can reach, on the ELF):
    # none of it calls the library. The --params build's struct copies (params_set, bank_init: the
    # publication of new numbers, outside the interrupt) are gcc's memcpy and not on that path.
    on_isr = {c for c in callers if re.match(rf"{prefix}_(step|rearm|rest|faulted|params_check|init)", c)}
    assert not on_isr, (name, callers)
    assert callers <= {f"{prefix}_params_set", f"{prefix}_params_bank_init"}, (name, callers)


@needs_tools
def test_the_issues_numbers_pc_relative_loads_and_double_register_stacking(tmp_path):
    # paper-2V: the worst path's PC-relative loads each add their "may add a cycle" at hi (31 of them on
    # the step before the loops were written out: 268 -> 299); tip-tilt: vpush/vpop {d8-d13} are 12
    # singles each, 1 + 12, where 1 + 6 was charged (+12).
    _generate(["codegen/paper-2V.toml", "-o", str(tmp_path / "p")], tmp_path / "p")
    _generate(["--preset", "tip-tilt", "-o", str(tmp_path / "t")], tmp_path / "t")
    for gen in (tmp_path / "p", tmp_path / "t"):
        elf = m4.build_elf([gen / "lqrdob.c"], [gen], "lqrdob", gen / "c.elf", defines=m4_defines(gen))
        insns = m4.parse_objdump(m4._run(["arm-none-eabi-objdump", "-d", elf]).stdout)
        w = m4.static_worst(insns, "lqrdob_step")
        path = [insns[a] for a in w["path"]]
        literal = sum(m4.pc_relative_load(i) for i in path)
        doubles = sum(
            sum(r.startswith("d") for r in m4._reglist(i.operands)) for i in path if i.mnemonic.startswith("vp")
        )
        old = w["cycles_hi"] - literal - doubles  # the same path at the old prices
        assert literal > 20 and w["cycles_hi"] == old + literal + doubles
        if gen.name == "t":
            assert doubles == 12  # vpush {d8-d13} and one vpop {d8-d13} on the path: 6 + 6
        else:
            assert doubles == 0


def m4_defines(gen: Path) -> list[str]:
    nu = re.search(r"#define LQRDOB_NU (\d+)", (gen / "lqrdob.h").read_text())
    return [f"-DPIL_NU={nu.group(1)}", "-DPIL_REARM"] if nu else ["-DPIL_REARM"]


@needs_tools
def test_the_retuning_steps_are_bounded_with_every_copy_the_macro_asks_for(tmp_path):
    # lqrdob_step_bank and lqrdob_rearm_bank copy the set in force up to LQRDOB_BANK_TRIES times: the
    # copies are written out (no loop), so the static search bounds them; each copy more costs more,
    # and a count outside 1..MAX_BANK_TRIES does not compile.
    from lqrdob_casadi.ccode.generate import MAX_BANK_TRIES

    gen = tmp_path / "p"
    _generate(["codegen/paper-2V.toml", "--params", "-o", str(gen)], gen)
    bound = {}
    for tries in (1, 2, MAX_BANK_TRIES):
        elf = m4.build_elf(
            [gen / "lqrdob.c"],
            [gen],
            "lqrdob",
            gen / f"t{tries}.elf",
            defines=["-DPIL_REARM", f"-DLQRDOB_BANK_TRIES={tries}"],
        )
        insns = m4.parse_objdump(m4._run(["arm-none-eabi-objdump", "-d", elf]).stdout)
        step = m4.static_worst(insns, "lqrdob_step_params")["cycles_hi"]
        for fn in ("lqrdob_step_bank", "lqrdob_rearm_bank"):
            w = m4.static_worst(insns, fn)
            assert all(f.startswith("lqrdob_") for f in w["reachable"]), w["reachable"]
            bound[fn, tries] = w["cycles_hi"]
        assert bound["lqrdob_step_bank", tries] > step  # the copy, then the step itself
    for fn in ("lqrdob_step_bank", "lqrdob_rearm_bank"):
        assert bound[fn, 1] < bound[fn, 2] < bound[fn, MAX_BANK_TRIES]
    # The generated measure reports them, from the same search.
    res = m4.measure(gen, prefix="lqrdob")
    assert res["generated"]["bank"]["lqrdob_step_bank"]["cycles_hi"] == bound["lqrdob_step_bank", 2]
    for bad in (0, MAX_BANK_TRIES + 1):
        with pytest.raises(m4.M4CyclesError, match="BANK_TRIES must be 1 to"):
            m4.build_elf([gen / "lqrdob.c"], [gen], "lqrdob", gen / "bad.elf", defines=[f"-DLQRDOB_BANK_TRIES={bad}"])
