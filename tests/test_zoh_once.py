"""One design samples each plant once: the axis' ZOH is computed one time, however many stages ask for it.

The pipeline's stages (matching, the sampled LQR, the observer, the certificates, the targets' search,
the margins) each need ``(Phi, Gamma)`` of the same axis at the same ``Ts``; they ask
:func:`lqrdob_casadi.model.sampling.zoh`, which keeps what it computed. The test counts the matrix
exponentials behind it during whole designs, from an empty cache: every distinct plant once, the axis
among them (its ``(Phi, Gamma)`` checked against scipy's own ``cont2discrete``, a second method).
"""

from __future__ import annotations

import collections

import numpy as np
import pytest
import scipy.signal as sig

import lqrdob_casadi as lq
from lqrdob_casadi import _cache
from lqrdob_casadi.model import sampling


@pytest.fixture
def counted(monkeypatch):
    made: collections.Counter = collections.Counter()
    real = sampling._zoh

    def spy(A, B, Ts):
        made[(A.tobytes(), B.tobytes(), A.shape, B.shape, float(Ts))] += 1
        return real(A, B, Ts)

    _cache.clear_all()
    monkeypatch.setattr(sampling, "_zoh", spy)
    yield made
    _cache.clear_all()  # nothing computed by the spy outlives the test


@pytest.mark.parametrize("preset", ["paper", "tip-tilt"])
def test_a_design_computes_each_zoh_once(counted, preset):
    d = lq.design(preset)
    assert counted, "the design sampled no plant through model.sampling.zoh"
    twice = {k[2:]: n for k, n in counted.items() if n > 1}
    assert not twice, f"computed more than once (shapes, Ts: times): {twice}"
    # The axis (both axes' plant, for a mirror) is among them, and is the exact ZOH.
    axis = d.design.axis if preset == "paper" else d.config.plant
    A, B = np.asarray(axis.A1, float), np.asarray(axis.B1, float)
    Ts = d.config.loop.Ts if preset == "paper" else d.config.axes[0].loop.Ts
    key = (np.ascontiguousarray(A).tobytes(), np.ascontiguousarray(B).tobytes(), A.shape, B.shape, float(Ts))
    assert counted[key] == 1
    Phi, Gam, *_ = sig.cont2discrete((A, B, np.eye(A.shape[0]), np.zeros(B.shape)), Ts, method="zoh")
    P, G = sampling.zoh(A, B, Ts)
    np.testing.assert_allclose(P, Phi, rtol=0, atol=1e-12 * max(1.0, np.abs(Phi).max()))
    np.testing.assert_allclose(G, Gam, rtol=0, atol=1e-12 * max(1.0, np.abs(Gam).max()))
