"""The ``lqrdob codegen --json`` document, and the generator run that it reports.

One function for the command and ``lq.generate``, so the same controller gets the same files, the
same design hash and the same document either way (issue 35).
"""

from __future__ import annotations

import math
import warnings

from .options import VECTORS, CodegenOptions

__all__ = ["default_prefix", "generate_report"]


def _margins(target) -> dict:
    """Peak |S| and delay margin of the generated controller's sampled loop, as `lqrdob analyze` gives them."""
    from ..loop.margins import loop_margins

    an = loop_margins(target.axis, target.controller, transfers=False)
    return {
        "stable": bool(an.stable),
        "peak_sensitivity_db": float(an.peak_sensitivity_db),
        "delay_margin_samples": float(an.delay_margin_samples),
    }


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


def generate_report(
    target, directory, options: CodegenOptions, *, vectors: bool = True, design=None, certified=None, rho=None
):
    """Write ``target``'s C into ``directory`` and build the ``lqrdob codegen --json`` document.

    The one place that document is built: the command prints it and ``lq.generate(...).to_json()``
    returns it, so the two cannot drift apart (issue 35).

    Parameters
    ----------
    target : Target
    directory : path
    options : CodegenOptions
    vectors : bool
        Also write ``vectors.csv``.
    design : Design, optional
        The config's certified one-axis design. When ``target`` is its controller as designed, its
        warnings lead the document's and ``certified`` is its; another controller has neither (None).
    certified, rho : bool and float, optional
        Of a two-axis step (its certificate and worst-corner spectral radius): given, the document is
        the two-axis one (``nu``, ``spectral_radius``, no one-axis ``margins``).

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
    two_axis = rho is not None
    as_designed = design is not None and target.controller is design.controller
    # One list for both channels: what stderr warns of is what --json's "warnings" holds, in order
    # (the design's own, certified but perhaps unfit, then the generator's).
    said = list(design.warnings) if as_designed else []
    said += [" ".join(str(w.message).split()) for w in caught if issubclass(w.category, UnboundedOutputWarning)]
    if not two_axis:
        certified = bool(design.certified) if as_designed else None
    ctrl = target.controller
    doc = {
        "directory": str(code.directory),
        "files": sorted(code.files) + ([VECTORS] if code.vectors else []),
        "design_sha256": code.design_hash,
        "controller": target.family,
        **({"nu": int(ctrl.nu)} if two_axis else {}),
        "knob": None if two_axis else target.knob,
        "knob_name": None if two_axis else (target.knob_name or None),
        "prefix": options.prefix,
        "real": options.real,
        "target": options.target,
        "params": options.params,
        "delay": ctrl.latency,  # [loop] delay: an int when whole, as it always was
        "u_max": _finite(float(ctrl.u_max)),
        "input_max": _finite(options.input_max),
        "fault_after": code.context["fault_after"],
        "safe_output": options.safe_output,
        "certified": None if certified is None else bool(certified),
        # One-axis loop margins; the two-axis loop has its certificate and spectral radius instead.
        "margins": None if two_axis else _margins(target),
        **({"spectral_radius": float(rho)} if two_axis else {}),
        "warnings": said,
    }
    return code, doc, list(caught)
