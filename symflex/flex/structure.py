"""FE structures from elsewhere: mass and stiffness matrices with nodes and a DOF map.

Files: a ``.npz`` with arrays ``K, M`` (dense, or COO triplets ``K_row, K_col,
K_val`` and ``M_*``), ``node_ids``, ``coords`` (N x 3), ``dof_node``,
``dof_comp`` (component 0..5 = ux, uy, uz, rx, ry, rz of every global DOF) and
``set_<name>`` node sets; or a ``structure.json`` manifest naming Matrix
Market files (``"K": "K.mtx"``) with the same data as lists.

Joints attach at interfaces: a node set tied to a master point (RBE2-like,
rigid spider). A slave node :math:`s` follows the master :math:`m`,

.. math:: u_s = u_m + \\theta_m \\times (x_s - x_m),\\qquad \\theta_s = \\theta_m ,

and the master DOF, in joint axes, that the joint does not free are eliminated:
the joint's DOF give the conditions at that interface (Heckmann 2010, "Boundary
Conditions II: FEM structures").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.sparse as sps

from symflex.atomic import atomic_open
from symflex.errors import ModeError
from symflex.flex import fem
from symflex.flex.fem import MassQuadrature
from symflex.flex.invariants import BodyData, NodeShapes
from symflex.model.kinds import JointKind


@dataclass(frozen=True)
class FEStructure:
    """Mass and stiffness of an FE model with its nodes and DOF map."""

    K: sps.csr_matrix
    M: sps.csr_matrix
    node_ids: np.ndarray
    coords: np.ndarray
    dof_node: np.ndarray
    dof_comp: np.ndarray
    node_sets: dict = field(default_factory=dict)

    def node_index(self, node_id: int) -> int:
        hit = np.nonzero(self.node_ids == node_id)[0]
        if hit.size == 0:
            raise ModeError(f"unknown node {node_id}", item=f"node {node_id}", fix="use a node id of the structure")
        return int(hit[0])

    def dof(self, node_id: int, comp: int) -> int | None:
        hit = np.nonzero((self.dof_node == node_id) & (self.dof_comp == comp))[0]
        return int(hit[0]) if hit.size else None

    def rigid_fields(self, origin=np.zeros(3)) -> np.ndarray:
        """Six rigid fields (translations, rotations about ``origin``) as DOF vectors.

        .. math:: u = a + \\alpha \\times (x - x_o),\\qquad \\theta = \\alpha
        """
        R = np.zeros((len(self.dof_node), 6))
        pos = self.coords[[self.node_index(n) for n in self.dof_node]] - origin
        for k in range(6):
            e = np.zeros(3); e[k % 3] = 1.0
            if k < 3:
                vals = np.where(self.dof_comp < 3, e[np.minimum(self.dof_comp, 2)], 0.0)
            else:
                rot = np.cross(e, pos)
                vals = np.where(self.dof_comp < 3, rot[np.arange(len(pos)), np.minimum(self.dof_comp, 2)],
                                e[np.clip(self.dof_comp - 3, 0, 2)])
            R[:, k] = vals
        return R


def structure_from_mesh(mesh: fem.FrameMesh, node_sets: dict | None = None) -> FEStructure:
    """Own FE frame model as an :class:`FEStructure` (node ids 1..N)."""
    K, M = fem.assemble(mesh)
    if mesh.quadratic_axial:
        raise ModeError("export needs node DOF only", item="mesh", fix="use linear axial elements")
    ids = np.arange(1, mesh.n_nodes + 1)
    return FEStructure(K, M, ids, mesh.coords.copy(), np.repeat(ids, 6), np.tile(np.arange(6), mesh.n_nodes),
                       {k: tuple(int(i) for i in v) for k, v in (node_sets or {}).items()})


def _atomic_write(path: Path, writer) -> None:
    """Write through ``writer(file_object)`` atomically (see :func:`symflex.atomic.atomic_open`)."""
    with atomic_open(path, "wb") as fh:
        writer(fh)


def save_structure(st: FEStructure, path) -> Path:
    """Write ``<dir>/structure.json`` + ``K.mtx``, ``M.mtx`` (path is a directory
    or a ``.json`` file) or one ``.npz`` file."""
    path = Path(path)
    if path.suffix == ".npz":
        arrays = {"K_row": sps.coo_matrix(st.K).row, "K_col": sps.coo_matrix(st.K).col,
                  "K_val": sps.coo_matrix(st.K).data, "M_row": sps.coo_matrix(st.M).row,
                  "M_col": sps.coo_matrix(st.M).col, "M_val": sps.coo_matrix(st.M).data,
                  "node_ids": st.node_ids, "coords": st.coords, "dof_node": st.dof_node, "dof_comp": st.dof_comp}
        arrays.update({f"set_{k}": np.array(v) for k, v in st.node_sets.items()})
        _atomic_write(path, lambda fh: np.savez(fh, **arrays))
        return path
    directory = path.parent if path.suffix == ".json" else path
    directory.mkdir(parents=True, exist_ok=True)
    manifest = directory / (path.name if path.suffix == ".json" else "structure.json")
    for name, mat in (("K", st.K), ("M", st.M)):
        _atomic_write(directory / f"{name}.mtx",
                      lambda fh, mat=mat: sio.mmwrite(fh, sps.coo_matrix(mat), symmetry="symmetric"))
    data = {"K": "K.mtx", "M": "M.mtx",
            "nodes": {str(int(i)): [float(v) for v in c] for i, c in zip(st.node_ids, st.coords)},
            "dofs": [[int(n), int(c)] for n, c in zip(st.dof_node, st.dof_comp)],
            "node_sets": {k: list(v) for k, v in st.node_sets.items()}}
    _atomic_write(manifest, lambda fh: fh.write(json.dumps(data, indent=1).encode()))
    return manifest


def load_structure(path) -> FEStructure:
    """Read a structure written by :func:`save_structure` (or by another FE code
    in the same layout); malformed input raises :class:`ModeError` naming the file."""
    path = Path(path)
    if path.is_dir():
        path = path / "structure.json"
    try:
        if path.suffix == ".npz":
            with np.load(path) as d:
                def mat(name):
                    if name in d.files:
                        return sps.csr_matrix(d[name])
                    n = len(d["dof_node"])
                    A = sps.coo_matrix((d[f"{name}_val"], (d[f"{name}_row"], d[f"{name}_col"])), shape=(n, n))
                    return sps.csr_matrix(A)
                K, M = mat("K"), mat("M")
                ids, coords = d["node_ids"].astype(int), d["coords"].astype(float)
                dof_node, dof_comp = d["dof_node"].astype(int), d["dof_comp"].astype(int)
                sets = {k[4:]: tuple(int(i) for i in d[k]) for k in d.files if k.startswith("set_")}
        else:
            data = json.loads(path.read_text())
            K = sps.csr_matrix(sio.mmread(path.parent / data["K"]))
            M = sps.csr_matrix(sio.mmread(path.parent / data["M"]))
            ids = np.array([int(k) for k in data["nodes"]])
            coords = np.array([data["nodes"][k] for k in data["nodes"]], dtype=float)
            dofs = np.array(data["dofs"], dtype=int)
            dof_node, dof_comp = dofs[:, 0], dofs[:, 1]
            sets = {k: tuple(int(i) for i in v) for k, v in data.get("node_sets", {}).items()}
    except (OSError, KeyError, ValueError) as err:
        raise ModeError(f"cannot read FE structure ({err})", source=str(path), item="structure",
                        fix="give K, M, nodes and the DOF map as documented") from None
    n = len(dof_node)
    if K.shape != (n, n) or M.shape != (n, n):
        raise ModeError(f"K {K.shape} and M {M.shape} do not match {n} DOF", source=str(path), item="K, M",
                        fix="write one DOF map entry per matrix row")
    missing = set(dof_node.tolist()) - set(ids.tolist())
    if missing:
        raise ModeError(f"DOF map names unknown nodes {sorted(missing)[:5]}", source=str(path), item="dofs",
                        fix="list every node in 'nodes'")
    return FEStructure(K, M, ids, coords, dof_node, dof_comp, sets)


@dataclass(frozen=True)
class Interface:
    """A joint attachment: nodes tied rigidly (RBE2) to a master point.

    Attributes
    ----------
    name : str
    nodes : tuple of node ids, or the name of a node set
    master : (3,) or None
        Master point (default: centroid of the nodes).
    joint : JointKind or None
        The joint there; its free directions stay free, the others are held.
        ``None`` leaves all six master DOF free.
    axes : (3, 3) or None
        Joint axes (rows x, y, z) in structure coordinates; default identity.
    """

    name: str
    nodes: tuple | str
    master: tuple | None = None
    joint: JointKind | None = None
    axes: np.ndarray | None = None

    def held_components(self) -> list[int]:
        """Master DOF (joint axes; 0..2 translations, 3..5 rotations) the joint holds."""
        if self.joint is None:
            return []
        free = set(self.joint.free_translations) | {3 + r for r in self.joint.free_rotations}
        return [k for k in range(6) if k not in free]


@dataclass(frozen=True)
class StructureModes:
    """Modes of a structure with its interfaces (full-DOF vectors, M-orthonormal)."""

    structure: FEStructure
    interfaces: tuple
    masters: dict
    omega: np.ndarray
    vectors: np.ndarray
    rigid: np.ndarray
    master_shapes: dict
    frame: str

    @property
    def n(self) -> int:
        return len(self.omega)

    def frame_residuals(self) -> dict:
        """Exact (consistent-mass) Buckens moments and master motions of the elastic modes.

        .. math:: r_{Ct} = \\max |R_t^T M \\phi| / \\sqrt{m},\\quad
                  r_{Cr} = \\max |R_r^T M \\phi| / \\sqrt{J_{max}}
        """
        st = self.structure
        R = st.rigid_fields(self.structure.coords.mean(axis=0))
        G = R.T @ (st.M @ self.vectors)
        RM = R.T @ (st.M @ R)
        out = {"Ct": float(np.abs(G[:3]).max(initial=0) / np.sqrt(RM[0, 0])),
               "Cr": float(np.abs(G[3:]).max(initial=0) / np.sqrt(np.linalg.eigvalsh(RM[3:, 3:]).max()))}
        for itf in self.interfaces:
            Phi, Psi, held = self.master_shapes[itf.name]
            A = np.eye(3) if itf.axes is None else np.asarray(itf.axes, dtype=float)
            full = np.vstack([A @ Phi, A @ Psi])
            out[f"held@{itf.name}"] = float(np.abs(full[held]).max(initial=0.0))
        return out


def _tie_matrix(st: FEStructure, interfaces):
    """Transformation T: full DOF = T @ reduced, with master DOF in joint axes."""
    n = len(st.dof_node)
    dependent = {}
    masters = {}
    for itf in interfaces:
        ids = st.node_sets[itf.nodes] if isinstance(itf.nodes, str) else tuple(itf.nodes)
        if not ids:
            raise ModeError(f"interface '{itf.name}' has no nodes", item=f"interface {itf.name}",
                            fix="give nodes or a node set")
        pts = st.coords[[st.node_index(i) for i in ids]]
        xm = pts.mean(axis=0) if itf.master is None else np.asarray(itf.master, dtype=float)
        A = np.eye(3) if itf.axes is None else np.asarray(itf.axes, dtype=float)
        masters[itf.name] = (xm, A, itf.held_components(), [])
        for nid, xs in zip(ids, pts):
            r = xs - xm
            for comp in range(6):
                d = st.dof(nid, comp)
                if d is None:
                    continue
                if d in dependent:
                    raise ModeError(f"node {nid} belongs to two interfaces", item=f"interface {itf.name}",
                                    fix="tie every node to one master only")
                # row of the master DOF (structure axes) giving this slave DOF
                row = np.zeros(6)
                if comp < 3:
                    row[comp] = 1.0
                    # (theta x r)_comp = sum_k theta_k (e_k x r)_comp
                    for k in range(3):
                        row[3 + k] = np.cross(np.eye(3)[k], r)[comp]
                else:
                    row[comp] = 1.0
                dependent[d] = (itf.name, row)
                masters[itf.name][3].append((d, row))
    independent = [d for d in range(n) if d not in dependent]
    cols = len(independent)
    col_of = {}
    for itf in interfaces:
        xm, A, held, _ = masters[itf.name]
        kept = [k for k in range(6) if k not in held]
        col_of[itf.name] = (cols, kept)
        cols += len(kept)
    T = sps.lil_matrix((n, cols))
    for j, d in enumerate(independent):
        T[d, j] = 1.0
    for d, (name, row) in dependent.items():
        xm, A, held, _ = masters[name]
        start, kept = col_of[name]
        B = np.zeros((6, 6)); B[:3, :3] = A.T; B[3:, 3:] = A.T   # structure axes <- joint axes
        coeffs = row @ B
        for j, k in enumerate(kept):
            if coeffs[k] != 0.0:
                T[d, start + j] = coeffs[k]
    return sps.csr_matrix(T), masters, col_of


def structure_modes(st: FEStructure, interfaces, n: int) -> StructureModes:
    """Elastic modes of a structure with joints at its interfaces.

    The rigid modes left by the joints are counted exactly: the rigid fields
    (3 translations, 3 rotations) that the held master DOF do not see,
    :math:`r = 6 - \\mathrm{rank}\\,C` with :math:`C` the held components of the
    six rigid master motions; they are reported apart.
    """
    interfaces = tuple(interfaces)
    T, masters, col_of = _tie_matrix(st, interfaces)
    Kr, Mr = sps.csr_matrix(T.T @ st.K @ T), sps.csr_matrix(T.T @ st.M @ T)
    rows = []
    for name, (xm, A, held, _) in masters.items():
        for k in held:
            e = np.zeros(6)
            for j in range(6):
                a = np.zeros(3); a[j % 3] = 1.0
                motion = np.concatenate([a, np.zeros(3)]) if j < 3 else np.concatenate([np.cross(a, xm), a])
                e[j] = (A @ motion[:3])[k] if k < 3 else (A @ motion[3:])[k - 3]
            rows.append(e)
    C = np.array(rows) if rows else np.zeros((0, 6))
    r = 6 - (np.linalg.matrix_rank(C, tol=1e-9) if rows else 0)
    if n + r > Kr.shape[0]:
        raise ModeError(f"{n} modes requested but the structure has only {Kr.shape[0] - r} elastic DOF",
                        item="n", fix=f"ask for at most {Kr.shape[0] - r} modes")
    lam, vec = fem.generalized_eigen(Kr, Mr, n + r)
    full = T @ vec
    rigid, elastic = full[:, :r], full[:, r:]
    if r:
        # exact rigid fields in the null space of the held components
        _, _, vh = np.linalg.svd(C) if rows else (None, None, np.eye(6))
        basis = st.rigid_fields() @ vh[6 - r:].T
        for k in range(r):
            basis[:, k] -= basis[:, :k] @ (basis[:, :k].T @ (st.M @ basis[:, k]))
            basis[:, k] /= np.sqrt(basis[:, k] @ (st.M @ basis[:, k]))
        rigid = basis
        elastic = elastic - rigid @ (rigid.T @ (st.M @ elastic))
        elastic /= np.sqrt(np.einsum("ik,ik->k", elastic, st.M @ elastic))
    shapes = {}
    for name, (xm, A, held, ties) in masters.items():
        # master motion (structure axes) from its tied DOF, which follow it exactly
        rows = np.array([row for _, row in ties])
        q = np.linalg.lstsq(rows, elastic[[d for d, _ in ties]], rcond=None)[0]
        shapes[name] = (q[:3], q[3:], [k for k in held])
    held_any = [h for (_, _, h, _) in masters.values() if h]
    frame = "buckens" if not held_any else ("tangent" if any(len(h) == 6 for h in held_any)
                                            else "partial_buckens" if r else "none")
    return StructureModes(st, interfaces, {k: v[0] for k, v in masters.items()},
                          np.sqrt(np.maximum(lam[r:], 0.0)), elastic, rigid, shapes, frame)


def invariants_from_structure(sm: StructureModes, points: dict | None = None, *, origin=None,
                              damping_ratio=None) -> BodyData:
    """Invariants of an imported structure.

    Only ``K`` and ``M`` are known (no element shape functions), so the mass
    moments ``F``, ``P`` use row-sum lumped nodal masses (exact for ``mass``,
    ``F[:,0]`` and ``F[:,1:] = C_t^T`` within lumping; exact for lumped-mass
    models), while ``Me = Phi^T M Phi`` and ``Ke`` are exact. Named nodes are
    the interface masters (by interface name) and any extra ``points`` given as
    node ids. ``origin`` (default the first interface master) is the body-frame
    origin.
    """
    st = sm.structure
    o = np.asarray(origin, dtype=float) if origin is not None else next(iter(sm.masters.values()))
    N = len(st.node_ids)
    m = np.zeros(N)
    j = np.zeros((N, 3, 3))
    phi = np.zeros((N, 3, sm.n))
    psi = np.zeros((N, 3, sm.n))
    Mc = sps.csr_matrix(st.M)
    node_of = np.array([st.node_index(nid) for nid in st.dof_node])
    for c in range(6):
        sel = np.nonzero(st.dof_comp == c)[0]
        p = node_of[sel]
        if c < 3:
            # row sums over the same component: the mass the rigid translation sees
            np.add.at(m, p, np.asarray(Mc[sel][:, sel].sum(axis=1)).ravel() / 3.0)
            phi[p, c] = sm.vectors[sel]
        else:
            j[p, c - 3, c - 3] = Mc[sel, sel].A1 if hasattr(Mc[sel, sel], "A1") else np.asarray(Mc[sel, sel]).ravel()
            psi[p, c - 3] = sm.vectors[sel]
    q = MassQuadrature(st.coords - o, m, phi, psi, j)
    nodes = {name: NodeShapes(xm - o, sm.master_shapes[name][0], sm.master_shapes[name][1])
             for name, xm in sm.masters.items()}
    for name, nid in (points or {}).items():
        p = st.node_index(nid)
        nodes[name] = NodeShapes(st.coords[p] - o, phi[p], psi[p])
    inv = BodyData.from_quadrature(q, np.diag(sm.omega**2), sm.omega, nodes, frame=sm.frame)
    from dataclasses import replace
    inv = replace(inv, Me=sm.vectors.T @ (st.M @ sm.vectors))
    if damping_ratio is not None:
        inv = inv.with_damping(ratio=damping_ratio)
    return inv
