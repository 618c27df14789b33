"""``lqrdob codegen``: write the C controller and its golden vectors into a folder."""

from __future__ import annotations

import json
import math
import sys
import warnings
from functools import partial

from ..ccode.options import FAULT_AFTER_S, INPUT_MAX, REALS, TARGETS, VECTORS, CodegenOptions
from ..ccode.report import default_prefix, generate_report
from ..tuning.knobs import target_knob_text
from ._common import (
    add_config_arguments,
    add_controller_arguments,
    check_memory,
    check_output_dir,
    load_config,
    on_track,
)

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    add_config_arguments(p)
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DIR",
        help="folder to write into (created; only the generated files are replaced)",
    )
    add_controller_arguments(p)
    p.add_argument(
        "--target",
        choices=tuple(TARGETS),
        default="host",
        help="the processor: host (default), cortex-m4f (float on its single-precision FPU) or cortex-m7 "
        "(double on its double-precision FPU); sets the default --real and writes <prefix>.flags",
    )
    p.add_argument(
        "--real", choices=REALS, default="", help="C type of every number (default: the target's; host: double)"
    )
    p.add_argument(
        "--prefix",
        default=None,
        help="prefix of every C symbol, macro and file (default: lqrdob, and a competitor's family: pid, adrc, "
        "lqg, so that two controllers link into one firmware for an A/B test)",
    )
    p.add_argument(
        "--params",
        action="store_true",
        help="gains in a <prefix>_params struct (retunable without recompiling) instead of constants",
    )
    p.add_argument(
        "--input-max",
        type=float,
        default=INPUT_MAX,
        metavar="V",
        help=f"reject a sample with |x_i| or |r| above this as implausible (default {INPUT_MAX:g}; inf: NaN/Inf only)",
    )
    p.add_argument(
        "--fault-after",
        type=int,
        default=None,
        metavar="N",
        help="latch FAULT and output the safe value after N rejected samples in a row from a clean record; "
        f"intermittent rejections fill the same leaky bucket (default: {FAULT_AFTER_S * 1e3:g} ms of samples)",
    )
    p.add_argument(
        "--safe-output",
        type=float,
        default=0.0,
        metavar="V",
        help="the output while the fault is latched and after an overflow (default 0; within +-u_max)",
    )
    p.add_argument(
        "--unbounded",
        action="store_true",
        help="allow a design without [loop] u_max: the step's output is then unbounded (never for hardware)",
    )
    p.add_argument("--no-vectors", action="store_true", help=f"skip {VECTORS} (the golden trajectory of the scenario)")


def _require_limit(config, args) -> None:
    """Refuse a config without ``[loop] u_max`` unless ``--unbounded`` says so, before any design work.

    The limit must be inside the step: the observer is fed the applied ``u``, so a clamp outside the
    step leaves it believing the unclamped ``u`` acted and ``d_hat`` winds up (codegen/README.md).
    """
    from ..errors import ConfigError

    if math.isinf(config.loop.u_max) and not args.unbounded:
        raise ConfigError(
            f"{config.name!r} has no [loop] u_max: the generated step's output would be unbounded; "
            "give [loop] u_max (the driver's range, V), or --unbounded to generate it anyway "
            "(expected a finite u_max or --unbounded; got neither)"
        )


def run(args) -> int:
    check_output_dir(args.output, "-o")
    prefix = args.prefix if args.prefix is not None else default_prefix(args.controller)
    options = CodegenOptions(
        prefix=prefix,
        real=args.real,
        target=args.target,
        params=args.params,
        input_max=args.input_max,
        fault_after=args.fault_after,
        safe_output=args.safe_output,
    )
    config = load_config(args)
    _require_limit(config, args)
    check_memory(config)  # the reference's range (and the vectors) span the scenario, even with --no-vectors
    # A tip-tilt config: both axes in one step.
    return on_track(args, config, partial(_run_axis, options=options), partial(_run_tip_tilt, options=options))


def _run_axis(args, config, *, options) -> int:
    from ..ccode.generate import UnboundedOutputWarning
    from ..ccode.target import as_target
    from ..selection.select import choose
    from ..synthesis.pipeline import design

    choice = choose(config, args.controller, knob=args.knob, design=design(config))
    target = as_target(choice)
    code, doc, caught = generate_report(
        target, args.output, options, vectors=not args.no_vectors, designed=choice.designed
    )
    for w in caught:
        if not issubclass(w.category, UnboundedOutputWarning):  # that one is in doc["warnings"]
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for line in doc["warnings"]:
        print(f"lqrdob codegen: WARNING: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    margins, u_max = doc["margins"], float(target.controller.u_max)
    knob = "" if target.knob is None else f" ({target_knob_text(target, config)})"
    print(f"{config.name}: {target.family}{knob}: wrote {', '.join(doc['files'])} to {code.directory}")
    print(
        f"  target {options.target}, real = {options.real}, prefix = {options.prefix}, "
        f"{'gains in ' + options.prefix + '_params' if options.params else 'gains baked in'}, "
        f"delay = {target.controller.latency:g}, u_max = {u_max:g}; design sha256 {code.design_hash[:16]}"
    )
    print(
        f"  sampled loop: peak |S| {margins['peak_sensitivity_db']:.2f} dB, "
        f"delay margin {margins['delay_margin_samples']:.2f} samples" + ("" if margins["stable"] else ", UNSTABLE")
    )
    return 0


def _run_tip_tilt(args, config, *, options) -> int:
    """Both axes of a tip-tilt config in one C step: the two-axis DOB-LQR only."""
    from ..ccode.target import target_of_tip_tilt
    from ..selection.runs import designed
    from .tiptilt import refuse_other_families

    refuse_other_families(args)
    x = designed(config, paper=False)  # what [observer] method names: the two-axis DOB-LQR or the spectrum one
    ctrl = x.controller
    target = target_of_tip_tilt(config, ctrl)
    code, doc, _ = generate_report(target, args.output, options, vectors=not args.no_vectors, designed=x)
    margins = doc["margins"]
    for line in doc["warnings"]:
        print(f"lqrdob codegen: WARNING: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(
        f"{config.name}: {ctrl.name}, both axes in one step (nu = {ctrl.nu}): wrote {', '.join(doc['files'])} "
        f"to {code.directory}"
    )
    print(
        f"  target {options.target}, real = {options.real}, prefix = {options.prefix}, "
        f"{'gains in ' + options.prefix + '_params' if options.params else 'gains baked in'}, "
        f"delay = {ctrl.delay}, u_max = {float(ctrl.u_max):g} each axis; design sha256 {code.design_hash[:16]}"
    )
    print(
        f"  sampled loop: spectral radius {doc['spectral_radius']:.6f} at the worst corner, "
        + ("certified" if doc["certified"] else "NOT certified")
        + (
            f"; peak sigma_max(S) {margins['peak_sensitivity_db']:.2f} dB, delay margin "
            f"{margins['delay_margin_samples']:.2f} samples (each input, the other closed), "
            f"{margins['common_delay_margin_samples']:.2f} (both together)"
            if margins["stable"]
            else "; the nominal loop UNSTABLE"
        )
    )
    return 0
