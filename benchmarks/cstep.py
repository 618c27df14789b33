"""Item 1: the controller step in C, generated against hand-written, double and float.

Builds (into the build folder, never the source tree):

* the generated controller, ``lqrdob codegen``'s files for ``real = double`` and ``float``, through
  ``codegen/Makefile`` (its strict flags, ``-O2``) into ``liblqrdob.a``;
* the hand-written ``c/hand_step.c`` with ``design.h`` from :mod:`benchmarks.design_header`, the
  same flags, ``REAL = double`` and ``float``;
* the hand-written ``c/hand_contract.c``: the same arithmetic with the generated step's contract
  (input check, result check, held output, flags, ``n_rejected``), same header, same flags;
* ``c/bench_step.c`` once per step (and once around an empty step, the harness's own cost); the
  same-contract step goes through its ``-DBENCH_GEN`` path behind a ``lqrdob.h`` that maps the
  generated API's names onto ``hand_contract_*`` (:data:`CONTRACT_SHIM`).

Measures instructions per step with callgrind (``--toggle-collect`` on the step function: the
instructions of that function and what it calls, divided by the calls) and ns per step with
``clock_gettime`` over batches of calls; checks the float builds for double precision with
``objdump``/``nm``, on the host and, where ``arm-none-eabi-gcc`` exists, for a Cortex-M4F; and,
where QEMU is installed too, counts the Cortex-M4F cycles of the float steps with ``codegen/m4cycles.py``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .design_header import design_header
from .stats import log, median, percentile

HERE = Path(__file__).resolve().parent
C_DIR = HERE / "c"
CODEGEN = HERE.parent / "codegen"
# The flags of codegen/Makefile (CFLAGS = -std=c99 $(WARN) $(OPT)), used for every object here too.
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2"]
M4_ARCH = "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard"
BUDGET_NS = 200_000.0  # the 5 kHz loop's period, 200 us

VARIANTS = ("generated_double", "generated_float", "hand_double", "hand_float", "contract_double", "contract_float")
STEP_SYMBOL = {"generated": "lqrdob_step", "hand": "hand_step", "contract": "hand_contract_step"}

# bench_step.c's BENCH_GEN path calls the generated API; this header, found first on the include
# path, points those names at the same-contract hand-written step.
CONTRACT_SHIM = """/* written by benchmarks/cstep.py: the generated API's names for hand_contract.c */
#include "hand_contract.h"
typedef hand_contract_real lqrdob_real;
typedef hand_contract_state lqrdob_state;
#define LQRDOB_NX HAND_CONTRACT_NX
#define lqrdob_init hand_contract_init
#define lqrdob_step hand_contract_step
"""

WORST_CASE = (
    "not measured: the worst single call on a shared VM is set by the hypervisor and the host's other "
    "tenants (preemption, cache and TLB flushes), not by the step; the p99 here is of batch means. "
    "Bound it on the target (cycle counter around the ISR, caches cold) instead."
)

# Double precision in a float build. x86-64: scalar/packed double SSE/AVX arithmetic, conversions and
# compares, and x87; any target: soft-float double helpers and double libm functions.
_X86_DOUBLE = re.compile(
    r"^v?(add|sub|mul|div|sqrt|min|max|cmp\w*|comi|ucomi|movs|movap|movup|unpck[lh]|shufp|andp|andnp|orp|xorp|"
    r"fmadd\w*|fmsub\w*|fnmadd\w*|fnmsub\w*)(sd|pd)$|cvt\w*(sd|pd)\w*$|^f(ld|st|add|sub|mul|div|comi|ucomi)\w*$"
)
_ARM_DOUBLE = re.compile(r"\.f64\b")
_DOUBLE_SYMBOLS = re.compile(
    r"^(__aeabi_d\w+|__\w*df\w*|sin|cos|tan|sqrt|exp|log|pow|fabs|fmin|fmax|floor|ceil|round|trunc|fmod|copysign)$"
)


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    return proc


def _cc() -> str:
    return os.environ.get("CC", "gcc")


def build(design, out: Path) -> dict:
    """Generate, compile and link everything; returns the paths."""
    from lqrdob_casadi.ccode import CodegenOptions, generate

    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "design.h").write_text(design_header(design), encoding="utf-8")
    paths = {"bin": {}, "objects": {}}
    for real in ("double", "float"):
        gen = out / f"gen_{real}"
        generate(design, gen, options=CodegenOptions(real=real), vectors=False)
        lib_dir = out / f"lib_{real}"
        _run(["make", "-s", "-C", CODEGEN, f"GEN={gen}", f"OUT={lib_dir}", f"CC={_cc()}", "lib"])
        paths["objects"][f"generated_{real}"] = [lib_dir / "lqrdob.o"]
        hand_o = out / f"hand_step_{real}.o"
        _run([_cc(), *CFLAGS, f"-DREAL={real}", f"-I{out}", f"-I{C_DIR}", "-c", C_DIR / "hand_step.c", "-o", hand_o])
        paths["objects"][f"hand_{real}"] = [hand_o]
        bench = C_DIR / "bench_step.c"
        exe = out / f"bench_generated_{real}"
        _run([_cc(), *CFLAGS, "-DBENCH_GEN", f"-I{gen}", bench, lib_dir / "liblqrdob.a", "-lm", "-o", exe])
        paths["bin"][f"generated_{real}"] = exe
        exe = out / f"bench_hand_{real}"
        _run([_cc(), *CFLAGS, "-DBENCH_HAND", f"-DREAL={real}", f"-I{C_DIR}", bench, hand_o, "-lm", "-o", exe])
        paths["bin"][f"hand_{real}"] = exe
        contract_o = out / f"hand_contract_{real}.o"
        _run(
            [
                _cc(),
                *CFLAGS,
                f"-DREAL={real}",
                f"-I{out}",
                f"-I{C_DIR}",
                "-c",
                C_DIR / "hand_contract.c",
                "-o",
                contract_o,
            ]
        )
        paths["objects"][f"contract_{real}"] = [contract_o]
        shim = out / f"contract_shim_{real}"
        shim.mkdir(exist_ok=True)
        (shim / "lqrdob.h").write_text(CONTRACT_SHIM, encoding="utf-8")
        exe = out / f"bench_contract_{real}"
        _run(
            [
                _cc(),
                *CFLAGS,
                "-DBENCH_GEN",
                f"-DREAL={real}",
                f"-I{shim}",
                f"-I{C_DIR}",
                bench,
                contract_o,
                "-lm",
                "-o",
                exe,
            ]
        )
        paths["bin"][f"contract_{real}"] = exe
        paths["gen_" + real] = gen
    exe = out / "bench_null_double"
    _run([_cc(), *CFLAGS, "-DBENCH_NULL", C_DIR / "bench_step.c", "-lm", "-o", exe])
    paths["bin"]["null_double"] = exe
    return paths


def callgrind(exe: Path, symbol: str, calls: int, out: Path) -> dict:
    """Instructions per call inside ``symbol`` (inclusive), and the split by function."""
    cg = out / f"callgrind.{exe.name}.out"
    _run(
        [
            "valgrind",
            "--tool=callgrind",
            f"--toggle-collect={symbol}",
            f"--callgrind-out-file={cg}",
            exe,
            "count",
            calls,
        ]
    )
    total = None
    for line in cg.read_text(encoding="utf-8", errors="replace").splitlines():
        if line.startswith(("summary:", "totals:")):
            total = int(line.split()[1])
    if total is None:
        raise RuntimeError(f"no summary line in {cg}")
    split = {}
    if shutil.which("callgrind_annotate"):
        ann = _run(["callgrind_annotate", "--inclusive=no", "--threshold=100", cg]).stdout
        for m in re.finditer(r"^\s*([\d,]+)\s+(?:\(\s*[\d.]+%\)\s+)?\S*?:?(\w+)\s", ann, re.M):
            n, fn = int(m.group(1).replace(",", "")), m.group(2)
            if fn != "PROGRAM" and n > 0:
                split[fn] = round(n / calls, 2)
    return {"instructions_per_step": total / calls, "calls": calls, "self_by_function": split}


def time_steps(bins: dict, *, rounds: int, batches: int, calls: int) -> dict:
    """ns per call of every binary: ``rounds`` runs of each, interleaved, pooled."""
    samples = {k: [] for k in bins}
    for _ in range(rounds):
        for k, exe in bins.items():
            out = _run([exe, "time", batches, calls]).stdout.split()
            samples[k].extend(float(v) for v in out)
    return samples


def _objdump(tool: str, objects) -> set[str]:
    text = _run([tool, "-d", "--no-show-raw-insn", *objects]).stdout
    mnemonics = set()
    for line in text.splitlines():
        parts = line.split("\t")
        if len(parts) >= 2 and parts[0].strip().endswith(":"):
            mnemonics.add(parts[1].split()[0] if parts[1].split() else "")
    return mnemonics


def _undefined(tool: str, objects) -> set[str]:
    text = _run([tool, "-u", *objects]).stdout
    return {line.split()[-1] for line in text.splitlines() if line.strip() and not line.endswith(":")}


def double_check(objects, *, objdump="objdump", nm="nm", arm=False) -> dict:
    mnemonics = _objdump(objdump, objects)
    if arm:
        text = _run([objdump, "-d", "--no-show-raw-insn", *objects]).stdout
        double_insns = sorted({m.group(0) for m in re.finditer(r"\bv\w+\.f64\b", text)})
    else:
        double_insns = sorted(m for m in mnemonics if _X86_DOUBLE.search(m))
    undefined = sorted(_undefined(nm, objects))
    double_calls = [s for s in undefined if _DOUBLE_SYMBOLS.match(s)]
    return {
        "double_instructions": double_insns,
        "undefined_symbols": undefined,
        "double_calls": double_calls,
        "ok": not double_insns and not double_calls,
    }


def arm_objects(design_paths: dict, out: Path) -> dict | None:
    """The float builds for a Cortex-M4F (single-precision FPU), if the cross compiler is here."""
    cc = shutil.which("arm-none-eabi-gcc")
    if cc is None:
        return None
    lib_dir = out / "lib_float_m4"
    _run(
        [
            "make",
            "-s",
            "-C",
            CODEGEN,
            f"GEN={design_paths['gen_float']}",
            f"OUT={lib_dir}",
            f"CC={cc}",
            f"ARCH={M4_ARCH}",
            "AR=arm-none-eabi-ar",
            "lib",
        ]
    )
    hand_o = out / "hand_step_float_m4.o"
    _run(
        [
            cc,
            *CFLAGS,
            *M4_ARCH.split(),
            "-DREAL=float",
            f"-I{out}",
            f"-I{C_DIR}",
            "-c",
            C_DIR / "hand_step.c",
            "-o",
            hand_o,
        ]
    )
    contract_o = out / "hand_contract_float_m4.o"
    _run(
        [
            cc,
            *CFLAGS,
            *M4_ARCH.split(),
            "-DREAL=float",
            f"-I{out}",
            f"-I{C_DIR}",
            "-c",
            C_DIR / "hand_contract.c",
            "-o",
            contract_o,
        ]
    )
    return {"generated_float": [lib_dir / "lqrdob.o"], "hand_float": [hand_o], "contract_float": [contract_o]}


M4_TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-objdump", "arm-none-eabi-nm", "qemu-system-arm")


def m4_cycles(design_paths: dict, out: Path) -> dict:
    """Cortex-M4F cycles of the generated and the same-contract float steps (codegen/m4cycles.py),
    without and with floating-point contraction."""
    import importlib.util

    missing = [t for t in M4_TOOLS if shutil.which(t) is None]
    if missing:
        return {
            "skipped": f"not installed: {', '.join(missing)} (apt-get install gcc-arm-none-eabi "
            "libnewlib-arm-none-eabi qemu-system-arm)"
        }
    import sys

    mod = sys.modules.get("m4cycles")
    if mod is None:  # a script in codegen/, not a package: load it by path (dataclasses need it registered)
        spec = importlib.util.spec_from_file_location("m4cycles", CODEGEN / "m4cycles.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["m4cycles"] = mod
        spec.loader.exec_module(mod)
    return {
        f"fp_contract_{mode}": mod.measure(
            design_paths["gen_float"], design_header=out / "design.h", fp_contract=mode, out=out / f"m4cycles_{mode}"
        )
        for mode in ("off", "fast")
    }


def run(design, out: Path, *, smoke: bool) -> dict:
    log("C step: building the generated and hand-written steps")
    out = out.resolve()
    paths = build(design, out)
    result: dict = {"variants": {}, "worst_case": WORST_CASE}

    # Instructions.
    calls = 2_000 if smoke else 100_000
    if shutil.which("valgrind"):
        for v in VARIANTS:
            log(f"C step: callgrind {v}")
            result["variants"].setdefault(v, {}).update(
                callgrind(paths["bin"][v], STEP_SYMBOL[v.split("_")[0]], calls, out)
            )
        result["callgrind"] = {"calls": calls}
    else:
        result["callgrind"] = {"skipped": "valgrind is not installed (apt-get install valgrind)"}

    # Time.
    rounds, batches, per_batch = (2, 20, 1000) if smoke else (5, 400, 1000)
    log(f"C step: timing {rounds} x {batches} batches of {per_batch} calls")
    samples = time_steps(paths["bin"], rounds=rounds, batches=batches, calls=per_batch)
    for v, ns in samples.items():
        ns = np.asarray(ns)
        entry = result["variants"].setdefault(v, {})
        entry.update(
            {
                "ns_median": median(ns),
                "ns_p99": percentile(ns, 99),
                "ns_min": float(ns.min()),
                "batches": int(ns.size),
                "calls_per_batch": per_batch,
            }
        )
        if not v.startswith("null"):
            entry["budget_ratio"] = BUDGET_NS / entry["ns_median"]
            entry["budget_ratio_p99"] = BUDGET_NS / entry["ns_p99"]
    result["timing"] = {
        "rounds": rounds,
        "batches_per_round": batches,
        "calls_per_batch": per_batch,
        "budget_ns": BUDGET_NS,
    }

    # Ratios generated / hand-written.
    V = result["variants"]
    result["ratios"] = {}
    for real in ("double", "float"):
        g, h, hc = V[f"generated_{real}"], V[f"hand_{real}"], V[f"contract_{real}"]
        r = {"ns_median": g["ns_median"] / h["ns_median"], "ns_median_vs_contract": g["ns_median"] / hc["ns_median"]}
        if "instructions_per_step" in g:
            r["instructions"] = g["instructions_per_step"] / h["instructions_per_step"]
            r["instructions_vs_contract"] = g["instructions_per_step"] / hc["instructions_per_step"]
        result["ratios"][real] = r

    # Double precision in the float builds.
    checks = {
        "x86_64": {k: double_check(paths["objects"][k]) for k in ("generated_float", "hand_float", "contract_float")}
    }
    m4 = arm_objects(paths, out)
    if m4 is None:
        checks["cortex_m4"] = {"skipped": "arm-none-eabi-gcc is not installed (apt-get install gcc-arm-none-eabi)"}
    else:
        checks["cortex_m4"] = {
            k: double_check(o, objdump="arm-none-eabi-objdump", nm="arm-none-eabi-nm", arm=True) for k, o in m4.items()
        }
    # And the double build, to show the check finds double precision where there is some.
    checks["x86_64_double_build_control"] = {"generated_double": double_check(paths["objects"]["generated_double"])}
    result["float_double_precision"] = checks
    log("C step: Cortex-M4F cycles (codegen/m4cycles.py on QEMU)")
    result["m4_cycles"] = m4_cycles(paths, out)
    result["flags"] = " ".join(CFLAGS)
    return result
