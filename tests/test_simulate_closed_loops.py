"""Closed loops from the model files: assembly from rough guesses, restarts, errors, simulate_system."""

import dataclasses

import numpy as np
import pytest

from symflex.errors import ModelError, SimulationError
from symflex.model import load_model
from symflex.simulate import consistent_initial_values, simulate_system, summary
from symflex.simulate.assembly import assemble

EXAMPLES = ("examples/four_bar.toml", "examples/two_loop.toml")


@pytest.fixture(scope="module", params=EXAMPLES)
def run(request):
    return simulate_system(load_model(request.param), t_end=0.5, n_out=201)


def test_example_simulates_on_the_constraints(run):
    traj = run.trajectory
    assert traj.t[-1] == pytest.approx(0.5)
    assert traj.projected and traj.max_constraint_residual <= 1e-9 and traj.max_velocity_residual <= 1e-9
    # the driver: theta0 + Omega t
    assert np.max(np.abs(traj.column("crank_pin.rz") - (np.pi / 3 + 20.0 * traj.t))) <= 1e-9
    s = summary(traj)
    assert s["max_constraint_residual_raw"] >= s["max_constraint_residual"]
    assert run.model.constraint_names == tuple(run.eom.constraint_names)


def test_example_starts_from_the_file_values(run):
    traj, system = run.trajectory, run.system
    for name, value in system.initial:
        if name in traj.coordinate_names:  # cut joints' coordinates are not among y
            assert traj.column(name)[0] == pytest.approx(value, abs=1e-12), name


@pytest.mark.parametrize("path", EXAMPLES)
def test_assembles_from_the_all_zero_guess(path):
    run = simulate_system(load_model(path), t_end=0.01, n_out=3)  # derive once, reuse the model
    model = run.model
    iv = consistent_initial_values(model, None, None, fixed_speeds=[])
    assert iv.position_residual <= 1e-12 and iv.velocity_residual <= 1e-10
    elastic = [i for i, n in enumerate(model.coordinate_names) if ".eta" in n]
    assert np.all(iv.y[elastic] == 0.0)  # a rigid assembly: the run starts undeformed
    assert iv.y[model.coordinate_names.index("crank_pin.rz")] == pytest.approx(np.pi / 3, abs=1e-12)


def test_four_bar_zero_guess_finds_the_files_assembly():
    # Of the open and crossed assemblies, the one the file gives is the nearer to 0.
    run = simulate_system(load_model(EXAMPLES[0]), t_end=0.01, n_out=3)
    iv = consistent_initial_values(run.model, None, None, fixed_speeds=[])
    for name, value in run.system.initial:
        if name in run.model.coordinate_names:
            assert iv.y[run.model.coordinate_names.index(name)] == pytest.approx(value, abs=1e-9), name


def test_no_assembly_error_names_constraints_and_guesses():
    run = simulate_system(load_model(EXAMPLES[0]), t_end=0.01, n_out=3)
    # Rocker held pointing back along -x: its tip is 0.087 m from the crank pin, the coupler is 0.35 m.
    y0 = {"crank_pin.rz": np.pi / 3, "rocker_pin.rz": np.pi}
    with pytest.raises(SimulationError) as info:
        consistent_initial_values(run.model, y0, fixed_speeds=[])
    text = str(info.value)
    assert "\n" not in text and "no assembly found" in text
    assert "coupler_rocker.t" in text and "starting guesses" in text
    assert "give initial guesses ([initial] table or y0) for coupler_pin.rz" in info.value.fix
    assert "rocker_pin.rz" in info.value.fix  # the held coordinates are named


def test_fixed_initial_must_name_coordinates():
    system = dataclasses.replace(load_model(EXAMPLES[0]), fixed_initial=("coupler_rocker.rz",))
    with pytest.raises(ModelError, match="not coordinates of the equations"):
        simulate_system(system, t_end=0.01, n_out=3)


def test_restart_leaves_a_stationary_guess_and_takes_the_nearest_branch():
    # g = cos(y) - 1/2 has zero slope at the guess y = 0: no Newton step exists there.
    def residual(y):
        return np.array([np.cos(y[0]) - 0.5]), np.array([[-np.sin(y[0])]])

    result = assemble(residual, np.array([0.0]), [0], [0])
    assert result.converged and result.starts > 1
    assert abs(result.y[0]) == pytest.approx(np.pi / 3, abs=1e-12)
    # From a guess on a slope the first run converges, to the branch below 2 pi.
    result = assemble(residual, np.array([5.0]), [0], [0])
    assert result.converged and result.starts == 1
    assert result.y[0] == pytest.approx(2 * np.pi - np.pi / 3, abs=1e-12)


def test_no_restart_without_angles():
    def residual(y):
        return np.array([np.cos(y[0]) - 0.5]), np.array([[-np.sin(y[0])]])

    result = assemble(residual, np.array([0.0]), [0], [])
    assert not result.converged and result.starts == 1


def test_simulate_system_reads_the_model_settings():
    system = load_model(EXAMPLES[0])
    system = dataclasses.replace(system, simulation=dataclasses.replace(system.simulation, t_end=0.02, n_out=5,
                                                                        reltol=1e-6))
    run = simulate_system(system)
    assert run.trajectory.t.size == 5 and run.trajectory.t[-1] == pytest.approx(0.02)
    assert run.derive_s > 0 and run.convert_s > 0 and run.simulate_s > 0
    fewer = simulate_system(system, modes=1, n_out=3)
    assert sum(".eta" in n for n in fewer.model.coordinate_names) == 1
    assert fewer.trajectory.t.size == 3


def test_flexible_bodies_start_undeformed_and_at_rest():
    """simulate_system corrects only the rigid speeds onto the constraints.

    A minimum-norm correction over all speeds would close the slider crank's
    velocity loop largely through the rod's modal speeds (a unit of eta moves
    the piston pin far more than a unit of angle) and start it vibrating.
    """
    from symflex.build import with_modes

    system = load_model("examples/slider_crank.toml")
    run = simulate_system(with_modes(system, 2), t_end=1e-3, n_out=3)
    names = list(run.model.coordinate_names)
    yd0 = dict(zip(names, run.trajectory.yd[0]))
    r, l, omega = 0.152, 0.304, 150.0
    assert yd0["rod.eta1"] == 0.0 and yd0["rod.eta2"] == 0.0
    # rigid kinematics at crank angle 0: rod angle rate -(r/l) omega, relative to the crank -(1 + r/l) omega
    assert abs(yd0["rod_pin.rz"] + (1.0 + r / l) * omega) < 1e-9 * omega
