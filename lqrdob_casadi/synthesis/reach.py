"""Design for the rejection a mirror engineer states: search the observer and the speed weight with ``R``.

``[lqr] targets`` of two kinds (:mod:`lqrdob_casadi.model.targets_table`): the robustness ones
(peak ``|S|``, the delay and disk margins, the highest crossover) bound how far ``R`` may fall, and
:func:`~.targets.choose_weighting` finds the smallest ``R`` they allow; the rejection ones
(``rejection_bandwidth_hz``, ``sensitivity_at``) only get better as ``R`` falls, so at that ``R``
they are either met or out of reach of ``R`` alone. ``R`` alone, though, leaves the observer at the
config's bandwidth (the mirror rule's ``2 pi fs / 50``) and the speed weighted by Bryson's rule: on a
stiff, lightly damped mirror the robustness targets then bind while the loop rejects little (the
issue's 52-102 Hz on a 1 kHz mode at 10 kHz, against 302-1,168 Hz with the observer at ``fs/10``
and the speed weight x 0.01).

So where a rejection target is set, the search widens to two more knobs: a factor on the config's
observer bandwidth (:data:`OBSERVER_FACTORS`, ``fs/50 .. fs/5`` from the rule's) and one on the
speed weight ``Q[1, 1]`` (:data:`SPEED_FACTORS`), with the existing ``R`` bisection inside each.
Why a small grid and not a joint optimisation: each inner search is a bisection on the Riccati
family (about a second), the two knobs have no monotone order a bisection could use (a faster
observer first helps, then its lag eats the phase margin), and a dozen points a decade apart are
what a mirror engineer would try by hand. The grid is walked in order of departure from the
config (the config's own weighting first) and stops at the first point whose loop meets every
target: the least change that does it. The chosen point is then designed and certified by the
LMIs as any other (:func:`~lqrdob_casadi.synthesis.pipeline.design_for_targets`). Without a
rejection target none of this runs: the single-``R`` search is the same call, bit for bit.

Where no point meets them, :func:`limit_text` names the physical limit that stops the loop (the
sample rate with the delay, the delay, the mode, ``u_max``) and a remedy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ConfigError, LqrdobError
from ..loop.targets import UPPER, Targets, bound
from ..model.config import Config
from ..model.targets_table import PERFORMANCE_KEYS
from ..modes import ObserverMethod
from .targets import MAX_STEPS, TargetsInfeasibleError, choose_weighting, targets_of

__all__ = ["OBSERVER_FACTORS", "SPEED_FACTORS", "at_rate", "choose", "knobbed", "rate_limit_hz", "robust_gain_missed"]

OBSERVER_FACTORS = (1.0, 2.5, 5.0, 10.0)  # x the config's observer bandwidth: fs/50, fs/20, fs/10, fs/5 by the rule
SPEED_FACTORS = (1.0, 0.1, 0.01)  # x the config's speed weight Q[1, 1]
# The knobs' grid, nearest the config first: fewest decades of change, then the observer before the weight.
GRID = sorted(
    ((i, j) for i in range(len(OBSERVER_FACTORS)) for j in range(len(SPEED_FACTORS))), key=lambda ij: (sum(ij), ij)
)
# A crossover where the loop's pure delay (the config's plus the hold's half sample) costs 90 deg:
# 1 / (4 tau), fs/6 with one sample. The -3 dB rejection bandwidth lies below the crossover, so a
# bandwidth asked above this is beyond what the sample rate and the delay allow any controller.
DELAY_PHASE_DEG = 90.0


def knobbed(config: Config, observer_factor: float, speed_factor: float) -> Config:
    """``config`` with its observer bandwidth and its speed weight ``Q[1, 1]`` scaled (1, 1: itself)."""
    if observer_factor == 1.0 and speed_factor == 1.0:
        return config
    Q = np.array(config.lqr.Q, dtype=float)
    Q[1, 1] *= speed_factor
    oc = config.observer
    obs = dataclasses.replace(oc, bandwidth=oc.bandwidth * observer_factor)
    return dataclasses.replace(config, lqr=dataclasses.replace(config.lqr, Q=Q), observer=obs)


def rate_limit_hz(config: Config) -> float:
    """The highest rejection bandwidth the sample rate and the delay allow (Hz): ``1 / (4 tau)``.

    ``tau`` is the loop's delay (``[loop] delay``), the hold's half sample and the delay margin the
    targets ask (``delay_margin_samples``: the loop must stay stable with that much more), in
    seconds. An integrator loop ``w_c / s`` rejects to ``|S| = -3 dB`` up to its crossover ``w_c``,
    and the delay ``tau`` takes its last 90 deg of phase at ``w_c tau = pi / 2``: fs/10 with one
    sample of delay and one of margin, fs/6 without the delay.
    """
    margin = float((config.lqr.targets or {}).get("delay_margin_samples", 0.0))
    tau = (float(config.loop.delay) + margin + 0.5) * config.loop.Ts
    return DELAY_PHASE_DEG / 360.0 / tau


def at_rate(config: Config, fs: float) -> Config:
    """``config`` sampled at ``fs`` Hz, its observer bandwidth kept the same fraction of the rate."""
    scale = fs * config.loop.Ts
    oc = config.observer
    return dataclasses.replace(
        config,
        loop=dataclasses.replace(config.loop, Ts=1.0 / fs),
        observer=dataclasses.replace(oc, bandwidth=oc.bandwidth * scale),
    )


def _search(config: Config, targets: dict):
    """The first point of the knobs' grid whose loop meets ``targets``, and every point tried."""
    perf = {k: v for k, v in targets.items() if k in PERFORMANCE_KEYS}
    robust = {k: v for k, v in targets.items() if k not in PERFORMANCE_KEYS}
    bandwidth_knob = config.observer.method == ObserverMethod.BANDWIDTH
    speed_knob = config.axis.nx > 1 and float(config.lqr.Q[1, 1]) > 0
    tried: list[tuple[float, float, dict | None]] = []
    for i, j in GRID:
        if (i and not bandwidth_knob) or (j and not speed_knob):
            continue
        ko, ks = OBSERVER_FACTORS[i], SPEED_FACTORS[j]
        try:
            rho, figs, binding, at_bound, below = choose_weighting(knobbed(config, ko, ks), robust)
        except LqrdobError:  # an observer too fast for Ts, or no R meeting the robustness targets
            tried.append((ko, ks, None))
            continue
        tried.append((ko, ks, figs))
        if Targets.of(perf).meets(figs):
            return (rho, at_bound, binding, below, (ko, ks)), tried
    return None, tried


def choose(config: Config) -> tuple[float, bool, tuple[str, ...], dict | None, tuple[float, float]]:
    """``(rho, at_bound, binding, below, (observer_factor, speed_factor))`` for ``config``'s targets.

    Raises
    ------
    ConfigError
        A rejection target without a robustness target beside it, or a line at or above Nyquist.
    TargetsInfeasibleError
        No point of the grid meets the targets: the message names the limit (:func:`limit_text`).
    """
    targets = targets_of(config)
    if not any(k in PERFORMANCE_KEYS for k in targets):
        rho, _, binding, at_bound, below = choose_weighting(config)  # the single-R search, unchanged
        return rho, at_bound, binding, below, (1.0, 1.0)
    if all(k in PERFORMANCE_KEYS for k in targets):
        raise ConfigError(
            "[lqr] targets: a rejection target (rejection_bandwidth_hz, sensitivity_at) needs a robustness target "
            "beside it (peak_sensitivity_db, delay_margin_samples, disk_alpha or crossover_hz_max), else R falls "
            f"without bound; got {sorted(targets)}"
        )
    nyq = 0.5 / config.loop.Ts
    for key, f in [("rejection_bandwidth_hz", targets.get("rejection_bandwidth_hz", 0.0))] + [
        ("sensitivity_at.hz", x) for x in targets.get("sensitivity_at", {}).get("hz", ())
    ]:
        if f >= nyq:
            raise ConfigError(f"[lqr] targets.{key} must lie below Nyquist, {nyq:g} Hz (1 / (2 Ts)); got {f:g}")
    found, tried = _search(config, targets)
    if found is not None:
        return found
    ok = [t for t in tried if t[2] is not None]
    best = {k: (min if k in UPPER else max)((t[2][k] for t in ok), default=math.nan) for k in targets}
    raise TargetsInfeasibleError(limit_text(config, targets, tried), best=best, targets=dict(targets))


def _modes(config: Config) -> list[tuple[float, float]]:
    """``(f Hz, zeta)`` of the axis' complex poles, lightest damped first."""
    out = []
    for lam in np.linalg.eigvals(config.axis.A1):
        if lam.imag > 0:
            out.append((abs(lam) / (2 * math.pi), -lam.real / abs(lam)))
    return sorted(out, key=lambda m: m[1])


def limit_text(config: Config, targets: dict, tried: list) -> str:
    """Why no weighting of the grid meets ``targets``: the physical limit that stops the loop, and remedies.

    The limits, each tested by the same search where a bound does not decide it: the **sample
    rate** (a bandwidth asked above :func:`rate_limit_hz`, where the delay takes its last 90 deg at
    the crossover, or one that a faster rate meets; remedy: the rate the search found, up to 8 x),
    the **delay** (with ``[loop] delay > 0``, the same search without it meets the targets; remedy:
    apply the output in the step that computes it; tested before the rate, the cheaper change),
    the **mode** (neither mends it: the robustness targets bind on the resonance's phase) and
    ``u_max`` (only through ``R``: Bryson's ``1/u_max^2`` is the scale ``R`` is
    searched on, over 16 decades, so it is named only as the scale of the search, never as the
    stop). Every message also gives the relaxation that the best point of the grid already meets.
    """
    ok = [t for t in tried if t[2] is not None]
    perf = {k: v for k, v in targets.items() if k in PERFORMANCE_KEYS}
    asked = perf.get("rejection_bandwidth_hz")
    head = f"no weighting meets [lqr] targets {', '.join(f'{k} {bound(k, v):g}' for k, v in targets.items())}"
    tried_text = (
        f"searched R with the observer at {OBSERVER_FACTORS[0]:g}-{OBSERVER_FACTORS[-1]:g} x [observer] bandwidth "
        f"and the speed weight at {SPEED_FACTORS[-1]:g}-{SPEED_FACTORS[0]:g} x Q[1, 1]"
    )
    if not ok:
        return f"{head}: {tried_text}, no point meets the robustness targets alone; relax them"
    key = "rejection_bandwidth_hz" if asked is not None else "sensitivity_at"
    # The best point: the widest bandwidth, or the least |S| at the lines.
    bo, bs, bfig = max(ok, key=lambda t: t[2][key] if key == "rejection_bandwidth_hz" else -t[2][key])
    reaches = "; ".join(Targets.of(perf).misses(bfig)) or "them"
    best_text = f"the best reaches {reaches} (observer x {bo:g}, speed weight x {bs:g})"
    relax = ", ".join(
        f"rejection_bandwidth_hz = {math.floor(0.9 * bfig[k]):g}"
        if k == "rejection_bandwidth_hz"
        else f"sensitivity_at.db = {math.ceil(bfig[k] + 1.0):g}"
        for k in perf
        if not Targets.of({k: perf[k]}).meets(bfig)
    )
    limit = _limit(config, targets, asked, bfig)
    return f"{head}: {tried_text}; {best_text}. The limit is {limit}; or relax [lqr] targets to {relax}"


def _faster(config: Config, targets: dict, asked: float | None, bfig: dict) -> float:
    """The loop rate (Hz) at which the same search meets ``targets``, or NaN (up to 8 x the first guess)."""
    fs = 1.0 / config.loop.Ts
    # The rate that puts the asked bandwidth where the best point's lies relative to the rate, a
    # quarter to spare (twice the rate without a bandwidth asked); doubled until the search meets it.
    guess = 2.0 if asked is None else 1.25 * asked / max(bfig["rejection_bandwidth_hz"], 1e-3 * asked)
    need = _nice_rate(fs * max(guess, 1.25))
    for _ in range(3):
        if _search(at_rate(config, need), targets)[0] is not None:
            return need
        need = _nice_rate(2 * need)
    return math.nan


def _limit(config: Config, targets: dict, asked: float | None, bfig: dict) -> str:
    lp, fs = config.loop, 1.0 / config.loop.Ts
    delay = float(lp.delay)
    f_rate = rate_limit_hz(config)
    above = asked is not None and asked >= f_rate
    if delay > 0 and not above:
        nodelay = dataclasses.replace(config, loop=dataclasses.replace(lp, delay=0))
        if _search(nodelay, targets)[0] is not None:
            return (
                f"the delay: without [loop] delay = {delay:g} the same search meets the targets. Remedy: apply the "
                "output in the step that computes it ([loop] delay = 0)"
            )
    need = _faster(config, targets, asked, bfig)
    if above or math.isfinite(need):
        margin = float(targets.get("delay_margin_samples", 0.0))
        remedy = (
            f"raise the loop rate to {need:g} Hz ([loop] Ts = {1 / need:.6g}, [observer] bandwidth = "
            f"{config.observer.bandwidth * need / fs:.6g} rad/s: the same fraction of the rate)"
            if math.isfinite(need)
            else "raise the loop rate (8 x the first guess did not suffice)"
        )
        bound_text = (
            f"with {delay:g} sample(s) of delay, the hold's half sample and the {margin:g} sample(s) of delay "
            f"margin asked, fs = {fs:g} Hz allows a rejection bandwidth of at most about {f_rate:.4g} Hz "
            f"(fs / {fs / f_rate:.3g}, where the delay takes {DELAY_PHASE_DEG:g} deg at the crossover), below the "
            f"{asked:g} Hz asked"
            if above
            else f"fs = {fs:g} Hz is too slow for these targets on this mirror; the same search meets them at the "
            "rate below"
        )
        return f"the sample rate: {bound_text}. Remedy: {remedy}" + (
            ", or apply the output in the step that computes it ([loop] delay = 0)" if delay > 0 and above else ""
        )
    modes = _modes(config)
    lag = float(getattr(config.axis, "T", 0.0) or 0.0)
    if modes:
        f0, z = modes[0]
        return (
            f"the mode at {f0:.4g} Hz (zeta {z:.3g}"
            + (f", with the driver lag's corner at {1 / (2 * math.pi * lag):.4g} Hz" if lag > 0 else "")
            + "): the robustness targets bind on its phase at every weighting searched, and neither a faster rate "
            "nor less delay mends it (u_max enters only as the scale of R, searched over 16 decades, so it is not "
            "what stops the loop). Remedy: damp the mode"
        )
    return "the robustness targets at every weighting searched (no mode; neither a faster rate nor less delay helps)"


def _nice_rate(f: float) -> float:
    """``f`` rounded up to 1, 2 or 5 x 10^k Hz."""
    decade = 10.0 ** math.floor(math.log10(f))
    return next(k * decade for k in (1.0, 2.0, 5.0, 10.0) if k * decade >= f * (1 - 1e-9))


def _relaxed(key: str, worst: float) -> float:
    """A bound on ``key`` below what a gain reached at worst: 0.8 x for a lower bound, +1 dB or 1.25 x for an upper."""
    if key in ("peak_sensitivity_db", "sensitivity_at"):
        return math.ceil(worst + 1.0)
    if key in UPPER:
        return float(f"{1.25 * worst:.2g}")
    return math.floor(80 * worst) / 100  # 0.8 x, two decimals, rounded towards the looser bound


def robust_gain_missed(targets: dict, R0: float, rho0: float, rho: float, binding: tuple, worst: dict) -> str:
    """The message of a robust LMI gain that misses the targets the nominal Riccati gain met.

    It says what the targets did (the ``R`` they chose, by how much they scaled the config's, which
    target bound it), what the robust gain reached at worst over the steps of ``R`` up to ``R0 rho``,
    and remedies that work: each missed target relaxed below what the robust gain reached, or a
    smaller uncertainty. ``worst`` holds, per target, the worst figure of the steps.
    """
    missed = [k for k in targets if not Targets.of({k: targets[k]}).meets(worst)]
    relax = ", ".join(f"{k}{'.db' if k == 'sensitivity_at' else ''} = {_relaxed(k, worst[k]):g}" for k in missed)
    return (
        f"[lqr] targets chose R = {R0 * rho0:.4g} ({rho0:.4g} x the config's {R0:g}; binding: "
        f"{', '.join(binding) or 'none'}) for the nominal Riccati gain, but the robust LMI gain, designed against "
        f"[axis] D2 F E1, misses them there and in {MAX_STEPS} steps of R up to {R0 * rho:.4g}: at worst "
        f"{'; '.join(Targets.of(targets).misses(worst))}. Relax [lqr] targets to {relax} (below what the robust "
        "gain reaches), "
        "or give D2, E1 the smaller uncertainty the axis really has"
    )
