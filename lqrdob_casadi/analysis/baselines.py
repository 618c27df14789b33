"""The paper's comparison methods (Tables 1-2) and the ablations, each a :class:`MethodKind`.

Every controller here comes from :func:`lqrdob_casadi.synthesis.pipeline.design` or from the proposed
design's controller by :meth:`~lqrdob_casadi.controllers.doblqr.DobLqr.with_gains`, so
each runs at the config's ``[loop]`` (``Ts``, ``u_max``, ``delay``) and is certified for that loop.

The paper names its two baselines but gives neither's design; these are our readings, stated so
they can be argued with:

- **LQR + DOB with H-infinity performance**: the proposed controller's LQR term ``K`` with an
  observer gain from :func:`~lqrdob_casadi.synthesis.hinf.hinf_dob`, the LMI that minimises the L2
  gain from ``(w, d')`` to the observer error ``e_d`` over the nominal error dynamics (eq. 26 with ``dA1 = 0``)
  ``e_d' = -L B1 e_d - L Dw w + d'``. That gain is ``|[-L Dw, 1]| / (L B1)``: it falls without bound
  as the observer gets faster, so the LMI needs the bandwidth cap that the sample rate imposes
  anyway; we give it the same cap as the proposed observer (``[observer] bandwidth``), so the two
  differ only in how they spend ``L``: the H-infinity one uses its free direction to null ``L Dw``.
- **DOB with L2-Linf performance**, without the LQR term: ``K = 0`` and the project's own observer
  design (the bandwidth gain certified by the LMIs (33), (37) for ``K = 0``). This is also the
  "no LQR term" ablation.
- **no observer**: the proposed ``K`` with ``L = 0`` (``d_hat = 0``: model matching and LQR only).
- **continuous LMI design**: ``[lqr] method = "continuous"``, the paper's own step 3, which is
  unstable when run at 5 kHz; it is reported by its sampled-loop certificate, never simulated.

A row other than the proposed design that cannot be built (any :class:`~lqrdob_casadi.errors.LqrdobError`
while designing or certifying it, e.g. ``K = 0`` on an axis that only feedback stabilises, or an
observer LMI that has no solution for that row's ``K``) is kept as a :class:`Method` with a
``reason`` and no controller: the table says "not compared: reason", and the commands that show it
(``lqrdob simulate``, ``lqrdob analyze --compare``) still succeed. The rows are context for the
config's own design; one of them failing says something about that baseline, not about the design.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ..controllers.doblqr import DobLqr
from ..errors import LqrdobError
from ..loop.closed import closed_loop
from ..model.axis import Axis
from ..model.config import Config
from ..modes import LqrKind
from ..synthesis.certify import SampledLoopCertificate, certify_sampled
from ..synthesis.hinf import hinf_dob
from ..synthesis.pipeline import Design, design

__all__ = ["MethodKind", "Method", "methods", "reason_of"]


class MethodKind(StrEnum):
    """What a row of the comparison is; its display name is :attr:`Method.name`."""

    PROPOSED = "proposed"
    """The config's own design."""
    OTHER = "other"
    """Another config's proposed design of the same axis (e.g. the paper's printed gains)."""
    HINF = "hinf"
    """LQR + DOB with the H-infinity observer (the paper's first baseline)."""
    NO_LQR = "no_lqr"
    """``K = 0``: the observer alone (the paper's second baseline and an ablation)."""
    NO_OBSERVER = "no_observer"
    """``L = 0``: model matching and LQR only (ablation)."""
    CONTINUOUS = "continuous"
    """The paper's continuous LMI gain run at ``Ts`` (reported by its certificate)."""


@dataclass(frozen=True, eq=False)
class Method:
    """One row of the comparison: a controller, or the reason there is none.

    Attributes
    ----------
    kind : MethodKind
    name : str
        The table's label.
    description : str
    controller : DobLqr or None
        None when the row could not be built (``reason`` says why).
    sampled : SampledLoopCertificate or None
        Its loop at ``Ts``; a method whose loop is unstable is reported, not simulated. None with
        ``controller``.
    reason : str or None
        Why the row is not compared: the error that building it raised, as ``"ErrorClass: message"``
        (worded as the ``lqrdob`` command words an error). None for a built row.
    R : float or None
        The control weight its ``K`` was designed at; None for ``K = 0`` and for a row not built. The
        rows differ: "continuous LMI K" runs the config's ``R``, the proposed design the one its
        ``[lqr] targets`` chose, and a table must say which.
    """

    kind: MethodKind
    name: str
    description: str
    controller: DobLqr | None
    sampled: SampledLoopCertificate | None
    reason: str | None = None
    R: float | None = None

    @property
    def compared(self) -> bool:
        """Whether the row was built (it may still be unstable at ``Ts``)."""
        return self.reason is None

    @property
    def stable(self) -> bool:
        """Built, and its sampled loop certified stable at ``Ts``."""
        return self.sampled is not None and self.sampled.holds


def reason_of(exc: BaseException) -> str:
    """``"ErrorClass: message"`` on one line: how a row that failed says why (as the CLI words errors)."""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _attempt(
    kind: MethodKind,
    name: str,
    description: str,
    build: Callable[[], tuple[DobLqr, SampledLoopCertificate, str | None]],
    R: Callable[[], float | None] | float | None = None,
) -> Method:
    """The row ``build()`` makes (controller, certificate, a description or None for ``description``),
    or, when it raises a :class:`~lqrdob_casadi.errors.LqrdobError`, the row with that reason.

    ``R`` is the row's control weight, or a function giving it once ``build`` has run.
    Only the package's own errors are caught: anything else is a bug and must surface.
    """
    try:
        ctrl, sampled, desc = build()
    except LqrdobError as exc:
        return Method(kind, name, description, None, None, reason=reason_of(exc))
    return Method(kind, name, desc or description, ctrl, sampled, R=R() if callable(R) else R)


def _R(d: Design) -> float:
    """The scalar control weight a design's ``K`` was made at (its config's, after any ``[lqr] targets``)."""
    return float(np.ravel(d.config.lqr.R)[0])


def _certify_without_observer(axis: Axis, ctrl: DobLqr) -> SampledLoopCertificate:
    """The sampled loop of an ``L = 0`` controller without its observer state.

    With ``L = 0`` the observer state ``sigma`` never moves from 0 (``sigma+ = sigma``): its eigenvalue
    1 is neither excited nor seen, so it is left out of the spectral radius.
    """
    # sigma's place in z = (x[, u_old], e_r, sigma, r_prev[, u_prev]); u_old: a fractional latency's hold
    i = 2 * axis.nx + (ctrl.nu if ctrl.fraction else 0)

    def rho_without_sigma(F: float) -> float:
        M = closed_loop(axis, ctrl, F)
        return float(np.max(np.abs(np.linalg.eigvals(np.delete(np.delete(M, i, axis=0), i, axis=1)))))

    rho = {F: rho_without_sigma(F) for F in axis.vertices(nominal=True)}
    return SampledLoopCertificate(ctrl.Ts, rho)


def _with_lqr(config: Config, **changes) -> Config:
    return dataclasses.replace(config, lqr=dataclasses.replace(config.lqr, **changes))


def _observer_bandwidth(d: Design) -> float:
    return float((d.L @ d.axis.B1)[0, 0])


def methods(config: Config, *, others: dict[str, Config] | None = None, main: Design | None = None) -> list[Method]:
    """The proposed design of ``config``, the given ``others`` (e.g. the paper's printed gains),
    the two baselines and the ablations, in table order.

    ``others`` maps a row name to a config of the same axis; each is designed as it is. ``main`` is
    ``design(config)`` when the caller has it already.

    Raises
    ------
    LqrdobError
        Only when the proposed design itself fails (``design(config)``, as ``lqrdob design`` would);
        every other row that fails is returned with its ``reason`` instead (see the module notes).

    See Also
    --------
    lqrdob_casadi.analysis.compare.compare : simulates and measures these rows.
    """
    main = design(config) if main is None else main
    rows = [
        Method(
            MethodKind.PROPOSED,
            f"LQR-DOB ({config.name})",
            "the proposed controller, designed by this package",
            main.controller,
            main.sampled,
            R=_R(main),
        )
    ]
    for name, other in (others or {}).items():
        made: list[Design] = []

        def build_other(other=other, made=made):
            made.append(design(other))
            return made[0].controller, made[0].sampled, None

        def R_other(made=made) -> float:
            return _R(made[0])

        rows.append(
            _attempt(
                MethodKind.OTHER,
                name,
                f"the proposed controller of config {other.name!r}",
                build_other,
                R=R_other,
            )
        )

    ax, c = config.axis, main.controller

    def build_hinf():
        hinf = hinf_dob(ax, bandwidth=_observer_bandwidth(main), solver=config.solver)
        ctrl = c.with_gains(L=hinf.L)
        desc = (
            f"K of the proposed design, L from the H-infinity LMI (gamma = {hinf.gamma:.3g}, "
            f"L B1 <= {hinf.bandwidth_cap:.4g} rad/s)"
        )
        return ctrl, certify_sampled(ax, ctrl), desc

    rows.append(
        _attempt(
            MethodKind.HINF,
            "LQR + DOB, H-inf",
            "K of the proposed design, L from the H-infinity LMI",
            build_hinf,
            R=_R(main),
        )
    )

    def build_no_lqr():
        d = design(_with_lqr(config, method=LqrKind.GIVEN, K=np.zeros((1, ax.nx))))
        return d.controller, d.sampled, None

    rows.append(
        _attempt(
            MethodKind.NO_LQR,
            "DOB L2-Linf, K = 0",
            "no LQR term; the project's certified observer for K = 0",
            build_no_lqr,
        )
    )

    def build_no_observer():
        ctrl = c.with_gains(L=np.zeros((1, ax.nx)))
        return ctrl, _certify_without_observer(ax, ctrl), None

    rows.append(
        _attempt(
            MethodKind.NO_OBSERVER,
            "no observer, L = 0",
            "K of the proposed design, d_hat = 0",
            build_no_observer,
            R=_R(main),
        )
    )

    continuous: list[Design] = []

    def build_continuous():
        # At the config's R: [lqr] targets choose R for method = 'sampled' only.
        continuous.append(design(_with_lqr(config, method=LqrKind.CONTINUOUS, K=None), strict=False))
        return continuous[0].controller, continuous[0].sampled, None

    rows.append(
        _attempt(
            MethodKind.CONTINUOUS,
            "continuous LMI K",
            "[lqr] method = 'continuous' (eq. 20-24) run at Ts",
            build_continuous,
            R=lambda: _R(continuous[0]),
        )
    )
    return rows
