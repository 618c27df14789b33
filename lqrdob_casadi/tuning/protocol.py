"""The jitter protocol: the scenario as the comparison runs it, and a run's record after its settle time.

Every row of ``lqrdob jitter`` and every search that judges a controller by the protocol (the
spectrum DOB-LQR's line width, :mod:`lqrdob_casadi.spectral.search`) goes through these two.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .._validate import is_count
from ..analysis.simulate import simulate
from ..errors import ScenarioError
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.scenario.spectrum import Spectrum, check_spectral

__all__ = ["jitter_scenario", "simulate_record"]


def jitter_scenario(config: Config, *, duration: float | None = None, seed: int | None = None) -> Scenario:
    """The config's scenario, checked to be spectral, with ``duration`` and the seeds replaced if given.

    ``seed`` reseeds ``d`` (``seed``), each distinct ``w`` spectrum (``seed + 1``, ...) and the noise (``seed + 100``).
    """
    sc = config.scenario
    if sc is None:
        raise ScenarioError("the jitter comparison needs a [scenario] with d or w of kind 'psd'")
    check_spectral(sc)
    if not any(isinstance(s, Spectrum) for s in (sc.d, *sc.w)) and not sc.has_noise:
        raise ScenarioError(
            "[scenario] has neither a 'psd' disturbance nor sensor noise: there is no jitter to compare"
        )
    kw: dict[str, Any] = {}
    if duration is not None:
        if not (isinstance(duration, (int, float)) and duration > 0 and math.isfinite(duration)):
            raise ScenarioError(f"--duration must be a positive number of seconds; got {duration!r}")
        kw["duration"] = float(duration)
    if seed is not None:
        if not is_count(seed, 0):
            raise ScenarioError(f"--seed must be an integer >= 0; got {seed!r}")
        if isinstance(sc.d, Spectrum):
            kw["d"] = dataclasses.replace(sc.d, seed=seed)
        fresh: dict[int, Spectrum] = {}
        for s in sc.w:
            if isinstance(s, Spectrum) and id(s) not in fresh:
                fresh[id(s)] = dataclasses.replace(s, seed=seed + 1 + len(fresh))
        kw["w"] = tuple(fresh.get(id(s), s) for s in sc.w)
        kw["noise_seed"] = seed + 100
    return dataclasses.replace(sc, **kw)


def simulate_record(config: Config, controller, scenario: Scenario, settle: float):
    """``(t, z, u)`` of ``controller`` on ``scenario`` by the project's simulator, after ``settle`` s."""
    res = simulate(config.axis, controller, scenario, compiled=False)
    keep = res.t >= settle
    if keep.sum() < 2:
        raise ScenarioError(
            f"[scenario] duration {scenario.duration:g} s leaves nothing after the {settle:g} s of settling"
        )
    z, u = res.z[keep], res.u[keep]
    return res.t[keep], z, u
