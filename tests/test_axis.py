import numpy as np
import pytest

from lqrdob_casadi.errors import ModelError
from lqrdob_casadi.model import axis as ax

# A voice-coil-like motor: Ra [Ohm], La [H], Kb [V s/rad], Cm [N m/A], fm [N m s/rad], Km [N m/rad], JL [kg m^2]
MOTOR = dict(Ra=2.0, La=1e-3, Kb=0.05, Cm=0.05, fm=1e-4, Km=0.5, JL=1e-3)


def eq2(s, Ra, La, Kb, Cm, fm, Km, JL):
    """Eq. (2) evaluated directly."""
    return Cm / ((JL * s**2 + fm * s + Km) * (La * s + Ra) + Kb * Cm * s)


def tf_of(axis, s):
    return (axis.C1 @ np.linalg.solve(s * np.eye(axis.nx) - axis.A1, axis.B1))[0, 0]


def test_transfer_function_gives_the_papers_state_space():
    a = ax.from_transfer_function(207.0, 25.78, 1151.2)
    np.testing.assert_array_equal(a.A1, [[0, 1], [-1151.2, -25.78]])  # eq. (39)
    np.testing.assert_array_equal(a.B1, [[0], [207.0]])
    np.testing.assert_array_equal(a.C1, [[1, 0]])


@pytest.mark.parametrize("w", [0.1, 10.0, 300.0, 5000.0])
def test_exact_motor_reduction_with_lag_equals_eq2(w):
    a = ax.from_motor_constants(**MOTOR, keep_lag=True)
    s = 1j * w
    assert tf_of(a, s) == pytest.approx(eq2(s, **MOTOR), rel=1e-9)


def test_exact_reduction_keeps_the_slow_roots_of_the_cubic():
    a = ax.from_motor_constants(**MOTOR)
    m = MOTOR
    cubic = [
        m["JL"] * m["La"],
        m["JL"] * m["Ra"] + m["fm"] * m["La"],
        m["fm"] * m["Ra"] + m["Km"] * m["La"] + m["Kb"] * m["Cm"],
        m["Km"] * m["Ra"],
    ]
    roots = np.roots(cubic)
    slow = sorted(roots[np.argsort(np.abs(roots))[:2]], key=lambda z: z.imag)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(a.A1), key=lambda z: z.imag), slow, rtol=1e-9)


def test_La_to_zero_limit_is_the_limit_of_the_exact_reduction():
    limit = ax.from_motor_constants(**MOTOR, reduction="La0")
    m = MOTOR
    # The La -> 0 formulas of the docstring, computed by hand: K = Cm/(JL Ra), a = (fm Ra + Kb Cm)/(JL Ra), b = Km/JL
    np.testing.assert_allclose(limit.A1, [[0, 1], [-500.0, -1.35]])
    np.testing.assert_allclose(limit.B1, [[0], [25.0]])
    near = ax.from_motor_constants(**{**m, "La": 1e-9})
    np.testing.assert_allclose(near.A1, limit.A1, rtol=1e-5)
    np.testing.assert_allclose(near.B1, limit.B1, rtol=1e-5)


def test_lagged_transfer_function_equals_eq3():
    a = ax.from_transfer_function(207.0, 25.78, 1151.2, T=1e-3)
    for w in (1.0, 100.0, 3000.0):
        s = 1j * w
        assert tf_of(a, s) == pytest.approx(207.0 / (s**2 + 25.78 * s + 1151.2) / (1e-3 * s + 1), rel=1e-12)


def test_uncontrollable_plant_is_rejected():
    with pytest.raises(ModelError, match=r"\(A1, B1\) is not controllable.*Assumption 1"):
        ax.from_state_space([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]])


def test_non_hurwitz_reference_is_rejected():
    with pytest.raises(ModelError, match=r"Ar has eigenvalue .* must be Hurwitz"):
        ax.ReferenceModel([[0.0, 1.0], [4.0, -2.0]], [[0.0], [1.0]])


def test_marginally_stable_reference_is_rejected():
    with pytest.raises(ModelError, match="Hurwitz"):
        ax.ReferenceModel([[0.0, 1.0], [0.0, -2.0]], [[0.0], [1.0]])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(A1=[[0, 1], [np.nan, 0]], B1=[0, 1]), "A1 must contain only finite numbers"),
        (dict(A1=[[0, 1], [1, 0]], B1=[0, 1, 2]), "B1 must have shape 2x1; got 3x1"),
        (dict(A1=[[0, 1, 2], [1, 0, 3]], B1=[0, 1]), "A1 must be square"),
        (dict(A1=[[0, 1], [1, 0]], B1=[0, np.inf]), "B1 must contain only finite numbers"),
        (dict(A1=[[0, 1], [1, 0]], B1=[0, 1], D2=[[1, 2]]), "D2 must have shape 2x1"),
        (dict(A1=[[0, 1], [1, 0]], B1=[0, 1], C1="position"), "C1 must be a matrix of numbers"),
    ],
)
def test_bad_matrices_name_the_parameter(kwargs, match):
    with pytest.raises(ModelError, match=match):
        ax.from_state_space(**kwargs)


def test_zero_gain_is_rejected():
    with pytest.raises(ModelError, match="K must be a finite nonzero gain"):
        ax.from_transfer_function(0.0, 1.0, 1.0)


def test_uncertainty_vertices_follow_from_d2_and_e1(paper_axis, nominal_axis):
    # The paper's axis has D2 = E1' = [0.01, 0.01]: uncertain; eq. (38) without them is not.
    assert paper_axis.is_uncertain and paper_axis.vertices() == (-1.0, 1.0)
    assert paper_axis.vertices(nominal=True) == (-1.0, 0.0, 1.0)
    assert not nominal_axis.is_uncertain and nominal_axis.vertices(nominal=True) == (0.0,)
    # One factor zero is no uncertainty, however large the other.
    half = ax.from_transfer_function(207.0, 25.78, 1151.2, D2=[1.0, 1.0])
    assert not half.is_uncertain and half.vertices() == (0.0,)
