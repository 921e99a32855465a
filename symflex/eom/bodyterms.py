r"""Floating-frame inertia terms of one body from its mass moments.

With :math:`s = S(c) z`, :math:`z = (1, \eta)` the position of a material point
in the body frame, and the mass moments :math:`F = \int S\,dm`,
:math:`P_{\alpha\beta} = \int S e_\alpha (S e_\beta)^T dm` (3 x 3 blocks), let

.. math::

    Q(a, b) = \sum_{\alpha\beta} a_\alpha b_\beta P_{\alpha\beta} = \int (S a)(S b)^T dm .

The body's equations in body components, for origin acceleration
:math:`\bar a`, angular velocity and acceleration :math:`\bar\omega, \bar\alpha`
(Heckmann's (2010) Buckens-frame matrix with the exact, :math:`\eta`-dependent
invariants):

.. math::

    \begin{pmatrix} m I & -\widetilde{Fz} & \bar\Phi \\
                    \widetilde{Fz} & J(z) & C_r(z) \\
                    \bar\Phi^T & C_r^T & M_e \end{pmatrix}
    \begin{pmatrix} \bar a \\ \bar\alpha \\ \ddot\eta \end{pmatrix}
    + \begin{pmatrix} \bar\omega\times(\bar\omega\times Fz) + 2\bar\omega\times\bar\Phi\dot\eta \\
      \bar\omega\times J\bar\omega + 2(\bar\omega\,\mathrm{tr}\,Q(\dot z,z) - Q(\dot z,z)\bar\omega) \\
      [\bar\omega^T Q(e_k,z)\bar\omega - \bar\omega^2\mathrm{tr}\,Q(e_k,z)
       + 2\bar\omega\cdot\mathrm{vex}\,Q(\dot z,e_k)]_k \end{pmatrix}
    + \begin{pmatrix} 0 \\ 0 \\ K_e\eta + D_e\dot\eta \end{pmatrix} = f

with :math:`J(z) = \mathrm{tr}\,Q(z,z) I - Q(z,z)`,
:math:`C_r[:,k] = \mathrm{vex}\,Q(z, e_k)` and
:math:`\mathrm{vex}\,X = (X_{12}-X_{21}, X_{20}-X_{02}, X_{01}-X_{10})`
(:math:`\int s\times\phi_k\,dm`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import sympy

from symflex.eom.frames import skew
from symflex.eom.parameters import ParameterTable
from symflex.flex.invariants import BodyData

Matrix = sympy.Matrix


class InertiaOrder(enum.Enum):
    """How the eta-dependence of the inertia terms is kept.

    ``EXACT`` keeps the kinetic energy of the linear Ritz field exact (default).
    ``FIRST_ORDER`` keeps :math:`J(\\eta)` to first order in eta.
    ``ZERO_ORDER`` uses the undeformed :math:`J_0`, :math:`C_{r0}` and
    :math:`m d_C` in the rotational coupling (the usual lumped approximation).
    """

    EXACT = "exact"
    FIRST_ORDER = "first-order"
    ZERO_ORDER = "zero-order"


def vex(X: Matrix) -> Matrix:
    """Axial vector of the antisymmetric part, times two: ``int s x w dm`` for ``X = int s w^T dm``."""
    return Matrix([X[1, 2] - X[2, 1], X[2, 0] - X[0, 2], X[0, 1] - X[1, 0]])


@dataclass(frozen=True)
class BodySymbols:
    """The symbolic invariants of one body (entries are symbols of ``p``, numbers, or 0)."""

    name: str
    n: int
    mass: sympy.Expr
    F: Matrix                       # 3 x (n+1)
    P: dict                         # (a, b) -> 3x3 Matrix, all a, b
    Ke: Matrix
    De: Matrix
    nodes: dict                     # point -> (c 3x1, Phi 3xn, Psi 3xn)
    J_rot: Matrix | None = None     # (3+n) x (3+n) section rotary inertia, or None

    @classmethod
    def build(cls, name: str, data: BodyData, table: ParameterTable) -> "BodySymbols":
        """Register a body's invariants in the parameter table.

        Symmetry :math:`P[i,j,a,b] = P[j,i,b,a]` is used so each independent
        entry is one parameter.
        """
        F_num = np.asarray(data.F, dtype=float)
        P_num = np.asarray(data.P, dtype=float)
        n = F_num.shape[1] - 1
        mass = table.scalar(f"{name}_m", data.mass)
        F = Matrix(table.array(f"{name}_F", F_num, scale=max(abs(F_num).max(), 1e-300)).tolist())
        P: dict = {}
        pscale = max(abs(P_num).max(), 1e-300)
        for a in range(n + 1):
            for b in range(a, n + 1):
                block = np.empty((3, 3), dtype=object)
                for i in range(3):
                    for j in range(3):
                        if a == b and j < i:
                            block[i, j] = None
                            continue
                        block[i, j] = table.entry(f"{name}_P_{i}{j}_{a}_{b}", P_num[i, j, a, b], pscale)
                if a == b:
                    for i in range(3):
                        for j in range(i):
                            block[i, j] = block[j, i]
                P[(a, b)] = Matrix(block.tolist())
                if a != b:
                    P[(b, a)] = P[(a, b)].T
        Ke = table.symmetric(f"{name}_K", data.Ke, n)
        De = table.symmetric(f"{name}_D", data.De, n)
        nodes = {}
        for point, node in sorted(data.nodes.items()):
            c = Matrix(table.array(f"{name}_{point}_c", np.asarray(node.c, dtype=float).reshape(3, 1),
                                   scale=1.0).tolist())
            Phi = np.asarray(node.Phi, dtype=float).reshape(3, n)
            Psi = np.asarray(node.Psi, dtype=float).reshape(3, n)
            Phi_s = Matrix(table.array(f"{name}_{point}_Phi", Phi, scale=max(abs(Phi).max(initial=0), 1e-300)).tolist()) if n else sympy.zeros(3, 0)
            Psi_s = Matrix(table.array(f"{name}_{point}_Psi", Psi, scale=max(abs(Psi).max(initial=0), 1e-300)).tolist()) if n else sympy.zeros(3, 0)
            nodes[point] = (c, Phi_s, Psi_s)
        J_rot = data.J_rot
        J_sym = None
        if J_rot is not None and np.abs(J_rot).max(initial=0.0) > 0:
            J_sym = table.symmetric(f"{name}_Jrot", J_rot, n + 3)
        return cls(name, n, mass, F, P, Ke, De, nodes, J_sym)

    # ------------------------------------------------------------------ moments
    def Q(self, a: list, b: list) -> Matrix:
        """:math:`Q(a,b) = \\sum a_\\alpha b_\\beta P_{\\alpha\\beta}` skipping zero weights."""
        out = sympy.zeros(3, 3)
        for alpha, wa in enumerate(a):
            if wa == 0:
                continue
            for beta, wb in enumerate(b):
                if wb == 0:
                    continue
                out += (wa * wb) * self.P[(alpha, beta)]
        return out

    def unit(self, k: int) -> list:
        """Unit weight vector e_k of length n+1."""
        e = [0] * (self.n + 1)
        e[k] = 1
        return e


@dataclass(frozen=True)
class BodyTerms:
    """Mass matrix block and bias/elastic forces of one body in body components.

    ``M`` is (6+n) x (6+n) ordered ``(a, alpha, eta_dd)``; ``f`` are the inertia
    forces at zero generalised accelerations plus the elastic and damping
    forces, i.e. what moves to the right-hand side with a minus sign.
    """

    M: Matrix
    f: Matrix
    Fz: Matrix   # first moment int s dm (body components)


def body_terms(body: BodySymbols, eta: Matrix, etad: Matrix, a_bar: Matrix, alpha_bar: Matrix,
               omega: Matrix, order: InertiaOrder = InertiaOrder.EXACT) -> BodyTerms:
    """Evaluate the body equations of the module docstring.

    Parameters
    ----------
    body : BodySymbols
    eta, etad : Matrix
        Modal coordinates and speeds (n x 1).
    a_bar, alpha_bar : Matrix
        Bias accelerations of the frame origin and angular acceleration at
        zero generalised accelerations, body components.
    omega : Matrix
        Angular velocity, body components.
    order : InertiaOrder
    """
    n = body.n
    z = [sympy.Integer(1)] + list(eta)
    zd = [sympy.Integer(0)] + list(etad)
    e0 = body.unit(0)
    if order is InertiaOrder.ZERO_ORDER:
        Qzz = body.Q(e0, e0)
        z_coupling = e0
    elif order is InertiaOrder.FIRST_ORDER:
        Qzz = body.Q(e0, e0)
        for k in range(n):
            ek = body.unit(k + 1)
            Qzz += eta[k] * (body.Q(e0, ek) + body.Q(ek, e0))
        z_coupling = z
    else:
        Qzz = body.Q(z, z)
        z_coupling = z
    Fz = body.F * Matrix(z_coupling)
    Phibar = body.F[:, 1:]
    J = Qzz.trace() * sympy.eye(3) - Qzz
    Qz_k = [body.Q(z_coupling, body.unit(k + 1)) for k in range(n)]   # int s phi_k^T dm
    Cr = Matrix.hstack(*[vex(X) for X in Qz_k]) if n else sympy.zeros(3, 0)
    Me = Matrix(n, n, lambda k, l: body.P[(k + 1, l + 1)].trace())

    m = body.mass
    Fz_t = skew(Fz)
    M = sympy.zeros(6 + n, 6 + n)
    M[0:3, 0:3] = m * sympy.eye(3)
    M[0:3, 3:6] = -Fz_t
    M[3:6, 0:3] = Fz_t
    M[3:6, 3:6] = J
    if n:
        M[0:3, 6:] = Phibar
        M[6:, 0:3] = Phibar.T
        M[3:6, 6:] = Cr
        M[6:, 3:6] = Cr.T
        M[6:, 6:] = Me

    f_t = m * a_bar - Fz_t * alpha_bar + omega.cross(omega.cross(Fz))
    f_r = Fz_t * a_bar + J * alpha_bar + omega.cross(J * omega)
    f = sympy.zeros(6 + n, 1)
    if n:
        u_dot_first = Phibar * etad
        f_t += 2 * omega.cross(u_dot_first)
        if order is InertiaOrder.ZERO_ORDER:
            Qzdz = sympy.zeros(3, 3)
        else:
            Qzdz = body.Q(zd, z)                   # int u_dot s^T dm
        f_r += 2 * (omega * Qzdz.trace() - Qzdz * omega)
        w2 = (omega.T * omega)[0]
        elastic = body.Ke * eta + body.De * etad
        for k in range(n):
            ek = body.unit(k + 1)
            Qkz = Qz_k[k].T                         # int phi_k s^T dm
            Qdk = body.Q(zd, ek) if order is not InertiaOrder.ZERO_ORDER else sympy.zeros(3, 3)
            f[6 + k] = ((Phibar[:, k].T * a_bar)[0] + (Cr[:, k].T * alpha_bar)[0]
                        + (omega.T * Qkz * omega)[0] - w2 * Qkz.trace()
                        + 2 * (omega.T * vex(Qdk))[0] + elastic[k])
    if body.J_rot is not None:
        # Rotary inertia of the sections, T = 1/2 w^T J_rot w with w = (omega, eta_dot)
        # and J_rot constant: its Euler term omega x (J_rot w)_omega is the only
        # velocity term (no eta-dependence at this order).
        M[3:, 3:] += body.J_rot
        spin = body.J_rot[:3, :3] * omega + (body.J_rot[:3, 3:] * etad if n else sympy.zeros(3, 1))
        f_r += body.J_rot[:3, :3] * alpha_bar + omega.cross(spin)
        if n:
            f[6:, 0] += body.J_rot[3:, :3] * alpha_bar
    f[0:3, 0] = f_t
    f[3:6, 0] = f_r
    return BodyTerms(M, f, Fz)
