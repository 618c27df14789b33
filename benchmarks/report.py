"""Targets met or missed, and the results as markdown for ``docs/benchmarks.md``."""

from __future__ import annotations

import math
from pathlib import Path

BEGIN = (
    "<!-- BEGIN RESULTS: written by `python -m benchmarks`; edit the prose around these markers, not between them -->"
)
END = "<!-- END RESULTS -->"


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _target(key, what, value, op, limit, unit=""):
    if value is None:
        return {
            "key": key,
            "what": what,
            "value": None,
            "op": op,
            "target": limit,
            "met": None,
            "note": "not measured in this run",
        }
    if op == "==":
        met = value == limit
        return {"key": key, "what": what, "value": value, "op": op, "target": limit, "met": met}
    met = value <= limit if op == "<=" else value >= limit
    ratio = value / limit if limit else math.inf
    if op == "<=":
        by = f"{ratio:.2f}x the limit" + ("" if met else f" ({(ratio - 1) * 100:.0f}% over)")
    else:
        by = f"{ratio:.2f}x the target" + ("" if met else f" ({(1 - ratio) * 100:.0f}% short)")
    return {
        "key": key,
        "what": what,
        "value": value,
        "op": op,
        "target": limit,
        "unit": unit,
        "met": met,
        "ratio_to_target": ratio,
        "by": by,
    }


def targets(res: dict) -> list[dict]:
    c = res.get("c_step", {})
    V = c.get("variants", {})
    out = []
    for real in ("double", "float"):
        out.append(
            _target(
                f"c_{real}_instr_ratio",
                f"generated {real} step instructions / hand-written {real}",
                _get(c, "ratios", real, "instructions"),
                "<=",
                1.3,
                "x",
            )
        )
        out.append(
            _target(
                f"c_{real}_instr",
                f"generated {real} step, instructions per step",
                _get(V, f"generated_{real}", "instructions_per_step"),
                "<=",
                100,
                "instructions",
            )
        )
        out.append(
            _target(
                f"c_{real}_instr_vs_contract",
                f"generated {real} step instructions / hand-written {real} with the same contract",
                _get(c, "ratios", real, "instructions_vs_contract"),
                "<=",
                1.1,
                "x",
            )
        )
    fp = _get(c, "float_double_precision")
    if fp:
        ok = all(
            v.get("ok")
            for arch, group in fp.items()
            if not arch.endswith("control") and "skipped" not in group
            for k, v in group.items()
            if k.startswith("generated")
        )
        out.append(
            _target(
                "c_float_no_double", "generated float step: no double-precision instructions or calls", ok, "==", True
            )
        )

    m4 = _get(c, "m4_cycles", "fp_contract_off", "ratio", "common")
    out.append(
        _target(
            "m4_cycles_vs_contract",
            "Cortex-M4F cycles, generated / same-contract hand-written, common path "
            "(the larger of the lo and hi bounds)",
            max(m4["lo"], m4["hi"]) if m4 else None,
            "<=",
            1.2,
            "x",
        )
    )

    L = _get(res, "loop", "methods") or {}
    comp = L.get("toolkit_compiled", {})
    hand = L.get("hand_c", {})
    out.append(
        _target(
            "sim_vs_hand_c",
            "simulate (compiled) wall time / hand-written C loop",
            comp.get("wall_s") / hand["wall_s"] if comp.get("wall_s") and hand.get("wall_s") else None,
            "<=",
            1.5,
            "x",
        )
    )
    for group, keys in (
        ("control", ("control_one_system", "control_interconnect")),
        ("scipy", ("scipy_rk45", "scipy_dop853")),
    ):
        ms = [L[k] for k in keys if k in L and "wall_s" in L[k]]
        fastest = min(ms, key=lambda m: m["wall_s"]) if ms else None
        speed = fastest["wall_s"] / comp["wall_s"] if fastest and comp.get("wall_s") else None
        name = "python-control" if group == "control" else "per-sample solve_ivp"
        t = _target(
            f"sim_speedup_{group}", f"{name} loop (fastest variant) wall / simulate (compiled)", speed, ">=", 200, "x"
        )
        if fastest:
            t["against"] = fastest["label"]
        out.append(t)
        # Accuracy on the same horizon: the toolkit's deviation over the samples the slow loop ran.
        dev = comp.get("max_state_deviation_slow_horizon")
        worst_ok = None
        if dev is not None and ms:
            worst_ok = all(dev <= m["max_state_deviation"] * (1 + 1e-9) + 1e-300 for m in ms)
        t = _target(
            f"sim_deviation_{group}",
            f"simulate (compiled) deviation from the reference <= every {name} loop's, same horizon",
            worst_ok,
            "==",
            True,
        )
        if dev is not None:
            t["toolkit_deviation"] = dev
            t["their_deviation"] = {m["label"]: m["max_state_deviation"] for m in ms}
        out.append(t)

    A = res.get("analysis", {})
    out.append(
        _target(
            "analysis_ms",
            "frequency analysis of one design (1,000 frequencies, margins, poles), median",
            A.get("ours_ms"),
            "<=",
            50,
            "ms",
        )
    )
    out.append(
        _target(
            "analysis_vs_control", "python-control on the same loop / ours (median wall)", A.get("ratio"), ">=", 1, "x"
        )
    )

    S = res.get("startup", {})
    out.append(
        _target("design_s", "design(config) after imports, median", _get(S, "design", "design_s"), "<=", 0.2, "s")
    )
    out.append(
        _target(
            "import_s",
            "import lqrdob_casadi (minus the bare interpreter)",
            _get(S, "imports", "lqrdob_casadi", "import_s"),
            "<=",
            0.3,
            "s",
        )
    )
    R = res.get("robust", {})
    out.append(
        _target(
            "robust_1000_s",
            "lqrdob robust: 1,000 plants of the 40 s scenario, 2 workers",
            _get(R, "simulate_big", "wall_s") if _get(R, "simulate_big", "samples") == 1000 else None,
            "<=",
            60,
            "s",
        )
    )
    out.append(
        _target(
            "robust_1000_vs_hand_c",
            "lqrdob robust, 1,000 plants on 2 workers / the hand-written C loop's bound (same run)",
            _get(R, "simulate_big_over_hand_c") if _get(R, "simulate_big", "samples") == 1000 else None,
            "<=",
            1.5,
            "x",
        )
    )
    out.append(
        _target(
            "robust_speedup_2",
            "lqrdob robust: 2 workers / 1 worker (simulated samples)",
            _get(R, "speedup_2_workers"),
            ">=",
            1.8,
            "x",
        )
    )
    out.append(
        _target(
            "robust_margins_100k_s",
            "lqrdob robust --no-simulate: 100,000 plants, 2 workers",
            _get(R, "no_simulate", "wall_s") if _get(R, "no_simulate", "samples") == 100_000 else None,
            "<=",
            10,
            "s",
        )
    )
    return out


# --- markdown --------------------------------------------------------------------------------------


def _f(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e5 or a < 1e-3:
        return f"{v:.{digits - 1}e}"
    if a >= 100:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


def _row(*cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def markdown(res: dict) -> str:
    lines = []
    m = res["machine"]
    lines += [
        f"Run `{res['command']}` on {res['date']} at commit `{res.get('git', {}).get('commit') or '?'}`"
        + (" (with uncommitted changes)" if res.get("git", {}).get("dirty") else "")
        + ".",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores ({', '.join(m['cpu_flags']) or 'no SIMD flags read'}); {m['platform']}; "
        f"Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, CasADi {m['casadi']}, cvxpy {m.get('cvxpy')}, "
        f"python-control {m.get('control') or 'absent'}; {m['gcc']}; {m.get('valgrind') or 'no valgrind'}"
        + (f"; OPENBLAS_CORETYPE={m['OPENBLAS_CORETYPE']}" if m.get("OPENBLAS_CORETYPE") else "")
        + (
            f"; numpy's OpenBLAS: kernel {m['openblas']['core']}, {m['openblas']['threads']} threads"
            if _get(m, "openblas", "core")
            else ""
        )
        + ".",
        "",
    ]
    if res.get("smoke"):
        lines += ["**Smoke run**: tiny horizons and few repetitions; the numbers only show that the code runs.", ""]

    # 1. C step.
    c = res.get("c_step")
    if c:
        V = c["variants"]
        lines += [
            f"**Controller step in C** (`{c['flags']}`; instructions by callgrind inside the step function, "
            f"{_f(_get(c, 'callgrind', 'calls'))} calls; ns per call: median and p99 of {_f(V['generated_double']['batches'])} "
            f"batch means of {_f(c['timing']['calls_per_batch'])} calls)",
            "",
        ]
        lines += [
            _row(
                "step",
                "instructions / step",
                "ns / step, median",
                "ns, p99 of batches",
                "generated / hand, instructions",
                "generated / hand, ns",
                "budget 200 us / median",
            ),
            _row(*["---"] * 7),
        ]
        for v, label in (
            ("generated_double", "generated, double"),
            ("hand_double", "hand-written, double"),
            ("contract_double", "hand-written, same contract, double"),
            ("generated_float", "generated, float"),
            ("hand_float", "hand-written, float"),
            ("contract_float", "hand-written, same contract, float"),
        ):
            e = V.get(v, {})
            if not e:
                continue
            real = v.split("_")[1]
            gen = v.startswith("generated")
            lines.append(
                _row(
                    label,
                    _f(e.get("instructions_per_step")),
                    _f(e.get("ns_median")),
                    _f(e.get("ns_p99")),
                    _f(_get(c, "ratios", real, "instructions")) if gen else "",
                    _f(_get(c, "ratios", real, "ns_median")) if gen else "",
                    _f(e.get("budget_ratio")),
                )
            )
        vs = [
            f"{real} {_f(_get(c, 'ratios', real, 'instructions_vs_contract'))}x instructions, "
            f"{_f(_get(c, 'ratios', real, 'ns_median_vs_contract'))}x ns"
            for real in ("double", "float")
            if _get(c, "ratios", real, "instructions_vs_contract") is not None
        ]
        if vs:
            lines += [
                "",
                "Generated / hand-written with the same contract (`benchmarks/c/hand_contract.c`: input check, "
                "result check, held output, flags, `n_rejected`): " + "; ".join(vs) + ".",
            ]
        nul = V.get("null_double", {})
        split = _get(V, "generated_double", "self_by_function") or {}
        lines += [
            "",
            f"Harness loop with an empty step: {_f(nul.get('ns_median'))} ns a call (included above). "
            + (
                "The generated double step's instructions by function: "
                + ", ".join(f"`{k}` {_f(v)}" for k, v in split.items())
                + ". "
                if split
                else ""
            )
            + f"Worst case single call: {c['worst_case']}",
            "",
        ]
        fp = c.get("float_double_precision", {})
        bits = []
        for arch, group in fp.items():
            if arch.endswith("control"):
                continue
            if "skipped" in group:
                bits.append(f"{arch}: skipped ({group['skipped']})")
                continue
            for k, v in group.items():
                bits.append(
                    f"{arch} {k.replace('_', ' ')}: "
                    + (
                        "no double precision"
                        if v["ok"]
                        else f"DOUBLE: {', '.join(v['double_instructions'] + v['double_calls'])}"
                    )
                )
        ctrl_check = _get(fp, "x86_64_double_build_control", "generated_double", "double_instructions")
        lines += [
            "Float builds, `objdump -d` and `nm -u`: "
            + "; ".join(bits)
            + (f" (the same check on the double build finds {', '.join(ctrl_check)})." if ctrl_check else "."),
            "",
        ]

    m4 = _get(c, "m4_cycles") if c else None
    if m4 and "skipped" in m4:
        lines += [f"**Cortex-M4F cycles**: skipped ({m4['skipped']}).", ""]
    elif m4:
        off = m4["fp_contract_off"]
        lines += [
            f"**Cortex-M4F cycles of the float step** (`python3 codegen/m4cycles.py GEN --design-header design.h "
            f"[--fp-contract fast]`: the executed path of each case traced on QEMU's mps2-an386, priced with "
            f"{off['model']}; `{off['flags']}`)",
            "",
        ]
        lines += [
            _row(
                "step",
                "-ffp-contract",
                "common, cycles",
                "worst, cycles",
                "worst case",
                "instructions (common)",
                "code B + literal pool B",
            ),
            _row(*["---"] * 7),
        ]
        for mode, r in m4.items():
            for who, label in (("generated", "generated"), ("hand_contract", "hand-written, same contract")):
                e = r.get(who)
                if not e:
                    continue
                cm, w, code = e["cases"]["common"], e["worst"], e["code"]
                lines.append(
                    _row(
                        label,
                        mode.rsplit("_", 1)[1],
                        f"{cm['cycles_lo']}-{cm['cycles_hi']}",
                        f"{w['cycles_lo']}-{w['cycles_hi']}",
                        w["case"].replace("_", " "),
                        cm["instructions"],
                        f"{code['text_bytes']} + {code['literal_pool_bytes']}",
                    )
                )
        q = off.get("ratio", {})
        if q:
            lines += [
                "",
                "Generated / same-contract, `-ffp-contract=off`: common "
                f"{q['common']['lo']:.2f}-{q['common']['hi']:.2f}x, worst {q['worst']['lo']:.2f}-{q['worst']['hi']:.2f}x.",
            ]
        lines.append("")

    # 2. Python step.
    p = res.get("py_step")
    if p:
        lines += [
            f"**Controller step from Python** (us per call, median of {p['repeats']} x {_f(p['calls_per_repeat'])} calls; "
            f"numpy and CasADi steps agree to {_f(p['numpy_vs_casadi_max_rel_diff'])} relative)",
            "",
        ]
        lines += [_row("implementation", "us / call, median", "us / call, min"), _row("---", "---", "---")]
        for k, label in (
            ("casadi_function", "CasADi Function `controller_step(ctrl)`, numpy in"),
            ("compiled_step", "generated C via `ccode.sil.compiled_step` (casadi.external)"),
            ("numpy", "plain numpy (`benchmarks/numpy_impl.py`)"),
            ("casadi_function_dm_inputs", "diagnostic: the CasADi Function with inputs already `casadi.DM`"),
        ):
            lines.append(_row(label, _f(p[k]["us_median"]), _f(p[k]["us_min"])))
        lines.append("")

    # 3. Loop.
    lp = res.get("loop")
    if lp:
        lines += [
            f"**Closed loop**: the paper scenario, {_f(lp['duration_s'])} s at {_f(1 / lp['Ts'])} Hz ({_f(lp['samples'])} samples), "
            f"RK4 with {lp['substeps']} sub-steps; wall time of the simulation only (median of {lp['repeats']} runs for the "
            f"fast methods); the per-sample Python loops ran {_f(lp['slow_horizon_s'])} s and are scaled by the number of samples. "
            f"Deviation: largest |x - x_ref| over the samples run, x_ref from `simulate_reference` (DOP853, rtol 1e-12); "
            f"|x_ref| reaches {', '.join(_f(v) for v in lp.get('reference_max_abs_by_state', []))} (position, velocity).",
            "",
        ]
        lines += [
            _row(
                "method",
                f"wall s ({_f(lp['duration_s'])} s)",
                "ran, s",
                "x hand C",
                "x simulate (compiled)",
                "max deviation",
                f"deviation, first {_f(lp['slow_horizon_s'])} s",
                f"vs exact-interval ref, first {_f(lp['slow_horizon_s'])} s",
                "compile s",
                "build s",
            ),
            _row(*["---"] * 10),
        ]
        for e in lp["methods"].values():
            if "skipped" in e:
                lines.append(_row(e["label"], f"skipped: {e['skipped']}", *[""] * 8))
                continue
            lines.append(
                _row(
                    e["label"],
                    _f(e["wall_s"]),
                    _f(e["horizon_s"]) + (" (scaled)" if e.get("scaled_from_s") else ""),
                    _f(e["ratio_to_hand_c"]),
                    _f(e["ratio_to_toolkit_compiled"]),
                    _f(e["max_state_deviation"]),
                    _f(e.get("max_state_deviation_slow_horizon", e["max_state_deviation"])),
                    _f(e.get("max_state_deviation_exact_ref")),
                    _f(e.get("compile_s")),
                    _f(e.get("build_s")),
                )
            )
        hand = lp["methods"].get("hand_c", {})
        lines += [
            "",
            f"The hand-written loop's signal table (sin/exp at the stage times, before its clock starts) takes "
            f"{_f(hand.get('signal_table_s'))} s; the toolkit's input data is in its build s. "
            f"The reference itself: `simulate_reference` and DOP853 on sample intervals of exactly Ts differ by "
            f"{_f(_get(lp, 'reference', 'exact_interval_vs_reference'))} over the first {_f(lp['slow_horizon_s'])} s"
            + (
                f"; computing the reference took {_f(_get(lp, 'reference', 'wall_s'))} s"
                if _get(lp, "reference", "wall_s")
                else " (reference from the build folder's cache)"
            )
            + ".",
            "",
        ]

    # 4. Start-up.
    s = res.get("startup")
    if s:
        d, im, cli = s["design"], s["imports"], s["cli_design"]
        lines += [
            '**Design and start-up** (fresh interpreters; imports: median wall of `python -c "import ..."` minus '
            f"`python -c pass`, {im['repeats']} runs each)",
            "",
        ]
        lines += [
            _row("what", "s"),
            _row("---", "---"),
            _row(
                f"`design(config)` after imports, median of {d['repeats']} calls in each of {d['processes']} processes",
                _f(d["design_s"]),
            ),
            _row(
                "`design(config)`, first call in the process (lazy cvxpy import, first solver set-up)",
                _f(d["first_design_s"]),
            ),
            _row(
                "`import lqrdob_casadi` (timed inside the interpreter)",
                f"{_f(im['lqrdob_casadi']['import_s'])} ({_f(im['lqrdob_casadi'].get('in_process_s'))})",
            ),
            _row(
                "`import lqrdob_casadi.synthesis` (timed inside)",
                f"{_f(im['lqrdob_casadi.synthesis']['import_s'])} ({_f(im['lqrdob_casadi.synthesis'].get('in_process_s'))})",
            ),
            _row(
                "`import cvxpy`, what the first design call pays (timed inside)",
                f"{_f(im['cvxpy']['import_s'])} ({_f(im['cvxpy'].get('in_process_s'))})",
            ),
            _row("`lqrdob design`: start to first output", _f(cli["first_output_s"])),
            _row("`lqrdob design`: start to exit", _f(cli["total_s"])),
            _row("bare interpreter start (subtracted above)", _f(im["bare_interpreter_s"])),
            "",
        ]

    # 5. The mirror family (issue 19).
    if res.get("mirror_grid"):
        from .mirror_grid import markdown as grid_markdown

        lines += grid_markdown(res["mirror_grid"])

    # Targets.
    lines += ["**Targets**", "", _row("target", "value", "limit", "met", "by"), _row("---", "---", "---", "---", "---")]
    for t in res.get("targets", []):
        met = "-" if t["met"] is None else ("met" if t["met"] else "**missed**")
        value = t["value"]
        if t["key"].startswith("sim_deviation") and "toolkit_deviation" in t:
            theirs = ", ".join(_f(v) for v in t["their_deviation"].values())
            value = f"{_f(t['toolkit_deviation'])} vs {theirs}"
        lines.append(
            _row(
                t["what"],
                _f(value) if not isinstance(value, str) else value,
                f"{t['op']} {_f(t['target'])}",
                met,
                t.get("by", t.get("note", "")),
            )
        )
    return "\n".join(lines) + "\n"


def update_docs(path: Path, table: str) -> None:
    """Replace what is between the markers (or append the section when they are missing)."""
    text = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    block = f"{BEGIN}\n\n{table}\n{END}"
    if BEGIN in text and END in text:
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip("\n") + "\n\n## Results\n\n" + block + "\n"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
