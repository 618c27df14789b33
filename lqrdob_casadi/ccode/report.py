"""The ``lqrdob codegen --json`` document, and the generator run that it reports.

One function for the command and ``lq.generate``, so the same controller gets the same files, the
same design hash and the same document either way (issue 35).
"""

from __future__ import annotations

import math
import warnings

from .options import VECTORS, CodegenOptions

__all__ = ["default_prefix", "generate_report"]


# The loop figures the document gives, by their target names (lqrdob_casadi.loop.targets.Targets).
MARGINS = ("peak_sensitivity_db", "delay_margin_samples", "common_delay_margin_samples")


def _margins(target) -> dict:
    """The generated controller's sampled loop as ``lqrdob analyze`` reports it: whether it is stable,
    peak ``|S|`` (with several inputs ``sigma_max(S)`` over the input directions), the delay margin
    (with several, the least over the inputs, each broken with the others closed) and the delay margin
    with every input delayed together (one input: the same number). A mirror's figures are None where
    its loop is unstable (one axis: ``loop_margins``' numbers, with ``stable`` false)."""
    ctrl = target.controller
    if ctrl.nu == 1:
        from ..loop.margins import loop_margins

        an = loop_margins(target.axis, ctrl, transfers=False)
        dm = float(an.delay_margin_samples)
        return {"stable": bool(an.stable), "peak_sensitivity_db": float(an.peak_sensitivity_db),
                "delay_margin_samples": dm, "common_delay_margin_samples": dm}  # fmt: skip
    from ..loop.targets import Targets
    from ..synthesis.tiptilt_targets import coupled_figures, loop_of

    loop = loop_of(target.axis, ctrl)
    if not loop.stable:
        return {"stable": False} | dict.fromkeys(MARGINS)
    figures, _ = coupled_figures(loop, Targets.of(dict.fromkeys(MARGINS, 1.0)))  # asks for each figure
    return {"stable": True} | {k: float(figures[k]) for k in MARGINS}


def default_prefix(family: str) -> str:
    """The C prefix of ``family``'s code without ``--prefix``: ``lqrdob`` for DOB-LQR, else the family.

    A competitor's default prefix is its family, so it links beside the DOB-LQR for an A/B test
    (as a C identifier: "pid-resonant" -> "pid_resonant"). ``family`` is the ``--controller`` name
    or the label (``"PID"``), so ``lq.generate`` of a competitor gets the command's prefix.
    """
    from ..modes import Family

    fam = Family(family)
    return "lqrdob" if fam is Family.DOB_LQR else fam.value.replace("-", "_")


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def generate_report(target, directory, options: CodegenOptions, *, vectors: bool = True, designed=None):
    """Write ``target``'s C into ``directory`` and build the ``lqrdob codegen --json`` document.

    The one place that document is built: the command prints it and ``lq.generate(...).to_json()``
    returns it, so the two cannot drift apart (issue 35). One document for one axis or a mirror.

    Parameters
    ----------
    target : Target
    directory : path
    options : CodegenOptions
    vectors : bool
        Also write ``vectors.csv``.
    designed : Designed, optional
        What the config designs (:func:`~lqrdob_casadi.selection.runs.designed`). When ``target``
        runs its controller, the document's ``certified`` and ``spectral_radius`` are its (a mirror's:
        at the coupling's worst corner), and when that is the paper's design its warnings lead the
        document's; another controller (a competitor, a given knob) has none of them (None).

    Returns
    -------
    code : GeneratedCode
    doc : dict
        The JSON document; ``doc["warnings"]`` is what the command prints as ``WARNING:`` lines.
    caught : list of warnings.WarningMessage
        Every warning the generator raised, for the caller to re-raise or print.
    """
    from .generate import UnboundedOutputWarning, generate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnboundedOutputWarning)
        code = generate(target, directory, options=options, vectors=vectors)
    ctrl = target.controller
    as_designed = designed is not None and ctrl is designed.controller
    # One list for both channels: what stderr warns of is what --json's "warnings" holds, in order
    # (the design's own, certified but perhaps unfit, then the generator's).
    said = list(designed.design.warnings) if as_designed and designed.spectrum is None else []
    said += [" ".join(str(w.message).split()) for w in caught if issubclass(w.category, UnboundedOutputWarning)]
    doc = {
        "directory": str(code.directory),
        "files": sorted(code.files) + ([VECTORS] if code.vectors else []),
        "design_sha256": code.design_hash,
        "controller": target.family,
        "nu": int(ctrl.nu),
        "knob": target.knob,
        "knob_name": target.knob_name or None,
        "prefix": options.prefix,
        "real": options.real,
        "target": options.target,
        "params": options.params,
        "delay": ctrl.latency,  # [loop] delay: an int when whole, as it always was
        "u_max": _finite(float(ctrl.u_max)),
        "input_max": _finite(options.input_max),
        "fault_after": code.context["fault_after"],
        "safe_output": options.safe_output,
        "certified": bool(designed.certified) if as_designed else None,
        "margins": _margins(target),
        "spectral_radius": float(designed.spectral_radius) if as_designed else None,
        "warnings": said,
    }
    return code, doc, list(caught)
