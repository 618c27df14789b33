"""A controller's knob as every command and the API print it: ``crossover = 425.2 Hz``, ``R = 5.962 (...)``.

Imports nothing heavy, so the commands can import it at module level and ``--help`` stays fast.
"""

from __future__ import annotations

__all__ = ["knob_text", "target_knob_text"]


def knob_text(
    family: str, knob: float | None, knob_name: str, config, *, compact: bool = False, tuned_by: str = ""
) -> str:
    """The knob as every command prints it: ``crossover = 425.2 Hz``, ``R = 5.962 (59.62 x the config's 0.1)``.

    DOB-LQR's knob (``--knob``) scales the config's ``[lqr] R``; it is shown as the ``R`` it gives,
    the number ``lqrdob design`` prints, with the scale beside it (the spectrum DOB-LQR's ``rho`` is
    shown as it is). ``compact``: ``R=5.962`` for a table.
    ``tuned_by="margins"`` (no ``--knob``, no spectrum) says how the knob was chosen.
    """
    if knob is None:
        return "-"
    if tuned_by == "margins" and not compact:
        rule = "the most aggressive with peak |S| <= 6 dB and delay margin >= 1 sample: the scenario has no spectrum"
        return f"{knob_text(family, knob, knob_name, config)}, {rule}"
    name, _, unit = knob_name.partition(" (")
    unit = unit.rstrip(")")
    if family == "DOB-LQR" and knob_name == "R scale":  # the spectrum DOB-LQR's knob is its rho, as it is
        import numpy as np

        R0 = np.ravel(config.lqr.R)
        if R0.size == 1:
            R = knob * float(R0[0])
            return f"R={R:.4g}" if compact else f"R = {R:.4g} ({knob:.4g} x the config's {float(R0[0]):g})"
        name, unit = "R scale", ""
    if compact:
        return f"{name}={knob:.4g}"
    return f"{name} = {knob:.4g}" + (f" {unit}" if unit else "")


def target_knob_text(target, config) -> str:
    """:func:`knob_text` of a :class:`Choice` or a :class:`~lqrdob_casadi.ccode.target.Target`."""
    return knob_text(target.family, target.knob, target.knob_name, config, tuned_by=target.tuned_by)
