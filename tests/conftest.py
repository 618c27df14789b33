import numpy as np
import pytest

from lqrdob_casadi.model import axis as axis_mod
from lqrdob_casadi.model.config import load_preset

# The paper's tip-tilt axis, eq. (38)-(40), and its printed results (41)-(44).
PAPER = dict(K=207.0, a=25.78, b=1151.2)
PAPER_AR = np.array([[0.0, 1.0], [-4.0, -2.828]])
PAPER_BR = np.array([[0.0], [1.0]])
PAPER_Q = np.diag([10.0, 1e4])
PAPER_R = np.array([[0.1]])
PAPER_K = np.array([[-0.0596, -0.003]])
PAPER_L = np.array([[0.0072, 0.2924]])
PAPER_P1 = np.array([[30.2459, 0.5843], [0.5843, 0.0377]])
PAPER_P2 = np.array([[31.1002]])
PAPER_P3 = np.array([[17.3446, 1.1595], [1.1595, 3.7649]])
TS = 2e-4  # s, the 5 kHz loop


def paper_weights():
    """The ``paper`` preset with its ``[lqr] targets`` removed: the weights as written (R = 0.1).

    Tests whose premise is the design at the paper's weights (the continuous design unstable at
    5 kHz, one sample of delay breaking the loop) use this; the preset itself scales R for its
    frequency-domain targets (docs/analysis.md, tests/test_targets.py).
    """
    import dataclasses

    cfg = load_preset("paper")
    return dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, targets=None))


@pytest.fixture(scope="session")
def paper_axis():
    u = [0.01, 0.01]
    return axis_mod.from_transfer_function(**PAPER, D2=u, E1=u, Dw=u)


@pytest.fixture(scope="session")
def nominal_axis():
    return axis_mod.from_transfer_function(**PAPER)


@pytest.fixture(scope="session")
def paper_ref():
    return axis_mod.ReferenceModel(PAPER_AR, PAPER_BR)


@pytest.fixture(scope="session")
def paper_design():
    from lqrdob_casadi.design import design

    return design(load_preset("paper"), cross_check=True)


@pytest.fixture(scope="session")
def printed_design():
    from lqrdob_casadi.design import design

    return design(load_preset("paper-printed"))
