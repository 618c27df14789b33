"""Every mode of the project as a :class:`~enum.StrEnum`, in one place.

A mode is a string in a config, on the command line or in JSON (a ``StrEnum`` member compares
equal to it and serialises as it), and an enum in the code, so a misspelt mode fails where it is
parsed and a comparison with a member cannot silently never match.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Family", "FitModel", "LqrKind", "LqrSource", "ObserverMethod", "Real", "SpeedSensor"]


class Family(StrEnum):
    """A controller family, by its command-line name (``--controller``); :attr:`label` for tables."""

    DOB_LQR = "dob-lqr"
    """The paper's disturbance-observer-based LQR (:mod:`lqrdob_casadi.controllers.doblqr`)."""
    PID = "pid"
    """Parallel PID with a filtered derivative (:mod:`lqrdob_casadi.controllers.pid`)."""
    PID_RESONANT = "pid-resonant"
    """The PID with a peak filter at each vibration line of the scenario (:mod:`lqrdob_casadi.controllers.resonant`)."""
    ADRC = "adrc"
    """Linear ADRC with the ZOH of its extended state observer (:mod:`lqrdob_casadi.controllers.adrc`)."""
    LQG = "lqg"
    """LQR gain on a disturbance Kalman filter (:mod:`lqrdob_casadi.controllers.lqg`)."""

    @classmethod
    def _missing_(cls, value):
        # The label ("PID", "DOB-LQR") names the family too: tables print it, users type it.
        if isinstance(value, str):
            for member in cls:
                if member.value == value.lower():
                    return member
        return None

    @property
    def label(self) -> str:
        """The family's name in tables, figures and the generated C: ``"DOB-LQR"``, ``"PID"``, ..."""
        return self.value.upper()


class LqrKind(StrEnum):
    """How ``K`` was obtained: the ``[lqr] method`` of a config."""

    SAMPLED = "sampled"
    """Synthesised by the LMI of the loop sampled at ``Ts``."""
    CONTINUOUS = "continuous"
    """Synthesised by the paper's continuous LMI (eq. 20-24)."""
    GIVEN = "given"
    """Given (e.g. the paper's printed gain); only its cost bound ``X`` was sought."""


class LqrSource(StrEnum):
    """Where the numbers of ``K`` came from (what decides their digits)."""

    RICCATI = "riccati"
    """No uncertainty: the LMI's optimum, computed exactly as the Riccati gain."""
    NOMINAL_CERTIFIED = "nominal-certified"
    """The nominal Riccati gain, certified over the uncertainty by the robust LMI."""
    LMI = "lmi"
    """Synthesised by the LMI: its digits beyond about 1e-5 are the solver's."""
    GIVEN = "given"
    """Given by the config; the LMI only sought its cost bound."""


class ObserverMethod(StrEnum):
    """Where ``L`` came from: the ``[observer] method`` of a config."""

    BANDWIDTH = "bandwidth"
    """The least-norm gain for ``[observer] bandwidth`` (:func:`~lqrdob_casadi.synthesis.bandwidth.bandwidth_gain`)."""
    GIVEN = "given"
    """A printed or hand-tuned ``L``, certified as it is."""
    SPECTRUM = "spectrum"
    """The estimate from a model of the scenario's spectrum (a resonator per line, the floor's filter)
    and of the sensors' noise, its weights co-designed for the least residual within the targets
    (:mod:`lqrdob_casadi.spectral.search`); the paper's bandwidth observer is still designed and
    certified beside it, as the reference."""


class FitModel(StrEnum):
    """The model structure of an identification (``lqrdob fit --model``)."""

    AUTO = "auto"
    """Every structure fitted (on a time record ``tf2`` and ``tf3``); the lower BIC kept."""
    TF2 = "tf2"
    """``K / (s^2 + a s + b)``, the paper's eq. (38)."""
    TF3 = "tf3"
    """``tf2 / (T s + 1)``: a driver or amplifier lag."""
    MODES2 = "modes2"
    """Two modes, ``sum_i K_i / (s^2 + a_i s + b_i)`` (the modal sum; ``tf2`` is one mode)."""
    MODES2_LAG = "modes2-lag"
    """``modes2 / (T s + 1)`` (``tf3`` is one mode with the lag)."""
    MODES3 = "modes3"
    """Three modes."""
    MODES3_LAG = "modes3-lag"
    """``modes3 / (T s + 1)``."""


class Real(StrEnum):
    """The floating-point type of the generated C."""

    DOUBLE = "double"
    FLOAT = "float"


class SpeedSensor(StrEnum):
    """How the loop measures the axis' speed: what the sensor noise on it is."""

    DIFFERENCED = "differenced"
    """The position sensor's samples differenced at ``Ts``: no information of its own."""
    INDEPENDENT = "independent"
    """A sensor of its own (a gyro or a rate sensor), its noise independent of the position's."""
