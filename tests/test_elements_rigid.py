"""Rigid body data (mass, centre of mass, inertia tensor) against independent answers.

- The compound pendulum's small-amplitude frequency,
  :math:`\\omega^2 = m g d / J_O`, :math:`J_O = J_{C,zz} + m d^2`, from ``M``
  and ``dh/dy`` of the generated model at rest.
- A body with products of inertia on a spherical joint in gravity, and a
  free body spinning about a non-principal axis while it falls, against
  rigid-body equations integrated here with scipy in other variables than
  symflex's (rotation matrix and angular momentum, or Euler's equations in
  body axes), so neither the joint's Cardan angles nor symflex's kinematics
  enter the reference.

The body's orientation and origin are read from the derived frames
(``eom.frames``), its angular velocity computed here from them,
:math:`\\tilde\\omega = \\dot A A^T` with :math:`\\dot A = \\sum_i
\\partial A / \\partial y_i\\,\\dot y_i`.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from elements_common import Pose, linearised
from symflex.eom import derive
from symflex.model import Ground, Joint, JointKind, RigidBody, System
from symflex.numeric.model import casadi_model
from symflex.simulate import simulate

G = 9.81


def one_body(body: RigidBody, kind: JointKind, gravity, point: str = "P", **axes) -> System:
    joint = Joint("j", kind, "ground", "O", body.name, point, **axes)
    return System("one_body", (Ground(points={"O": (0.0, 0.0, 0.0)}), body), (joint,), gravity=gravity)


# ----------------------------------------------------------------------- compound pendulum
@pytest.mark.parametrize("mass, com, inertia", [
    (1.0, (0.0, -0.5, 0.0), (0.0, 0.0, 0.0)),                   # a point mass: g / d
    (3.0, (0.0, -0.5, 0.0), (0.0, 0.0, 0.2)),                   # J_C adds to m d^2
    (1.0, (0.0, -0.5, 0.0), (0.0, 0.0, 0.2)),                   # the mass no longer cancels
    (1.0, (0.0, -0.2, 0.3), ((0.07, 0.01, -0.02), (0.01, 0.06, 0.015), (-0.02, 0.015, 0.05))),
])
def test_compound_pendulum_frequency(mass, com, inertia):
    """Revolute about z, gravity -y, centre of mass below the pivot: omega^2 = m g d / (Izz + m d^2).

    The offset of the centre of mass along the axis and the products of
    inertia with the axis do not enter this one-coordinate motion.
    """
    body = RigidBody("b", mass, com=com, inertia=inertia, points={"P": (0.0, 0.0, 0.0)})
    M, K, _ = linearised(derive(one_body(body, JointKind.REVOLUTE, (0.0, -G, 0.0))))
    d = np.hypot(com[0], com[1])
    J_O = np.array(body.inertia)[2, 2] + mass * d * d
    assert M[0, 0] == pytest.approx(J_O, rel=1e-12)
    assert np.sqrt(K[0, 0] / M[0, 0]) == pytest.approx(np.sqrt(mass * G * d / J_O), rel=1e-12)


# --------------------------------------------------------------- rigid-body reference motions
def fixed_point_reference(R0, H0, J_O, m, c, gravity, t):
    """A rigid body about a fixed point: :math:`\\dot R = \\tilde\\omega R`, :math:`\\dot H = (R c) \\times m g`.

    ``H`` is the angular momentum about the point in world axes,
    :math:`\\omega = R J_O^{-1} R^T H`; ``c`` the centre of mass relative to
    the point in body axes. Returns the rotation matrices at ``t``.
    """
    Jinv = np.linalg.inv(J_O)
    mg = m * np.asarray(gravity, float)

    def rhs(_, x):
        R, H = x[:9].reshape(3, 3), x[9:]
        w = R @ Jinv @ R.T @ H
        return np.concatenate([(np.cross(w, R.T).T).ravel(), np.cross(R @ c, mg)])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([R0.ravel(), H0]), t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-13)
    assert sol.success
    return sol.y[:9].T.reshape(-1, 3, 3)


def euler_reference(R0, w0_body, J_C, t):
    """Torque-free rotation by Euler's equations in body axes, :math:`J\\dot w + w \\times J w = 0`, :math:`\\dot R = R\\tilde w`.

    Returns ``(R, w_body)`` at ``t``.
    """
    Jinv = np.linalg.inv(J_C)

    def rhs(_, x):
        R, w = x[:9].reshape(3, 3), x[9:]
        wt = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return np.concatenate([(R @ wt).ravel(), -Jinv @ np.cross(w, J_C @ w)])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([R0.ravel(), w0_body]), t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-13)
    assert sol.success
    return sol.y[:9].T.reshape(-1, 3, 3), sol.y[9:].T


J_PRODUCTS = ((0.30, 0.04, -0.03), (0.04, 0.20, 0.05), (-0.03, 0.05, 0.25))
J_DIAGONAL = tuple(tuple(v if i == j else 0.0 for j, v in enumerate(row)) for i, row in enumerate(J_PRODUCTS))
COM, POINT = (0.1, -0.4, 0.15), (0.05, 0.1, -0.05)   # the joint point is not the centre of mass


@pytest.fixture(scope="module", params=[J_PRODUCTS, J_DIAGONAL], ids=["products", "diagonal"])
def spherical_run(request):
    """A heavy body with its joint point off the centre of mass on a spherical joint, 2 s."""
    body = RigidBody("b", 2.5, com=COM, inertia=request.param, points={"P": POINT})
    eom = derive(one_body(body, JointKind.SPHERICAL, (0.0, -G, 0.0)))
    traj = simulate(casadi_model(eom), 2.0, y0=[0.3, -0.2, 0.4], yd0=[1.0, -0.5, 2.0], n_out=101,
                    reltol=1e-11, abstol=1e-13)
    pose = Pose(eom, "b")
    d = np.array(COM) - np.array(POINT)
    J_O = np.array(request.param) + body.mass * (d @ d * np.eye(3) - np.outer(d, d))
    R0 = pose.A(traj.y[0])
    H0 = R0 @ J_O @ R0.T @ pose.omega_world(traj.y[0], traj.yd[0])
    R = fixed_point_reference(R0, H0, J_O, body.mass, d, (0.0, -G, 0.0), traj.t)
    A = np.stack([pose.A(y) for y in traj.y])
    return {"A": A, "R": R, "pose": pose, "traj": traj, "J_O": J_O, "d": d, "mass": body.mass,
            "has_products": request.param is J_PRODUCTS}


def test_spherical_joint_body_follows_the_rigid_body_equations(spherical_run):
    run = spherical_run
    err = np.abs(run["A"] - run["R"]).max()
    print(f"spherical joint: max |A - R| over 2 s = {err:.2e}")
    assert err < 1e-7
    # the joint point stays at the ground point
    pose, traj = run["pose"], run["traj"]
    P = np.array([pose.r(y) + pose.A(y) @ np.array(POINT) for y in traj.y])
    assert np.abs(P).max() < 1e-12


def test_products_of_inertia_change_the_motion(spherical_run):
    """Control of the comparison: the reference with the products of inertia dropped (or added) is far off."""
    run = spherical_run
    products = np.array(J_PRODUCTS) - np.array(J_DIAGONAL)
    J_other = run["J_O"] + (-products if run["has_products"] else products)
    pose, traj = run["pose"], run["traj"]
    R0 = run["A"][0]
    H0 = R0 @ J_other @ R0.T @ pose.omega_world(traj.y[0], traj.yd[0])
    R = fixed_point_reference(R0, H0, J_other, run["mass"], run["d"], (0.0, -G, 0.0), traj.t)
    assert np.abs(run["A"] - R).max() > 1e-2


def test_centre_of_mass_changes_the_heavy_body_motion(spherical_run):
    """Control of the comparison: a reference with the centre of mass moved by 1 cm is far off."""
    run = spherical_run
    pose, traj = run["pose"], run["traj"]
    R0 = run["A"][0]
    H0 = R0 @ run["J_O"] @ R0.T @ pose.omega_world(traj.y[0], traj.yd[0])
    R = fixed_point_reference(R0, H0, run["J_O"], run["mass"], run["d"] + [0.01, 0, 0], (0.0, -G, 0.0), traj.t)
    assert np.abs(run["A"] - R).max() > 1e-2


# --------------------------------------------------------------------------- free body
def cardan_rates(pose: Pose, y, w_body) -> np.ndarray:
    """Rates of the free joint's three angles (the last three coordinates) giving body angular velocity ``w_body``."""
    E = np.column_stack([pose.omega_body(y, np.eye(6)[3 + i]) for i in range(3)])
    return np.linalg.solve(E, w_body)


@pytest.fixture(scope="module", params=[J_DIAGONAL, J_PRODUCTS], ids=["principal", "non-principal"])
def free_run(request):
    """A free body in gravity -z, joint point off the centre of mass, spinning about its body x axis."""
    J_C = np.array(request.param)
    body = RigidBody("b", 1.7, com=COM, inertia=request.param, points={"P": POINT})
    gravity = (0.0, 0.0, -G)
    eom = derive(one_body(body, JointKind.FREE, gravity))
    assert eom.coordinate_names == ("j.tx", "j.ty", "j.tz", "j.rz", "j.ry", "j.rx")
    pose = Pose(eom, "b")
    y0 = np.array([0.2, -0.1, 1.0, 0.4, -0.3, 0.2])
    w0 = np.array([6.0, 0.0, 0.0])                  # about body x: the largest principal value of J_DIAGONAL
    yd0 = np.concatenate([[0.5, 0.3, 2.0], cardan_rates(pose, y0, w0)])
    traj = simulate(casadi_model(eom), 1.0, y0=y0, yd0=yd0, n_out=101, reltol=1e-11, abstol=1e-13)
    R, w_ref = euler_reference(pose.A(y0), w0, J_C, traj.t)
    return {"eom": eom, "pose": pose, "traj": traj, "R": R, "w_ref": w_ref, "w0": w0,
            "principal": request.param is J_DIAGONAL}


def test_free_body_centre_of_mass_falls_as_g_t2_over_2(free_run):
    pose, traj = free_run["pose"], free_run["traj"]
    c = np.array(COM)
    com = np.array([pose.r(y) + pose.A(y) @ c for y in traj.y])
    v0 = pose.r_dot(traj.y[0], traj.yd[0]) + pose.A_dot(traj.y[0], traj.yd[0]) @ c
    t = traj.t[:, None]
    exact = com[0] + v0 * t + 0.5 * np.array([0.0, 0.0, -G]) * t ** 2
    err = np.abs(com - exact).max()
    print(f"free body: centre of mass vs r0 + v0 t + g t^2/2: {err:.2e} m")
    assert err < 1e-8
    # the joint point itself does not move on a parabola: the spin carries it round the centre of mass
    P = traj.y[:, :3]
    assert np.abs(P - (P[0] + traj.yd[0, :3] * t + 0.5 * np.array([0.0, 0.0, -G]) * t ** 2)).max() > 1e-2


def test_free_body_rotation_is_torque_free_by_eulers_equations(free_run):
    pose, traj = free_run["pose"], free_run["traj"]
    A = np.stack([pose.A(y) for y in traj.y])
    w = np.array([pose.omega_body(y, yd) for y, yd in zip(traj.y, traj.yd)])
    err_A, err_w = np.abs(A - free_run["R"]).max(), np.abs(w - free_run["w_ref"]).max()
    print(f"free body: |A - R| {err_A:.2e}, |w - w_Euler| {err_w:.2e} rad/s")
    assert err_A < 1e-7 and err_w < 1e-6


def test_spin_about_a_principal_axis_keeps_its_body_rate_and_about_another_does_not(free_run):
    pose, traj = free_run["pose"], free_run["traj"]
    w = np.array([pose.omega_body(y, yd) for y, yd in zip(traj.y, traj.yd)])
    drift = np.abs(w - free_run["w0"]).max()
    if free_run["principal"]:
        assert drift < 1e-6                         # constant body-axis rate
    else:
        assert drift > 0.1                          # the products make it wobble (Euler's equations)
