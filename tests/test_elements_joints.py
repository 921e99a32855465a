"""Every joint kind, and the joint axes, against independent answers.

1. One rigid body on a joint of each kind, with oblique ``axis``, ``axis2``,
   ``child_axis``, ``child_axis2``, an offset joint point and gravity: ``M``
   and ``h`` at random states equal the Newton-Euler equations projected
   with Jacobians that CasADi differentiates here from the joint's
   definition (docs/architecture.md "Joint kinds": translations along the
   joint-frame axes, then rotations about the moving axes in the kind's
   order; the joint frame's z axis is ``axis``, its x axis ``axis2``
   orthogonalised; on the child the same frame is ``child_axis``,
   ``child_axis2``).
2. Motions with closed-form answers: the compound pendulum on a tilted
   hinge (only the gravity across the axis acts), the pendulum about a body
   axis chosen by ``child_axis``, sliding down an incline (prismatic),
   sliding while swinging (cylindrical), the two rotations of a universal
   joint, a body thrown in a plane (planar), a welded pair (fixed).
"""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from elements_common import Pose, frequencies, linearised, pendulum_exact
from symflex.eom import derive
from symflex.model import Ground, Joint, JointKind, Motion, RigidBody, System
from symflex.numeric.model import casadi_model
from symflex.simulate import simulate

G = 9.81


def one_body(body: RigidBody, kind: JointKind, gravity, ground_point=(0.0, 0.0, 0.0), **axes) -> System:
    joint = Joint("j", kind, "ground", "O", body.name, "P", **axes)
    return System("one_body", (Ground(points={"O": ground_point}), body), (joint,), gravity=gravity)


# -------------------------------------------------------------------------- 1. M and h of every kind
def frame_of(z, x) -> np.ndarray:
    """Columns x, y, z of the joint frame from its z axis and a second axis (Gram-Schmidt)."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    x = np.asarray(x, float) - z * (np.asarray(x, float) @ z)
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def elementary(axis: int, a):
    c, s = casadi.cos(a), casadi.sin(a)
    rows = {0: [[1, 0, 0], [0, c, -s], [0, s, c]], 1: [[c, 0, s], [0, 1, 0], [-s, 0, c]],
            2: [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
    return casadi.vertcat(*[casadi.horzcat(*r) for r in rows])


def reference_equations(system: System):
    """``M(q)``, ``h(q, qd)`` of the one-body system by Newton-Euler and CasADi's derivatives.

    .. math::

        M = m J_v^T J_v + J_\\omega^T I_w J_\\omega, \\qquad
        h = J_v^T m (g - \\dot J_v \\dot q) - J_\\omega^T (I_w \\dot J_\\omega \\dot q + \\omega \\times I_w \\omega),

    with the centre of mass :math:`r_C = O + J_p t(q) + A(q)(c - p)`,
    :math:`A = J_p R(q) J_c^T`, :math:`\\tilde\\omega = \\dot A A^T`,
    :math:`I_w = A J_C A^T`.
    """
    joint, body = system.joints[0], system.bodies[1]
    n = joint.kind.dof
    q, qd = casadi.SX.sym("q", n), casadi.SX.sym("qd", n)
    Jp, Jc = frame_of(joint.axis, joint.axis2), frame_of(joint.child_axis, joint.child_axis2)
    t = casadi.SX.zeros(3, 1)
    R = casadi.SX.eye(3)
    for i, c in enumerate(joint.kind.coordinates):
        if c.motion is Motion.TRANSLATION:
            t[c.axis] += q[i]
        else:
            R = casadi.mtimes(R, elementary(c.axis, q[i]))
    A = casadi.mtimes([casadi.DM(Jp), R, casadi.DM(Jc.T)])
    O = casadi.DM(system.ground.point("O"))
    rc = O + casadi.mtimes(casadi.DM(Jp), t) + casadi.mtimes(A, casadi.DM(np.subtract(body.com, body.point("P"))))
    v = casadi.jtimes(rc, q, qd)
    Adot = casadi.reshape(casadi.jtimes(casadi.reshape(A, 9, 1), q, qd), 3, 3)
    W = casadi.mtimes(Adot, A.T)
    w = casadi.vertcat(W[2, 1], W[0, 2], W[1, 0])
    Jv, Jw = casadi.jacobian(v, qd), casadi.jacobian(w, qd)
    Iw = casadi.mtimes([A, casadi.DM(np.array(body.inertia)), A.T])
    m, g = body.mass, casadi.DM(system.gravity)
    M = m * casadi.mtimes(Jv.T, Jv) + casadi.mtimes([Jw.T, Iw, Jw])
    h = (casadi.mtimes(Jv.T, m * (g - casadi.jtimes(v, q, qd)))
         - casadi.mtimes(Jw.T, casadi.mtimes(Iw, casadi.jtimes(w, q, qd)) + casadi.cross(w, casadi.mtimes(Iw, w))))
    return casadi.Function("M_ref", [q], [M]), casadi.Function("h_ref", [q, qd], [h])


OBLIQUE = dict(axis=(0.3, -0.5, 0.8), axis2=(1.0, 0.2, 0.0), child_axis=(0.0, 1.0, 0.3), child_axis2=(0.2, 0.0, 1.0))
BODY = RigidBody("b", 1.3, com=(0.2, -0.35, 0.1),
                 inertia=((0.05, 0.01, -0.004), (0.01, 0.03, 0.006), (-0.004, 0.006, 0.04)),
                 points={"P": (-0.05, 0.1, 0.2)})
KINDS = [k for k in JointKind if k is not JointKind.FIXED]


@pytest.mark.parametrize("kind", KINDS, ids=[k.value for k in KINDS])
@pytest.mark.parametrize("axes", [{}, OBLIQUE], ids=["default-axes", "oblique-axes"])
def test_mass_matrix_and_forces_equal_newton_euler(kind, axes):
    system = one_body(BODY, kind, (0.5, -G, 1.0), ground_point=(0.1, 0.2, -0.3), **axes)
    eom = derive(system)
    assert eom.coordinate_names == tuple(f"j.{c.label}" for c in kind.coordinates)
    cm = casadi_model(eom)
    fM = casadi.Function("M", [cm.y, cm.t, cm.p], [cm.M])
    fh = casadi.Function("h", [cm.y, cm.yd, cm.t, cm.p], [cm.h])
    M_ref, h_ref = reference_equations(system)
    rng = np.random.default_rng(7)
    for _ in range(5):
        y, yd = rng.uniform(-1.2, 1.2, kind.dof), rng.uniform(-2.0, 2.0, kind.dof)
        M, h = np.array(fM(y, 0.0, cm.p_values)), np.array(fh(y, yd, 0.0, cm.p_values)).ravel()
        Mr, hr = np.array(M_ref(y)), np.array(h_ref(y, yd)).ravel()
        assert np.allclose(M, Mr, rtol=0, atol=1e-12 * np.abs(Mr).max())
        assert np.allclose(h, hr, rtol=0, atol=1e-12 * np.abs(hr).max())


def test_the_reference_sees_the_axes():
    """Control: the reference with the default axes differs from the one with the oblique axes."""
    rng = np.random.default_rng(3)
    y, yd = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    for kind in (JointKind.FREE, JointKind.SPHERICAL, JointKind.PRISMATIC):
        plain = reference_equations(one_body(BODY, kind, (0.5, -G, 1.0)))
        oblique = reference_equations(one_body(BODY, kind, (0.5, -G, 1.0), **OBLIQUE))
        n = kind.dof
        assert np.abs(np.array(plain[1](y[:n], yd[:n])) - np.array(oblique[1](y[:n], yd[:n]))).max() > 1e-2


# ------------------------------------------------------------------------------- 2. motions
def hanging(d: float, inertia, mass: float = 2.0, direction=(0.0, -1.0, 0.0)) -> RigidBody:
    return RigidBody("b", mass, com=tuple(d * np.asarray(direction, float)), inertia=inertia,
                     points={"P": (0.0, 0.0, 0.0)})


@pytest.mark.parametrize("beta", [0.0, 0.6, 1.2])
def test_revolute_on_a_tilted_axis_feels_only_the_gravity_across_it(beta):
    """Hinge axis (0, sin b, cos b), gravity -y: omega^2 = m g cos(b) d / J_axis, J_axis = a^T J_C a + m d^2.

    The centre of mass sits where the gravity across the axis points,
    d (0, -cos b, sin b); at b = pi/2 (a vertical axis) nothing would restore.
    """
    a = np.array([0.0, np.sin(beta), np.cos(beta)])
    J_C = np.diag([0.05, 0.03, 0.08])
    d, m = 0.4, 2.0
    body = hanging(d, J_C, m, direction=(0.0, -np.cos(beta), np.sin(beta)))
    M, K, _ = linearised(derive(one_body(body, JointKind.REVOLUTE, (0.0, -G, 0.0), axis=tuple(a))))
    J_axis = a @ J_C @ a + m * d * d
    assert M[0, 0] == pytest.approx(J_axis, rel=1e-12)
    assert np.sqrt(K[0, 0] / M[0, 0]) == pytest.approx(np.sqrt(m * G * np.cos(beta) * d / J_axis), rel=1e-12)


def test_child_axis_chooses_the_body_axis_the_hinge_turns_about():
    """child_axis = body x (child_axis2 = body y): the hinge turns the body about its x axis, J = Ixx + m d^2.

    The joint frame on the body is then x_J = body y, z_J = body x, so
    y_J = body z: the centre of mass hangs below the pivot at body (0, 0, -d).
    """
    J_C = np.diag([0.02, 0.05, 0.09])
    d, m = 0.3, 1.5
    default = linearised(derive(one_body(hanging(d, J_C, m), JointKind.REVOLUTE, (0.0, -G, 0.0))))
    turned = linearised(derive(one_body(hanging(d, J_C, m, direction=(0.0, 0.0, -1.0)), JointKind.REVOLUTE,
                                        (0.0, -G, 0.0), child_axis=(1.0, 0.0, 0.0), child_axis2=(0.0, 1.0, 0.0))))
    assert default[0][0, 0] == pytest.approx(J_C[2, 2] + m * d * d, rel=1e-12)
    assert turned[0][0, 0] == pytest.approx(J_C[0, 0] + m * d * d, rel=1e-12)
    for M, K, _ in (default, turned):
        assert K[0, 0] == pytest.approx(m * G * d, rel=1e-12)


def test_prismatic_slides_down_its_incline():
    """Axis a at 35 deg below the horizontal: s = s0 + v0 t + (g . a) t^2 / 2, whatever the body's rotation data."""
    b = np.radians(35.0)
    a = (np.cos(b), -np.sin(b), 0.0)
    body = RigidBody("b", 0.7, com=(0.1, 0.2, -0.1), inertia=(0.01, 0.02, 0.03), points={"P": (0.3, 0.0, 0.0)})
    eom = derive(one_body(body, JointKind.PRISMATIC, (0.0, -G, 0.0), axis=a, axis2=(0.0, 0.0, 1.0)))
    traj = simulate(casadi_model(eom), 1.5, y0=[0.2], yd0=[-1.0], n_out=31, reltol=1e-10, abstol=1e-12)
    t = traj.t
    assert np.abs(traj.y[:, 0] - (0.2 - t + 0.5 * G * np.sin(b) * t ** 2)).max() < 1e-9
    # the body does not turn, and its points move along the axis
    pose = Pose(eom, "b")
    P = np.array([pose.point(y, (0.3, 0.0, 0.0)) for y in traj.y])
    assert np.allclose(P, traj.y[:, :1] * np.array(a), rtol=0, atol=1e-12)
    assert np.allclose(np.stack([pose.A(y) for y in traj.y]), np.eye(3), rtol=0, atol=1e-14)


def test_cylindrical_slides_and_swings_independently():
    """Axis a at 30 deg to the horizontal, com at d across it: tz = (g . a) t^2/2 exactly, rz a pendulum in g_perp.

    With the centre of mass across the axis the sliding and the turning do not
    couple (their velocity directions are orthogonal), even at large angles.
    """
    b = np.radians(30.0)
    a = np.array([np.cos(b), -np.sin(b), 0.0])
    g = np.array([0.0, -G, 0.0])
    g_perp = g - (g @ a) * a
    d, m = 0.25, 1.2
    J_C = np.diag([0.004, 0.006, 0.002])
    down = g_perp / np.linalg.norm(g_perp)
    body = hanging(d, J_C, m, direction=down)
    eom = derive(one_body(body, JointKind.CYLINDRICAL, tuple(g), axis=tuple(a), axis2=tuple(down)))
    assert eom.coordinate_names == ("j.tz", "j.rz")
    traj = simulate(casadi_model(eom), 2.0, y0=[0.0, 1.5], yd0=[0.4, 0.0], n_out=81, reltol=1e-10, abstol=1e-12)
    J_axis = a @ J_C @ a + m * d * d
    theta, _ = pendulum_exact(traj.t, 1.5, 0.0, np.sqrt(m * np.linalg.norm(g_perp) * d / J_axis))
    assert np.abs(traj.column("j.tz") - (0.4 * traj.t + 0.5 * (g @ a) * traj.t ** 2)).max() < 1e-9
    err = np.abs(traj.column("j.rz") - theta).max()
    print(f"cylindrical joint: swing vs elliptic solution {err:.2e} rad")
    assert err < 1e-7


def test_universal_joint_two_rotations_have_the_inertia_about_their_axes():
    """Hanging body, first axis z, second axis x (axis2): omega_z^2 = m g d / (Izz + m d^2), omega_x^2 = m g d / (Ixx + m d^2).

    With the axes turned by gamma about the vertical the mass matrix at rest is
    the inertia about the pivot projected on them (coupled), and the
    frequencies stay those of the principal axes.
    """
    J_C = np.diag([0.02, 0.04, 0.07])
    d, m = 0.5, 1.0
    body = hanging(d, J_C, m)
    J_O = J_C + m * d * d * np.diag([1.0, 0.0, 1.0])
    M, K, _ = linearised(derive(one_body(body, JointKind.UNIVERSAL, (0.0, -G, 0.0))))
    assert np.allclose(M, np.diag([J_O[2, 2], J_O[0, 0]]), rtol=1e-12, atol=1e-14)
    expected = np.sort(np.sqrt(m * G * d / np.array([J_O[2, 2], J_O[0, 0]])))
    assert np.allclose(frequencies(M, K), expected, rtol=1e-12)
    gamma = 0.5
    a1 = np.array([np.sin(gamma), 0.0, np.cos(gamma)])
    a2 = np.array([np.cos(gamma), 0.0, -np.sin(gamma)])
    M, K, _ = linearised(derive(one_body(body, JointKind.UNIVERSAL, (0.0, -G, 0.0), axis=tuple(a1), axis2=tuple(a2))))
    assert np.allclose(M, [[a1 @ J_O @ a1, a1 @ J_O @ a2], [a2 @ J_O @ a1, a2 @ J_O @ a2]], rtol=1e-12, atol=1e-14)
    assert abs(M[0, 1]) > 1e-3
    assert np.allclose(frequencies(M, K), expected, rtol=1e-12)


def test_universal_joint_swings_about_its_second_axis_as_a_pendulum():
    """Released about the second axis only, the first stays at rest and the second follows the exact pendulum."""
    J_C = np.diag([0.02, 0.04, 0.07])
    d, m = 0.5, 1.0
    eom = derive(one_body(hanging(d, J_C, m), JointKind.UNIVERSAL, (0.0, -G, 0.0)))
    traj = simulate(casadi_model(eom), 2.0, y0=[0.0, 1.0], n_out=81, reltol=1e-10, abstol=1e-12)
    theta, _ = pendulum_exact(traj.t, 1.0, 0.0, np.sqrt(m * G * d / (J_C[0, 0] + m * d * d)))
    assert np.abs(traj.column("j.rz")).max() < 1e-9         # integration noise at abstol, no coupling
    assert np.abs(traj.column("j.rx") - theta).max() < 1e-7


@pytest.mark.parametrize("gamma", [0.0, 0.7])
def test_planar_body_flies_on_a_parabola_spinning_at_constant_rate(gamma):
    """Planar joint in the x-y plane (axis z, axis2 at gamma), gravity (0, -g, -5) partly out of the plane.

    The joint carries the out-of-plane part; the centre of mass moves as
    r0 + v0 t + g_plane t^2 / 2 and the body turns at its initial rate (no
    torque about the centre of mass), while the joint point, off the
    centre of mass, circles around it.
    """
    gravity = np.array([0.0, -G, -5.0])
    com, point = np.array([0.0, 0.0, 0.0]), (0.2, 0.1, 0.0)
    body = RigidBody("b", 0.9, com=tuple(com), inertia=(0.01, 0.02, 0.015), points={"P": point})
    axis2 = (np.cos(gamma), np.sin(gamma), 0.0)
    eom = derive(one_body(body, JointKind.PLANAR, tuple(gravity), axis2=axis2))
    assert eom.coordinate_names == ("j.tx", "j.ty", "j.rz")
    traj = simulate(casadi_model(eom), 1.0, y0=[0.1, 0.2, 0.3], yd0=[1.0, 2.0, 4.0], n_out=41,
                    reltol=1e-12, abstol=1e-14)
    pose = Pose(eom, "b")
    c = np.array([pose.point(y, com) for y in traj.y])
    v0 = pose.r_dot(traj.y[0], traj.yd[0]) + pose.A_dot(traj.y[0], traj.yd[0]) @ com
    t = traj.t[:, None]
    g_plane = gravity * np.array([1.0, 1.0, 0.0])
    assert np.abs(c - (c[0] + v0 * t + 0.5 * g_plane * t ** 2)).max() < 1e-9
    assert np.abs(traj.column("j.rz") - (0.3 + 4.0 * traj.t)).max() < 1e-9
    # tx, ty are the joint point's travel along axis2 and along axis x axis2
    Jp = frame_of((0.0, 0.0, 1.0), axis2)
    P = np.array([pose.point(y, point) for y in traj.y])
    assert np.allclose(P, traj.y[:, :2] @ Jp[:, :2].T, rtol=0, atol=1e-12)


def test_fixed_joint_welds_two_bodies_into_one_compound_pendulum():
    """Hinge -> b1 -> weld -> b2: one pendulum with J_O = J1 + J2 (parallel axes) and m g d of both.

    The weld's child_axis2 = (0, 1, 0) makes b2's y axis the weld frame's x
    (b1's x), so b2 is turned by -90 deg about z and its centre of mass, at
    (0.3, 0, 0) in its own frame, hangs 0.3 below the weld point.
    """
    b1 = RigidBody("b1", 1.0, com=(0.0, -0.2, 0.0), inertia=(0.0, 0.0, 0.01),
                   points={"P": (0.0, 0.0, 0.0), "Q": (0.0, -0.4, 0.0)})
    b2 = RigidBody("b2", 0.5, com=(0.3, 0.0, 0.0), inertia=(0.0, 0.0, 0.02), points={"A": (0.0, 0.0, 0.0)})
    joints = (Joint("hinge", JointKind.REVOLUTE, "ground", "O", "b1", "P"),
              Joint("weld", JointKind.FIXED, "b1", "Q", "b2", "A", child_axis2=(0.0, 1.0, 0.0)))
    system = System("welded", (Ground(points={"O": (0.0, 0.0, 0.0)}), b1, b2), joints, gravity=(0.0, -G, 0.0))
    eom = derive(system)
    assert eom.coordinate_names == ("hinge.rz",)
    M, K, _ = linearised(eom)
    J_O = (0.01 + 1.0 * 0.2 ** 2) + (0.02 + 0.5 * 0.7 ** 2)
    assert M[0, 0] == pytest.approx(J_O, rel=1e-12)
    assert K[0, 0] == pytest.approx(G * (1.0 * 0.2 + 0.5 * 0.7), rel=1e-12)
    pose = Pose(eom, "b2")
    assert np.allclose(pose.point([0.0], (0.3, 0.0, 0.0)), [0.0, -0.7, 0.0], rtol=0, atol=1e-14)
