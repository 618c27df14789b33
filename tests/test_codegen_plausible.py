"""The generated C's plausibility bounds come from what the plant can reach (issue 32, item 1).

The old default bound, ten times the reference model's range (4.77 rad/s on the paper's axis), was
below speeds the plant reaches in its first samples after ``init`` or ``rearm`` 0.02 rad from the
reference: the step rejected them, held a saturated output and latched the fault within 74 samples.

Expected values come from physics, not from the generator's sums: numpy simulations of the exactly
sampled plant (``model.sampling.zoh``) under chosen inputs give states the plant does reach (a bound
below them rejects a real state); the closed-loop runs put the generated C on that plant and require
what a working controller does: the mirror settles at the reference and the fault is never set.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil

import numpy as np
import pytest
from codegen_support import (  # noqa: F401  (fresh_sil_cache: an autouse fixture, by import)
    CODEGEN,
    FAULT,
    REJECTED_INPUT,
    config_data,
    design_of,
    fresh_sil_cache,
)

from lqrdob_casadi.ccode import CodegenOptions, render, sil
from lqrdob_casadi.ccode.plausible import BOUND_DIGITS, position_range
from lqrdob_casadi.ccode.target import as_target
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model import config
from lqrdob_casadi.model.sampling import zoh

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the SIL library")
TS = 2e-4


def _header_bounds(d, **options) -> list[float]:
    h = render(d, CodegenOptions(**options)).files["lqrdob.h"]
    return [float(v) for v in re.findall(r"#define LQRDOB_X_MAX_\w+ ([\d.e+-]+)", h)]


def _with_loop(d, **loop):
    """The design ``d`` with keys added to its config's ``[loop]`` (the gains are unchanged)."""
    data = config_data()
    data["loop"].update(loop)
    return dataclasses.replace(d, config=config.parse(data))


def _reached(Phi, Gam, x0, u_max, i, horizons):
    """The largest ``|x_i|`` the plant reaches from ``x0``, over the given horizons ``N``: for each,
    the input that pushes ``x_i`` at sample ``N`` hardest (``+-u_max`` with the sign of the pulse
    response ``(Phi^(N-1-k) Gamma)_i``, the sign of the free response at ``N``), simulated sample by
    sample. Each is a trajectory the plant can take, so a plausibility bound must not be below it."""
    pulse, h = Gam[:, 0].copy(), []
    for _ in range(max(horizons)):
        h.append(pulse[i])
        pulse = Phi @ pulse
    best = 0.0
    for n in horizons:
        free = (np.linalg.matrix_power(Phi, n) @ x0)[i]
        s = 1.0 if free >= 0 else -1.0
        x = np.array(x0, float)
        for k in range(n):
            x = Phi @ x + Gam[:, 0] * (s * u_max * math.copysign(1.0, h[n - 1 - k]))
        best = max(best, abs(x[i]))
    return best


def test_each_bound_contains_states_the_plant_reaches_and_is_at_most_twice_them():
    # The paper-2V axis (2 V) with a mechanical range of 2.5 rad: released from rest at 2.5 rad and
    # driven by +-2 V, the mirror reaches these states; the bounds must contain them, and as the sum
    # of two peaks (free release + what the limit adds) they are at most twice what is reached.
    d = _with_loop(design_of(2.0, 0), position_max=2.5)
    got = _header_bounds(d)
    Phi, Gam = zoh(d.axis.A1, d.axis.B1, TS)
    x0 = np.array([2.5, 0.0])  # at rest at the position bound (the spring holds it with u = 0 there)
    horizons = list(range(20, 2500, 20))  # to 0.5 s: the axis (33.9 rad/s, zeta 0.38) has settled
    for i, name in enumerate(("position", "speed")):
        reached = _reached(Phi, Gam, x0, 2.0, i, horizons)
        assert reached <= got[i] <= 2 * reached, (name, reached, got[i])
    # The free plant released from the bound: its peak speed, from the ZOH loop with u = 0.
    x, free = x0.copy(), 0.0
    for _ in range(5000):
        x = Phi @ x
        free = max(free, abs(x[1]))
    assert got[1] >= free and free > 40  # 56 rad/s, where the old bound was 4.77
    print(f"bounds {got}, reached {[_reached(Phi, Gam, x0, 2.0, i, horizons) for i in (0, 1)]}, free {free:.4g}")


def test_the_default_position_range_is_ten_times_the_reference_models_range():
    d = design_of(2.0, 0)
    # Independently: the reference model's step response to r = 1 (the scenario's largest |r|), its peak
    # position, is a lower bound of its range; the l1 bound for the paper model is within 10 % above it.
    Pr, Gr = zoh(d.config.ref.Ar, np.asarray(d.config.ref.Br, float).reshape(-1, 1), TS)
    xr, peak = np.zeros(2), 0.0
    for _ in range(100_000):
        xr = Pr @ xr + Gr[:, 0]
        peak = max(peak, abs(xr[0]))
    (p,) = position_range(as_target(d))
    assert 10 * peak <= p <= 10 * 1.1 * peak
    assert p == pytest.approx(2.726, rel=1e-3)  # the README's figure
    # Given as the same number, the key gives the same bounds.
    assert _header_bounds(_with_loop(d, position_max=float(p))) == _header_bounds(d)


def test_without_a_limit_the_bound_is_the_reference_range_or_the_free_release_whichever_is_larger():
    # No u_max: nothing bounds what the plant reaches, so a state keeps 10 x the reference model's
    # range (2.726 rad, 4.766 rad/s), raised to the free plant's release from the position bound.
    d = design_of(None, 0)
    (p,) = position_range(as_target(d))
    free = np.zeros(2)
    for F in (-1.0, 0.0, 1.0):  # the nominal axis and the corners of its uncertainty dA1 = D2 F E1
        Phi, _ = zoh(d.axis.A1 + F * d.axis.D2 @ d.axis.E1, d.axis.B1, TS)
        x = np.array([p, 0.0])
        for _ in range(5000):
            free = np.maximum(free, np.abs(x))
            x = Phi @ x
    got = _header_bounds(d)
    assert got[0] == pytest.approx(max(2.726, free[0]), rel=1e-3)
    # The bound is the free release rounded up to BOUND_DIGITS significant digits: never below it.
    assert got[1] == pytest.approx(max(4.766, free[1]), rel=10.0 ** (1 - BOUND_DIGITS)) and free[1] > 4.766
    assert got[1] >= free[1] * (1 - 1e-12)


def test_position_max_reaches_the_header_and_bad_values_are_refused_naming_the_key():
    small, big = (_header_bounds(_with_loop(design_of(2.0, 0), position_max=p)) for p in (0.1, 1.0))
    assert small[0] < big[0] and small[1] < big[1]
    data = config_data()
    for bad in (-1.0, 0.0, math.inf, math.nan, "1"):
        data["loop"] = {**config_data()["loop"], "position_max": bad}
        with pytest.raises(ConfigError, match=r"\[loop\] position_max must be a positive finite number"):
            config.parse(data)
    data["loop"] = {**config_data()["loop"], "position_max": 1.0, "x_max": [1.0, 10.0]}
    with pytest.raises(ConfigError, match=r"\[loop\] position_max and \[loop\] x_max both given"):
        config.parse(data)


# ---- the lockout of issue 32: init / rearm away from the reference ---------------------------------------


@pytest.fixture(scope="module")
def targets():
    """The spectrum config's controller (the one `lqrdob codegen` writes for it), the paper preset's
    DOB-LQR at the same 5 V (`paper-jitter`) and at 2 V (codegen/paper-2V.toml)."""
    from lqrdob_casadi.model.config import load, load_preset
    from lqrdob_casadi.selection.select import choose
    from lqrdob_casadi.synthesis.pipeline import design

    out = {}
    for name, cfg in (
        ("spectrum", load("docs/examples/jitter-spectrum.toml")),
        ("paper-jitter", load_preset("paper-jitter")),
        ("paper-2V", load(str(CODEGEN / "paper-2V.toml"))),
    ):
        out[name] = as_target(choose(cfg, "dob-lqr", design=design(cfg)))
    return out


def _from_rest_at(target, p, mode, seconds, **options):
    """The generated C on the nominal ZOH plant, the mirror at rest at ``p`` rad, ``r = 0``, after
    ``init`` or ``rearm(x, 0)``: the plant states and the flags of every sample."""
    c = sil.CController(sil.build(target, options=CodegenOptions(**options)))
    Phi, Gam = zoh(target.axis.A1, target.axis.B1, TS)
    x = np.zeros(target.axis.nx)
    x[0] = p
    if mode == "rearm":
        assert c.rearm(x, 0.0) == 0
    n = round(seconds / TS)
    xs, flags = np.empty((n, x.size)), np.empty(n, dtype=int)
    for k in range(n):
        xs[k] = x
        u, flags[k] = c.step(x, 0.0)
        x = Phi @ x + Gam[:, 0] * u
    return xs, flags, c


@pytest.mark.parametrize("mode", ["init", "rearm"])
@pytest.mark.parametrize("p", [0.02, 0.2, 2.0])
@pytest.mark.parametrize("name", ["spectrum", "paper-jitter", "paper-2V"])
def test_started_away_from_the_reference_the_c_loop_settles_and_never_faults(targets, name, p, mode):
    xs, flags, c = _from_rest_at(targets[name], p, mode, 10.0)
    assert not np.any(flags & (FAULT | REJECTED_INPUT)), np.flatnonzero(flags)[:5]
    assert not c.state()["faulted"] and c.state()["n_rejected"] == 0
    # Settled at r = 0: the last second within 1e-3 of the start's offset, and at rest.
    tail = xs[-5000:]
    assert np.max(np.abs(tail[:, 0])) <= 1e-3 * p, np.max(np.abs(tail[:, 0]))
    assert np.max(np.abs(tail[:, 1])) <= 1e-2 * p


def test_the_old_reference_model_bound_latches_the_same_start_so_the_check_can_fail(targets):
    # The reproducer of issue 32 with the old default bound (10 x the reference model's range, 2.726
    # rad and 4.766 rad/s on this axis): the fault latches within 100 samples of init 0.02 rad away.
    _, flags, _ = _from_rest_at(targets["spectrum"], 0.02, "init", 0.05, x_max=(2.72605253941, 4.76592402373))
    assert np.any(flags & FAULT) and np.flatnonzero(flags & FAULT)[0] < 100
