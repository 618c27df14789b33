"""Software in the loop: the generated C, compiled on the host, as a CasADi Function and via ctypes.

``compiled_step(design)`` builds ``<prefix>.c`` (exactly what ``lqrdob codegen`` ships) together
with a small shim in CasADi's external-function convention, and loads it with
``casadi.external``: the result has the signature of
``symbolic.controller_step``, ``(x, r, s) -> (u, s_next, d_hat, u_raw)``, so a simulator can put
the shipped code in the loop where it would put the CasADi step. :class:`CController` drives the
same library statefully, with a caller-owned ``<prefix>_state``, as the firmware does.

Builds go through :func:`.build.build_library`: the one compiler look-up and the one cache
(``$LQRDOB_CACHE_DIR``), whose entries are complete before they get their final name.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .._build import build_library
from ..errors import CodegenError
from .generate import CodegenOptions, render, render_sil

__all__ = ["SilBuild", "build", "compiled_step", "CController", "CFLAGS"]

CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-fPIC")


@dataclass(frozen=True)
class SilBuild:
    """A compiled shared library of the generated controller and its shim.

    Attributes
    ----------
    library : Path
    name : str
        The shim's CasADi function name (``<prefix>_sil``); its entry points start with it.
    options : CodegenOptions
    design_hash : str
    """

    library: Path
    name: str
    options: CodegenOptions
    design_hash: str


def build(
    design,
    *,
    real: str = "double",
    params: bool = False,
    prefix: str = "lqrdob",
    cc: str | None = None,
    options: CodegenOptions | None = None,
) -> SilBuild:
    """Compile the generated controller for this host (cached).

    ``options`` (all of :class:`CodegenOptions`) replaces ``real``, ``params`` and ``prefix`` when given.

    Raises
    ------
    CodegenError
        Without a C compiler, or when it fails (its output is in the message).
    """
    if options is None:
        options = CodegenOptions(prefix=prefix, real=real, params=params)
    code = render(design, options)
    name = f"{options.prefix}_sil"
    files = dict(code.files)
    files[f"{name}.c"] = render_sil(design, code, name)
    lib, _ = build_library(files, name=name, cflags=CFLAGS, cc=cc)
    return SilBuild(library=lib, name=name, options=options, design_hash=code.design_hash)


def compiled_step(
    design, *, real: str = "double", params: bool = False, options: CodegenOptions | None = None
) -> ca.Function:
    """The shipped ``<prefix>_step`` as ``f(x, r, s) -> (u, s_next, d_hat, u_raw)``.

    Each call starts from a fresh ``<prefix>_state`` loaded with ``s``: on a rejected sample (NaN/Inf
    in ``x`` or ``r``) it returns ``s_next = s`` and ``u = d_hat = u_raw = 0``, the values after init;
    the held last output needs the state kept across calls (:class:`CController`).

    Parameters
    ----------
    design : Design or Target
        The DOB-LQR as designed, or any controller through :func:`.target.controller_target`.
    real : {"double", "float"}
        The C type; with ``"float"`` inputs and outputs are converted at the boundary.
    params : bool
        Build the ``--params`` variant (run with its default parameters).
    options : CodegenOptions, optional
        All the options (replaces ``real`` and ``params``), e.g. a wider ``x_max`` to compare the
        arithmetic beyond the default plausibility bound.
    """
    b = build(design, real=real, params=params, options=options)
    return ca.external(b.name, str(b.library))


class CController:
    """The compiled controller with its state kept in memory owned here, sample after sample.

    A two-axis build (``nu = 2``) takes ``r`` and ``u_applied`` as arrays of ``nu`` and returns ``u``
    as an array; a one-input build takes and returns numbers.

    Parameters
    ----------
    sil : SilBuild
        From :func:`build`.
    """

    def __init__(self, sil: SilBuild):
        self.sil = sil
        lib = ctypes.CDLL(str(sil.library))
        p, n = sil.options.prefix, sil.name
        self.nx = int(getattr(lib, f"{n}_nx")())
        self.ns = int(getattr(lib, f"{n}_ns")())
        self.nu = int(getattr(lib, f"{n}_nu")())
        num = ctypes.POINTER(ctypes.c_double) if self.nu > 1 else ctypes.c_double  # r, u_applied
        size = getattr(lib, f"{n}_sizeof_state")
        size.restype = ctypes.c_size_t
        self._state = (ctypes.c_double * ((size() + 7) // 8))()  # 8-byte aligned storage
        self._init = getattr(lib, f"{p}_init")
        self._step = getattr(lib, f"{n}_step_d")
        self._step.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(ctypes.c_double),
            num,
            ctypes.POINTER(ctypes.c_double),
        ]
        self._get = getattr(lib, f"{n}_get")
        self._set_s = getattr(lib, f"{n}_set_s")
        self._rearm = getattr(lib, f"{n}_rearm_d")
        self._rearm.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), num]
        self._step_params = None
        self._params_set = None
        if sil.options.params:
            self._step_params = getattr(lib, f"{n}_step_params_d")
            self._step_params.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), *self._step.argtypes[1:]]
            self._params_set = getattr(lib, f"{n}_params_set_d")
            self._params_set.argtypes = [ctypes.POINTER(ctypes.c_double)]
        self.real_is_float = bool(getattr(lib, f"{n}_real_is_float")())
        self.reset()

    def reset(self) -> None:
        """``<prefix>_init``: at rest."""
        self._init(ctypes.byref(self._state))

    def _num(self, v, what: str):
        """A number, or with ``nu > 1`` a pointer to ``nu`` doubles (kept alive by the caller's array)."""
        if self.nu == 1:
            return float(v), None
        a = np.ascontiguousarray(v, dtype=float).reshape(-1)
        if a.size != self.nu:
            raise CodegenError(f"{what} must have {self.nu} entries, one per input; got {a.size}")
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), a

    def step(self, x, r, *, p=None):
        """One ``<prefix>_step`` (or ``<prefix>_step_params`` with the vector ``p``): ``(u, flags)``.

        ``r`` and ``u``: numbers, or arrays of ``nu`` for a two-axis build."""
        xv = np.ascontiguousarray(x, dtype=float)
        rv, _keep = self._num(r, "r")
        ub = (ctypes.c_double * self.nu)()
        u = ctypes.cast(ub, ctypes.POINTER(ctypes.c_double))
        xp = xv.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if p is None:
            flags = self._step(ctypes.byref(self._state), xp, rv, u)
        else:
            if self._step_params is None:
                raise CodegenError("step(p=...) needs a build with params=True")
            pv = np.ascontiguousarray(p, dtype=float)
            flags = self._step_params(
                ctypes.byref(self._state),
                pv.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                xp,
                rv,
                u,
            )
        return (np.array(ub[:]) if self.nu > 1 else float(ub[0])), int(flags)

    def set_params(self, p) -> int:
        """``<prefix>_params_set`` on the vector ``p``: 0, or the ``<PREFIX>_PARAMS_*`` error (nothing is kept)."""
        if self._params_set is None:
            raise CodegenError("set_params needs a build with params=True")
        pv = np.ascontiguousarray(p, dtype=float)
        return int(self._params_set(pv.ctypes.data_as(ctypes.POINTER(ctypes.c_double))))

    def state(self) -> dict:
        """The ``<prefix>_state`` fields: ``s`` (``s[<PREFIX>_S_*]``), ``u``, ``d_hat``, ``u_raw``, ``flags``,
        ``n_rejected``, ``fault_level`` (the leaky bucket) and ``faulted`` (the latch, ``<prefix>_faulted``)."""
        ns, nu = self.ns, self.nu
        v = np.zeros(ns + 3 * nu + 4)
        self._get(ctypes.byref(self._state), v.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        k = ns + 3 * nu

        def one(i):  # u, d_hat, u_raw: a number, or nu of them
            return v[ns + i * nu] if nu == 1 else v[ns + i * nu : ns + (i + 1) * nu].copy()

        return {
            "s": v[:ns].copy(),
            "u": one(0),
            "d_hat": one(1),
            "u_raw": one(2),
            "flags": int(v[k]),
            "n_rejected": int(v[k + 1]),
            "fault_level": int(v[k + 2]),
            "faulted": bool(v[k + 3]),
        }

    def rearm(self, x, u_applied) -> int:
        """``<prefix>_rearm(s, x, u_applied)``: 0, or ``<PREFIX>_REARM_BAD_INPUT`` (-1, the state unchanged).

        ``u_applied``: a number, or an array of ``nu`` for a two-axis build."""
        xv = np.ascontiguousarray(x, dtype=float)
        ua, _keep = self._num(u_applied, "u_applied")
        return int(self._rearm(ctypes.byref(self._state), xv.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), ua))

    def set_s(self, s) -> None:
        """Load ``s = (e_r, sigma, r_prev)`` into the state (the other fields stay)."""
        sv = np.ascontiguousarray(s, dtype=float)
        self._set_s(ctypes.byref(self._state), sv.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
