"""The config ``lqrdob fit -o`` writes: the fitted axis, its ``D2 F E1`` from the intervals, the preset's rest.

:func:`uncertainty` turns the 95 % intervals of ``a`` and ``b`` (of the lowest mode) into the axis's
``D2 F E1``, and :func:`config_text` writes a complete config with it (docs/fit.md derives both).
"""

from __future__ import annotations

import tomllib

import numpy as np

from .models import PARAMS, ModelFit, has_lag, n_modes
from .summary import CRITERION, FitResult

__all__ = ["axis_section", "config_text", "sections", "uncertainty"]


def uncertainty(f: ModelFit) -> tuple[np.ndarray, np.ndarray]:
    """``(D2, E1)`` such that ``D2 F E1``, ``|F| <= 1``, spans the 95 % intervals of ``b`` and ``a``.

    In the axis's coordinates ``x = (position, speed[, ...])`` the second row of ``A1`` is
    ``[-b, -a(, K)]`` (several modes: ``[-b1, -a1, b1 - b2, a1 - a2, ...]``, :mod:`..modal`), so
    ``b -> b + db`` and ``a -> a + da`` change ``A1`` by ``-db [1, 0, -1, 0, ...] - da [0, 1, 0, -1,
    ...]`` in that row only. With ``D2 = s e2`` and ``E1 = [h_b, sigma h_a(, -h_b, -sigma h_a, ...)] /
    s`` (``h`` the half-widths of the intervals about the estimate, ``sigma`` the sign of the
    estimates' correlation, ``s`` balancing ``|D2| = |E1|``), ``D2 F E1`` gives ``db = -F h_b`` and
    ``da = -F sigma h_a``: ``F`` from -1 to 1 sweeps both intervals end to end, along the direction
    in which the estimates err together. A scalar ``F`` spans a segment, not the rectangle: the
    corners off that diagonal are not covered, nor, with several modes, any mode but the lowest
    (docs/fit.md).
    """
    names = PARAMS[f.model]
    i_a, i_b = names.index(names[1]), names.index(names[2])  # "a", "b" or "a1", "b1"
    h = []
    for i in (i_b, i_a):
        lo, hi = f.ci95[names[i]]
        h.append(max(hi - f.theta[i], f.theta[i] - lo, 0.0))
    hb, ha = h
    sigma = 1.0 if f.cov[i_a, i_b] >= 0 else -1.0
    m = n_modes(f.model)
    nx = 2 * m + has_lag(f.model)
    norm = float(np.hypot(hb, ha))
    s = np.sqrt(norm) if norm > 0 else 1.0
    D2 = np.zeros((nx, 1))
    D2[1, 0] = s
    E1 = np.zeros((1, nx))
    E1[0, :2] = [hb / s, sigma * ha / s]
    E1[0, 2 : 2 * m] = np.tile([-hb / s, -sigma * ha / s], m - 1)  # q_1 = y - q_2 - ...: mode 1's a, b act there
    return D2, E1


def _num(v: float) -> str:
    return repr(float(v))


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in np.ravel(v)) + "]"


def _mat(M) -> str:
    return "[" + ", ".join(_vec(r) for r in np.atleast_2d(M)) + "]"


def sections(text: str) -> dict:
    """The preset's text cut at its ``[section]`` lines (the part before the first under ``""``)."""
    out: dict[str, list[str]] = {"": []}
    key = ""
    for line in text.splitlines():
        if line.startswith("["):
            key = line.split("]")[0][1:]
            out[key] = []
        out[key].append(line)
    return out


def config_text(result: FitResult, *, name: str = "fitted", preset: str = "paper") -> str:
    """A complete config: the fitted axis with its ``D2``, ``E1``, the rest from ``preset``.

    For ``tf3`` (three states) the preset's two-state sections are extended: the reference model
    keeps the preset's two poles and adds the lag's own pole ``-1/T``, matched through the lag
    (``Ar`` rows 1-2 are the plant's), and ``Q`` gets a zero weight on the lag state. For several
    modes the same: ``[reference]`` is the preset's ``wn``, ``zeta``, ``dc_gain``, which the parser
    matches with the other modes' and the lag's poles kept (:func:`..modal.matched_reference`), and
    ``Q`` weighs position and speed alone.
    """
    from ..config import parse, preset_text

    f = result.best
    p = f.params
    base = tomllib.loads(preset_text(preset))
    sec = sections(preset_text(preset))
    D2, E1 = uncertainty(f)
    nx = D2.shape[0]
    Dw = np.zeros(nx)
    Dw[:2] = np.ravel(base["axis"]["Dw"])[:2]
    ci = "; ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in f.ci95.items())
    rms = ", ".join(f"{k} {v:.3g}" for k, v in f.fit_rms.items())
    head = [
        (
            f"# Written by `lqrdob fit {result.data.source}`: model {f.model} chosen by {CRITERION} "
            f"from {', '.join(result.candidates)} on {f.n_points} {result.kind} points."
        ),
        f"# 95 % intervals ({f.ci_method}): {ci}.",
        f"# Fit rms: {rms}. Sections after [axis] come from the {preset!r} preset.",
        *(
            [
                "# Three states: the design report's cross-check (the nominal sampled LQR LMI) may make the solver",
                "# give up; the report then says so and the design is unaffected (docs/fit.md, Limits).",
            ]
            if p["T"] is not None
            else []
        ),
        f'name = "{name}"',
        "",
        *axis_section(f, D2, E1, Dw),
    ]
    modal = n_modes(f.model) > 1
    body = []
    for key, lines in sec.items():
        if key in ("", "axis"):
            continue
        if modal and key == "reference":
            Ar2, Br2 = np.array(base["reference"]["Ar"]), np.ravel(base["reference"]["Br"])
            wn = float(np.sqrt(-Ar2[1, 0]))
            lines = [
                "[reference]                   # the preset's two poles; the other modes' (and the lag's) kept",
                f"wn = {_num(wn)}",
                f"zeta = {_num(-Ar2[1, 1] / (2 * wn))}",
                f"dc_gain = {_num(Br2[1] / wn**2)}",
                "",
            ]
        elif nx == 3 and key == "reference":
            Ar, Br = _lag_reference(p, np.array(base["reference"]["Ar"]), np.ravel(base["reference"]["Br"]))
            lines = [
                "[reference]                   # the preset's two poles and the lag's own pole -1/T",
                f"Ar = {_mat(Ar)}",
                f"Br = {_vec(Br)}",
                "",
            ]
        elif nx > 2 and key == "lqr":
            Q = np.zeros((nx, nx))
            Q[:2, :2] = base["lqr"]["Q"]
            what = "the other modes' states" if modal else "the lag state (the input seen through the lag)"
            lines = [(f"Q = {_mat(Q)}   # {what} cost through R only" if ln.startswith("Q =") else ln) for ln in lines]
        body += lines
    text = "\n".join(head + body) + "\n"
    parse(tomllib.loads(text), name=name)  # never write a config that does not load
    return text


def axis_section(f: ModelFit, D2: np.ndarray, E1: np.ndarray, Dw: np.ndarray) -> list[str]:
    """The ``[axis]`` section of the fitted axis: ``transfer_function`` for one mode, ``modes`` for several."""
    p = f.params
    m = n_modes(f.model)
    if m == 1:
        lines = ["[axis]", 'model = "transfer_function"', *(f"{k} = {_num(p[k])}" for k in ("K", "a", "b"))]
    else:
        lines = [
            "[axis]",
            'model = "modes"                # sum of gain b / (s^2 + a s + b), lowest first',
            "modes = [",
        ]
        for K, a, b in f.theta[: 3 * m].reshape(m, 3):
            lines.append(
                f"    {{ b = {_num(b)}, a = {_num(a)}, gain = {_num(K / b)} }},"
                f"   # {np.sqrt(b) / (2 * np.pi):.6g} Hz, zeta {a / (2 * np.sqrt(b)):.4g}"
            )
        lines.append("]")
    if p["T"] is not None:
        lines.append(f"T = {_num(p['T'])}")
    return [
        *lines,
        "# D2 F E1, |F| <= 1, sweeps b and a over their 95 % intervals (docs/fit.md, 'The uncertainty').",
        f"D2 = {_vec(D2)}",
        f"E1 = {_vec(E1)}",
        f"Dw = {_vec(Dw)}",
        "",
    ]


def _lag_reference(p: dict, Ar2: np.ndarray, Br2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A three-state reference model matched by the ``tf3`` axis (Assumption 2).

    Rows 1-2 are the plant's, row 3 (the range of ``B1``) places the characteristic polynomial at
    ``(s^2 + c1 s + c0)(s + 1/T)``, the preset's reference poles and the lag's; ``Br = [0, 0,
    br2 / (K T)]`` makes the position response the preset reference's times ``1/(T s + 1)``.
    """
    K, a, b, T = p["K"], p["a"], p["b"], p["T"]
    c0, c1, br2 = -Ar2[1, 0], -Ar2[1, 1], Br2[1]
    lam = 1.0 / T
    # det(sI - Ar) = (s - r3)(s^2 + a s + b) - K r2 s - K r1; equate with (s^2 + c1 s + c0)(s + lam).
    r3 = a - c1 - lam
    r2 = (b - a * r3 - c0 - c1 * lam) / K
    r1 = (-b * r3 - c0 * lam) / K
    Ar = np.array([[0.0, 1.0, 0.0], [-b, -a, K], [r1, r2, r3]])
    return Ar, np.array([0.0, 0.0, br2 * lam / K])
