"""Small hand-built CasADi models shared by the simulation tests.

Each is written out by hand from its physics (not derived by symflex), so the
tests can compare symflex's integrators with closed-form answers: the
pendulum's period (elliptic integral), the oscillator's cosine, the blow-up
time of u'' = 2 u^3, the slider crank's x(phi).
"""

import casadi as ca
import numpy as np

from symflex.simulate import CasadiModel

# Planar pendulum in Cartesian coordinates: an index-3 DAE with one constraint.
L, MASS, GRAV = 1.3, 2.0, 9.81
THETA0 = 1.2  # large amplitude: the period differs from 2 pi sqrt(L/g) by ~10 %


def pendulum() -> CasadiModel:
    """Point mass on a massless rod, x^2 + y^2 - L^2 = 0, gravity along -y."""
    y, v, t, p = ca.SX.sym("y", 2), ca.SX.sym("yd", 2), ca.SX.sym("t"), ca.SX.sym("p", 3)
    length, m, grav = p[0], p[1], p[2]
    return CasadiModel(
        name="pendulum", y=y, yd=v, t=t, p=p, p_values=np.array([L, MASS, GRAV]),
        M=m * ca.SX.eye(2), h=ca.vertcat(0, -m * grav), g=ca.vertcat(y[0] ** 2 + y[1] ** 2 - length**2),
        energy=0.5 * m * ca.dot(v, v) + m * grav * y[1], coordinate_names=("x", "y"),
        outputs={"r": ca.sqrt(y[0] ** 2 + y[1] ** 2)},
    )


def upward_crossings(t, x, xd):
    """Times where x crosses 0 upwards, by cubic Hermite interpolation of the samples."""
    times = []
    for i in np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]:
        h = t[i + 1] - t[i]
        # Hermite basis in s in [0, 1]; a few Newton steps on the cubic.
        def cubic(s):
            h00, h10, h01, h11 = 2*s**3 - 3*s**2 + 1, s**3 - 2*s**2 + s, -2*s**3 + 3*s**2, s**3 - s**2
            return h00 * x[i] + h10 * h * xd[i] + h01 * x[i + 1] + h11 * h * xd[i + 1]
        s = -x[i] / (x[i + 1] - x[i])
        for _ in range(20):
            s -= cubic(s) / ((cubic(s + 1e-7) - cubic(s - 1e-7)) / 2e-7)
        times.append(t[i] + s * h)
    return np.array(times)


# Unconstrained models (ng = 0).

def oscillator(mass=1.5, stiffness=6.0) -> CasadiModel:
    """m u'' = -k u: u = cos(sqrt(k/m) t) from u(0) = 1, u'(0) = 0."""
    y, v, t, p = ca.SX.sym("y", 1), ca.SX.sym("yd", 1), ca.SX.sym("t"), ca.SX.sym("p", 2)
    return CasadiModel(
        name="oscillator", y=y, yd=v, t=t, p=p, p_values=np.array([mass, stiffness]),
        M=ca.reshape(p[0], 1, 1), h=-p[1] * y, g=ca.SX(0, 1),
        energy=0.5 * p[0] * v**2 + 0.5 * p[1] * y**2, coordinate_names=("u",),
    )


def blow_up() -> CasadiModel:
    """u'' = 2 u^3 with u(0) = u'(0) = 1 has u = 1/(1 - t): infinite at t = 1."""
    y, v, t = ca.SX.sym("y", 1), ca.SX.sym("yd", 1), ca.SX.sym("t")
    return CasadiModel(
        name="blowup", y=y, yd=v, t=t, p=ca.SX(0, 1), p_values=np.zeros(0), M=ca.SX.eye(1),
        h=2 * y**3, g=ca.SX(0, 1), energy=0.5 * v**2 - 0.5 * y**4, coordinate_names=("u",),
    )


# Rigid slider crank in relative joint coordinates with a cut joint.
R, ROD, OMEGA = 0.15, 0.45, 2 * np.pi  # crank, rod [m]; crank speed [rad/s]
P_VALUES = np.array([R, ROD, 1.0, 2.0, 0.5, 9.81, OMEGA])  # r, l, m1, m2, m3, g, w


def slider_crank(driven: bool) -> CasadiModel:
    """Crank (phi1 from ground), rod (phi2 relative to the crank), slider x on the ground x axis.

    The tree is ground-crank-rod and ground-slider; the revolute joint
    between rod tip and slider is cut, giving two loop constraints. With
    ``driven`` a third constraint phi1 - w t = 0 drives the crank.
    Uniform bars; M and h from the Lagrangian by AD.
    """
    q, qd, t, p = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("t"), ca.SX.sym("p", 7)
    r, l, m1, m2, m3, grav, w = (p[i] for i in range(7))
    phi1, phi2, s = q[0], q[1], q[2]
    a2 = phi1 + phi2
    tip = ca.vertcat(r * ca.cos(phi1), r * ca.sin(phi1))
    c1 = tip / 2
    c2 = tip + l / 2 * ca.vertcat(ca.cos(a2), ca.sin(a2))
    c3 = ca.vertcat(s, 0)
    J1, J2, J3 = (ca.jacobian(c, q) for c in (c1, c2, c3))
    e1 = ca.DM([[1, 0, 0]])
    e2 = ca.DM([[1, 1, 0]])
    M = (m1 * J1.T @ J1 + m1 * r**2 / 12 * e1.T @ e1 + m2 * J2.T @ J2 + m2 * l**2 / 12 * e2.T @ e2
         + m3 * J3.T @ J3)
    T = 0.5 * ca.mtimes([qd.T, M, qd])
    V = grav * (m1 * c1[1] + m2 * c2[1])
    # Lagrange: M qdd + dM/dt qd - dT/dq = -dV/dq.
    h = -ca.jtimes(M @ qd, q, qd) + ca.gradient(T, q) - ca.gradient(V, q)
    g = [r * ca.cos(phi1) + l * ca.cos(a2) - s, r * ca.sin(phi1) + l * ca.sin(a2)]
    if driven:
        g.append(phi1 - w * t)
    return CasadiModel(
        name="slider_crank", y=q, yd=qd, t=t, p=p, p_values=P_VALUES.copy(), M=M, h=h, g=ca.vertcat(*g),
        energy=T + V, coordinate_names=("phi1", "phi2", "x"), outputs={"tip": tip},
    )


def exact_x(phi):
    """The slider's position at crank angle phi: x = r cos(phi) + sqrt(l^2 - r^2 sin(phi)^2)."""
    return R * np.cos(phi) + np.sqrt(ROD**2 - R**2 * np.sin(phi) ** 2)
