"""Trajectory files and the exportable DAE functions."""

import casadi as ca
import numpy as np
import pytest

from symflex.simulate import (Formulation, Trajectory, consistent_initial_values, dae_functions, simulate,
                              validate_model)
from _models import L, THETA0, pendulum


@pytest.fixture(scope="module")
def traj():
    return simulate(pendulum(), 1.0, y0=[L * np.sin(THETA0), -L], fixed=["x"], n_out=51)


def test_npz_round_trip(traj, tmp_path):
    path = tmp_path / "run.npz"
    traj.save_npz(path)
    back = Trajectory.load_npz(path)
    assert back.name == traj.name and back.coordinate_names == traj.coordinate_names
    for field in ("t", "y", "yd", "lam", "position_residual", "velocity_residual", "energy", "kinetic"):
        assert np.array_equal(getattr(back, field), getattr(traj, field)), field
    assert np.array_equal(back.outputs["r"], traj.outputs["r"])
    assert back.stats["nsteps"] == traj.stats["nsteps"] and back.formulation == "ggl"
    assert back.energy_drift_rel == traj.energy_drift_rel
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temp file left


def test_csv_header_and_rows(traj, tmp_path):
    path = tmp_path / "run.csv"
    traj.save_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == ("t,x,y,x_dot,y_dot,lam_0,position_residual,velocity_residual,"
                        "position_residual_raw,velocity_residual_raw,energy,r_0")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (51, 12)
    assert np.array_equal(table[:, 1:3], traj.y)


def test_failed_write_keeps_old_file(traj, tmp_path):
    path = tmp_path / "run.csv"
    path.write_text("old")
    broken = Trajectory(**{**traj.__dict__, "y": traj.y[:3]})  # rows do not stack
    with pytest.raises(ValueError):
        broken.save_csv(path)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]


def test_dae_functions_named_and_consistent():
    model = validate_model(pendulum())
    funcs = {f.name(): f for f in dae_functions(model, Formulation.GGL)}
    res = funcs["pendulum_residual"]
    assert res.name_in() == ["x", "z", "xdot", "t", "u", "p"] and res.name_out() == ["res"]
    assert funcs["pendulum_residual_jac"].name_in()[-1] == "cj"
    assert {"pendulum_ode", "pendulum_alg", "pendulum_constraints", "pendulum_energy", "pendulum_outputs"} <= set(funcs)
    iv = consistent_initial_values(model, [L * np.sin(THETA0), -L], fixed=["x"])
    x, z = np.r_[iv.y, iv.yd], np.r_[iv.ydd, iv.lam, 0.0]
    xdot = np.asarray(funcs["pendulum_ode"](x, z, 0.0, [], model.p_values)).ravel()
    assert np.max(np.abs(np.asarray(res(x, z, xdot, 0.0, [], model.p_values)))) <= 1e-12
    ca.CodeGenerator("pendulum_dae.c").add(res)  # exportable (SX, no free symbols)


def test_fixed_step_implicit_euler_from_exported_functions():
    """A fixed-step GGL implicit Euler built only on residual/residual_jac (the C path)."""
    model = validate_model(pendulum())
    funcs = {f.name(): f for f in dae_functions(model)}
    res, jac = funcs["pendulum_residual"], funcs["pendulum_residual_jac"]
    p = model.p_values
    iv = consistent_initial_values(model, [L * np.sin(THETA0), -L], fixed=["x"])
    x, z = np.r_[iv.y, iv.yd], np.r_[iv.ydd, iv.lam, 0.0]
    h, nx = 1e-3, 4
    g_max = 0.0
    for k in range(1000):
        t = (k + 1) * h
        w = np.r_[x, z]
        for _ in range(20):  # Newton on F(w, (x - x_n)/h) = 0
            xdot = (w[:nx] - x) / h
            r = np.asarray(res(w[:nx], w[nx:], xdot, t, [], p)).ravel()
            if np.max(np.abs(r)) < 1e-12:
                break
            w = w - np.linalg.solve(np.asarray(jac(w[:nx], w[nx:], xdot, t, [], p, 1.0 / h)), r)
        x, z = w[:nx], w[nx:]
        g_max = max(g_max, abs(x[0] ** 2 + x[1] ** 2 - L**2))
    ref = simulate(model, 1.0, y0=[L * np.sin(THETA0), -L], fixed=["x"], n_out=2)
    assert g_max <= 1e-11  # GGL enforces g = 0 at every step
    assert np.max(np.abs(x[:2] - ref.y[-1])) <= 2e-2  # first order in h
