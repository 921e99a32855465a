"""Rigid limit: with zero modes the derived M, h (and g) equal sympy.physics.mechanics.

The reference models are written here with KanesMethod in the coordinates
symflex uses (joint angles relative to the parent, slider travel along the
track), generalised speeds u = q_dot, so that ``M u_dot = forcing`` is
``M ydd = h``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi
import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

from symflex.build import with_modes
from symflex.eom import derive
from symflex.model import load_model
from symflex.numeric.model import casadi_model

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-10


def numeric(eom):
    """Callables M(y, t), h(y, yd, t), g(y, t) at the default parameters (CasADi SX)."""
    cm = casadi_model(eom)
    p = cm.p_values
    fM = casadi.Function("M", [cm.y, cm.t, cm.p], [cm.M])
    fh = casadi.Function("h", [cm.y, cm.yd, cm.t, cm.p], [cm.h])
    fg = casadi.Function("g", [cm.y, cm.t, cm.p], [cm.g])
    return (lambda y, t: np.asarray(fM(y, t, p)), lambda y, yd, t: np.asarray(fh(y, yd, t, p)).ravel(),
            lambda y, t: np.asarray(fg(y, t, p)).ravel())


def kane(q, u, bodies, loads, frame):
    """M(q) and forcing(q, u) of KanesMethod with u = q_dot, lambdified."""
    kd = [qi.diff(me.dynamicsymbols._t) - ui for qi, ui in zip(q, u)]
    km = me.KanesMethod(frame, q_ind=q, u_ind=u, kd_eqs=kd)
    km.kanes_equations(bodies, loads)
    M = sp.lambdify([q, u], km.mass_matrix, "numpy")
    f = sp.lambdify([q, u], km.forcing, "numpy")
    return lambda y: np.asarray(M(y, y * 0), float), lambda y, yd: np.asarray(f(y, yd), float).ravel()


def double_pendulum_reference(L1, rhoA, m2, c2, I2, g):
    q1, q2 = me.dynamicsymbols("q1 q2")
    u1, u2 = me.dynamicsymbols("u1 u2")
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (q1, N.z))
    B = A.orientnew("B", "Axis", (q2, A.z))
    A.set_ang_vel(N, u1 * N.z)
    B.set_ang_vel(A, u2 * A.z)
    O = me.Point("O")
    O.set_vel(N, 0)
    m1 = rhoA * L1
    C1 = O.locatenew("C1", L1 / 2 * A.x)
    C1.v2pt_theory(O, N, A)
    P = O.locatenew("P", L1 * A.x)
    P.v2pt_theory(O, N, A)
    C2 = P.locatenew("C2", c2 * B.x)
    C2.v2pt_theory(P, N, B)
    rod = me.RigidBody("rod", C1, A, m1, (me.inertia(A, 0, m1 * L1 ** 2 / 12, m1 * L1 ** 2 / 12), C1))
    link2 = me.RigidBody("link2", C2, B, m2, (me.inertia(B, *I2), C2))
    loads = [(C1, -m1 * g * N.y), (C2, -m2 * g * N.y)]
    return kane([q1, q2], [u1, u2], [rod, link2], loads, N)


def test_double_pendulum_zero_modes_equals_kane():
    system = load_model(ROOT / "examples" / "double_pendulum.toml")
    eom = derive(with_modes(system, 0))
    assert eom.coordinate_names == ("shoulder.rz", "elbow.rz")
    M, h, _ = numeric(eom)
    link1, link2 = system.body("link1"), system.body("link2")
    Mr, fr = double_pendulum_reference(link1.length, link1.section.rhoA, link2.mass, link2.com[0],
                                       np.diag(link2.inertia), -system.gravity[1])
    rng = np.random.default_rng(1)
    for _ in range(5):
        y, yd, t = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2), float(rng.uniform(0, 1))
        assert np.allclose(M(y, t), Mr(y), rtol=0, atol=TOL)
        assert np.allclose(h(y, yd, t), fr(y, yd), rtol=0, atol=TOL * 10)  # h ~ 10..100: relative 1e-10


def slider_crank_reference(crank, L, rhoA, slider_mass, lB, g):
    """Tree of the slider crank: crank and rod on revolute joints, slider on the track (x)."""
    q1, s, q3 = me.dynamicsymbols("q1 s q3")
    u1, us, u3 = me.dynamicsymbols("u1 us u3")
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (q1, N.z))
    B = A.orientnew("B", "Axis", (q3, A.z))
    A.set_ang_vel(N, u1 * N.z)
    B.set_ang_vel(A, u3 * A.z)
    O = me.Point("O")
    O.set_vel(N, 0)
    Cc = O.locatenew("Cc", crank.com[0] * A.x)
    Cc.v2pt_theory(O, N, A)
    Pb = O.locatenew("Pb", lB * A.x)
    Pb.v2pt_theory(O, N, A)
    m_rod = rhoA * L
    Cr = Pb.locatenew("Cr", L / 2 * B.x)
    Cr.v2pt_theory(Pb, N, B)
    S = O.locatenew("S", s * N.x)
    S.set_vel(N, us * N.x)
    bodies = [me.RigidBody("crank", Cc, A, crank.mass, (me.inertia(A, *np.diag(crank.inertia)), Cc)),
              me.RigidBody("rod", Cr, B, m_rod, (me.inertia(B, 0, m_rod * L ** 2 / 12, m_rod * L ** 2 / 12), Cr)),
              me.Particle("slider", S, slider_mass)]
    loads = [(Cc, -crank.mass * g * N.y), (Cr, -m_rod * g * N.y), (S, -slider_mass * g * N.y)]
    Mr, fr = kane([q1, s, q3], [u1, us, u3], bodies, loads, N)
    end = Pb.locatenew("E", L * B.x)
    gap = S.pos_from(end)
    gfun = sp.lambdify([[q1, s, q3]], [gap.dot(B.x), gap.dot(B.y)], "numpy")
    return Mr, fr, gfun


def test_slider_crank_zero_modes_tree_and_constraints_equal_kane():
    system = load_model(ROOT / "examples" / "slider_crank.toml")
    system = dataclasses.replace(system, gravity=(0.0, -9.81, 0.0))  # gravity makes h test more than v^2 terms
    eom = derive(with_modes(system, 0))
    assert eom.coordinate_names == ("crank_pin.rz", "track.tz", "rod_pin.rz")
    assert eom.constraint_names == ("piston_pin.tx", "piston_pin.ty", "driver.motor")
    M, h, g = numeric(eom)
    rod = system.body("rod")
    Mr, fr, gr = slider_crank_reference(system.body("crank"), rod.length, rod.section.rhoA,
                                        system.body("slider").mass, dict(system.body("crank").points)["B"][0], 9.81)
    omega = dict(system.parameters)["Omega"]
    rng = np.random.default_rng(2)
    for _ in range(5):
        y = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.1, 0.5), rng.uniform(-np.pi, np.pi)])
        yd, t = rng.uniform(-100, 100, 3), float(rng.uniform(0, 0.1))
        Mref = Mr(y)
        assert np.allclose(M(y, t), Mref, rtol=0, atol=TOL * np.abs(Mref).max())
        fref = fr(y, yd)
        assert np.allclose(h(y, yd, t), fref, rtol=0, atol=TOL * np.abs(fref).max())
        assert np.allclose(g(y, t), [*gr(y), y[0] - omega * t], rtol=0, atol=TOL)


def test_rigid_limit_fails_for_wrong_inertia():
    """The comparison is sharp: a 1e-6 change of the second body's inertia is seen."""
    system = load_model(ROOT / "examples" / "double_pendulum.toml")
    M, _, _ = numeric(derive(with_modes(system, 0)))
    link1, link2 = system.body("link1"), system.body("link2")
    Mr, _ = double_pendulum_reference(link1.length, link1.section.rhoA, link2.mass, link2.com[0],
                                      np.diag(link2.inertia) * (1 + 1e-6), -system.gravity[1])
    y = np.array([0.3, -0.7])
    assert not np.allclose(M(y, 0.0), Mr(y), rtol=0, atol=TOL)
