"""The symbolic pieces of the dopri5 right-hand side (symflex.simulate.explicit)."""

import casadi as ca
import numpy as np
import pytest

from symflex.errors import SimulationError
from symflex.simulate import CasadiModel, simulate
from symflex.simulate.explicit import explicit_functions, ldl, ldl_solve


def test_ldl_solve_matches_numpy_on_spd_matrices():
    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 9):
        B = rng.normal(size=(n, n))
        A = B @ B.T + n * np.eye(n)
        rhs = rng.normal(size=(n, 3))
        S = ca.SX.sym("A", n, n)
        R = ca.SX.sym("R", n, 3)
        f = ca.Function("f", [S, R], [ldl_solve(ldl(S), R)])
        assert np.allclose(np.asarray(f(A, rhs)), np.linalg.solve(A, rhs), rtol=1e-12, atol=1e-12)


def test_ldl_keeps_structural_zeros_out():
    """A block-diagonal M costs less than a dense one: the zero block is folded, not multiplied."""
    a, b = ca.SX.sym("a", 2, 2), ca.SX.sym("b", 2, 2)
    dense = ca.SX.sym("d", 4, 4)
    block = ca.blockcat([[a, ca.SX(2, 2)], [ca.SX(2, 2), b]])
    rhs = ca.SX.sym("r", 4)
    n_block = ca.Function("f", [a, b, rhs], [ldl_solve(ldl(block), rhs)]).n_nodes()
    n_dense = ca.Function("g", [dense, rhs], [ldl_solve(ldl(dense), rhs)]).n_nodes()
    assert n_block < n_dense


def test_kkt_right_hand_side_matches_the_dense_solve():
    """ode's accelerations and multipliers solve [[M, G^T], [G, 0]] [ydd; -lam] = [h; -gamma - ...]."""
    y, v, t, p = ca.SX.sym("y", 2), ca.SX.sym("yd", 2), ca.SX.sym("t"), ca.SX.sym("p", 1)
    model = CasadiModel(
        name="pend", y=y, yd=v, t=t, p=p, p_values=np.array([1.3]),
        M=ca.diag(ca.vertcat(2.0, 3.0)) + 0.1 * ca.SX.ones(2, 2), h=ca.vertcat(0.4 * y[1], -9.81),
        g=ca.vertcat(y[0] ** 2 + y[1] ** 2 - p[0] ** 2), energy=0.5 * ca.dot(v, v), coordinate_names=("x", "y"),
    )
    ode = explicit_functions(model)[0]
    yv, vv = np.array([0.8, -1.02]), np.array([0.3, 0.2])
    xdot, lam = (np.asarray(o, float).ravel() for o in ode(np.concatenate([yv, vv]), 0.0, [], [1.3], [10.0, 10.0]))
    M = np.array([[2.1, 0.1], [0.1, 3.1]])
    h = np.array([0.4 * yv[1], -9.81])
    G = 2 * yv.reshape(1, 2)
    g, gdot, gamma = yv @ yv - 1.3**2, G @ vv, 2 * vv @ vv
    K = np.block([[M, G.T], [G, np.zeros((1, 1))]])
    sol = np.linalg.solve(K, np.concatenate([h, [-gamma - 20 * gdot[0] - 100 * g]]))
    assert np.allclose(xdot[:2], vv) and np.allclose(xdot[2:], sol[:2], rtol=1e-12)
    assert np.allclose(lam, -sol[2:], rtol=1e-12)


def test_singular_mass_matrix_at_t0_is_one_line():
    """A mass matrix that is singular at the start: the C integrator's first right-hand side is not finite."""
    y, v, t = ca.SX.sym("y", 1), ca.SX.sym("yd", 1), ca.SX.sym("t")
    model = CasadiModel(
        name="singular", y=y, yd=v, t=t, p=ca.SX(0, 1), p_values=np.zeros(0), M=ca.reshape(y**2, 1, 1),
        h=-y, g=ca.SX(0, 1), energy=0.5 * y**2 * v**2, coordinate_names=("u",),
    )
    with pytest.raises(SimulationError) as info:
        simulate(model, 1.0, y0=[0.0], yd0=[1.0], integrator="dopri5")
    text = str(info.value)
    assert "\n" not in text and "t0=0" in text and "singular" in text and "fix:" in text


def test_structurally_sparse_outputs_keep_their_shape():
    """An output with a structural zero comes back from dopri5 as from IDAS (C writes only nonzeros)."""
    y, v, t, p = ca.SX.sym("y", 1), ca.SX.sym("yd", 1), ca.SX.sym("t"), ca.SX.sym("p", 2)
    q = ca.SX(3, 1)
    q[0], q[2] = y[0], v[0]                     # q[1] is a structural zero
    model = CasadiModel(
        name="osc_sparse_out", y=y, yd=v, t=t, p=p, p_values=np.array([1.5, 6.0]), M=ca.reshape(p[0], 1, 1),
        h=-p[1] * y, g=ca.SX(0, 1), energy=0.5 * p[0] * v**2 + 0.5 * p[1] * y**2, coordinate_names=("u",),
        outputs={"q": q},
    )
    kw = dict(y0=[1.0], n_out=11, reltol=1e-10, abstol=1e-12)
    a, b = simulate(model, 1.0, **kw), simulate(model, 1.0, integrator="dopri5", **kw)
    assert a.outputs["q"].shape == b.outputs["q"].shape == (11, 3)
    assert np.all(b.outputs["q"][:, 1] == 0.0)
    assert np.allclose(b.outputs["q"][:, 0], b.y[:, 0]) and np.allclose(b.outputs["q"][:, 2], b.yd[:, 0])
    # Both integrators at reltol 1e-10 on the same oscillator: measured 3.2e-9 apart (IDAS's speed error).
    assert np.allclose(a.outputs["q"], b.outputs["q"], rtol=0, atol=1e-8)
