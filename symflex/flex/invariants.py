"""Body data: what the equations of motion need of a body, whatever it came from.

:class:`BodyData` is the one type :mod:`symflex.eom` reads: a rigid body
(:meth:`BodyData.rigid`), an analytic or FE beam
(:func:`symflex.pipeline.beam_body_data`) and an FE structure
(:func:`symflex.flex.structure.structure_invariants`) all become one. Its
optional foreshortening data (``stiffening``) and mode fields (``modesets``)
are for beams whose stiffening or sampled points are asked for.

With :math:`S(c) = [c, \\Phi(c)]` (3 x (n+1)) and :math:`z = (1, \\eta)`
(docs/architecture.md):

.. math:: m = \\int dm,\\quad F = \\int S\\,dm,\\quad
          P_{ijab} = \\int S_{ia} S_{jb}\\,dm,\\quad
          M_{e,kl} = \\sum_i P_{i i, k+1, l+1} + J^{rot}_{3+k, 3+l} .

All integrals are evaluated on a :class:`~symflex.flex.fem.MassQuadrature`:
composite Gauss rules for analytic shapes (checked against a rule twice as
fine), element Gauss points for own FE models (reproduces the consistent mass),
nodal (row-sum lumped) masses for imported FE structures.

``J_rot`` (optional) is the rotary inertia of the sections, which a line mass
does not carry: with :math:`\\hat\\Psi = [I_3, \\Psi]` and the section inertia
per length :math:`j(x)` (polar :math:`\\rho I_p` about the beam axis),

.. math:: J^{rot} = \\int \\hat\\Psi^T j\\,\\hat\\Psi\\,dx
          \\quad (3+n) \\times (3+n),

the kinetic energy :math:`\\tfrac12 (\\omega, \\dot\\eta)^T J^{rot} (\\omega, \\dot\\eta)`
of the section rotations. Torsion modes get their modal mass from it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from symflex.atomic import atomic_open
from symflex.errors import ModeError
from symflex.flex.analytic import gauss_panels
from symflex.flex.enums import DeformationKind
from symflex.flex.fem import MassQuadrature, fe_mass_quadrature
from symflex.flex.stiffening import StiffeningInvariants, foreshortening_G


@dataclass(frozen=True)
class NodeShapes:
    """A named node (joint attachment point): position and shapes there.

    Attributes
    ----------
    c : ndarray (3,)
    Phi : ndarray (3, n)   translation shapes
    Psi : ndarray (3, n)   rotation shapes
    """

    c: np.ndarray
    Phi: np.ndarray
    Psi: np.ndarray


@dataclass(frozen=True)
class BodyData:
    """Mass moments, modal matrices and node shapes of one body (see module docstring).

    Attributes
    ----------
    mass : float
    F : ndarray (3, n+1)
    P : ndarray (3, 3, n+1, n+1)
    Me, Ke, De : ndarray (n, n)
    omega : ndarray (n,)
    nodes : dict of str -> NodeShapes
    J_rot : ndarray (3+n, 3+n) or None
        Section rotary inertia (polar inertia of beam sections), not part of ``P``.
    frame : str
        Reference frame(s) the modes meet, e.g. ``"buckens"``.
    quadrature_error : float
        Relative change of ``P`` with a rule twice as fine (0 when not checked).
    """

    mass: float
    F: np.ndarray
    P: np.ndarray
    Me: np.ndarray
    Ke: np.ndarray
    De: np.ndarray
    omega: np.ndarray
    nodes: dict = field(default_factory=dict)
    J_rot: np.ndarray | None = None
    frame: str = "none"
    quadrature_error: float = 0.0
    stiffening: StiffeningInvariants | None = field(default=None, repr=False)
    modesets: tuple = field(default=(), repr=False, compare=False)

    def shape_samples(self, x) -> tuple:
        r"""``(x, Phi)`` with Phi (N, 3, n): the translational field at axis points ``x`` of a beam.

        With stiffening, ``(x, Phi, G)`` with the foreshortening matrices G (N, n, n):
        the axial displacement there is :math:`-\tfrac12 \eta^T G \eta`.
        Needs the mode sets the data were computed from (``modesets``).
        """
        if not self.modesets and self.n:
            raise ModeError("these body data keep no mode fields to sample", item="shape_samples",
                            fix="compute them with symflex.pipeline.beam_body_data")
        x = np.atleast_1d(np.asarray(x, float))
        Phi = beam_fields(self.modesets, x)[0].transpose(2, 0, 1)
        if self.stiffening is None:
            return x, Phi
        G = np.stack([foreshortening_G(lambda xs: beam_fields(self.modesets, xs), self.stiffening.anchor, float(xi))
                      for xi in x])
        return x, Phi, G

    def axis_samples(self, count: int) -> tuple | None:
        """:meth:`shape_samples` at ``count`` equally spaced points along a beam's axis, or None
        for body data that keep no beam fields (rigid bodies, FE bodies)."""
        if not self.modesets or count <= 0:
            return None
        return self.shape_samples(np.linspace(0.0, self.modesets[0].length, int(count)))

    @property
    def n(self) -> int:
        return self.F.shape[1] - 1

    @property
    def com(self) -> np.ndarray:
        """Centre of mass :math:`d_C = F_{:,0}/m`."""
        return self.F[:, 0] / self.mass

    @property
    def inertia_origin(self) -> np.ndarray:
        """Inertia tensor about the body origin (undeformed), incl. ``J_rot``.

        .. math:: J_o = \\mathrm{tr}(P_{00}) I - P_{00} + J^{rot}_{0:3,0:3}
        """
        P00 = self.P[:, :, 0, 0]
        J = np.trace(P00) * np.eye(3) - P00
        return J + (self.J_rot[:3, :3] if self.J_rot is not None else 0.0)

    @classmethod
    def rigid(cls, mass: float, com, inertia, points: dict | None = None, *,
              about: str = "com") -> "BodyData":
        """Invariants of a rigid body (n = 0).

        .. math:: F_{:,0} = m\\,d_C,\\qquad P_{:,:,0,0} = \\int c\\,c^T dm
                  = \\tfrac12 \\mathrm{tr}(J_o) I - J_o,\\qquad
                  J_o = J_C + m(d_C^T d_C I - d_C d_C^T)

        Parameters
        ----------
        mass : float
        com : (3,) centre of mass in the body frame
        inertia : (3, 3) inertia tensor, about the centre of mass (``about="com"``,
            default) or about the body origin (``about="origin"``)
        points : dict of name -> (3,) positions of named nodes
        """
        if not (np.isfinite(mass) and mass > 0):
            raise ModeError(f"mass = {mass} must be positive", item="mass", fix="give a positive mass")
        d = np.asarray(com, dtype=float).reshape(3)
        J = np.asarray(inertia, dtype=float).reshape(3, 3)
        if about == "com":
            J = J + mass * (d @ d * np.eye(3) - np.outer(d, d))
        elif about != "origin":
            raise ModeError(f"unknown inertia reference '{about}'", item="about", fix="use 'com' or 'origin'")
        P = np.zeros((3, 3, 1, 1))
        P[:, :, 0, 0] = 0.5 * np.trace(J) * np.eye(3) - J
        nodes = {k: NodeShapes(np.asarray(v, dtype=float).reshape(3), np.zeros((3, 0)), np.zeros((3, 0)))
                 for k, v in (points or {}).items()}
        z = np.zeros((0, 0))
        return cls(float(mass), (mass * d).reshape(3, 1), P, z, z, z, np.zeros(0), nodes, None, "rigid")

    @classmethod
    def from_quadrature(cls, q: MassQuadrature, Ke, omega, nodes: dict, *, De=None,
                        frame: str = "none", quadrature_error: float = 0.0) -> "BodyData":
        """Integrate the mass moments on a quadrature (see module docstring)."""
        n = q.phi.shape[2]
        S = np.concatenate([q.c[:, :, None], q.phi], axis=2)            # (G, 3, n+1)
        F = np.einsum("g,gia->ia", q.m, S)
        P = np.einsum("g,gia,gjb->ijab", q.m, S, S)
        J_rot = None
        if q.j is not None and np.abs(q.j).max(initial=0.0) > 0:
            hat = np.concatenate([np.broadcast_to(np.eye(3), (len(q.m), 3, 3)), q.psi], axis=2)
            J_rot = np.einsum("gia,gij,gjb->ab", hat, q.j, hat)
        Me = np.einsum("iikl->kl", P[:, :, 1:, 1:]) + (J_rot[3:, 3:] if J_rot is not None else 0.0)
        Ke = np.asarray(Ke, dtype=float).reshape(n, n)
        De = np.zeros((n, n)) if De is None else np.asarray(De, dtype=float)
        return cls(float(q.m.sum()), F, P, Me, Ke, De, np.asarray(omega, dtype=float), dict(nodes),
                   J_rot, frame, quadrature_error)

    def with_damping(self, *, ratio=None, rayleigh=None) -> "BodyData":
        """Return a copy with modal damping, see :func:`modal_damping`."""
        return replace(self, De=modal_damping(self.Me, self.Ke, ratio=ratio, rayleigh=rayleigh))

    # ------------------------------------------------------------- persistence
    def to_arrays(self) -> dict:
        out = {"mass": np.array(self.mass), "F": self.F, "P": self.P, "Me": self.Me, "Ke": self.Ke,
               "De": self.De, "omega": self.omega, "frame": np.array(self.frame),
               "quadrature_error": np.array(self.quadrature_error),
               "node_names": np.array(sorted(self.nodes), dtype=str)}
        if self.J_rot is not None:
            out["J_rot"] = self.J_rot
        for k in sorted(self.nodes):
            out[f"node_{k}_c"], out[f"node_{k}_Phi"], out[f"node_{k}_Psi"] = (
                self.nodes[k].c, self.nodes[k].Phi, self.nodes[k].Psi)
        return out

    def save(self, path) -> Path:
        """Write ``.npz`` or ``.json`` (by suffix), atomically (temp file, rename)."""
        path = Path(path)
        arrays = self.to_arrays()
        if path.suffix not in (".json", ".npz"):
            raise ModeError(f"unknown invariants file type '{path.suffix}'", item=str(path),
                            fix="use .npz or .json")
        with atomic_open(path, "wb") as fh:
            if path.suffix == ".json":
                fh.write(json.dumps({k: np.asarray(v).tolist() for k, v in arrays.items()}).encode())
            else:
                np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path) -> "BodyData":
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if path.suffix == ".json":
            raw = {k: np.asarray(v) for k, v in json.loads(path.read_text()).items()}
        else:
            with np.load(path, allow_pickle=False) as data:
                raw = {k: data[k] for k in data.files}
        n = raw["F"].shape[1] - 1

        def mat(key, shape):
            return np.asarray(raw[key], dtype=float).reshape(shape)

        nodes = {str(k): NodeShapes(mat(f"node_{k}_c", (3,)), mat(f"node_{k}_Phi", (3, n)),
                                    mat(f"node_{k}_Psi", (3, n))) for k in np.atleast_1d(raw["node_names"])}
        return cls(float(raw["mass"]), mat("F", (3, n + 1)), mat("P", (3, 3, n + 1, n + 1)),
                   mat("Me", (n, n)), mat("Ke", (n, n)), mat("De", (n, n)), mat("omega", (n,)), nodes,
                   mat("J_rot", (n + 3, n + 3)) if "J_rot" in raw else None, str(raw["frame"]),
                   float(raw["quadrature_error"]))


def modal_damping(Me, Ke, *, ratio=None, rayleigh=None) -> np.ndarray:
    """Modal damping matrix by modal ratio(s) or Rayleigh coefficients.

    .. math:: D_e = M_e V\\,\\mathrm{diag}(2\\zeta_k\\omega_k)\\,V^T M_e
              \\quad\\text{or}\\quad D_e = \\alpha M_e + \\beta K_e ,

    with :math:`K_e V = M_e V \\Omega^2`, :math:`V^T M_e V = I` (for
    mass-normalised modes :math:`D_e = \\mathrm{diag}(2\\zeta_k\\omega_k)`).
    """
    Me = np.asarray(Me, dtype=float)
    Ke = np.asarray(Ke, dtype=float)
    if (ratio is None) == (rayleigh is None):
        raise ModeError("give exactly one of a damping ratio or Rayleigh coefficients", item="damping",
                        fix="use ratio=... or rayleigh=(alpha, beta)")
    if rayleigh is not None:
        alpha, beta = rayleigh
        return alpha * Me + beta * Ke
    if Me.size == 0:
        return np.zeros((0, 0))
    lam, V = sla.eigh(Ke, Me)
    zeta = np.broadcast_to(np.asarray(ratio, dtype=float), lam.shape)
    if np.any(zeta < 0):
        raise ModeError("negative damping ratio", item="damping", fix="give ratios >= 0")
    W = Me @ V
    return W @ np.diag(2.0 * zeta * np.sqrt(np.maximum(lam, 0.0))) @ W.T


def combined_fields(modesets, x):
    """Phi, Psi of several mode sets of one beam side by side: arrays (n, 3, m)."""
    phis, psis = zip(*(ms.fields(x) for ms in modesets))
    return np.concatenate(phis, axis=0), np.concatenate(psis, axis=0)


def beam_fields(modesets, x) -> tuple[np.ndarray, np.ndarray]:
    """Phi, Psi of all mode sets side by side in the equations' layout: arrays (3, n, m)."""
    if not modesets:
        m = np.atleast_1d(x).size
        return np.zeros((3, 0, m)), np.zeros((3, 0, m))
    phi, psi = combined_fields(modesets, x)          # (n, 3, m)
    return phi.transpose(1, 0, 2), psi.transpose(1, 0, 2)


def beam_bending(modesets, x) -> tuple[np.ndarray, np.ndarray]:
    r"""Slopes :math:`(u_y', u_z')` and curvatures :math:`(u_y'', u_z'')` of all modes: arrays (2, n, m).

    Columns in the order of :func:`beam_fields`; modes of other kinds (axial,
    torsion) have zero columns.
    """
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    rows = {DeformationKind.BENDING_Y: 0, DeformationKind.BENDING_Z: 1}
    n = sum(ms.n for ms in modesets)
    slopes, curvatures = np.zeros((2, n, xs.size)), np.zeros((2, n, xs.size))
    k = 0
    for ms in modesets:
        if ms.kind in rows:
            slopes[rows[ms.kind], k:k + ms.n] = ms.shapes(xs, 1)
            curvatures[rows[ms.kind], k:k + ms.n] = ms.shapes(xs, 2)
        k += ms.n
    return slopes, curvatures


def invariants_from_beam(modeset, points: dict, *, damping_ratio=None, rayleigh=None,
                         check_quadrature: bool = True) -> BodyData:
    """Invariants of a beam on the body x axis from one or several mode sets.

    Parameters
    ----------
    modeset : ModeSet or sequence of ModeSet
        Sets of the same beam (e.g. bending y, bending z, axial, torsion); their
        modes are concatenated in the given order.
    points : dict of name -> x
        Named nodes on the axis: :math:`c = (x, 0, 0)`.
    damping_ratio, rayleigh : modal damping (see :func:`modal_damping`), default none.
    check_quadrature : bool
        For analytic shapes, also integrate with a rule of twice the panels and
        store the relative change of ``P`` in ``quadrature_error``.
    """
    sets = [modeset] if hasattr(modeset, "fields") else list(modeset)
    L = sets[0].length
    if any(abs(s.length - L) > 1e-12 * L for s in sets):
        raise ModeError("mode sets of different beam lengths combined", item="modeset",
                        fix="combine sets of one beam")
    fe_sets = [s for s in sets if s.fe_model is not None]
    base = max(fe_sets or sets, key=lambda s: s.quad_points.size)

    def quadrature(xq, wq):
        proto = replace(base, quad_points=xq, quad_weights=wq).quadrature()
        phi, psi = combined_fields(sets, xq)
        return MassQuadrature(proto.c, proto.m, phi.transpose(2, 1, 0), psi.transpose(2, 1, 0), proto.j)

    q = quadrature(base.quad_points, base.quad_weights)
    Ke = _block_diag([s.Ke for s in sets])
    omega = np.concatenate([s.omega for s in sets])
    nodes = {}
    for name, x in points.items():
        if not (0.0 <= x <= L):
            raise ModeError(f"node '{name}' at x = {x} is outside the beam [0, {L}]", item=f"points.{name}",
                            fix="give points on the beam axis")
        phi, psi = combined_fields(sets, [x])
        nodes[name] = NodeShapes(np.array([x, 0.0, 0.0]), phi[:, :, 0].T, psi[:, :, 0].T)
    frame = "+".join(s.frame.value for s in sets)
    inv = BodyData.from_quadrature(q, Ke, omega, nodes, frame=frame)
    if check_quadrature and not fe_sets:
        panels = base.quad_points.size // 16
        fine = BodyData.from_quadrature(quadrature(*gauss_panels(L, 2 * panels)), Ke, omega, nodes)
        err = float(np.abs(fine.P - inv.P).max() / max(np.abs(fine.P).max(), 1e-300))
        inv = BodyData.from_quadrature(q, Ke, omega, nodes, frame=frame, quadrature_error=err)
    if damping_ratio is not None or rayleigh is not None:
        inv = inv.with_damping(ratio=damping_ratio, rayleigh=rayleigh)
    return inv


def invariants_from_fe(mesh, vectors, Ke, omega, nodes: dict, *, frame: str = "none",
                       damping_ratio=None, rayleigh=None, origin=None) -> BodyData:
    """Invariants of an own FE frame model by element quadrature (consistent mass).

    Parameters
    ----------
    mesh : FrameMesh
    vectors : (n_dof, n) shape vectors (global DOF numbering of ``mesh``)
    Ke, omega : modal stiffness and frequencies
    nodes : dict of name -> node index of the mesh
    origin : (3,) body-frame origin in mesh coordinates (default: 0)
    """
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=float)
    q = fe_mass_quadrature(mesh, vectors)
    q = MassQuadrature(q.c - o, q.m, q.phi, q.psi, q.j)
    named = {name: NodeShapes(mesh.coords[i] - o, vectors[6 * i:6 * i + 3], vectors[6 * i + 3:6 * i + 6])
             for name, i in nodes.items()}
    inv = BodyData.from_quadrature(q, Ke, omega, named, frame=frame)
    if damping_ratio is not None or rayleigh is not None:
        inv = inv.with_damping(ratio=damping_ratio, rayleigh=rayleigh)
    return inv


def _block_diag(blocks) -> np.ndarray:
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    k = 0
    for b in blocks:
        out[k:k + b.shape[0], k:k + b.shape[0]] = b
        k += b.shape[0]
    return out
