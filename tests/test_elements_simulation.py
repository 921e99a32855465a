r"""Drivers, initial values, fixed_initial and the [simulation] settings, each against an analytic answer.

The reference motion is the compound pendulum, whose exact solution is known
in Jacobi elliptic functions (:func:`elements_common.pendulum_exact`), with
:math:`\omega_n^2 = m g d / J_O`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from elements_common import model, pendulum_exact
from symflex.simulate import simulate_system

G = 9.81
M_BOB, D_BOB, IZZ_BOB = 2.0, 0.6, 0.04
J_BOB = IZZ_BOB + M_BOB * D_BOB ** 2          # about the pivot axis (parallel axes)
OMEGA_N = np.sqrt(M_BOB * G * D_BOB / J_BOB)

PENDULUM = f"""
name = "pendulum"
gravity = [0.0, -{G}, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = {{ O = [0.0, 0.0, 0.0] }}
[[bodies]]
name = "bob"
type = "rigid"
mass = {M_BOB}
com = [0.0, -{D_BOB}, 0.0]
inertia = [0.05, 0.02, {IZZ_BOB}]
points = {{ P = [0.0, 0.0, 0.0] }}
[[joints]]
name = "pivot"
kind = "revolute"
parent = "ground.O"
child = "bob.P"
"""


def with_settings(text: str, **settings) -> str:
    lines = "\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in settings.items())
    return text + "\n[simulation]\n" + lines + "\n"


def angle_error(run, theta0, rate0, omega_n=OMEGA_N, name="pivot.rz") -> float:
    traj = run.trajectory
    theta, _ = pendulum_exact(traj.t, theta0, rate0, omega_n)
    return float(np.abs(traj.column(name) - theta).max())


# ------------------------------------------------------------------------- initial values and speeds
@pytest.fixture(scope="module")
def released():
    text = PENDULUM + '\n[initial]\n"pivot.rz" = 1.2\n[initial_speeds]\n"pivot.rz" = -2.5\n'
    return simulate_system(model(with_settings(text, t_end=3.0, n_out=301, reltol=1e-10, abstol=1e-12)))


def test_exact_solution_is_the_pendulum_ode():
    """The reference itself: its rate is the derivative of its angle and it solves the ODE."""
    t = np.linspace(0.0, 3.0, 30001)
    theta, rate = pendulum_exact(t, 1.2, -2.5, OMEGA_N)
    assert theta[0] == pytest.approx(1.2, abs=1e-14) and rate[0] == pytest.approx(-2.5, abs=1e-13)
    assert np.abs(np.gradient(theta, t)[1:-1] - rate[1:-1]).max() < 1e-6
    acc = np.gradient(rate, t)[1:-1]
    assert np.abs(acc + OMEGA_N ** 2 * np.sin(theta[1:-1])).max() < 1e-5


def test_initial_values_and_speeds_start_the_trajectory_and_the_exact_solution_follows(released):
    traj = released.trajectory
    assert traj.y[0, 0] == 1.2 and traj.yd[0, 0] == -2.5          # held as given, not corrected
    theta, rate = pendulum_exact(traj.t, 1.2, -2.5, OMEGA_N)
    err = np.abs(traj.column("pivot.rz") - theta).max()
    err_rate = np.abs(traj.yd[:, 0] - rate).max()
    print(f"released pendulum vs elliptic solution: angle {err:.2e} rad, rate {err_rate:.2e} rad/s")
    assert err < 1e-7 and err_rate < 1e-6
    # the start matters: the same pendulum from rest at 1.2 rad is a different motion
    other, _ = pendulum_exact(traj.t, 1.2, 0.0, OMEGA_N)
    assert np.abs(other - theta).max() > 0.5


# -------------------------------------------------------------------------------- drivers
DRIVEN = PENDULUM + """
[parameters]
A0 = 0.7
w = 5.0
[[drivers]]
name = "motor"
joint = "pivot"
coordinate = 0
motion = "A0*sin(w*t) + 0.3*t"
"""


@pytest.fixture(scope="module", params=["idas", "dopri5"])
def driven(request):
    return simulate_system(model(with_settings(DRIVEN, t_end=2.0, n_out=201, reltol=1e-10, abstol=1e-12,
                                               integrator=request.param)))


def test_driven_coordinate_follows_the_motion_exactly(driven):
    traj = driven.trajectory
    A0, w = 0.7, 5.0
    assert np.abs(traj.y[:, 0] - (A0 * np.sin(w * traj.t) + 0.3 * traj.t)).max() < 1e-10
    assert np.abs(traj.yd[:, 0] - (A0 * w * np.cos(w * traj.t) + 0.3)).max() < 1e-9
    assert traj.max_constraint_residual < 1e-10


def test_driver_reaction_is_the_torque_of_the_motion(driven):
    """lam = J_O theta'' + m g d sin(theta): M ydd = h + G^T lam with g = q - f(t), G = 1."""
    traj = driven.trajectory
    A0, w = 0.7, 5.0
    theta = A0 * np.sin(w * traj.t) + 0.3 * traj.t
    torque = J_BOB * (-A0 * w * w * np.sin(w * traj.t)) + M_BOB * G * D_BOB * np.sin(theta)
    err = np.abs(traj.lam[:, 0] - torque).max()
    print(f"driver reaction vs J alpha + m g d sin(theta) ({traj.stats.get('integrator', 'idas')}): {err:.2e} N m")
    assert err < 1e-6 * np.abs(torque).max()


def test_driver_reaction_without_gravity_is_j_alpha():
    """A driven rigid body spun up about a fixed axis, no gravity: lam = J_O alpha exactly."""
    text = DRIVEN.replace(f"gravity = [0.0, -{G}, 0.0]", "gravity = [0.0, 0.0, 0.0]").replace(
        'motion = "A0*sin(w*t) + 0.3*t"', 'motion = "A0*t**2/2"')
    traj = simulate_system(model(with_settings(text, t_end=1.0, n_out=11, reltol=1e-10, abstol=1e-12))).trajectory
    assert np.allclose(traj.lam[:, 0], J_BOB * 0.7, rtol=1e-8, atol=0)


def test_driver_coordinate_picks_the_joint_coordinate_it_drives():
    """A cylindrical joint on a vertical axis: driving coordinate 1 (rz) spins the body, tz still falls freely;
    driving coordinate 0 (tz) moves it down at the prescribed rate and the spin stays as released."""
    text = PENDULUM.replace('kind = "revolute"', 'kind = "cylindrical"\naxis = [0.0, 1.0, 0.0]\naxis2 = [1.0, 0.0, 0.0]')
    for coordinate, driven, free in ((1, "pivot.rz", "pivot.tz"), (0, "pivot.tz", "pivot.rz")):
        drv = f'[[drivers]]\nname = "motor"\njoint = "pivot"\ncoordinate = {coordinate}\nmotion = "2*t"\n'
        run = simulate_system(model(with_settings(text + drv + '[initial_speeds]\n"pivot.rz" = 0.5\n',
                                                  t_end=1.0, n_out=11, reltol=1e-10, abstol=1e-12)))
        traj = run.trajectory
        assert run.eom.coordinate_names == ("pivot.tz", "pivot.rz")
        assert np.abs(traj.column(driven) - 2 * traj.t).max() < 1e-10
        # the axis is vertical: the free coordinate falls as -g t^2/2 (tz) or keeps its initial rate (rz)
        exact = -0.5 * G * traj.t ** 2 if free == "pivot.tz" else 0.5 * traj.t
        assert np.abs(traj.column(free) - exact).max() < 1e-8


# ------------------------------------------------------------------------- fixed_initial, closed loop
# A parallelogram linkage: two cranks (length L) hanging from ground pivots 0.4 m apart, joined by a
# coupler that only translates. One degree of freedom, an exact pendulum with
# J_eff = J1 + J2 + m_c L^2 and the moment m1 g d1 + m2 g d2 + m_c g L.
L_CRANK = 0.3
PARALLELOGRAM = f"""
name = "parallelogram"
gravity = [0.0, -{G}, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = {{ O1 = [0.0, 0.0, 0.0], O2 = [0.4, 0.0, 0.0] }}
[[bodies]]
name = "crank1"
mass = 0.5
com = [0.0, -0.15, 0.0]
inertia = [0.003, 0.001, 0.002]
points = {{ A = [0.0, 0.0, 0.0], B = [0.0, -{L_CRANK}, 0.0] }}
[[bodies]]
name = "crank2"
mass = 0.8
com = [0.0, -0.1, 0.0]
inertia = [0.003, 0.001, 0.004]
points = {{ A = [0.0, 0.0, 0.0], B = [0.0, -{L_CRANK}, 0.0] }}
[[bodies]]
name = "coupler"
mass = 1.2
com = [0.2, 0.05, 0.0]
inertia = [0.001, 0.02, 0.02]
points = {{ A = [0.0, 0.0, 0.0], B = [0.4, 0.0, 0.0] }}
[[joints]]
name = "j1"
kind = "revolute"
parent = "ground.O1"
child = "crank1.A"
[[joints]]
name = "j2"
kind = "revolute"
parent = "crank1.B"
child = "coupler.A"
[[joints]]
name = "j3"
kind = "revolute"
parent = "ground.O2"
child = "crank2.A"
[[joints]]
name = "j4"
kind = "revolute"
parent = "coupler.B"
child = "crank2.B"
"""
J_EFF = (0.002 + 0.5 * 0.15 ** 2) + (0.004 + 0.8 * 0.1 ** 2) + 1.2 * L_CRANK ** 2
OMEGA_LOOP = np.sqrt(G * (0.5 * 0.15 + 0.8 * 0.1 + 1.2 * L_CRANK) / J_EFF)


@pytest.mark.parametrize("initial, fixed", [
    ('"j1.rz" = 0.5', None),                           # default: the coordinates given are held
    ('"j1.rz" = 0.1\n"j3.rz" = 0.5', '["j3.rz"]'),      # j1's guess is corrected onto the loop
])
def test_fixed_initial_on_a_closed_loop_holds_its_coordinate_and_the_exact_motion_follows(initial, fixed):
    # top-level keys must come before the tables in TOML
    text = (f"fixed_initial = {fixed}\n" if fixed else "") + PARALLELOGRAM + f"\n[initial]\n{initial}\n"
    run = simulate_system(model(with_settings(text, t_end=1.5, n_out=151, reltol=1e-10, abstol=1e-12)))
    traj = run.trajectory
    assert run.eom.topology.cut_joints == ("j4",)
    y0 = dict(zip(traj.coordinate_names, traj.y[0]))
    held = "j3.rz" if fixed else "j1.rz"
    assert y0[held] == 0.5                                          # exactly as given
    assert y0["j1.rz"] == pytest.approx(0.5, abs=1e-12)             # the parallelogram's assembly
    assert y0["j3.rz"] == pytest.approx(0.5, abs=1e-12)
    assert y0["j2.rz"] == pytest.approx(-0.5, abs=1e-12)            # the coupler does not rotate
    theta, _ = pendulum_exact(traj.t, 0.5, 0.0, OMEGA_LOOP)
    err = max(np.abs(traj.column("j1.rz") - theta).max(), np.abs(traj.column("j3.rz") - theta).max(),
              np.abs(traj.column("j2.rz") + theta).max())
    print(f"parallelogram (fixed_initial={fixed}) vs elliptic solution: {err:.2e} rad")
    assert err < 1e-7
    assert traj.max_constraint_residual < 1e-10


# ------------------------------------------------------------------------- [simulation] settings
def test_t_end_and_n_out_give_the_sample_times():
    run = simulate_system(model(with_settings(PENDULUM + '\n[initial]\n"pivot.rz" = 0.3\n', t_end=0.9, n_out=37)))
    assert run.trajectory.t.shape == (37,)
    assert np.array_equal(run.trajectory.t, np.linspace(0.0, 0.9, 37))


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_tolerances_lower_the_error_against_the_exact_solution(integrator):
    base = PENDULUM + '\n[initial]\n"pivot.rz" = 2.0\n'
    errors, steps = [], []
    for reltol, abstol in ((1e-5, 1e-7), (1e-10, 1e-12)):
        run = simulate_system(model(with_settings(base, t_end=3.0, n_out=61, reltol=reltol, abstol=abstol,
                                                  integrator=integrator)))
        assert run.trajectory.stats.get("integrator", "idas") == integrator
        errors.append(angle_error(run, 2.0, 0.0))
        steps.append(run.trajectory.stats["nsteps"])
    print(f"{integrator}: error at reltol 1e-5 {errors[0]:.2e}, at 1e-10 {errors[1]:.2e}; steps {steps}")
    assert errors[1] < 1e-7
    assert errors[1] < errors[0] / 100
    assert steps[1] > 2 * steps[0]


def test_integrator_of_the_model_file_is_the_one_simulate_system_runs():
    """Regression: simulate_system ran IDAS whatever [simulation] integrator said."""
    base = PENDULUM + '\n[initial]\n"pivot.rz" = 2.0\n'
    system = model(with_settings(base, t_end=2.0, n_out=41, integrator="dopri5"))
    assert system.simulation.integrator == "dopri5"
    run = simulate_system(system)
    assert run.trajectory.stats.get("integrator") == "dopri5" and run.trajectory.formulation == "index1"
    assert angle_error(run, 2.0, 0.0) < 1e-6
    idas = simulate_system(system, integrator="idas").trajectory        # the keyword overrides the file
    assert "integrator" not in idas.stats and idas.formulation == "ggl"
    default = simulate_system(dataclasses.replace(system, simulation=dataclasses.replace(
        system.simulation, integrator="idas"))).trajectory
    assert default.formulation == "ggl"
