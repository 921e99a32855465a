"""Rigid slider crank in relative joint coordinates with a cut joint."""

import numpy as np
import pytest

from symflex.errors import SimulationError
from symflex.simulate import consistent_initial_values, simulate

from _models import OMEGA, P_VALUES, R, ROD, exact_x, slider_crank


@pytest.fixture(scope="module")
def driven():
    t_end = 2 * 2 * np.pi / OMEGA  # two revolutions
    # Nothing fixed: the minimum-norm Newton puts phi1 on the driver.
    return simulate(slider_crank(True), t_end, y0=[0.1, -0.1, R + ROD - 0.01], n_out=801,
                    reltol=1e-10, abstol=1e-12)


def test_driven_constraint_residual(driven):
    assert driven.max_constraint_residual <= 1e-9
    assert driven.max_velocity_residual <= 1e-7


def test_driven_crank_follows_driver(driven):
    assert np.max(np.abs(driven.column("phi1") - OMEGA * driven.t)) <= 1e-9


def test_driven_slider_closed_form(driven):
    assert np.max(np.abs(driven.column("x") - exact_x(OMEGA * driven.t))) <= 1e-7


def test_driven_slider_default_tolerances():
    traj = simulate(slider_crank(True), 1.0, y0=[0.0, 0.0, R + ROD], n_out=201)
    assert np.max(np.abs(traj.column("x") - exact_x(OMEGA * traj.t))) <= 1e-7
    assert traj.max_constraint_residual <= 1e-7


def test_initial_values_from_crank_angle_only():
    model = slider_crank(False)
    phi1 = 0.3
    iv = consistent_initial_values(model, {"phi1": phi1}, {"phi1": 1.5})
    assert iv.y[0] == phi1 and iv.yd[0] == 1.5
    assert iv.y[2] == pytest.approx(exact_x(phi1), abs=1e-12)
    assert iv.y[1] == pytest.approx(-np.arcsin(R * np.sin(phi1) / ROD) - phi1, abs=1e-12)
    assert iv.position_residual <= 1e-12 and iv.velocity_residual <= 1e-10
    # Slider speed from differentiating the closed form.
    xdot = -R * np.sin(phi1) * 1.5 - R**2 * np.sin(phi1) * np.cos(phi1) * 1.5 / np.sqrt(
        ROD**2 - R**2 * np.sin(phi1) ** 2)
    assert iv.yd[2] == pytest.approx(xdot, abs=1e-10)


def test_fixed_by_index_equals_by_name():
    model = slider_crank(False)
    a = consistent_initial_values(model, [0.3, 0.0, 0.0], fixed=[0])
    b = consistent_initial_values(model, [0.3, 0.0, 0.0], fixed=["phi1"])
    assert np.array_equal(a.y, b.y)


def test_no_assembly_is_one_line_error():
    short = P_VALUES.copy()
    short[1] = 0.1  # rod shorter than the crank: at phi1 = pi/2 it cannot reach the slider line
    with pytest.raises(SimulationError) as info:
        consistent_initial_values(slider_crank(False), {"phi1": np.pi / 2}, p_values=short)
    text = str(info.value)
    assert "\n" not in text
    assert "did not converge" in text and "phi1" in text and "g[1]" in text
    assert info.value.fix


def test_unknown_coordinate_name():
    with pytest.raises(SimulationError, match="unknown coordinate 'phi3'"):
        consistent_initial_values(slider_crank(False), {"phi3": 0.0})


def test_free_mechanism_conserves_energy():
    # Unforced under gravity, passing both dead centres.
    traj = simulate(slider_crank(False), 3.0, y0={"phi1": 0.0}, yd0={"phi1": 30.0}, n_out=301,
                    reltol=1e-10, abstol=1e-12)
    assert np.ptp(traj.column("phi1")) > 2 * np.pi
    assert traj.energy_drift_rel <= 1e-6
    assert traj.max_constraint_residual <= 1e-9
