"""The controller a config runs: the one place that reads ``[observer] method`` to choose it.

With ``method = "bandwidth"`` or ``"given"`` it is the paper's DOB-LQR design
(:func:`~lqrdob_casadi.synthesis.pipeline.design`); with ``method = "spectrum"`` it is the spectrum
DOB-LQR co-designed on the config's jitter scenario (:func:`~lqrdob_casadi.spectral.search.design_spectrum_dob`),
the paper's design beside it as the reference. A tip-tilt config runs the two-axis DOB-LQR
(:func:`~lqrdob_casadi.synthesis.tiptilt.design_tip_tilt`) or, with both axes' ``method = "spectrum"``,
the two-axis spectrum DOB-LQR (:func:`~lqrdob_casadi.spectral.tiptilt.design_tip_tilt_spectrum`).

Every path calls :func:`designed`: ``lqrdob design``, :func:`~lqrdob_casadi.selection.select.choose` (so
``analyze``, ``simulate``, ``robust`` and ``codegen``), the tip-tilt commands and the Python API, so
they cannot run different controllers for one config (issue 30).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .._json import to_jsonable
from ..errors import ConfigError
from ..model.tiptilt_config import TipTiltConfig
from ..modes import ObserverMethod

__all__ = ["Designed", "designed"]

SPECTRUM_PHASE = "co-designing the spectrum DOB-LQR (its two weights, for the least residual)"


@dataclass(frozen=True, eq=False)
class Designed:
    """What a config designs, and which of it runs.

    Attributes
    ----------
    config : Config or TipTiltConfig
    design : Design, TipTiltDesign or None
        The paper's DOB-LQR design (one axis or two); None only for a tip-tilt spectrum config
        designed without it (``paper=False``).
    spectrum : SpectrumDesign, TipTiltSpectrumDesign or None
        The spectrum DOB-LQR of ``[observer] method = "spectrum"``, else None.
    """

    config: Any
    design: Any
    spectrum: Any = None

    @property
    def runs(self):
        """The design object whose controller runs: the spectrum one if there is one, else the paper's."""
        return self.design if self.spectrum is None else self.spectrum

    @property
    def controller(self):
        """The controller that runs."""
        return self.runs.controller

    @property
    def tuned_by(self) -> str:
        """``"spectrum"`` (co-designed on the scenario) or ``""`` (as designed), as a Choice says it."""
        return "" if self.spectrum is None else "spectrum"

    @property
    def certified(self) -> bool:
        """The certificate of the controller that runs (the spectrum one's Lyapunov certificate)."""
        return bool(self.design.certified if self.spectrum is None else self.spectrum.certificate.holds)

    @property
    def spectral_radius(self) -> float:
        """Of the sampled loop of the controller that runs, at the worst corner its certificate checks
        (one axis: of ``D2 F E1``; a mirror: of the coupling's uncertainty)."""
        if self.spectrum is not None:
            return float(max(self.spectrum.certificate.spectral_radius.values()))
        return float(self.design.sampled.rho)

    def document(self) -> dict:
        """The ``lqrdob design --json`` document: the paper's design, and its spectrum DOB-LQR as ``spectrum``.

        The one place it is built: the command prints it and ``lq.design(...).to_json()`` returns it,
        so the two cannot drift apart (issue 35).
        """
        out = to_jsonable(self.design.summary())
        if self.spectrum is not None:
            out["spectrum"] = to_jsonable(self.spectrum.summary())
        return out


def _spectrum(config) -> bool:
    """Whether ``config`` asks for the spectrum DOB-LQR: the one test of ``[observer] method``."""
    asked = [c.observer.method is ObserverMethod.SPECTRUM for c in config.axes]
    if any(asked) and not all(asked):
        raise ConfigError("[observer] method = 'spectrum' is for both axes of a tip-tilt mirror or neither")
    return all(asked)


def designed(
    config,
    *,
    design=None,
    spectrum=None,
    cross_check: bool = False,
    paper: bool = True,
    phase: Callable[[str], None] | None = None,
) -> Designed:
    """The controller ``config``'s ``[observer] method`` names, designed (and the paper's beside it).

    Parameters
    ----------
    config : Config or TipTiltConfig
    design : Design or TipTiltDesign, optional
        The paper's design of ``config``, if already made (it is reused, not made again).
    spectrum : SpectrumDesign or TipTiltSpectrumDesign, optional
        The spectrum DOB-LQR, if already co-designed; only for a config with ``method = "spectrum"``.
    cross_check : bool
        Also solve the Riccati cross-checks of a one-axis design made here.
    paper : bool
        Make the paper's tip-tilt design even when the spectrum one runs (``lqrdob design`` reports
        both); a one-axis config always has it (the spectrum DOB-LQR shares its reference model).
    phase : callable, optional
        Told what is being done, for a progress line.

    Raises
    ------
    ConfigError
        A tip-tilt config with ``method = "spectrum"`` on one axis only, or ``spectrum`` given to a
        config that does not ask for it.
    """
    asks = _spectrum(config)
    if spectrum is not None and not asks:
        raise ConfigError(f"{config.name!r}: a spectrum DOB-LQR was given, but [observer] method is not 'spectrum'")
    two_axis = isinstance(config, TipTiltConfig)
    if design is None and (paper or not asks or not two_axis):
        if two_axis:
            from ..synthesis.tiptilt import design_tip_tilt

            design = design_tip_tilt(config)
        else:
            from ..synthesis.pipeline import design as make_design

            design = make_design(config, cross_check=cross_check)
    if asks and spectrum is None:
        if phase is not None:
            phase(SPECTRUM_PHASE)
        if two_axis:
            from ..spectral.tiptilt import design_tip_tilt_spectrum

            spectrum = design_tip_tilt_spectrum(config)
        else:
            from ..spectral.search import design_spectrum_dob
            from ..tuning.protocol import jitter_scenario

            if config.observer.line_tracking:  # the same co-design, scheduled over the lines' range
                from ..spectral.tracking import design_tracking_dob

                spectrum = design_tracking_dob(config, jitter_scenario(config))
            else:
                spectrum = design_spectrum_dob(config, jitter_scenario(config))
    return Designed(config, design, spectrum)
