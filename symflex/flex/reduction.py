"""Mode sets beyond eigenmodes: user Ritz functions, static modes, Craig-Bampton.

Ritz functions (Heckmann 2010, "Ritz approach") must be linearly independent and
meet the kinematic end conditions; a good fit of the dynamic ones speeds up
convergence, so it is reported. With :math:`\\mu` the inertia and :math:`E`
the stiffness per length of the kind (order :math:`p = 2` bending, 1 bar):

.. math:: M_{e,ij} = \\int_0^L \\mu\\,\\phi_i\\phi_j\\,dx,\\qquad
          K_{e,ij} = \\int_0^L E\\,\\phi_i^{(p)}\\phi_j^{(p)}\\,dx .

Craig-Bampton: fixed-interface modes plus constraint modes,

.. math:: \\begin{pmatrix} u_i \\\\ u_b \\end{pmatrix} =
          \\begin{pmatrix} \\Phi_i & -K_{ii}^{-1}K_{ib} \\\\ 0 & I \\end{pmatrix}
          \\begin{pmatrix} \\eta \\\\ u_b \\end{pmatrix} .
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
import sympy as sp

from symflex.errors import ModeError
from symflex.flex import fem
from symflex.flex.analytic import gauss_panels
from symflex.flex.enums import DeformationKind
from symflex.flex.frames import FrameCondition, declared_frames, frame_residual
from symflex.flex.enums import ReferenceFrame
from symflex.flex.modes import ModeSet, _as_pair, _kind_dofs, _FE_COMPONENTS
from symflex.flex.ritz import _solve, constraint_modes
from symflex.flex.section import Section

#: Largest accepted condition number of the normalised Gram (mass) matrix.
GRAM_CONDITION_LIMIT = 1e10
#: Tolerance of the kinematic end conditions of Ritz functions (relative).
KINEMATIC_TOL = 1e-10


@dataclass(frozen=True)
class RitzReport:
    """How well user functions meet the Ritz conditions.

    Attributes
    ----------
    gram_condition : float
        Condition number of :math:`D^{-1/2} M_e D^{-1/2}` (linear independence).
    kinematic : dict of str -> ndarray
        Relative residual of each kinematic condition, per function.
    dynamic : dict of str -> ndarray
        Relative residual of each dynamic (natural) condition, per function:
        :math:`|E\\phi^{(k)}(x_e)| / \\max_x |E\\phi^{(k)}(x)|`.
    """

    gram_condition: float
    kinematic: dict
    dynamic: dict


def ritz_modeset(functions, x: sp.Symbol, length: float, section: Section, bc_pair,
                 kind: DeformationKind = DeformationKind.BENDING_Y, *, orthonormalize: bool = False) -> ModeSet:
    """A mode set from user Ritz functions (sympy expressions in ``x``).

    Raises :class:`ModeError` when the functions are linearly dependent or break
    a kinematic end condition; the dynamic ones are reported in ``ritz_report``.
    With ``orthonormalize`` the functions are replaced by the Ritz eigenvectors
    (:math:`M_e = I`, :math:`K_e = \\mathrm{diag}\\,\\omega^2`).
    """
    pair = _as_pair(bc_pair, kind)
    section.check(kind)
    stiff, inert = section.stiffness_inertia(kind)
    p = 2 if kind.is_bending else 1
    funcs = [[sp.lambdify(x, sp.diff(f, x, k), "numpy") for k in range(4)] for f in functions]
    if not funcs:
        raise ModeError("no Ritz functions given", item="functions", fix="give at least one function")

    def raw(xv, deriv):
        return np.array([np.broadcast_to(np.asarray(f[deriv](xv), dtype=float), xv.shape) for f in funcs])

    xq, wq = gauss_panels(length, 16)
    Me = inert * np.einsum("g,ig,jg->ij", wq, raw(xq, 0), raw(xq, 0))
    Ke = stiff * np.einsum("g,ig,jg->ij", wq, raw(xq, p), raw(xq, p))
    d = np.sqrt(np.diag(Me))
    if np.any(d == 0):
        raise ModeError("a Ritz function is identically zero", item="functions", fix="remove it")
    cond = float(np.linalg.cond(Me / np.outer(d, d)))
    if cond > GRAM_CONDITION_LIMIT:
        raise ModeError(f"Ritz functions are not linearly independent (Gram condition {cond:.1e})",
                        item="functions", fix="remove dependent functions")
    xs = np.linspace(0.0, length, 401)
    kin, dyn = {}, {}
    for xe, bc in zip((0.0, float(length)), pair):
        for k in bc.zero_derivatives:
            scale = np.maximum(np.abs(raw(xs, k)).max(axis=1), 1e-300)
            res = np.abs(raw(np.array([xe]), k)[:, 0]) / scale
            res[np.abs(raw(xs, k)).max(axis=1) < 1e-300] = 0.0
            key = f"x={xe:g}: d{k}"
            if k in bc.kinematic_derivatives:
                kin[key] = res
            else:
                dyn[key] = res
    for key, res in kin.items():
        bad = np.nonzero(res > KINEMATIC_TOL)[0]
        if bad.size:
            raise ModeError(f"Ritz function {int(bad[0])} violates the kinematic condition {key} "
                            f"(relative {res[bad[0]]:.1e})", item="functions",
                            fix="use functions that meet the kinematic end conditions")
    coef = np.eye(len(funcs))
    lam, V = sla.eigh(Ke, Me)
    if orthonormalize:
        coef = V.T
        Me, Ke = np.eye(len(funcs)), np.diag(lam)

    def scalar(xv, deriv):
        return coef @ raw(xv, deriv)

    report = RitzReport(cond, kin, dyn)
    ms = ModeSet(kind, pair, float(length), section, np.sqrt(np.maximum(lam, 0.0)), None, Me, Ke,
                 (FrameCondition(ReferenceFrame.NONE),), 0, "ritz", scalar,
                 lambda xv, deriv: np.zeros((0, xv.size)), xq, wq, ritz_report=report)
    # a Ritz set meets only the frame conditions that hold numerically
    met = tuple(c for c in declared_frames(pair, kind, length, 0)
                if c.frame is not ReferenceFrame.PARTIAL_BUCKENS and frame_residual(ms, c) < 1e-10)
    return replace(ms, frames=met or (FrameCondition(ReferenceFrame.NONE),))


def attachment_modes(K, loaded) -> np.ndarray:
    """Static attachment modes: response to a unit load at each ``loaded`` DOF of a
    held (non-singular) stiffness matrix.

    .. math:: \\Psi_a = K^{-1} E_{loaded}
    """
    K = sps.csr_matrix(K)
    E = np.zeros((K.shape[0], len(loaded)))
    E[loaded, np.arange(len(loaded))] = 1.0
    try:
        return _solve(K, E)
    except (RuntimeError, sla.LinAlgError):
        raise ModeError("attachment modes need a held structure (stiffness is singular)", item="K",
                        fix="hold the structure at an interface first") from None


def craig_bampton(K, M, boundary, interior, n: int):
    """Craig-Bampton transformation of a (held) model.

    Returns
    -------
    T : ndarray (len(interior)+len(boundary), n + len(boundary))
        Rows ordered ``concat(interior, boundary)``; columns ``(eta, u_b)``.
    Kr, Mr : reduced stiffness and mass; ``omega_i`` the fixed-interface frequencies.
    """
    K, M = sps.csr_matrix(K), sps.csr_matrix(M)
    Kii, Mii = K[interior][:, interior], M[interior][:, interior]
    lam, phi = fem.generalized_eigen(Kii, Mii, n)
    psi = constraint_modes(K, boundary, interior)
    T = np.hstack([np.vstack([phi, np.zeros((len(boundary), n))]), psi])
    order = np.concatenate([interior, boundary])
    Ko, Mo = K[order][:, order], M[order][:, order]
    return T, T.T @ (Ko @ T), T.T @ (Mo @ T), np.sqrt(np.maximum(lam, 0.0))


def craig_bampton_beam(length: float, section, n: int, elements: int,
                       kind: DeformationKind = DeformationKind.BENDING_Y) -> ModeSet:
    """Craig-Bampton set of a beam held at ``x = 0`` (tangent frame there), with
    the kind's DOF at ``x = L`` as interface: ``n`` fixed-interface modes (the
    clamped-clamped / fixed-fixed ones) followed by the constraint modes of the
    tip DOF (``w, w'`` for bending, ``u`` or ``theta_x`` otherwise)."""
    base = "clamped-free" if kind.is_bending else "fixed-free"
    pair = _as_pair(base, kind)
    mesh = fem.line_mesh(length, elements, section)
    K, M = fem.assemble(mesh)
    free = _kind_dofs(mesh, kind, pair)
    comp, slope = _FE_COMPONENTS[kind]
    tip = [6 * (mesh.n_nodes - 1) + comp] + ([6 * (mesh.n_nodes - 1) + slope] if slope is not None else [])
    interior = np.array([d for d in free if d not in tip])
    if n > len(interior):
        raise ModeError(f"{n} fixed-interface modes requested but {elements} elements give {len(interior)}",
                        item="n", fix="ask for fewer modes or use more elements")
    T, Kr, Mr, _ = craig_bampton(K, M, np.array(tip), interior, n)
    vectors = np.zeros((mesh.n_dof, T.shape[1]))
    vectors[np.concatenate([interior, tip])] = T
    lam = sla.eigh(Kr, Mr, eigvals_only=True)

    def scalar(xv, deriv):
        if kind is DeformationKind.TORSION and deriv > 1:
            return np.zeros((T.shape[1], xv.size))
        u, th = fem.evaluate_line_field(mesh, vectors, xv, deriv)
        return (th if kind is DeformationKind.TORSION else u)[:, comp if kind is not DeformationKind.TORSION else 0]

    t, w = np.polynomial.legendre.leggauss(5)
    nodes = mesh.coords[:, 0]
    h = np.diff(nodes)
    xq = (nodes[:-1, None] + 0.5 * h[:, None] * (1 + t[None, :])).ravel()
    wq = (0.5 * h[:, None] * w[None, :]).ravel()
    return ModeSet(kind, pair, float(length), section, np.sqrt(np.maximum(lam, 0.0)), None, Mr, Kr,
                   (FrameCondition(ReferenceFrame.TANGENT, (0.0,)),), 0, "craig-bampton", scalar,
                   lambda xv, deriv: np.zeros((0, xv.size)), xq, wq, fe_model=(mesh, vectors, vectors[:, :0]))
