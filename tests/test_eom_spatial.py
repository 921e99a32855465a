"""A spatial case: a flexible beam on a universal joint, bending in both planes."""

from __future__ import annotations

from pathlib import Path

import casadi
import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

from symflex.build import build, with_modes
from symflex.simulate import run_model
from symflex.eom import derive
from symflex.model import DeformationKind, load_model
from symflex.numeric.model import casadi_model

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "spatial_beam.toml"


def kane_hooke_rod(L, m, g):
    """Rigid slender rod on a Hooke joint: A = Rz(a) Ry(b), gravity -g e_z."""
    a, b = me.dynamicsymbols("a b")
    ua, ub = me.dynamicsymbols("ua ub")
    N = me.ReferenceFrame("N")
    F = N.orientnew("F", "Axis", (a, N.z))
    B = F.orientnew("B", "Axis", (b, F.y))
    F.set_ang_vel(N, ua * N.z)
    B.set_ang_vel(F, ub * F.y)
    O = me.Point("O")
    O.set_vel(N, 0)
    C = O.locatenew("C", L / 2 * B.x)
    C.v2pt_theory(O, N, B)
    rod = me.RigidBody("rod", C, B, m, (me.inertia(B, 0, m * L ** 2 / 12, m * L ** 2 / 12), C))
    t = me.dynamicsymbols._t
    km = me.KanesMethod(N, q_ind=[a, b], u_ind=[ua, ub], kd_eqs=[a.diff(t) - ua, b.diff(t) - ub])
    km.kanes_equations([rod], [(C, -m * g * N.z)])
    Mf = sp.lambdify([[a, b], [ua, ub]], km.mass_matrix, "numpy")
    ff = sp.lambdify([[a, b], [ua, ub]], km.forcing, "numpy")
    return (lambda y: np.asarray(Mf(y, [0, 0]), float)), (lambda y, yd: np.asarray(ff(y, yd), float).ravel())


def test_rigid_limit_equals_spatial_kane_model():
    system = load_model(MODEL)
    cm = casadi_model(derive(with_modes(system, 0)))
    assert cm.coordinate_names == ("pivot.rz", "pivot.rx")
    beam = system.body("beam")
    Mr, fr = kane_hooke_rod(beam.length, beam.section.rhoA * beam.length, -system.gravity[2])
    fM = casadi.Function("M", [cm.y, cm.t, cm.p], [cm.M])
    fh = casadi.Function("h", [cm.y, cm.yd, cm.t, cm.p], [cm.h])
    rng = np.random.default_rng(5)
    for _ in range(5):
        y, yd = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 1.2)]), rng.uniform(-3, 3, 2)
        assert np.allclose(np.asarray(fM(y, 0.0, cm.p_values)), Mr(y), rtol=0, atol=1e-10)
        ref = fr(y, yd)
        assert np.allclose(np.asarray(fh(y, yd, 0.0, cm.p_values)).ravel(), ref, rtol=0,
                           atol=1e-10 * np.abs(ref).max())


def test_flexible_spatial_beam_bends_in_both_planes_and_keeps_energy():
    prep = build(load_model(MODEL))
    assert dict(prep.system.body("beam").modes.counts) == {DeformationKind.BENDING_Y: 2, DeformationKind.BENDING_Z: 2}
    traj, fallback = run_model(prep.model, prep.system)
    assert fallback is None
    eta = np.abs(traj.y[:, 2:]).max(axis=0)
    assert eta[:2].max() > 1e-5 and eta[2:].max() > 1e-5        # both planes deform
    assert np.ptp(traj.column("pivot.rz")) > 1.0                 # it swings round the vertical
    assert traj.energy_drift_rel < 1e-6
