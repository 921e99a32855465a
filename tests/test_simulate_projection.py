"""Projection of the output samples onto the constraints (slider crank at default tolerances)."""

import casadi as ca
import numpy as np
import pytest

from symflex.model import load_model
from symflex.simulate import (constraint_kinematics, project_samples, simulate, simulate_system, summary,
                              validate_model)
from _models import OMEGA, R, ROD, exact_x, slider_crank

TWO_REVOLUTIONS = 2 * 2 * np.pi / OMEGA


@pytest.fixture(scope="module")
def runs():
    kw = dict(y0=[0.1, -0.1, R + ROD - 0.01], n_out=801)  # default reltol 1e-8, abstol 1e-10
    return (simulate(slider_crank(True), TWO_REVOLUTIONS, **kw),
            simulate(slider_crank(True), TWO_REVOLUTIONS, project=False, **kw))


def test_projected_residual_at_default_tolerances(runs):
    projected, raw = runs
    assert projected.projected and not raw.projected
    assert projected.max_constraint_residual <= 1e-9
    assert projected.max_velocity_residual <= 1e-9
    # IDAS's interpolated samples are off by ~reltol; the raw residual is kept.
    assert projected.max_constraint_residual_raw > 10 * projected.max_constraint_residual
    assert projected.max_velocity_residual_raw > 10 * projected.max_velocity_residual


def test_raw_residual_is_that_of_the_unprojected_run(runs):
    projected, raw = runs
    # The projection acts on the samples only; IDAS runs the same steps.
    assert projected.stats["nsteps"] == raw.stats["nsteps"]
    assert np.array_equal(projected.position_residual_raw, raw.position_residual)
    assert raw.max_constraint_residual_raw == raw.max_constraint_residual
    s = summary(projected)
    assert s["projected"] is True
    assert s["max_constraint_residual"] == projected.max_constraint_residual
    assert s["max_constraint_residual_raw"] == raw.max_constraint_residual


def test_projection_moves_samples_by_the_integration_error_only(runs):
    projected, raw = runs
    assert 0 < np.max(np.abs(projected.y - raw.y)) <= 1e-7
    # and towards the closed form, not away from it
    err_p = np.max(np.abs(projected.column("x") - exact_x(OMEGA * projected.t)))
    assert err_p <= 1e-7
    assert np.max(np.abs(projected.column("phi1") - OMEGA * projected.t)) <= 1e-9


def test_correction_is_minimum_norm_in_the_mass_metric():
    model = validate_model(slider_crank(False))
    rng = np.random.default_rng(3)
    iv_y = np.array([0.4, -0.4 - np.arcsin(R * np.sin(0.4) / ROD), exact_x(0.4)])
    Y = iv_y + 1e-4 * rng.standard_normal((5, 3))
    YD = rng.standard_normal((5, 3))
    t = np.zeros(5)
    out = project_samples(model, Y, YD, t, model.p_values)
    assert out.converged
    kin = constraint_kinematics(model)
    f = ca.Function("f", [model.y, model.yd, model.t, model.p], [kin.g, kin.gdot, kin.G, model.M])
    for k in range(5):
        g, gdot, G, M = (np.asarray(v) for v in f(out.y[k], out.yd[k], 0.0, model.p_values))
        assert np.max(np.abs(g)) <= 1e-12 and np.max(np.abs(gdot)) <= 1e-12
        # Speed correction: M dyd lies in the range of G^T (M-orthogonal to the constraint tangent).
        dyd = out.yd[k] - YD[k]
        null = np.linalg.svd(G)[2][-1]          # tangent direction, G null = 0
        assert abs(null @ M @ dyd) <= 1e-10 * np.linalg.norm(M @ dyd)


@pytest.fixture(scope="module")
def flexible():
    # One revolution of the flexible slider crank (150 rad/s) at default tolerances.
    return {form: simulate_system(load_model("examples/slider_crank.toml"), t_end=0.042, n_out=201,
                                  formulation=form).trajectory
            for form in ("ggl", "baumgarte")}


@pytest.mark.parametrize("form", ["ggl", "baumgarte"])
def test_flexible_slider_crank_projected(flexible, form):
    traj = flexible[form]
    assert traj.projected and traj.formulation == form
    assert traj.max_constraint_residual <= 1e-9 and traj.max_velocity_residual <= 1e-9
    assert traj.max_constraint_residual_raw >= traj.max_constraint_residual
    assert traj.max_velocity_residual_raw > 10 * traj.max_velocity_residual


def test_flexible_baumgarte_raw_drift_larger(flexible):
    traj = flexible["baumgarte"]
    assert traj.max_constraint_residual_raw > 10 * traj.max_constraint_residual
