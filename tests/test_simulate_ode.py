"""Unconstrained models (ng = 0) and integrator failures."""

import re

import casadi as ca
import numpy as np
import pytest

from symflex.errors import ModelError, SimulationError
from symflex.simulate import CasadiModel, simulate, summary

from _models import blow_up, oscillator


def test_harmonic_oscillator_matches_cosine():
    omega = np.sqrt(6.0 / 1.5)
    # Global error grows ~ linearly in time: default tolerances give ~3e-7 here.
    traj = simulate(oscillator(), 10.0, y0=[1.0], yd0=[0.0], n_out=1001, reltol=1e-10, abstol=1e-12)
    assert traj.lam.shape == (1001, 0)
    assert np.max(np.abs(traj.y[:, 0] - np.cos(omega * traj.t))) <= 1e-7
    assert np.max(np.abs(traj.yd[:, 0] + omega * np.sin(omega * traj.t))) <= 1e-6
    assert traj.max_constraint_residual == 0.0
    assert traj.energy_drift_rel <= 1e-7


def test_p_values_override():
    traj = simulate(oscillator(), 2.0, y0=[1.0], n_out=201, p_values=[1.0, 1.0])
    assert np.max(np.abs(traj.y[:, 0] - np.cos(traj.t))) <= 1e-7


def test_explicit_grid():
    grid = np.concatenate([np.linspace(0.0, 1.0, 11), np.linspace(1.5, 4.0, 6)])
    traj = simulate(oscillator(), None, y0=[1.0], t_grid=grid, reltol=1e-10, abstol=1e-12)
    assert np.array_equal(traj.t, grid)
    assert np.max(np.abs(traj.y[:, 0] - np.cos(2.0 * grid))) <= 1e-8


def test_blow_up_names_the_time():
    with pytest.raises(SimulationError) as info:
        simulate(blow_up(), 2.0, y0=[1.0], yd0=[1.0], n_out=201)
    text = str(info.value)
    assert "\n" not in text
    m = re.search(r"between t=(\S+) and t=(\S+) ", text)
    assert m, text
    a, b = float(m.group(1)), float(m.group(2))
    assert 0.9 <= a < 1.0 <= b + 1e-12 and b - a == pytest.approx(0.01)
    assert "IDA_" in text and info.value.fix


def test_summary_is_json_ready():
    import json

    traj = simulate(oscillator(), 1.0, y0=[1.0], n_out=11)
    s = summary(traj)
    json.dumps(s)
    for key in ("t_end", "steps", "rhs_evals", "wall_s", "max_constraint_residual", "energy_drift_rel"):
        assert key in s
    assert s["t_end"] == 1.0 and s["final"]["y"]["u"] == pytest.approx(np.cos(2.0), abs=1e-7)


def test_bad_requests():
    with pytest.raises(SimulationError, match="t_end"):
        simulate(oscillator(), -1.0)
    with pytest.raises(SimulationError, match="unknown formulation"):
        simulate(oscillator(), 1.0, formulation="index0")
    with pytest.raises(SimulationError, match="2 entries for 1 coordinates"):
        simulate(oscillator(), 1.0, y0=[1.0, 2.0])


def test_model_validation():
    good = oscillator()
    stray = ca.SX.sym("k")
    bad = CasadiModel(**{**good.__dict__, "h": -stray * good.y})
    with pytest.raises(ModelError, match="symbols outside y, yd, t, u, p: k"):
        simulate(bad, 1.0)
    bad = CasadiModel(**{**good.__dict__, "M": ca.reshape(1 + good.yd**2, 1, 1)})
    with pytest.raises(ModelError, match="depends on the speeds"):
        simulate(bad, 1.0)
