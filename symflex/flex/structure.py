r"""FE structures from elsewhere: mass and stiffness matrices with nodes and a DOF map.

Files
-----
* a ``structure.json`` manifest naming Matrix Market files (``"K": "K.mtx"``,
  ``"M": "M.mtx"``; plain names inside the manifest's folder) with ``nodes``
  (id -> [x, y, z]), ``dofs`` ([node, component] per matrix row, component
  0..5 = ux, uy, uz, rx, ry, rz) and ``node_sets`` (name -> node ids);
* an ``.npz`` with arrays ``K, M`` (dense, or COO triplets ``K_row, K_col,
  K_val`` and ``M_*``), ``node_ids``, ``coords`` (N x 3), ``dof_node``,
  ``dof_comp`` and ``set_<name>`` node sets (read without pickles).

A planar structure has only the in-plane components 0, 1, 5 in its DOF map.
Files are parsed, never executed. :func:`load_structure` checks what it reads
(:func:`check_structure`): the DOF map against the matrices, symmetric ``K``
and ``M``, a positive semi-definite ``M``, a free structure (the rigid-body
fields strain nothing), and node sets of known nodes; each failure is one
:class:`~symflex.errors.ModeError` naming the file and the item.

Interfaces
----------
Joints attach at interfaces: a node set tied to a master point (RBE2-like,
rigid spider). A slave node :math:`s` follows the master :math:`m`,

.. math:: u_s = u_m + \theta_m \times (x_s - x_m),\qquad \theta_s = \theta_m ,

and the master directions an interface holds (rows :math:`C` acting on
:math:`(u_m, \theta_m)`) are eliminated: the joint's constrained DOF give the
conditions at that interface (Heckmann 2010, "Boundary Conditions II: FEM
structures"). The rigid-body modes the conditions leave are counted exactly,
from the rigid fields :math:`u = a + \alpha\times x`, :math:`\theta = \alpha`
that the DOF map can carry (three for a planar structure).

Invariants
----------
:func:`invariants_from_structure` gives the body data in the structure's
coordinate frame. Exact for any consistent mass matrix, from ``M`` and the
rigid fields :math:`R = [R_t, R_r]` and the modes :math:`\Phi`: the mass, the
first moment :math:`m d_C`, the inertia about the origin (the block
:math:`R^T M R`), :math:`C_t = R_t^T M \Phi`, :math:`C_{r0} = R_r^T M \Phi` and
:math:`M_e = \Phi^T M \Phi`, :math:`K_e = \Phi^T K \Phi`. The undeformed mass
matrix of the body, :math:`[R, \Phi]^T M [R, \Phi]`, is therefore exact.
Only the second mass moments that make the inertia depend on the deformation
(the symmetric part of :math:`\int c\,\Phi_k^T dm` and
:math:`\int \Phi_k \Phi_l^T dm` beyond its trace) need the element shape
functions, which a matrix file does not carry: they come from lumped nodal
masses (HRZ: the diagonal of ``M`` scaled to the exact mass).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.io as sio
import scipy.linalg as sla
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from symflex.atomic import atomic_open, write_files_atomically
from symflex.errors import ModeError
from symflex.flex import fem
from symflex.flex.enums import ReferenceFrame
from symflex.flex.fem import MassQuadrature
from symflex.flex.invariants import BodyData, NodeShapes, modal_damping
from symflex.flex.ritz import ritz_vectors
from symflex.model.kinds import JointKind

#: Names of the six DOF components of a node (translations, then small rotations).
COMPONENTS = ("ux", "uy", "uz", "rx", "ry", "rz")
#: Relative size of an asymmetry (of K or M), negative eigenvalue of M or strain of a rigid field that is accepted.
_SYMMETRY_TOL = 1e-9
_FREE_TOL = 1e-7
#: Above this many DOF the definiteness of M is checked by Lanczos instead of a dense eigensolver.
_DENSE_CHECK = 2500


@dataclass(frozen=True)
class FEStructure:
    """Mass and stiffness of an FE model with its nodes and DOF map.

    Attributes
    ----------
    K, M : sparse (n, n)
    node_ids : (N,) int
    coords : (N, 3)
        Node positions in the structure's frame (the body frame of an FE body).
    dof_node, dof_comp : (n,) int
        Node id and component (0..5 = ux, uy, uz, rx, ry, rz) of every matrix row.
    node_sets : dict of name -> tuple of node ids
    source : str
        The file it was read from (for messages).
    """

    K: sps.csr_matrix
    M: sps.csr_matrix
    node_ids: np.ndarray
    coords: np.ndarray
    dof_node: np.ndarray
    dof_comp: np.ndarray
    node_sets: dict = field(default_factory=dict)
    source: str = field(default="api", compare=False)

    def node_index(self, node_id: int) -> int:
        hit = np.nonzero(self.node_ids == node_id)[0]
        if hit.size == 0:
            raise ModeError(f"unknown node {node_id}", source=self.source, item=f"node {node_id}",
                            fix="use a node id of the structure")
        return int(hit[0])

    def dof(self, node_id: int, comp: int) -> int | None:
        hit = np.nonzero((self.dof_node == node_id) & (self.dof_comp == comp))[0]
        return int(hit[0]) if hit.size else None

    @property
    def components(self) -> tuple[int, ...]:
        """The DOF components present in the DOF map."""
        return tuple(sorted(set(int(c) for c in self.dof_comp)))

    @property
    def planar(self) -> bool:
        """Only in-plane components (ux, uy, rz) in the DOF map."""
        return set(self.components) <= set(fem.PLANAR_COMPONENTS)

    @property
    def n_dof(self) -> int:
        return len(self.dof_node)

    def rigid_fields(self, origin=np.zeros(3)) -> np.ndarray:
        """Six rigid fields (translations, rotations about ``origin``) as DOF vectors.

        .. math:: u = a + \\alpha \\times (x - x_o),\\qquad \\theta = \\alpha

        A field the DOF map cannot carry (e.g. ``uz`` of a planar structure) is a zero column.
        """
        R = np.zeros((len(self.dof_node), 6))
        pos = self.coords[self._dof_rows()] - np.asarray(origin, dtype=float)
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

    def _dof_rows(self) -> np.ndarray:
        """Row of ``coords`` of every DOF's node."""
        order = np.argsort(self.node_ids)
        return order[np.searchsorted(self.node_ids[order], self.dof_node)]

    def length_scale(self) -> float:
        """Size of the structure (largest extent of its nodes; 1 for a single point)."""
        ext = float(np.ptp(self.coords, axis=0).max()) if len(self.coords) else 0.0
        return ext if ext > 0 else 1.0


def structure_from_mesh(mesh: fem.FrameMesh, node_sets: dict | None = None) -> FEStructure:
    """Own FE frame model as an :class:`FEStructure` (node ids 1..N).

    A planar mesh (``mesh.planar``) gives a planar structure: only the in-plane
    DOF ``(ux, uy, rz)`` of every node.
    """
    K, M = fem.assemble(mesh)
    if mesh.quadratic_axial:
        raise ModeError("export needs node DOF only", item="mesh", fix="use linear axial elements")
    ids = np.arange(1, mesh.n_nodes + 1)
    dof_node, dof_comp = np.repeat(ids, 6), np.tile(np.arange(6), mesh.n_nodes)
    if mesh.planar:
        keep = mesh.active_dofs()
        K, M = K[keep][:, keep], M[keep][:, keep]
        dof_node, dof_comp = dof_node[keep], dof_comp[keep]
    return FEStructure(sps.csr_matrix(K), sps.csr_matrix(M), ids, mesh.coords.copy(), dof_node, dof_comp,
                       {k: tuple(int(i) for i in v) for k, v in (node_sets or {}).items()})


def _mtx_bytes(mat) -> bytes:
    buf = io.BytesIO()
    sio.mmwrite(buf, sps.coo_matrix(mat), symmetry="symmetric")
    return buf.getvalue()


def save_structure(st: FEStructure, path) -> Path:
    """Write ``<dir>/structure.json`` + ``K.mtx``, ``M.mtx`` (path is a directory
    or a ``.json`` file) or one ``.npz`` file; all files or none (atomic)."""
    path = Path(path)
    if path.suffix == ".npz":
        Kc, Mc = sps.coo_matrix(st.K), sps.coo_matrix(st.M)
        arrays = {"K_row": Kc.row, "K_col": Kc.col, "K_val": Kc.data, "M_row": Mc.row, "M_col": Mc.col,
                  "M_val": Mc.data, "node_ids": st.node_ids, "coords": st.coords, "dof_node": st.dof_node,
                  "dof_comp": st.dof_comp}
        arrays.update({f"set_{k}": np.array(v) for k, v in st.node_sets.items()})
        with atomic_open(path, "wb") as fh:
            np.savez(fh, **arrays)
        return path
    directory = path.parent if path.suffix == ".json" else path
    directory.mkdir(parents=True, exist_ok=True)
    manifest = directory / (path.name if path.suffix == ".json" else "structure.json")
    data = {"K": "K.mtx", "M": "M.mtx",
            "nodes": {str(int(i)): [float(v) for v in c] for i, c in zip(st.node_ids, st.coords)},
            "dofs": [[int(n), int(c)] for n, c in zip(st.dof_node, st.dof_comp)],
            "node_sets": {k: [int(i) for i in v] for k, v in st.node_sets.items()}}
    write_files_atomically({directory / "K.mtx": _mtx_bytes(st.K), directory / "M.mtx": _mtx_bytes(st.M),
                            manifest: json.dumps(data, indent=1).encode()})
    return manifest


def _fail(source, item: str, what: str, fix: str) -> ModeError:
    return ModeError(what, source=str(source), item=item, fix=fix)


def _manifest_file(manifest: Path, data: dict, key: str) -> Path:
    """A matrix file named in a manifest: a relative name inside the manifest's folder."""
    name = data.get(key)
    if not isinstance(name, str) or not name:
        raise _fail(manifest, key, f"the manifest names no {key} matrix file",
                    fix=f'write "{key}": "{key}.mtx" (a Matrix Market file beside the manifest)')
    folder = manifest.parent.resolve()
    target = (manifest.parent / name).resolve()
    if Path(name).is_absolute() or folder not in target.parents:
        raise _fail(manifest, key, f"matrix file {name!r} lies outside the manifest's folder",
                    fix="keep K and M beside the manifest and name them relatively, e.g. \"K.mtx\"")
    if not target.is_file():
        raise _fail(manifest, key, f"matrix file {name!r} does not exist" if not target.exists()
                    else f"{name!r} is not a regular file", fix="write the Matrix Market file beside the manifest")
    return target


def _read_manifest(path: Path):
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise _fail(path, "structure", "not UTF-8 text: not a JSON manifest", fix="give the structure.json manifest") from None
    except json.JSONDecodeError as err:
        raise _fail(path, "structure", f"not valid JSON ({err.msg} at line {err.lineno})",
                    fix="correct the manifest's JSON syntax") from None
    if not isinstance(data, dict):
        raise _fail(path, "structure", "the manifest is not a JSON object", fix="see docs/model_file.md")
    for key in ("nodes", "dofs"):
        if key not in data:
            raise _fail(path, key, f"the manifest has no {key!r}", fix="give nodes, dofs, K and M as documented")
    mats = []
    for key in ("K", "M"):
        target = _manifest_file(path, data, key)
        try:
            mats.append(sps.csr_matrix(sio.mmread(target)))
        except (ValueError, OSError, IndexError, TypeError) as err:
            raise _fail(target, key, f"not a Matrix Market matrix ({err})", fix="write K and M with scipy.io.mmwrite "
                        "or another Matrix Market writer") from None
    nodes = data["nodes"]
    if not isinstance(nodes, dict) or not nodes:
        raise _fail(path, "nodes", "expected an object of node id -> [x, y, z]", fix='write "nodes": {"1": [0, 0, 0]}')
    try:
        ids = np.array([int(k) for k in nodes])
        coords = np.array([nodes[k] for k in nodes], dtype=float).reshape(len(nodes), 3)
    except (ValueError, TypeError):
        raise _fail(path, "nodes", "every node needs an integer id and three coordinates",
                    fix='write "nodes": {"1": [0.0, 0.0, 0.0], ...}') from None
    try:
        dofs = np.array(data["dofs"], dtype=float)
        if dofs.ndim != 2 or dofs.shape[1] != 2 or not np.all(dofs == np.round(dofs)):
            raise ValueError
        dofs = dofs.astype(int)
    except (ValueError, TypeError):
        raise _fail(path, "dofs", "expected a list of [node, component] pairs, one per matrix row",
                    fix='write "dofs": [[1, 0], [1, 1], ...]') from None
    raw_sets = data.get("node_sets", {})
    if not isinstance(raw_sets, dict):
        raise _fail(path, "node_sets", "expected an object of name -> node ids", fix='write "node_sets": {"A": [1]}')
    sets = {}
    for k, v in raw_sets.items():
        if not isinstance(v, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in v):
            raise _fail(path, f"node_sets.{k}", "a node set is a list of node ids", fix=f'write "{k}": [1, 2]')
        sets[str(k)] = tuple(v)
    return mats[0], mats[1], ids, coords, dofs[:, 0], dofs[:, 1], sets


def _read_npz(path: Path):
    try:
        with np.load(path, allow_pickle=False) as d:
            def mat(name):
                if name in d.files:
                    return sps.csr_matrix(np.asarray(d[name], dtype=float))
                n = len(d["dof_node"])
                A = sps.coo_matrix((d[f"{name}_val"], (d[f"{name}_row"], d[f"{name}_col"])), shape=(n, n))
                return sps.csr_matrix(A)
            K, M = mat("K"), mat("M")
            ids, coords = d["node_ids"].astype(int), d["coords"].astype(float).reshape(-1, 3)
            dof_node, dof_comp = d["dof_node"].astype(int), d["dof_comp"].astype(int)
            sets = {k[4:]: tuple(int(i) for i in np.atleast_1d(d[k])) for k in d.files if k.startswith("set_")}
    except KeyError as err:
        raise _fail(path, "structure", f"the .npz has no array {err}", fix="give K, M, node_ids, coords, dof_node, "
                    "dof_comp as documented") from None
    except (OSError, ValueError, EOFError) as err:
        raise _fail(path, "structure", f"cannot read the .npz ({' '.join(str(err).split())})",
                    fix="write it with symflex.flex.structure.save_structure or numpy.savez") from None
    return K, M, ids, coords, dof_node, dof_comp, sets


def load_structure(path) -> FEStructure:
    """Read a structure written by :func:`save_structure` (or by another FE code
    in the same layout) and check it (:func:`check_structure`).

    Raises
    ------
    ModeError
        One line naming the file and the item: unreadable or malformed file,
        a DOF map that does not match the matrices, non-symmetric ``K`` or
        ``M``, an indefinite ``M``, a supported (not free) structure, a node
        set of unknown nodes.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "structure.json"
    if not path.is_file():
        raise _fail(path, "structure", "no such structure file" if not path.exists() else "not a regular file",
                    fix="check the path")
    if path.suffix.lower() == ".npz":
        parts = _read_npz(path)
    elif path.suffix.lower() == ".json":
        parts = _read_manifest(path)
    else:
        raise _fail(path, "structure", f"unknown structure file type {path.suffix!r}", fix="give a .json manifest or an .npz")
    st = FEStructure(*parts, source=str(path))
    check_structure(st)
    return st


_CACHE: dict = {}


def read_structure(path) -> FEStructure:
    """:func:`load_structure`, remembered per file (path, size and modification time)."""
    p = Path(path)
    try:
        stat = p.stat()
        key = (str(p.resolve()), stat.st_size, stat.st_mtime_ns)
    except OSError:
        return load_structure(p)
    if key not in _CACHE:
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = load_structure(p)
    return _CACHE[key]


def check_structure(st: FEStructure) -> None:
    """Check a structure's data; raise :class:`ModeError` for the first problem.

    * the DOF map: one ``[node, component]`` per row of ``K`` and ``M``,
      components 0..5, no pair twice, nodes listed in ``nodes``;
    * ``K`` and ``M`` finite and symmetric to :math:`10^{-9}` of their largest entry;
    * ``M`` positive semi-definite (smallest eigenvalue above
      :math:`-10^{-9}\\lambda_{max}`) with a positive mass;
    * the structure free: :math:`\\|K r\\| \\le 10^{-7} \\|K\\| \\|r\\|` for
      every rigid field ``r`` (supports come from the joints, not the file);
    * node sets of known nodes, none empty.
    """
    src = st.source
    n = len(st.dof_node)
    if len(st.dof_comp) != n:
        raise _fail(src, "dofs", f"{len(st.dof_node)} node entries but {len(st.dof_comp)} components",
                    fix="give one [node, component] pair per matrix row")
    for name, mat in (("K", st.K), ("M", st.M)):
        if mat.shape != (n, n):
            raise _fail(src, name, f"{name} is {mat.shape[0]} x {mat.shape[1]} but the DOF map has {n} entries",
                        fix="write one DOF map entry per matrix row (same order as K and M)")
        if not np.all(np.isfinite(mat.data)):
            raise _fail(src, name, f"{name} has entries that are not finite numbers", fix=f"check the export of {name}")
    if n == 0:
        raise _fail(src, "dofs", "the structure has no DOF", fix="export K, M with their DOF map")
    bad = np.nonzero((st.dof_comp < 0) | (st.dof_comp > 5))[0]
    if bad.size:
        raise _fail(src, "dofs", f"row {bad[0]} has component {st.dof_comp[bad[0]]}, not 0..5",
                    fix="number the components 0..5 = ux, uy, uz, rx, ry, rz")
    if len(set(st.node_ids.tolist())) != len(st.node_ids):
        raise _fail(src, "nodes", "a node id is listed twice", fix="give every node its own id")
    if st.coords.shape != (len(st.node_ids), 3) or not np.all(np.isfinite(st.coords)):
        raise _fail(src, "nodes", "node coordinates must be three finite numbers per node", fix="check the node list")
    missing = set(st.dof_node.tolist()) - set(st.node_ids.tolist())
    if missing:
        raise _fail(src, "dofs", f"DOF map names unknown nodes {sorted(missing)[:5]}", fix="list every node in 'nodes'")
    pairs = st.dof_node.astype(np.int64) * 8 + st.dof_comp
    uniq, counts = np.unique(pairs, return_counts=True)
    if np.any(counts > 1):
        twice = uniq[counts > 1][0]
        raise _fail(src, "dofs", f"node {twice // 8} component {COMPONENTS[twice % 8]} appears twice in the DOF map",
                    fix="give every (node, component) pair one matrix row")
    for name, mat in (("K", st.K), ("M", st.M)):
        scale = abs(mat).max()
        asym = abs(mat - mat.T).max() if mat.nnz else 0.0
        if asym > _SYMMETRY_TOL * max(scale, 1e-300):
            raise _fail(src, name, f"{name} is not symmetric (largest |{name} - {name}^T| = {asym:.3g}, "
                        f"{asym / scale:.2g} of its largest entry)",
                        fix=f"export the symmetric {name} (both triangles, or a symmetric Matrix Market file)")
    _check_mass_definite(st)
    _check_free(st)
    known = set(st.node_ids.tolist())
    for name, ids in st.node_sets.items():
        if not ids:
            raise _fail(src, f"node_sets.{name}", "the node set is empty", fix="list its node ids")
        unknown = [i for i in ids if i not in known]
        if unknown:
            raise _fail(src, f"node_sets.{name}", f"node set lists unknown nodes {unknown[:5]}",
                        fix="use node ids of 'nodes'")


def _check_mass_definite(st: FEStructure) -> None:
    M = st.M
    n = M.shape[0]
    lmax = float(abs(M).sum(axis=1).max())   # Gershgorin bound of the largest eigenvalue
    if n <= _DENSE_CHECK:
        Md = M.toarray()
        lmin = float(sla.eigvalsh(0.5 * (Md + Md.T), subset_by_index=[0, 0])[0])
    else:
        lmin = float(spla.eigsh(sps.csc_matrix(0.5 * (M + M.T)), k=1, which="SA", tol=1e-6,
                                return_eigenvectors=False)[0])
    if lmin < -_SYMMETRY_TOL * lmax:
        raise _fail(st.source, "M", f"M is indefinite: it has the eigenvalue {lmin:.3g} (largest about {lmax:.3g}), "
                    "a negative kinetic energy", fix="export the structure's consistent or lumped mass matrix")
    R = st.rigid_fields()
    diag = np.einsum("ik,ik->k", R[:, :3], M @ R[:, :3])
    if not np.any(diag > 0):
        raise _fail(st.source, "M", "the structure has no mass (M r = 0 for every rigid translation r)",
                    fix="export the mass matrix with the translational masses")


def _check_free(st: FEStructure) -> None:
    R = st.rigid_fields(st.coords.mean(axis=0))
    norms = np.linalg.norm(R, axis=0)
    Kscale = float(abs(st.K).max())
    if Kscale == 0:
        return
    strain = np.linalg.norm(st.K @ R, axis=0)
    for k in range(6):
        if norms[k] > 0 and strain[k] > _FREE_TOL * Kscale * norms[k]:
            what = ["translation x", "translation y", "translation z", "rotation x", "rotation y", "rotation z"][k]
            raise _fail(st.source, "K", f"K strains the rigid {what} (|K r| / (|K| |r|) = "
                        f"{strain[k] / (Kscale * norms[k]):.2g}): the structure is supported, not free",
                        fix="export the free structure without supports; the joints give the interface conditions")


# ---------------------------------------------------------------------------------------- points

def point_nodes(st: FEStructure, spec, item: str) -> tuple[int, ...]:
    """The node ids of a point: a node set's name, or one node id.

    Raises
    ------
    ModeError
        A missing node set or a node id the structure does not have (``item`` names the point).
    """
    if isinstance(spec, str):
        if spec not in st.node_sets:
            raise ModeError(f"the structure has no node set {spec!r}", source=st.source, item=item,
                            fix="use one of its node sets: " + (", ".join(sorted(st.node_sets)) or "(none)")
                                + ", or { node = <id> }")
        ids = st.node_sets[spec]
    else:
        ids = (int(spec),)
    carried, known = set(st.dof_node.tolist()), set(st.node_ids.tolist())
    for i in ids:
        if i not in known:
            raise ModeError(f"the point lies on no node: node {i} is not in the structure", source=st.source,
                            item=item, fix=f"use a node id between {st.node_ids.min()} and {st.node_ids.max()} "
                                           "that the structure lists")
    if not any(i in carried for i in ids):
        raise ModeError(f"the point's nodes {list(ids)[:5]} carry no DOF", source=st.source, item=item,
                        fix="attach the point to nodes of the mesh")
    return tuple(int(i) for i in ids)


# ------------------------------------------------------------------------------------ interfaces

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
    held : (k, 6) or None
        The held master directions as rows acting on :math:`(u_m, \\theta_m)`
        in structure axes; given, it replaces ``joint`` and ``axes``.
    """

    name: str
    nodes: tuple | str
    master: tuple | None = None
    joint: JointKind | None = None
    axes: np.ndarray | None = None
    held: tuple | None = None

    def held_components(self) -> list[int]:
        """Master DOF (joint axes; 0..2 translations, 3..5 rotations) the joint holds."""
        if self.joint is None:
            return []
        free = set(self.joint.free_translations) | {3 + r for r in self.joint.free_rotations}
        return [k for k in range(6) if k not in free]

    def constraint_rows(self) -> np.ndarray:
        """Rows :math:`C` (k x 6) of the held master directions, :math:`C (u_m, \\theta_m) = 0`, structure axes."""
        if self.held is not None:
            return np.asarray(self.held, dtype=float).reshape(-1, 6)
        A = np.eye(3) if self.axes is None else np.asarray(self.axes, dtype=float)
        rows = []
        for k in self.held_components():
            row = np.zeros(6)
            row[(0 if k < 3 else 3):(3 if k < 3 else 6)] = A[k % 3]
            rows.append(row)
        return np.array(rows).reshape(-1, 6)


@dataclass(frozen=True)
class _Master:
    """An interface's master point, its conditions and its tied DOF (dof, row on the master's 6 DOF)."""

    position: np.ndarray
    held: np.ndarray
    ties: tuple


def _slave_row(comp: int, r: np.ndarray) -> np.ndarray:
    """Row of the master DOF (structure axes) that gives a slave DOF at offset ``r`` from the master."""
    row = np.zeros(6)
    row[comp] = 1.0
    if comp < 3:
        for k in range(3):  # (theta x r)_comp = sum_k theta_k (e_k x r)_comp
            row[3 + k] = np.cross(np.eye(3)[k], r)[comp]
    return row


def _null_basis(C: np.ndarray, size: int = 6) -> np.ndarray:
    """Orthonormal basis (size x m) of the null space of the rows ``C``."""
    if C.shape[0] == 0:
        return np.eye(size)
    _, s, vh = np.linalg.svd(C)
    rank = int(np.sum(s > 1e-10 * max(s.max(), 1e-300)))
    return vh[rank:].T


def _tie_matrix(st: FEStructure, interfaces):
    """Transformation T: full DOF = T @ reduced; the masters' free directions are reduced DOF.

    Master directions that no tied DOF sees (e.g. ``uz`` of a planar structure) are dropped.
    Returns ``(T, masters, columns)`` (see :func:`_tie`).
    """
    dependent: dict[int, tuple] = {}
    masters: dict[str, _Master] = {}
    index = {(int(nd), int(c)): i for i, (nd, c) in enumerate(zip(st.dof_node, st.dof_comp))}
    for itf in interfaces:
        ids = st.node_sets[itf.nodes] if isinstance(itf.nodes, str) else tuple(itf.nodes)
        if not ids:
            raise ModeError(f"interface '{itf.name}' has no nodes", source=st.source, item=f"interface {itf.name}",
                            fix="give nodes or a node set")
        pts = st.coords[[st.node_index(i) for i in ids]]
        xm = pts.mean(axis=0) if itf.master is None else np.asarray(itf.master, dtype=float)
        ties = []
        for nid, xs in zip(ids, pts):
            for comp in range(6):
                d = index.get((int(nid), comp))
                if d is None:
                    continue
                if d in dependent:
                    raise ModeError(f"node {nid} belongs to two interfaces ({dependent[d][0]!r} and {itf.name!r})",
                                    source=st.source, item=f"interface {itf.name}",
                                    fix="tie every node to one master only (points must not share nodes)")
                row = _slave_row(comp, xs - xm)
                dependent[d] = (itf.name, row)
                ties.append((d, row))
        masters[itf.name] = _Master(xm, itf.constraint_rows(), tuple(ties))
    return _tie(st, interfaces, dependent, masters)


def _tie(st: FEStructure, interfaces, dependent, masters):
    """The tie matrix from the slave rows, and each master's reduced columns with their motion.

    Returns ``(T, masters, columns)``; ``columns[name] = (indices, N)``: the
    master's reduced coordinates and the (6 x k) map from them to its motion
    :math:`(u_m, \theta_m)` in structure axes.
    """
    n = st.n_dof
    independent = [d for d in range(n) if d not in dependent]
    blocks = []
    for name, m in masters.items():
        N = _null_basis(m.held)
        blocks.append((name, N))
    cols = len(independent) + sum(N.shape[1] for _, N in blocks)
    T = sps.lil_matrix((n, cols))
    for j, d in enumerate(independent):
        T[d, j] = 1.0
    start = len(independent)
    starts = {}
    for name, N in blocks:
        starts[name] = start
        for d, row in masters[name].ties:
            coeffs = row @ N
            for j in np.nonzero(np.abs(coeffs) > 1e-15)[0]:
                T[d, start + j] = coeffs[j]
        start += N.shape[1]
    T = sps.csc_matrix(T)
    seen = np.asarray(abs(T).sum(axis=0)).ravel() > 0
    new_index = np.cumsum(seen) - 1
    columns = {}
    for name, N in blocks:
        old = np.arange(starts[name], starts[name] + N.shape[1])
        kept = seen[old]
        columns[name] = (new_index[old[kept]], N[:, kept])
    return sps.csr_matrix(T[:, np.nonzero(seen)[0]]), masters, columns


def _master_motion(xm: np.ndarray) -> np.ndarray:
    """Master motion (u, theta) at ``xm`` of the rigid motion (a, alpha) about the origin, 6 x 6."""
    X = np.zeros((6, 6))
    X[:3, :3] = np.eye(3)
    X[:3, 3:] = -np.array([[0, -xm[2], xm[1]], [xm[2], 0, -xm[0]], [-xm[1], xm[0], 0]])
    X[3:, 3:] = np.eye(3)
    return X


@dataclass(frozen=True)
class RigidAnalysis:
    """What the interface conditions leave of the rigid-body motion.

    Attributes
    ----------
    present : (6, rho)
        Rigid motions (a, alpha) about the origin that the DOF map carries
        (scaled: rotations per unit of the structure's size).
    left : (6, r)
        The ones the held master directions do not stop (the joints' rigid modes).
    frame : ReferenceFrame
        Declared by the conditions: none held -> Buckens; one interface holding
        every rigid motion -> tangent; conditions at several interfaces holding
        them all -> chord; rigid modes left -> partial Buckens (the elastic
        modes mass-orthogonal to them).
    """

    present: np.ndarray
    left: np.ndarray
    frame: ReferenceFrame
    ranks: dict

    @property
    def n_rigid(self) -> int:
        return self.left.shape[1]


def rigid_analysis(st: FEStructure, masters: dict) -> RigidAnalysis:
    """Rigid motions the DOF map carries, those the conditions at the masters leave, and the frame they imply."""
    L = st.length_scale()
    scale = np.diag([1.0, 1.0, 1.0, 1.0 / L, 1.0 / L, 1.0 / L])
    R = st.rigid_fields() @ scale
    G = R.T @ (st.M @ R)
    lam, V = np.linalg.eigh(0.5 * (G + G.T))
    present = scale @ V[:, lam > 1e-10 * lam.max()]
    return rigid_left(present, masters)


def rigid_left(present: np.ndarray, masters: dict) -> RigidAnalysis:
    """What the held rows at the masters leave of the rigid motions ``present`` (6 x rho), and the frame."""
    rows, ranks = [], {}
    for name, m in masters.items():
        A = m.held @ _master_motion(m.position) @ present
        rank = int(np.linalg.matrix_rank(A, tol=1e-9)) if A.size else 0
        ranks[name] = rank
        rows.append(A)
    A = np.vstack(rows) if rows else np.zeros((0, present.shape[1]))
    null = _null_basis(A, present.shape[1])
    left = present @ null
    rho = present.shape[1]
    if not any(ranks.values()):
        frame = ReferenceFrame.BUCKENS
    elif any(r == rho for r in ranks.values()):
        frame = ReferenceFrame.TANGENT
    elif left.shape[1] == 0:
        frame = ReferenceFrame.CHORD
    else:
        frame = ReferenceFrame.PARTIAL_BUCKENS
    return RigidAnalysis(present, left, frame, ranks)


@dataclass(frozen=True)
class StructureModes:
    """Ritz vectors of a structure with its interfaces (full-DOF vectors, M-orthonormal).

    Attributes
    ----------
    omega : (n,)
        Frequencies of the reduced model (eigenvalues of ``Ke``, ``Me``).
    vectors : (n_dof, n)
    rigid : (n_dof, r)
        The rigid modes the conditions leave (M-orthonormal).
    master_shapes : dict name -> (Phi (3, n), Psi (3, n), held rows (k, 6))
    frame : str
        The frame the conditions imply (:class:`RigidAnalysis`).
    method : str
        ``eigen``, ``craig-bampton`` or ``eigen+static``.
    """

    structure: FEStructure
    interfaces: tuple
    masters: dict
    omega: np.ndarray
    vectors: np.ndarray
    rigid: np.ndarray
    master_shapes: dict
    frame: str
    method: str = "eigen"

    @property
    def n(self) -> int:
        return self.vectors.shape[1]

    def frame_residuals(self) -> dict:
        """How well the vectors meet the frame: relative residuals, ~1e-15 when met.

        .. math:: r_{held} = \\max |C\\,(\\Phi_m, \\Psi_m)| / \\max|\\Phi|,\\quad
                  r_{rigid} = \\max |R_{left}^T M \\Phi|,\\quad
                  r_{Ct} = \\max |R_t^T M \\phi| / \\sqrt{m},\\quad
                  r_{Cr} = \\max |R_r^T M \\phi| / \\sqrt{J_{max}}

        ``Ct``, ``Cr`` (about the centroid of the nodes) vanish in the Buckens frame only.
        """
        st = self.structure
        R = st.rigid_fields(st.coords.mean(axis=0))
        G = R.T @ (st.M @ self.vectors)
        RM = R.T @ (st.M @ R)
        Jmax = max(float(np.linalg.eigvalsh(RM[3:, 3:]).max()), 1e-300)
        out = {"Ct": float(np.abs(G[:3]).max(initial=0) / np.sqrt(RM[:3, :3].diagonal().max())),
               "Cr": float(np.abs(G[3:]).max(initial=0) / np.sqrt(Jmax))}
        scale = max(float(np.abs(self.vectors).max(initial=0.0)), 1e-300)
        held = 0.0
        for name, (Phi, Psi, rows) in self.master_shapes.items():
            r = float(np.abs(rows @ np.vstack([Phi, Psi])).max(initial=0.0)) / scale if rows.size else 0.0
            out[f"held@{name}"] = r
            held = max(held, r)
        out["held"] = held
        out["rigid"] = float(np.abs(self.rigid.T @ (st.M @ self.vectors)).max(initial=0.0))
        return out

    def verify_frame(self, tol: float = 1e-8) -> dict:
        """The declared frame and its residuals; raises :class:`ModeError` when the vectors do not meet it."""
        res = self.frame_residuals()
        checks = {"held": res["held"], "rigid": res["rigid"]}
        if self.frame == ReferenceFrame.BUCKENS.value:
            checks.update(Ct=res["Ct"], Cr=res["Cr"])
        worst = max(checks, key=checks.get)
        if checks[worst] > tol:
            raise ModeError(f"the modes do not meet the {self.frame} frame ({worst} residual {checks[worst]:.2g})",
                            source=self.structure.source, item="modes",
                            fix="check the structure (a mechanism, or nodes tied twice)")
        return {"frame": self.frame, **checks}


def _m_orthonormal(V: np.ndarray, M) -> np.ndarray:
    """Columns of ``V`` made M-orthonormal (symmetric orthonormalisation keeps their span and order)."""
    if V.shape[1] == 0:
        return V
    G = V.T @ (M @ V)
    lam, W = np.linalg.eigh(0.5 * (G + G.T))
    return V @ (W / np.sqrt(lam)) @ W.T


def _rigid_modes(st: FEStructure, ra: RigidAnalysis) -> np.ndarray:
    return _m_orthonormal(st.rigid_fields() @ ra.left, st.M)


def _sign_fixed(V: np.ndarray) -> np.ndarray:
    """Each column with its largest entry positive (a deterministic sign of eigenvectors)."""
    if V.size == 0:
        return V
    idx = np.argmax(np.abs(V), axis=0)
    return V * np.where(V[idx, np.arange(V.shape[1])] < 0, -1.0, 1.0)


def _master_shapes(masters: dict, vectors: np.ndarray) -> dict:
    """Master motion (structure axes) of every interface from its tied DOF, which follow it exactly."""
    shapes = {}
    for name, m in masters.items():
        rows = np.array([row for _, row in m.ties])
        q = np.linalg.lstsq(rows, vectors[[d for d, _ in m.ties]], rcond=None)[0]
        q = np.where(np.abs(q) < 1e-13 * max(np.abs(q).max(initial=0.0), 1e-300), 0.0, q)
        shapes[name] = (q[:3], q[3:], m.held)
    return shapes


def structure_modes(st: FEStructure, interfaces, n: int, method: str = "eigen", *, boundary=(),
                    loads=()) -> StructureModes:
    r"""Elastic Ritz vectors of a structure with joints at its interfaces.

    The rigid modes left by the conditions are counted exactly
    (:func:`rigid_analysis`) and reported apart; every vector is M-orthogonal
    to their exact rigid fields. ``method`` (see
    :func:`symflex.flex.ritz.ritz_vectors`): ``"eigen"``, the ``n``
    lowest eigenmodes; ``"craig-bampton"``, ``n`` fixed-interface modes (the
    ``boundary`` interfaces held in all directions) and the constraint modes
    of the directions those interfaces leave free; ``"eigen+static"``, ``n``
    eigenmodes and the attachment modes of unit ``loads`` ``(interface, w)``,
    ``w`` a (6,) force/moment direction at the master in structure axes.
    The vectors are the Ritz eigenvectors of the set (M-orthonormal,
    :math:`\Phi^T K\Phi = \mathrm{diag}\,\omega^2`).
    """
    interfaces = tuple(interfaces)
    T, masters, columns = _tie_matrix(st, interfaces)
    Kr, Mr = sps.csr_matrix(T.T @ st.K @ T), sps.csr_matrix(T.T @ st.M @ T)
    ra = rigid_analysis(st, masters)
    r = ra.n_rigid
    if n + r > Kr.shape[0]:
        raise ModeError(f"{n} modes requested but the structure has only {Kr.shape[0] - r} elastic DOF",
                        source=st.source, item="n", fix=f"ask for at most {Kr.shape[0] - r} modes")
    rigid = _rigid_modes(st, ra)
    # the rigid modes in reduced coordinates (they satisfy every tie: T x = rigid exactly)
    TT = sps.csc_matrix(T.T @ T)
    rigid_r = spla.splu(TT).solve(np.asarray(T.T @ rigid)) if r else np.zeros((Kr.shape[0], 0))
    b = np.concatenate([columns[name][0] for name in boundary]).astype(int) if boundary else np.zeros(0, int)
    F = np.zeros((Kr.shape[0], len(loads)))
    for j, (name, w) in enumerate(loads):
        idx, N = columns[name]
        F[idx, j] = N.T @ np.asarray(w, dtype=float)
    V, omega = ritz_vectors(Kr, Mr, rigid_r, method, n, boundary=b, loads=F)
    elastic = _sign_fixed(T @ V)
    return StructureModes(st, interfaces, {k: m.position for k, m in masters.items()}, omega, elastic, rigid,
                          _master_shapes(masters, elastic), ra.frame.value, method)


# ------------------------------------------------------------------------------------ invariants

def _hrz_masses(st: FEStructure, mass: float) -> np.ndarray:
    """Nodal masses by HRZ lumping: the translational diagonal of M scaled to the exact mass, per component,
    averaged over the components the DOF map has."""
    rows = st._dof_rows()
    diag = st.M.diagonal()
    m = np.zeros(len(st.node_ids))
    comps = [c for c in range(3) if np.any(st.dof_comp == c)]
    for c in comps:
        sel = np.nonzero(st.dof_comp == c)[0]
        d = diag[sel]
        np.add.at(m, rows[sel], d * (mass / d.sum()) / len(comps))
    return m


def _first_moment(Mtr: np.ndarray, present_t: np.ndarray, present_r: np.ndarray, lumped: np.ndarray) -> np.ndarray:
    r"""``m d_C`` from the translation-rotation block :math:`R_t^T M R_r = -\widetilde{m d_C}`.

    Each component comes from the pairs of rigid fields the DOF map carries; one no pair gives stays lumped.
    """
    pairs = {0: [((1, 2), 1.0), ((2, 1), -1.0)], 1: [((2, 0), 1.0), ((0, 2), -1.0)],
             2: [((0, 1), 1.0), ((1, 0), -1.0)]}
    out = lumped.copy()
    for comp, options in pairs.items():
        vals = [sign * Mtr[i, j] for (i, j), sign in options if present_t[i] and present_r[j]]
        if vals:
            out[comp] = float(np.mean(vals))
    return out


def invariants_from_structure(sm: StructureModes, points: dict | None = None, *, origin=None,
                              damping_ratio=None) -> BodyData:
    r"""Body data of an imported structure in its own frame (see the module docstring).

    With the rigid fields :math:`R = [R_t, R_r]` about the origin and the
    Ritz vectors :math:`\Phi`:

    .. math::

        m I = R_t^T M R_t,\quad R_t^T M R_r = -\widetilde{m d_C},\quad J_o = R_r^T M R_r,\quad
        C_t = R_t^T M\Phi,\quad C_{r0} = R_r^T M\Phi,\quad M_e = \Phi^T M\Phi,\quad K_e = \Phi^T K\Phi .

    ``F`` carries :math:`m d_C` and :math:`C_t^T`; ``P_00`` is set to
    :math:`\tfrac12\mathrm{tr}(J_o) I - J_o` (a planar structure: the lumped
    :math:`\int c\,c^T dm` with its in-plane block scaled to the exact
    :math:`J_{zz}`); the lumped second moments
    (HRZ nodal masses) give the rest of ``P``; what the lumped moments miss of
    :math:`C_{r0}` and :math:`M_e` is the constant ``J_rot`` block, so the
    undeformed body mass matrix is :math:`[R, \Phi]^T M [R, \Phi]` exactly.

    Parameters
    ----------
    sm : StructureModes
    points : dict name -> node id, optional
        Extra named nodes (not tied), besides the interface masters.
    origin : (3,), optional
        Body-frame origin in structure coordinates (default: the structure's origin).
    damping_ratio : float, optional
    """
    st = sm.structure
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=float)
    Phi = sm.vectors
    n = Phi.shape[1]
    R = st.rigid_fields(o)
    RM = R.T @ (st.M @ R)
    RMP = R.T @ (st.M @ Phi)
    pt, pr = _present_fields(st, RM)
    mass = float(np.mean(RM.diagonal()[:3][pt]))
    rows = st._dof_rows()
    N = len(st.node_ids)
    phi = np.zeros((N, 3, n))
    for c in range(3):
        sel = np.nonzero(st.dof_comp == c)[0]
        phi[rows[sel], c] = Phi[sel]
    m_nodes = _hrz_masses(st, mass)
    q = MassQuadrature(st.coords - o, m_nodes, phi, np.zeros_like(phi), None)
    lump = BodyData.from_quadrature(q, np.zeros((n, n)), np.zeros(n), {})
    F, P = lump.F.copy(), lump.P.copy()
    F[:, 0] = _first_moment(RM[:3, 3:], pt, pr, lump.F[:, 0])
    F[pt, 1:] = RMP[:3][pt]
    if st.planar:
        # only J_zz = int (x^2 + y^2) dm is carried exactly: the lumped in-plane block is scaled to it
        # (a positive semi-definite int c c^T dm stays so)
        P00 = P[:, :, 0, 0]
        P00[:2, :2] *= RM[5, 5] / (P00[0, 0] + P00[1, 1])
    else:
        J = np.trace(P[:, :, 0, 0]) * np.eye(3) - P[:, :, 0, 0]
        J[np.ix_(pr, pr)] = RM[3:, 3:][np.ix_(pr, pr)]
        J = 0.5 * (J + J.T)
        P[:, :, 0, 0] = 0.5 * np.trace(J) * np.eye(3) - J
    Cr_lump = np.array([P[1, 2, 0, 1:] - P[2, 1, 0, 1:], P[2, 0, 0, 1:] - P[0, 2, 0, 1:],
                        P[0, 1, 0, 1:] - P[1, 0, 0, 1:]]).reshape(3, n)
    Me = Phi.T @ (st.M @ Phi)
    Me = 0.5 * (Me + Me.T)
    J_rot = np.zeros((3 + n, 3 + n))
    dCr = np.where(pr[:, None], RMP[3:] - Cr_lump, 0.0)
    J_rot[:3, 3:] = dCr
    J_rot[3:, :3] = dCr.T
    J_rot[3:, 3:] = Me - np.einsum("iikl->kl", P[:, :, 1:, 1:])
    # the vectors are Ritz eigenvectors (eigenmodes, or the rotated Craig-Bampton / eigen+static set):
    # Phi^T K Phi = diag(omega^2) to the solver's accuracy, kept exactly diagonal
    Ke = np.diag(np.asarray(sm.omega, dtype=float) ** 2)
    nodes = {name: NodeShapes(xm - o, sm.master_shapes[name][0], sm.master_shapes[name][1])
             for name, xm in sm.masters.items()}
    for name, nid in (points or {}).items():
        p = st.node_index(nid)
        psi = np.zeros((3, n))
        for c in range(3, 6):
            d = st.dof(nid, c)
            if d is not None:
                psi[c - 3] = Phi[d]
        nodes[name] = NodeShapes(st.coords[p] - o, phi[p], psi)
    De = np.zeros((n, n)) if damping_ratio is None else modal_damping(Me, Ke, ratio=damping_ratio)
    return BodyData(mass, F, P, Me, Ke, De, np.asarray(sm.omega, dtype=float), nodes,
                    J_rot if n else None, sm.frame)


def _present_fields(st: FEStructure, RM: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which rigid translations and rotations the DOF map carries (a planar structure: x, y and z)."""
    if st.planar:
        return np.array([True, True, False]), np.array([False, False, True])
    d = RM.diagonal()
    return d[:3] > 1e-10 * max(d[:3].max(), 1e-300), d[3:] > 1e-10 * max(d[3:].max(), 1e-300)
