"""Planar pendulum in Cartesian coordinates: an index-3 DAE with one constraint."""

import numpy as np
import pytest
from scipy.special import ellipk

from symflex.simulate import Formulation, simulate, summary

from _models import GRAV, L, MASS, THETA0, pendulum, upward_crossings


@pytest.fixture(scope="module")
def traj():
    # x = L sin(theta0) fixed; Newton finds y = -L cos(theta0) from the guess -L.
    return simulate(pendulum(), 10.0, y0=[L * np.sin(THETA0), -L], yd0=[0.0, 0.0], fixed=["x"],
                    n_out=2001, reltol=1e-10, abstol=1e-12)


def test_initial_values_on_constraint(traj):
    assert traj.y[0, 0] == pytest.approx(L * np.sin(THETA0), abs=1e-15)
    assert traj.y[0, 1] == pytest.approx(-L * np.cos(THETA0), abs=1e-12)


def test_energy_conserved(traj):
    assert traj.energy_drift_rel <= 1e-6


def test_position_residual(traj):
    assert traj.max_constraint_residual <= 1e-9
    assert np.max(np.abs(traj.outputs["r"][:, 0] - L)) <= 1e-9


def test_period_matches_elliptic_integral(traj):
    exact = 4.0 * np.sqrt(L / GRAV) * ellipk(np.sin(THETA0 / 2) ** 2)
    up = upward_crossings(traj.t, traj.y[:, 0], traj.yd[:, 0])
    assert len(up) >= 3
    period = (up[-1] - up[0]) / (len(up) - 1)
    assert period == pytest.approx(exact, rel=1e-5)


def test_multiplier_is_rod_force(traj):
    # lam G^T is the rod force; G = 2 (x, y) so the tension is -2 L lam:
    # T = m g cos(theta) + m v^2 / L must hold along the motion.
    y = traj.y[:, 1]
    v2 = np.sum(traj.yd**2, axis=1)
    tension = MASS * GRAV * (-y / L) + MASS * v2 / L
    assert np.allclose(-2 * L * traj.lam[:, 0], tension, rtol=1e-5, atol=1e-5)


def test_ggl_drifts_less_than_baumgarte():
    kw = dict(y0=[L * np.sin(THETA0), -L], fixed=["x"], n_out=501)
    ggl = simulate(pendulum(), 5.0, formulation=Formulation.GGL, **kw)
    baum = simulate(pendulum(), 5.0, formulation="baumgarte", **kw)
    assert ggl.formulation == "ggl" and baum.formulation == "baumgarte"
    # The drift of the integration itself: the samples before the projection.
    assert ggl.max_constraint_residual_raw < baum.max_constraint_residual_raw
    for traj in (ggl, baum):
        assert traj.projected and traj.max_constraint_residual <= 1e-12
    s = summary(ggl)
    assert s["projected"] and s["max_constraint_residual"] == ggl.max_constraint_residual
    assert s["max_constraint_residual_raw"] == ggl.max_constraint_residual_raw
    assert s["steps"] > 0 and s["rhs_evals"] >= s["steps"] and s["jac_evals"] > 0
