"""Mode sets of beams: analytic, finite-element and user Ritz functions.

A :class:`ModeSet` holds ``n`` shapes of one :class:`DeformationKind` of a beam
on the body x axis, their modal mass and stiffness, the rigid (zero-frequency)
shapes the end conditions leave (reported apart, never among the elastic ones)
and the reference-frame conditions the shapes meet. Its 3-D fields follow
docs/architecture.md:

.. math:: \\Phi(x) = \\text{rows } (u_x, u_y, u_z),\\qquad
          \\Psi(x) = \\text{rows } (\\theta_x, \\theta_y, \\theta_z),\\qquad
          \\theta_z = u_y',\\ \\theta_y = -u_z' .
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from symflex.errors import ModeError
from symflex.flex import fem
from symflex.flex.analytic import analytic_modes, gauss_panels, rigid_polynomials
from symflex.flex.enums import AxialBC, BendingBC, DeformationKind, ReferenceFrame, bc_pair_name, parse_bc_pair
from symflex.flex.fem import MassQuadrature
from symflex.flex.frames import declared_frames, frame_residual
from symflex.flex.ritz import ritz_vectors
from symflex.flex.section import Section, SectionLike, section_at

#: Row of Phi (translation) and of Psi (rotation) a scalar field of each kind moves.
_FIELD_ROWS = {DeformationKind.AXIAL: (0, None, 0.0), DeformationKind.BENDING_Y: (1, 2, 1.0),
               DeformationKind.BENDING_Z: (2, 1, -1.0), DeformationKind.TORSION: (None, 0, 0.0)}
#: FE global DOF components of each kind: (displacement-like, slope-like).
_FE_COMPONENTS = {DeformationKind.AXIAL: (0, None), DeformationKind.BENDING_Y: (1, 5),
                  DeformationKind.BENDING_Z: (2, 4), DeformationKind.TORSION: (3, None)}


def scalar_to_fields(kind: DeformationKind, f0: np.ndarray, f1: np.ndarray):
    """Map a scalar field (values ``f0``, x-derivative ``f1``; shape (n, m)) to
    ``Phi, Psi`` of shape (n, 3, m)."""
    n, m = f0.shape
    phi = np.zeros((n, 3, m))
    psi = np.zeros((n, 3, m))
    trow, rrow, sign = _FIELD_ROWS[kind]
    if kind is DeformationKind.TORSION:
        psi[:, 0] = f0
    else:
        phi[:, trow] = f0
        if rrow is not None:
            psi[:, rrow] = sign * f1
    return phi, psi


@dataclass(frozen=True)
class ModeSet:
    """Shapes of one deformation kind of a beam ``0 <= x <= length``.

    Attributes
    ----------
    kind : DeformationKind
    bc : tuple or None
        End conditions ``(left, right)``; ``None`` for sets without them.
    length : float
    section : Section or callable
    omega : ndarray (n,)
        Circular frequencies (Ritz frequencies for non-eigen sets).
    beta_l : ndarray (n,) or None
        Roots of the characteristic equation (analytic sets).
    Me, Ke : ndarray (n, n)
        Modal mass and stiffness.
    frames : tuple of FrameCondition
        Reference conditions the elastic shapes meet.
    n_rigid : int
        Number of rigid shapes left by the end conditions.
    source : str
        ``"analytic"``, ``"fem"``, ``"ritz"`` or ``"craig-bampton"``.
    """

    kind: DeformationKind
    bc: tuple | None
    length: float
    section: SectionLike
    omega: np.ndarray
    beta_l: np.ndarray | None
    Me: np.ndarray
    Ke: np.ndarray
    frames: tuple
    n_rigid: int
    source: str
    scalar: Callable = field(repr=False)
    rigid_scalar: Callable = field(repr=False)
    quad_points: np.ndarray = field(repr=False, default=None)
    quad_weights: np.ndarray = field(repr=False, default=None)
    fe_model: object = field(repr=False, default=None)
    ritz_report: object = None

    @property
    def n(self) -> int:
        return len(self.omega)

    @property
    def frame(self) -> ReferenceFrame:
        """The first declared reference frame (``NONE`` if none is met)."""
        return self.frames[0].frame

    @property
    def bc_name(self) -> str:
        return bc_pair_name(self.bc) if self.bc else "none"

    def shapes(self, x, deriv: int = 0) -> np.ndarray:
        """Scalar elastic shapes (or ``deriv``-th derivative) at ``x``: (n, m)."""
        return self.scalar(np.atleast_1d(np.asarray(x, dtype=float)), deriv)

    def rigid_shapes(self, x, deriv: int = 0) -> np.ndarray:
        """Scalar mass-normalised rigid shapes at ``x``: (n_rigid, m)."""
        return self.rigid_scalar(np.atleast_1d(np.asarray(x, dtype=float)), deriv)

    def fields(self, x):
        """``Phi, Psi`` (n, 3, m) of the elastic shapes at axis points ``x``."""
        return scalar_to_fields(self.kind, self.shapes(x, 0), self.shapes(x, 1))

    def quadrature(self) -> MassQuadrature:
        """Mass quadrature of the beam with the elastic fields at its points.

        .. math:: m_g = w_g\\,\\rho A(x_g),\\qquad j_g = w_g\\,\\mathrm{diag}(\\rho I_p(x_g), 0, 0)

        (a line mass plus the polar inertia of the sections; Euler-Bernoulli
        neglects the rotary inertia of bending).
        """
        x, w = self.quad_points, self.quad_weights
        secs = [section_at(self.section, xi) for xi in x]
        m = w * np.array([s.rhoA for s in secs])
        j = np.zeros((x.size, 3, 3))
        j[:, 0, 0] = w * np.array([s.rhoIp for s in secs])
        phi, psi = self.fields(x)
        c = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
        return MassQuadrature(c, m, phi.transpose(2, 1, 0), psi.transpose(2, 1, 0), j)

    def rigid_quadrature_fields(self):
        """Rigid fields at the quadrature points: array (2, G, 3, r) of (Phi, Psi)."""
        x = self.quad_points
        phi, psi = scalar_to_fields(self.kind, self.rigid_shapes(x, 0), self.rigid_shapes(x, 1))
        return np.stack([phi.transpose(2, 1, 0), psi.transpose(2, 1, 0)])

    def verify_frames(self) -> dict:
        """Relative residual of every declared frame condition (should be round-off)."""
        return {c.describe(): frame_residual(self, c) for c in self.frames}


def _as_pair(bc_pair, kind: DeformationKind):
    if isinstance(bc_pair, str):
        return parse_bc_pair(bc_pair, kind)
    pair = tuple(bc_pair)
    enum_cls = BendingBC if kind.is_bending else AxialBC
    if len(pair) != 2 or not all(isinstance(b, enum_cls) for b in pair):
        raise ModeError(f"end conditions {bc_pair!r} do not fit {kind.value} modes", item="bc",
                        fix=f"give two {enum_cls.__name__} values or a string like 'pinned-free'")
    return pair


def modes_for_bc(length: float, section: SectionLike, bc_pair, n: int | None,
                 kind: DeformationKind = DeformationKind.BENDING_Y, fem: int | None = None, *,
                 omega_max: float | None = None, quadratic_axial: bool = False, method: str = "eigen",
                 interfaces=(), loads=(), nodes_at=()) -> ModeSet:
    """Elastic modes of a beam with end conditions ``bc_pair``.

    Parameters
    ----------
    length : float
    section : Section, or callable ``x -> Section`` (non-uniform; needs ``fem``)
    bc_pair : str ``"left-right"`` or a pair of enums
    n : int or None
        Number of elastic modes; with ``omega_max`` (rad/s) instead, all modes
        with :math:`\\omega < \\omega_{max}`.
    kind : DeformationKind
    fem : int or None
        Number of finite elements; ``None`` for the analytic solution.
    quadratic_axial : bool
        FE axial/torsion-free bars with a quadratic axial field.
    method : str
        ``"eigen"`` (default), ``"craig-bampton"`` or ``"eigen+static"``
        (:func:`symflex.flex.ritz.ritz_vectors`; FE only): ``n`` is then the
        number of fixed-interface modes or of eigenmodes, and the set adds
        the constraint modes of the kind's DOF at the ``interfaces`` (axis
        positions) that the end conditions leave free, or the attachment
        modes of the unit ``loads`` ``(x, order)`` (order 0: a force along the
        kind's displacement, 1: a moment about its rotation).
    nodes_at : sequence of float
        FE: axis positions that get a node (where a piecewise section changes).
    """
    pair = _as_pair(bc_pair, kind)
    if method != "eigen":
        if fem is None:
            raise ModeError(f"{method} modes are built on finite elements", item="fem",
                            fix="give fem=<number of elements> (fem_elements in a model file)")
        if n is None:
            raise ModeError(f"{method} modes need a number of modes", item="n", fix="give n")
    if n is None and omega_max is None:
        raise ModeError("neither a number of modes nor a frequency limit given", item="n",
                        fix="give n or omega_max")
    if n is not None and n < 0:
        raise ModeError(f"{n} modes requested", item="n", fix="ask for a non-negative number of modes")
    if fem is None:
        if not isinstance(section, Section):
            raise ModeError("a non-uniform section needs finite elements", item="section",
                            fix="give fem=<number of elements>")
        return _analytic_set(length, section, pair, n, kind, omega_max)
    return _fe_set(length, section, pair, n, kind, fem, omega_max, quadratic_axial, method, interfaces, loads,
                   nodes_at)


def _mesh_through(length: float, n_el: int, section, quadratic_axial: bool, points) -> fem.FrameMesh:
    """A line mesh of ``n_el`` equal elements with nodes added at the axis positions ``points``."""
    mesh = fem.line_mesh(length, n_el, section, quadratic_axial)
    x = mesh.coords[:, 0]
    extra = [float(p) for p in points if np.min(np.abs(x - p)) > 1e-9 * length]
    if not extra:
        return mesh
    x = np.unique(np.concatenate([x, extra]))
    coords = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    elements = np.column_stack([np.arange(len(x) - 1), np.arange(1, len(x))])
    return fem.FrameMesh(coords, elements, (mesh.sections[0],) * len(elements), quadratic_axial=quadratic_axial)


def _node_at(mesh, x: float) -> int:
    return int(np.argmin(np.abs(mesh.coords[:, 0] - x)))


def _analytic_set(length, section, pair, n, kind, omega_max) -> ModeSet:
    section.check(kind)
    stiff, inert = section.stiffness_inertia(kind)
    if n is None:
        n = 1
        while analytic_modes(pair, n, length, stiff, inert, kind).omega[-1] < omega_max:
            n *= 2
        am = analytic_modes(pair, n, length, stiff, inert, kind)
        n = int(np.sum(am.omega < omega_max))
    am = analytic_modes(pair, n, length, stiff, inert, kind)
    xq, wq = gauss_panels(length, int(np.ceil(max(am.beta_l.max(initial=1.0), 1.0) / np.pi)) + 4)
    omega = am.omega
    return ModeSet(kind, pair, float(length), section, omega, am.beta_l, np.eye(n), np.diag(omega**2),
                   declared_frames(pair, kind, length, len(am.rigid)), len(am.rigid), "analytic",
                   am.shapes, am.rigid_shapes, xq, wq)


def _kind_dofs(mesh, kind: DeformationKind, pair) -> np.ndarray:
    """Free DOF of a line mesh for one kind, after eliminating the end conditions."""
    comp, slope = _FE_COMPONENTS[kind]
    nn = mesh.n_nodes
    keep = {6 * i + comp for i in range(nn)}
    if slope is not None:
        keep |= {6 * i + slope for i in range(nn)}
    if kind is DeformationKind.AXIAL and mesh.quadratic_axial:
        keep |= set(range(6 * nn, mesh.n_dof))
    for node, bc in zip((0, nn - 1), pair):
        for order in bc.kinematic_derivatives:
            keep.discard(6 * node + (comp if order == 0 else slope))
    return np.array(sorted(keep))


def _sign_convention(scalar, length: float, n: int) -> np.ndarray:
    """Signs making the first non-vanishing derivative (orders 0 to 3) at x = L
    positive (the convention of the analytic shapes)."""
    xs = np.linspace(0.0, length, 201)
    signs = np.ones(n)
    ends = [scalar(np.array([length]), k)[:, 0] for k in range(4)]
    scales = [np.abs(scalar(xs, k)).max(axis=1, initial=0.0) for k in range(4)]
    for i in range(n):
        for k in range(4):
            if abs(ends[k][i]) > 1e-6 * scales[k][i]:
                signs[i] = np.sign(ends[k][i])
                break
    return signs


def _rigid_dof_vectors(mesh, kind, pair, M) -> np.ndarray:
    """Mass-orthonormal FE DOF vectors of the rigid polynomials of ``pair``."""
    import sympy as sp
    comp, slope = _FE_COMPONENTS[kind]
    L = mesh.coords[-1, 0]
    xi = sp.Symbol("xi", positive=True)
    vecs = []
    for poly in rigid_polynomials(pair, kind):
        f = sp.lambdify(xi, poly, "numpy")
        df = sp.lambdify(xi, sp.diff(poly, xi) / L, "numpy")
        v = np.zeros(mesh.n_dof)
        x = mesh.coords[:, 0]
        v[6 * np.arange(mesh.n_nodes) + comp] = np.broadcast_to(f(x / L), x.shape)
        if slope is not None:
            v[6 * np.arange(mesh.n_nodes) + slope] = (1.0 if slope == 5 else -1.0) * np.broadcast_to(df(x / L), x.shape)
        if kind is DeformationKind.AXIAL and mesh.quadratic_axial:
            xm = 0.5 * (x[:-1] + x[1:])
            v[6 * mesh.n_nodes:] = np.broadcast_to(f(xm / L), xm.shape)
        vecs.append(v)
    R = np.array(vecs).T
    for k in range(R.shape[1]):  # Gram-Schmidt in the mass inner product
        R[:, k] -= R[:, :k] @ (R[:, :k].T @ (M @ R[:, k]))
        R[:, k] /= np.sqrt(R[:, k] @ (M @ R[:, k]))
    return R


def _fe_set(length, section, pair, n, kind, n_el, omega_max, quadratic_axial, method="eigen", interfaces=(),
            loads=(), nodes_at=()) -> ModeSet:
    for xs in (0.0, 0.5 * length, length):
        section_at(section, xs).check(kind)
    mesh = _mesh_through(length, n_el, section, quadratic_axial and kind is DeformationKind.AXIAL,
                         list(interfaces) + [x for x, _ in loads] + list(nodes_at))
    K, M = fem.assemble(mesh)
    free = _kind_dofs(mesh, kind, pair)
    r = len(rigid_polynomials(pair, kind))
    Kf, Mf = K[free][:, free], M[free][:, free]
    want = len(free) if n is None else n + r
    if want > len(free):
        raise ModeError(f"{n} elastic modes requested but {n_el} elements give only {len(free) - r}",
                        item="n", fix=f"ask for at most {len(free) - r} modes or use more elements")
    # one elastic pair beyond the rigid ones even for n = 0 (an eigen+static set of static modes
    # only): the check below compares the rigid eigenvalues with the first elastic one
    lam, vec = fem.generalized_eigen(Kf, Mf, min(max(want, r + 1), len(free)))
    if r and len(lam) > r and lam[r - 1] > 1e-3 * abs(lam[r]):  # round-off of fine meshes is ~eps N^4
        raise ModeError("rigid modes of the FE model are not at zero frequency", item="fem",
                        fix="check the section data")
    lam, vec = lam[:want], vec[:, :want]
    full = np.zeros((mesh.n_dof, want))
    full[free] = vec
    rigid_v, elastic_v = full[:, :r], full[:, r:]
    if r:
        # The computed null space is only accurate to ~sqrt(eps); the rigid
        # polynomials (degree <= 1) are exact FE fields, so use them and
        # M-orthogonalise the elastic vectors against them.
        rigid_v = _rigid_dof_vectors(mesh, kind, pair, M)
        elastic_v = elastic_v - rigid_v @ (rigid_v.T @ (M @ elastic_v))
        elastic_v = elastic_v / np.sqrt(np.einsum("ik,ik->k", elastic_v, M @ elastic_v))
    omega = np.sqrt(np.maximum(lam[r:], 0.0))
    if n is None:
        sel = omega < omega_max
        omega, elastic_v = omega[sel], elastic_v[:, sel]
    if method != "eigen":
        elastic_v, omega = _ritz_set(mesh, kind, free, Kf, Mf, rigid_v, method, n, interfaces, loads)
    comp = {DeformationKind.AXIAL: ("u", 0), DeformationKind.BENDING_Y: ("u", 1),
            DeformationKind.BENDING_Z: ("u", 2), DeformationKind.TORSION: ("t", 0)}[kind]

    def scalar_from(vectors):
        def evaluate(x, deriv):
            if vectors.shape[1] == 0:
                return np.zeros((0, x.size))
            if comp[0] == "t" and deriv > 1:
                return np.zeros((vectors.shape[1], x.size))
            u, th = fem.evaluate_line_field(mesh, vectors, x, deriv)
            return (u if comp[0] == "u" else th)[:, comp[1], :]
        return evaluate

    elastic_v = elastic_v * _sign_convention(scalar_from(elastic_v), length, elastic_v.shape[1])
    t, w = np.polynomial.legendre.leggauss(5)
    nodes = mesh.coords[:, 0]
    h = np.diff(nodes)
    xq = (nodes[:-1, None] + 0.5 * h[:, None] * (1 + t[None, :])).ravel()
    wq = (0.5 * h[:, None] * w[None, :]).ravel()
    beta_l = None
    if isinstance(section, Section):
        # equivalent roots of the uniform member: omega = (bL)^p / L^p sqrt(E/mu)
        stiff, inert = section.stiffness_inertia(kind)
        power = 2 if kind.is_bending else 1
        beta_l = (omega * np.sqrt(inert / stiff)) ** (1.0 / power) * length
    ms = ModeSet(kind, pair, float(length), section, omega, beta_l if method == "eigen" else None,
                 np.eye(len(omega)), np.diag(omega**2), declared_frames(pair, kind, length, r), r,
                 "fem" if method == "eigen" else method, scalar_from(elastic_v), scalar_from(rigid_v), xq, wq,
                 fe_model=(mesh, elastic_v, rigid_v))
    if method != "eigen":  # the set meets the frames of its conditions: checked, as for user Ritz functions
        bad = [c for c in ms.frames if frame_residual(ms, c) > 1e-9]
        if bad:
            raise ModeError(f"the {method} set does not meet the {bad[0].frame.value} frame", item="modes",
                            fix="report this: the conditions should hold by construction")
    return ms


def _ritz_set(mesh, kind, free, Kf, Mf, rigid_v, method, n, interfaces, loads):
    """Craig-Bampton or eigen+static vectors (full DOF) of one kind of a line mesh."""
    comp, slope = _FE_COMPONENTS[kind]
    where = {int(d): i for i, d in enumerate(free)}
    boundary = []
    for x in interfaces:
        node = _node_at(mesh, x)
        boundary += [where[d] for d in (6 * node + comp, None if slope is None else 6 * node + slope)
                     if d is not None and d in where]
    F = np.zeros((len(free), len(loads)))
    for j, (x, order) in enumerate(loads):
        d = 6 * _node_at(mesh, x) + (comp if order == 0 or slope is None else slope)
        if d in where:
            F[where[d], j] = 1.0
    rigid_f = rigid_v[free]
    V, omega = ritz_vectors(Kf, Mf, rigid_f, method, n, boundary=boundary, loads=F)
    full = np.zeros((mesh.n_dof, V.shape[1]))
    full[free] = V
    return full, omega
