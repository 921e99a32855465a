"""Simulated behaviour of the derived equations: energy, vibration, closed loop, mode sets."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np

from symflex.boundary import BoundaryWarning
from symflex.build import with_modes
from symflex.eom import derive
from symflex.model import DeformationKind, load_model
from symflex.numeric.model import casadi_model
from symflex.pipeline import flexible_invariants
from symflex.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]

CLAMPED_BEAM = """
name = "clamped_beam"
gravity = [0.0, 0.0, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }
[[bodies]]
name = "beam"
type = "beam"
length = 0.8
rhoA = 1.5
EI = 40.0
EA = 1.0e7
points = { A = 0.0 }
[bodies.modes]
bending_y = 3
[[joints]]
name = "weld"
kind = "fixed"
parent = "ground.O"
child = "beam.A"
"""


def test_flexible_double_pendulum_five_modes_keeps_energy():
    system = with_modes(load_model(ROOT / "examples" / "double_pendulum.toml"), 5)
    assert system.body("link1").modes.counts == ((DeformationKind.BENDING_Y, 5),)
    cm = casadi_model(derive(system))
    assert cm.ny == 7
    traj = simulate(cm, 2.0, n_out=401, reltol=1e-10, abstol=1e-12)  # released from rest, horizontal
    assert abs(traj.y[-1, 0]) > 1.0                       # it did swing
    assert np.abs(traj.y[:, 2:]).max() > 1e-5               # and deform
    assert traj.energy_drift_rel < 1e-6


def zero_crossings(t, v):
    """Times where v changes sign, by linear interpolation (v is nearly linear there)."""
    i = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    return t[i] - v[i] * (t[i + 1] - t[i]) / (v[i + 1] - v[i])


def test_clamped_beam_oscillates_at_first_clamped_free_frequency(tmp_path):
    path = tmp_path / "clamped_beam.toml"
    path.write_text(CLAMPED_BEAM)
    system = load_model(path)
    beam = system.body("beam")
    omega1 = 1.8751041 ** 2 * np.sqrt(beam.section.EIz / (beam.section.rhoA * beam.length ** 4))
    cm = casadi_model(derive(system))
    assert cm.coordinate_names == ("beam.eta1", "beam.eta2", "beam.eta3")
    periods = 30
    T = 2 * np.pi / omega1
    traj = simulate(cm, periods * T * 1.02, y0={"beam.eta1": 1e-4}, n_out=int(periods * 60),
                    reltol=1e-11, abstol=1e-15)
    tz = zero_crossings(traj.t, traj.column("beam.eta1"))
    assert tz.size >= 2 * periods - 1
    period = 2 * (tz[-1] - tz[0]) / (tz.size - 1)
    assert abs(period - T) / T < 1e-4


def test_slider_crank_supported_modes_meets_constraints_over_two_revolutions(example):
    from symflex.simulate import run_model
    prep = example("slider_crank")
    omega = dict(prep.system.parameters)["Omega"]
    t_end = 2 * 2 * np.pi / omega
    traj, _ = run_model(prep.model, prep.system, t_end=t_end, n_out=401, reltol=1e-8, abstol=1e-10)
    assert np.allclose(traj.column("crank_pin.rz"), omega * traj.t, rtol=0, atol=1e-9)   # constant speed
    assert np.abs(traj.y[:, 3:]).max() > 1e-6                                            # the rod deforms
    assert traj.max_constraint_residual <= 1e-9


def _slider_crank_rod_points(n: int, free: bool, x_rel=(0.25, 0.5, 0.75)) -> np.ndarray:
    base = load_model(ROOT / "examples" / "slider_crank.toml")
    rod = base.body("rod")
    overrides = (("A", DeformationKind.BENDING_Y, "free"), ("B", DeformationKind.BENDING_Y, "free")) if free else ()
    rod = dataclasses.replace(rod, modes=dataclasses.replace(rod.modes, counts=((DeformationKind.BENDING_Y, n),),
                                                               overrides=overrides))
    system = dataclasses.replace(base, bodies=tuple(rod if b.name == "rod" else b for b in base.bodies))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundaryWarning)  # free ends at joints: wanted here
        inv = flexible_invariants(system)
    cm = casadi_model(derive(system, inv), samples={"rod": inv["rod"].shape_samples(np.array(x_rel) * rod.length)})
    eta = [c for c in cm.coordinate_names if ".eta" in c]
    omega = dict(system.parameters)["Omega"]
    traj = simulate(cm, 4 * np.pi / omega, fixed=eta, fixed_speeds=eta, n_out=201)
    assert traj.max_constraint_residual < 1e-9
    return traj.outputs["rod.r"]


def test_free_free_modes_approach_the_supported_model():
    reference = _slider_crank_rod_points(6, free=False)
    errors = [float(np.abs(_slider_crank_rod_points(n, free=True) - reference).max()) for n in (2, 4, 8)]
    print("free-free rod points vs supported (6 modes), n = 2, 4, 8:", errors)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < errors[0] / 10
