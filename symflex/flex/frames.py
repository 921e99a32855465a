"""Reference-frame conditions of mode sets: declaration, verification, change of frame.

A mode set's elastic shapes satisfy, by their end conditions, one or more of
the conditions of :class:`ReferenceFrame` (Heckmann 2010, "Reference Frames"):

.. math::
   \\text{tangent: } u(c_0) = 0,\\ u'(c_0) = 0;\\qquad
   \\text{chord: } u(c_1) = 0,\\ u(c_2) \\times (c_2 - c_1) = 0;\\qquad
   \\text{Buckens: } \\int \\Phi\\,dm = 0,\\ \\int \\tilde c\\,\\Phi\\,dm = 0 .

The chord condition is written with the cross product: the frame's x axis
passes through :math:`c_1` and :math:`c_2`, so only the part of
:math:`u(c_2)` along the chord (stretch) may remain. (Written with a dot
product it would hold for every transverse mode and test nothing.)
``PARTIAL_BUCKENS``: the elastic modes are mass-orthogonal to the rigid modes
the end conditions leave, e.g. to the rotation about the pin of a pinned-free
beam, :math:`\\int (c - c_p) \\times \\Phi\\,dm = 0`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symflex.errors import ModeError
from symflex.flex.enums import AxialBC, BendingBC, DeformationKind, ReferenceFrame


@dataclass(frozen=True)
class FrameCondition:
    """One reference condition with its points on the beam axis.

    Attributes
    ----------
    frame : ReferenceFrame
    points : tuple of float
        ``(c0,)`` for TANGENT, ``(c1, c2)`` for CHORD, ``()`` for BUCKENS,
        ``(c_p,)`` for PARTIAL_BUCKENS.
    mean : str
        PARTIAL_BUCKENS only: ``"rotation"`` (mean rotation about the fixed
        point ``c_p``, pinned end) or ``"translation"`` (mean translation with
        the section at ``c_p`` not rotating, sliding end).
    """

    frame: ReferenceFrame
    points: tuple = ()
    mean: str = ""

    def describe(self) -> str:
        text = self.frame.value
        if self.points:
            text += "(" + ", ".join(f"{p:g}" for p in self.points) + ")"
        return text + (f"[{self.mean}]" if self.mean else "")


def declared_frames(bc_pair, kind: DeformationKind, length: float, n_rigid: int) -> tuple:
    """Frame conditions a set with end conditions ``bc_pair`` meets by construction."""
    ends = (0.0, float(length))
    out: list[FrameCondition] = []
    if kind.is_bending:
        for x, bc in zip(ends, bc_pair):
            if bc is BendingBC.CLAMPED:
                out.append(FrameCondition(ReferenceFrame.TANGENT, (x,)))
        if all(0 in bc.kinematic_derivatives for bc in bc_pair):
            out.append(FrameCondition(ReferenceFrame.CHORD, ends))
        if bc_pair == (BendingBC.FREE, BendingBC.FREE):
            out.append(FrameCondition(ReferenceFrame.BUCKENS))
        elif n_rigid:
            for x, bc in zip(ends, bc_pair):
                if bc is BendingBC.PINNED:
                    out.append(FrameCondition(ReferenceFrame.PARTIAL_BUCKENS, (x,), "rotation"))
                elif bc is BendingBC.SLIDING:
                    out.append(FrameCondition(ReferenceFrame.PARTIAL_BUCKENS, (x,), "translation"))
                    break  # sliding-sliding: one rigid translation, one condition
    else:
        for x, bc in zip(ends, bc_pair):
            if bc is AxialBC.FIXED:
                out.append(FrameCondition(ReferenceFrame.TANGENT, (x,)))
        if bc_pair == (AxialBC.FREE, AxialBC.FREE):
            out.append(FrameCondition(ReferenceFrame.BUCKENS))
    return tuple(out) or (FrameCondition(ReferenceFrame.NONE),)


def _rel(num: np.ndarray, den: float) -> float:
    return float(np.max(np.abs(num)) / den) if num.size else 0.0


def frame_residual(modeset, cond: FrameCondition) -> float:
    """Largest relative violation of ``cond`` by the elastic modes of ``modeset``.

    Point conditions are divided by the largest value of the same field over the
    beam; integral ones by their Cauchy-Schwarz bound, e.g.

    .. math:: r_t = \\max_k \\frac{|\\int \\Phi_k\\,dm|}{\\sqrt{m\\, M_{e,kk}}}
    """
    if cond.frame is ReferenceFrame.NONE or modeset.n == 0:
        return 0.0
    xs = np.linspace(0.0, modeset.length, 401)
    phi, psi = modeset.fields(xs)
    scale_u = max(np.abs(phi).max(), 1e-300)
    scale_t = max(np.abs(psi).max(), 1e-300)
    if cond.frame is ReferenceFrame.TANGENT:
        u0, t0 = modeset.fields([cond.points[0]])
        return max(_rel(u0, scale_u), _rel(t0, scale_t) if np.abs(psi).max() > 0 else 0.0)
    if cond.frame is ReferenceFrame.CHORD:
        u1, _ = modeset.fields([cond.points[0]])
        u2, _ = modeset.fields([cond.points[1]])
        chord = np.array([cond.points[1] - cond.points[0], 0.0, 0.0])
        chord /= np.linalg.norm(chord)
        perp = u2[:, :, 0] - np.outer(u2[:, :, 0] @ chord, chord)
        return max(_rel(u1, scale_u), _rel(perp, scale_u))
    q = modeset.quadrature()
    me = np.maximum(np.diag(modeset.Me), 1e-300)
    if cond.frame is ReferenceFrame.BUCKENS:
        mass = q.m.sum()
        ct = np.einsum("g,gin->in", q.m, q.phi)
        cr = np.einsum("g,gi,gjn->ijn", q.m, q.c, q.phi)
        cr = cr[[1, 2, 0], [2, 0, 1]] - cr[[2, 0, 1], [1, 2, 0]] + np.einsum("gij,gjn->in", q.j, q.psi)
        J = np.einsum("g,gi,gj->ij", q.m, q.c, q.c)
        Jo = np.trace(J) * np.eye(3) - J + q.j.sum(axis=0)
        jmax = max(np.linalg.eigvalsh(Jo).max(), 1e-300)
        return max(_rel(ct / np.sqrt(mass * me), 1.0), _rel(cr / np.sqrt(jmax * me), 1.0))
    # PARTIAL_BUCKENS: mass-orthogonality to the set's own rigid shapes
    rig = modeset.rigid_quadrature_fields()
    if rig is None or rig.shape[3] == 0:
        raise ModeError("partial Buckens condition needs rigid modes", item="frame",
                        fix="use a set whose end conditions leave a rigid mode")
    rphi, rpsi = rig[0], rig[1]
    cross = (np.einsum("g,gir,gin->rn", q.m, rphi, q.phi)
             + np.einsum("gij,gir,gjn->rn", q.j, rpsi, q.psi))
    rnorm = (np.einsum("g,gir,gir->r", q.m, rphi, rphi) + np.einsum("gij,gir,gjr->r", q.j, rpsi, rpsi))
    return _rel(cross / np.sqrt(np.outer(rnorm, me)), 1.0)


@dataclass(frozen=True)
class FrameChange:
    """Result of :func:`change_frame`: the field in the new frame and the rigid motion."""

    u: np.ndarray
    theta: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray


def _condition_rows(cond: FrameCondition, x, u, theta, mu, j):
    """Linear functionals of ``cond`` applied to the field (u, theta) on samples x."""
    def at(field, x0):
        return np.array([np.interp(x0, x, field[i]) for i in range(3)])

    c = np.vstack([x, np.zeros_like(x), np.zeros_like(x)])
    # trapezoid weights on the samples
    w = np.concatenate([[0.5 * (x[1] - x[0])], 0.5 * (x[2:] - x[:-2]), [0.5 * (x[-1] - x[-2])]])
    if cond.frame is ReferenceFrame.TANGENT:
        return np.concatenate([at(u, cond.points[0]), at(theta, cond.points[0])])
    if cond.frame is ReferenceFrame.CHORD:
        u1, u2 = at(u, cond.points[0]), at(u, cond.points[1])
        return np.concatenate([u1, u2[1:], at(theta, cond.points[0])[:1]])
    dm = w * mu
    if cond.frame is ReferenceFrame.BUCKENS:
        ct = (u * dm).sum(axis=1)
        cr = (np.cross(c.T, u.T) * dm[:, None]).sum(axis=0) + (theta * (w * j)).sum(axis=1) * np.array([1, 0, 0])
        return np.concatenate([ct, cr])
    if cond.frame is ReferenceFrame.PARTIAL_BUCKENS:
        cp = np.array([cond.points[0], 0.0, 0.0])
        if cond.mean == "rotation":
            cr = (np.cross((c.T - cp), u.T) * dm[:, None]).sum(axis=0)
            cr[0] += (theta[0] * w * j).sum()
            return np.concatenate([at(u, cond.points[0]), cr])
        return np.concatenate([(u * dm).sum(axis=1), at(theta, cond.points[0])])
    raise ModeError(f"no rigid motion brings a field into frame '{cond.frame.value}'", item="frame",
                    fix="choose tangent, chord, buckens or partial_buckens")


def change_frame(x, u, target: FrameCondition, theta=None, mass_per_length=1.0,
                 polar_inertia=0.0) -> FrameChange:
    """Express a deformation field sampled on the beam axis in another reference frame.

    The field :math:`(u, \\theta)` of frame A gets the small rigid motion
    :math:`(a, \\alpha)` that makes the target frame's (linear) conditions
    :math:`L(u, \\theta) = 0` hold,

    .. math:: u_B(x) = u_A(x) + a + \\alpha \\times c(x),\\quad
              \\theta_B = \\theta_A + \\alpha,\\qquad
              L(u_B, \\theta_B) = 0 ,

    solved in the least-squares / minimum-norm sense (a motion the conditions do
    not see, e.g. the rotation about the axis without torsion data, is left 0).
    Components are unchanged to first order by the small frame rotation.

    Parameters
    ----------
    x : (m,) sample points on the axis, increasing
    u : (3, m) displacements; theta : (3, m) section rotations (default: from
        :math:`\\theta_z = u_y'`, :math:`\\theta_y = -u_z'`, :math:`\\theta_x = 0`)
    mass_per_length, polar_inertia : float or (m,) arrays (for Buckens kinds)
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if theta is None:
        theta = np.vstack([np.zeros_like(x), -np.gradient(u[2], x, edge_order=2), np.gradient(u[1], x, edge_order=2)])
    theta = np.asarray(theta, dtype=float)
    mu = np.broadcast_to(np.asarray(mass_per_length, dtype=float), x.shape)
    j = np.broadcast_to(np.asarray(polar_inertia, dtype=float), x.shape)
    c = np.vstack([x, np.zeros_like(x), np.zeros_like(x)])
    base = _condition_rows(target, x, u, theta, mu, j)
    A = np.zeros((base.size, 6))
    for k in range(6):
        e = np.zeros(3); e[k % 3] = 1.0
        if k < 3:
            du, dth = np.outer(e, np.ones_like(x)), np.zeros_like(theta)
        else:
            du, dth = np.cross(e, c.T).T, np.outer(e, np.ones_like(x))
        A[:, k] = _condition_rows(target, x, du, dth, mu, j)
    sol = np.linalg.lstsq(A, -base, rcond=1e-10)[0]
    a, alpha = sol[:3], sol[3:]
    return FrameChange(u + a[:, None] + np.cross(alpha, c.T).T, theta + alpha[:, None], a, alpha)
