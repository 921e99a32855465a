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
from symflex.flex.analytic import gauss_panels, rigid_polynomials
from symflex.flex.enums import DeformationKind
from symflex.flex.frames import FrameCondition, declared_frames, frame_residual
from symflex.flex.enums import ReferenceFrame
from symflex.flex.modes import ModeSet, _as_pair, _kind_dofs, _sign_convention, _FE_COMPONENTS
from symflex.flex.ritz import _solve, constraint_modes
from symflex.flex.section import Section, section_at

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


def ritz_modeset(functions, x: sp.Symbol, length: float, section, bc_pair,
                 kind: DeformationKind = DeformationKind.BENDING_Y, *, orthonormalize: bool = False,
                 rigid: bool = False, names=None, ends=("x = 0", "x = L")) -> ModeSet:
    r"""A mode set from user Ritz functions (sympy expressions in ``x``): the admissibility report.

    Checks, each failure one :class:`ModeError` naming the function: a
    function identically zero; a kinematic end condition of ``bc_pair``
    broken (:math:`|\phi^{(k)}(x_e)| > 10^{-10} \max_x |\phi^{(k)}|`); the
    functions linearly dependent (condition of the normalised Gram matrix
    :math:`D^{-1/2} M_e D^{-1/2}` above :data:`GRAM_CONDITION_LIMIT`; the first
    function that depends on those before it is named). The dynamic
    (natural) conditions are reported in ``ritz_report``, not enforced.

    With ``rigid`` the rigid shapes the conditions leave (the mass-normalised
    polynomials :math:`r_k` of :func:`~symflex.flex.analytic.rigid_polynomials`)
    are taken out of every function,

    .. math:: \tilde\phi_i = \phi_i - \sum_k r_k \int_0^L \mu\, r_k \phi_i\,dx ,

    so the set meets the frame its conditions imply (partial Buckens at a pin,
    Buckens free-free; verified) and the set carries the rigid shapes, as an
    eigenmode set does; a function that is a rigid motion is refused. With
    ``orthonormalize`` the functions are replaced by the Ritz eigenvectors
    (:math:`M_e = I`, :math:`K_e = \mathrm{diag}\,\omega^2`).

    Parameters
    ----------
    section : Section, or callable ``x -> Section`` (non-uniform)
    names : sequence of str, optional
        How the messages name the functions (default: their sympy text).
    ends : (str, str)
        How the messages name the two ends (e.g. the points and their joints).
    """
    pair = _as_pair(bc_pair, kind)
    functions = list(functions)
    if not functions:
        raise ModeError("no Ritz functions given", item="functions", fix="give at least one function")
    names = [str(f) for f in functions] if names is None else [str(n) for n in names]
    p = 2 if kind.is_bending else 1
    funcs = [[sp.lambdify(x, sp.diff(f, x, k), "numpy") for k in range(4)] for f in functions]

    def raw(xv, deriv):
        return np.array([np.broadcast_to(np.asarray(f[deriv](xv), dtype=float), xv.shape) for f in funcs])

    xq, wq = gauss_panels(length, 16)
    stiff, inert = _section_arrays(section, kind, xq)
    Me = np.einsum("g,ig,jg->ij", wq * inert, raw(xq, 0), raw(xq, 0))
    for i in np.nonzero(np.diag(Me) == 0)[0]:
        raise ModeError(f"Ritz function {names[i]!r} is identically zero", item="functions", fix="remove it")
    xs = np.linspace(0.0, length, 401)
    kin, dyn = _end_residuals(raw, xs, length, pair)
    for key, res in kin.items():
        bad = np.nonzero(res > KINEMATIC_TOL)[0]
        if bad.size:
            i = int(bad[0])
            raise ModeError(f"Ritz function {names[i]!r} violates the kinematic condition "
                            f"{_condition_words(key, kind, ends)} (relative {res[i]:.1e})", item="functions",
                            fix="use functions that meet the kinematic conditions the joints hold")
    rigid_fn = _rigid_shapes(pair, kind, length, xq, wq * inert) if rigid else None
    r = 0 if rigid_fn is None else rigid_fn(xq, 0).shape[0]
    proj = np.zeros((len(funcs), r))
    if r:
        proj = np.einsum("g,ig,kg->ik", wq * inert, raw(xq, 0), rigid_fn(xq, 0))

    def plain(xv, deriv):
        out = raw(xv, deriv)
        return out - proj @ rigid_fn(xv, deriv) if r else out

    raw_norms = np.sqrt(np.diag(Me))
    Me = np.einsum("g,ig,jg->ij", wq * inert, plain(xq, 0), plain(xq, 0))
    Ke = np.einsum("g,ig,jg->ij", wq * stiff, plain(xq, p), plain(xq, p))
    cond = _check_independent(Me, names, raw_norms if r else None)
    coef = np.eye(len(funcs))
    lam, V = sla.eigh(Ke, Me)
    if orthonormalize:
        coef = V.T
        Me, Ke = np.eye(len(funcs)), np.diag(lam)

    def scalar(xv, deriv):
        return coef @ plain(xv, deriv)

    if orthonormalize:
        coef = coef * _sign_convention(scalar, length, len(funcs))[:, None]
    report = RitzReport(cond, kin, dyn)
    no_rigid = (lambda xv, deriv: np.zeros((0, xv.size)))
    ms = ModeSet(kind, pair, float(length), section, np.sqrt(np.maximum(lam, 0.0)), None, Me, Ke,
                 (FrameCondition(ReferenceFrame.NONE),), r, "ritz", scalar, rigid_fn or no_rigid, xq, wq,
                 ritz_report=report)
    if rigid:  # the frame of the conditions holds by construction: verified
        frames = declared_frames(pair, kind, length, r)
        ms = replace(ms, frames=frames)
        bad = [c for c in frames if frame_residual(ms, c) > 1e-9]
        if bad:
            raise ModeError(f"the Ritz set does not meet the {bad[0].frame.value} frame of its conditions",
                            item="functions", fix="report this: the projection should make it hold")
        return ms
    # without the projection a Ritz set meets only the frame conditions that hold numerically
    met = tuple(c for c in declared_frames(pair, kind, length, 0)
                if c.frame is not ReferenceFrame.PARTIAL_BUCKENS and frame_residual(ms, c) < 1e-10)
    return replace(ms, frames=met or (FrameCondition(ReferenceFrame.NONE),))


def _section_arrays(section, kind: DeformationKind, xq: np.ndarray):
    """Stiffness and inertia per length of ``kind`` at the points ``xq`` (a uniform or varying section)."""
    if isinstance(section, Section):
        section.check(kind)
        stiff, inert = section.stiffness_inertia(kind)
        return np.full(xq.shape, float(stiff)), np.full(xq.shape, float(inert))
    pairs = []
    for xv in xq:
        sec = section_at(section, float(xv))
        sec.check(kind)
        pairs.append(sec.stiffness_inertia(kind))
    arr = np.array(pairs, dtype=float)
    return arr[:, 0], arr[:, 1]


def _end_residuals(raw, xs: np.ndarray, length: float, pair):
    """Relative residuals of every end condition, per function: (kinematic, dynamic) dicts ``"x=..: dk"``."""
    kin, dyn = {}, {}
    for xe, bc in zip((0.0, float(length)), pair):
        for k in bc.zero_derivatives:
            top = np.abs(raw(xs, k)).max(axis=1)
            res = np.abs(raw(np.array([xe]), k)[:, 0]) / np.maximum(top, 1e-300)
            res[top < 1e-300] = 0.0
            key = f"x={xe:g}: d{k}"
            (kin if k in bc.kinematic_derivatives else dyn)[key] = res
    return kin, dyn


def _condition_words(key: str, kind: DeformationKind, ends) -> str:
    """``"x=0: d1"`` as words: ``w'(x) = 0 at x = 0`` (the kind's field, its derivative, the end)."""
    where, order = key.split(": d")
    field = {DeformationKind.AXIAL: "u", DeformationKind.TORSION: "theta"}.get(kind, "w")
    end = ends[0] if where.strip() == "x=0" else ends[1]
    return f"{field}{chr(39) * int(order)} = 0 at {end}"


def _check_independent(Me: np.ndarray, names, raw_norms=None) -> float:
    """Condition of the normalised Gram matrix; raises naming the first function that depends on those before it.

    ``raw_norms``: the functions' mass norms before the rigid modes were taken out (``None``: nothing
    taken out); a function keeping less than 1e-7 of its norm was a rigid motion.
    """
    d = np.sqrt(np.maximum(np.diag(Me), 0.0))
    r = raw_norms is not None
    for i in np.nonzero(d <= 1e-7 * raw_norms)[0] if r else ():
        raise ModeError(f"Ritz function {names[i]!r} is a rigid motion the conditions leave (nothing elastic "
                        "remains once the rigid modes are taken out)", item="functions",
                        fix="remove it: the body frame carries the rigid motions")
    G = Me / np.outer(d, d)
    for k in range(1, len(d) + 1):
        cond = float(np.linalg.cond(G[:k, :k]))
        if cond > GRAM_CONDITION_LIMIT:
            after = ", once the rigid modes are taken out" if r else ""
            raise ModeError(f"Ritz functions are not linearly independent: {names[k - 1]!r} is a combination of "
                            f"those before it{after} (Gram condition {cond:.1e})", item="functions",
                            fix="remove dependent functions")
    return cond


def _rigid_shapes(pair, kind: DeformationKind, length: float, xq: np.ndarray, mq: np.ndarray):
    """The rigid shapes of ``pair``, mass-orthonormal (Gram-Schmidt with the weights ``mq``); None if none.

    Returns ``shapes(x, deriv) -> (r, m)``.
    """
    polys = rigid_polynomials(pair, kind)
    if not polys:
        return None
    xi = sp.Symbol("xi", positive=True)          # the polynomials' variable, x / L: d^k/dx^k = L^-k d^k/dxi^k
    fns = [[sp.lambdify(xi, sp.diff(p, xi, k) / length**k, "numpy") for k in range(4)] for p in polys]

    def basis(xv, deriv):
        return np.array([np.broadcast_to(np.asarray(f[deriv](xv / length), dtype=float), xv.shape) for f in fns])

    B = basis(xq, 0)
    G = np.einsum("g,ig,jg->ij", mq, B, B)
    C = np.linalg.inv(np.linalg.cholesky(G))     # C G C^T = I: mass-orthonormal combinations

    def shapes(xv, deriv):
        return C @ basis(np.atleast_1d(np.asarray(xv, dtype=float)), deriv)

    return shapes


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
