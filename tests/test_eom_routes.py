r"""Three evaluations of one model agree, and an independent derivation agrees.

* sympy (lambdified) == CasADi SX == compiled C at random states (1e-12);
* M and h by automatic differentiation of a Lagrangian built here directly
  from the Ritz field of the flexible double pendulum, with our own
  kinematics, equal the derived ones (1e-10):

.. math::

    T = \tfrac12\sum_k \rho A\,w_k\,|\dot r(x_k)|^2 + T_2, \qquad
    r(x) = r_1 + A_1\,(c(x) + \Phi(x)\,\eta),

    M = \frac{\partial^2 T}{\partial\dot y^2}, \qquad
    h = \frac{\partial (T - V)}{\partial y} - \frac{\partial^2 T}{\partial\dot y\,\partial y}\,\dot y .
"""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from symflex.boundary import choose
from symflex.flex.analytic import gauss_panels
from symflex.numeric.codegen import compile_shared, generate_c, load_external
from symflex.numeric.model import model_functions
from symflex.pipeline import beam_fields, beam_mode_sets
from symflex.topology import analyse

ROOT = Path(__file__).resolve().parents[1]


def _random_state(prep, rng):
    nq = prep.eom.n_q
    scale = np.where(np.arange(prep.model.ny) < nq, 1.0, 1e-2)   # small deformation
    return rng.uniform(-1, 1, prep.model.ny) * scale, rng.uniform(-2, 2, prep.model.ny), float(rng.uniform(0, 0.1))


def _close(a, b, tol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.allclose(a, b, rtol=0, atol=tol * max(1.0, np.abs(b).max()))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.parametrize("name", ["double_pendulum", "slider_crank"])
def test_sympy_equals_sx_equals_c(name, tmp_path, example):
    prep = example(name)
    eom, cm = prep.eom, prep.model
    args = [list(eom.y), list(eom.yd), eom.t, list(eom.p)]
    # cse: the printed code keeps sympy's shared subexpressions (M of the double pendulum is a tree
    # of 150k operations written out; lambdify took ~25 s on it and on the energy, with cse ~3 s)
    lam = {key: sp.lambdify(args, getattr(eom, key), "numpy", cse=True) for key in ("M", "h", "g", "energy")}
    fns = model_functions(cm)
    code = generate_c(fns, tmp_path, name)
    so = compile_shared(code.c_path, tmp_path / f"{name}_routes.so").so_path
    rng = np.random.default_rng(7)
    for _ in range(4):
        y, yd, t = _random_state(prep, rng)
        values = {"y": y, "yd": yd, "t": t, "u": np.zeros(0), "p": cm.p_values}
        for f in fns:
            key = f.name()[len(name) + 1:]
            if key not in lam:
                continue
            ins = [values[f.name_in(i)] for i in range(f.n_in())]
            ref = np.asarray(lam[key](y, yd, t, cm.p_values), float).reshape(np.asarray(f(*ins)).shape)
            assert _close(np.asarray(f(*ins)), ref, 1e-12), f"SX {key}"
            assert _close(np.asarray(load_external(f.name(), so)(*ins)), ref, 1e-12), f"C {key}"


def _rot_z(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def lagrangian_route(system, ny):
    """M(y), h(y, yd) of the flexible double pendulum from T and V by CasADi AD."""
    beam, link2 = system.body("link1"), system.body("link2")
    sets = beam_mode_sets(beam, choose(system, analyse(system)))
    n = sum(ms.n for ms in sets)
    assert ny == 2 + n
    y, yd = ca.SX.sym("y", ny), ca.SX.sym("yd", ny)
    q1, q2, eta = y[0], y[1], y[2:]
    # The shoulder angle is that of the section at A, which the deformation turns by
    # Psi_A eta against the floating frame; the frame's origin is where the node A
    # (moved by Phi_A eta) meets the ground point.
    PhiA, PsiA = beam_fields(sets, np.array([0.0]))
    A1 = _rot_z(q1) @ _rot_z(-ca.dot(ca.DM(PsiA[2, :, 0]), eta))
    r1 = -A1 @ (ca.DM(PhiA[:, :, 0]) @ eta)
    x, w = gauss_panels(beam.length, 16, 16)
    Phi, _ = beam_fields(sets, x)                             # (3, n, m)
    rhoA = beam.section.rhoA
    grav = ca.DM(system.gravity)
    T, V = 0, 0
    for k in range(x.size):
        r = r1 + A1 @ (ca.DM([x[k], 0, 0]) + ca.DM(Phi[:, :, k]) @ eta)
        v = ca.jtimes(r, y, yd)
        T += 0.5 * rhoA * w[k] * ca.dot(v, v)
        V -= rhoA * w[k] * ca.dot(grav, r)
    Ke = np.zeros((n, n))
    i = 0
    for ms in sets:  # stiffness of each mode set in its own (mass-normalised) modes
        Ke[i:i + ms.n, i:i + ms.n] = ms.Ke / np.sqrt(np.outer(np.diag(ms.Me), np.diag(ms.Me)))
        i += ms.n
    V += 0.5 * ca.bilin(ca.DM(Ke), eta, eta)
    # link2 hangs at node B: moved by Phi_B eta, turned by the small rotation Psi_B eta (about z)
    PhiB, PsiB = beam_fields(sets, np.array([beam.length]))
    rB = r1 + A1 @ (ca.DM([beam.length, 0, 0]) + ca.DM(PhiB[:, :, 0]) @ eta)
    A2 = A1 @ _rot_z(ca.dot(ca.DM(PsiB[2, :, 0]), eta)) @ _rot_z(q2)
    rC = rB + A2 @ ca.DM(link2.com)
    vC = ca.jtimes(rC, y, yd)
    W = A2.T @ ca.jtimes(ca.vec(A2), y, yd).reshape((3, 3))    # body angular velocity, skew
    om = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
    T += 0.5 * link2.mass * ca.dot(vC, vC) + 0.5 * ca.bilin(ca.DM(np.array(link2.inertia)), om, om)
    V -= link2.mass * ca.dot(grav, rC)
    L = T - V
    dT = ca.gradient(T, yd)
    M = ca.jacobian(dT, yd)
    h = ca.gradient(L, y) - ca.jacobian(dT, y) @ yd
    return ca.Function("M", [y], [M]), ca.Function("h", [y, yd], [h])


def test_lagrangian_of_ritz_field_equals_derived_equations(example):
    prep = example("double_pendulum")
    cm = prep.model
    fM, fh = lagrangian_route(prep.system, cm.ny)
    dM = ca.Function("dM", [cm.y, cm.t, cm.p], [cm.M])
    dh = ca.Function("dh", [cm.y, cm.yd, cm.t, cm.p], [cm.h])
    rng = np.random.default_rng(3)
    for _ in range(4):
        y, yd, t = _random_state(prep, rng)
        y[2:] *= 5  # deformations of a few centimetres: the eta-dependent inertia terms matter
        assert _close(dM(y, t, cm.p_values), fM(y), 1e-10)
        assert _close(dh(y, yd, t, cm.p_values), fh(y, yd), 1e-10)
