r"""An FE space frame on a revolute joint: symflex against Exudyn's ``ObjectFFRFreducedOrder``.

The model is ``examples/fe_truss.toml``: the space truss mast of
``examples/fe_truss/`` (21 nodes, translations only, 63 DOF; bar stiffness,
lumped masses; ``examples/make_fe_truss.py``) hangs from a hinge along the
world :math:`x` axis through its two top corner nodes and swings under
gravity from :math:`\varphi_0 = 0.5` rad, a rigid bob (2 kg, 0.3 m below its
ball joint) at its apex.

**The same data in both tools.** Exudyn reads the structure's own files:
``K.mtx`` and ``M.mtx`` (``scipy.io.mmread``) and the nodes of
``structure.json``, re-ordered to Exudyn's node-major :math:`(x, y, z)`
coordinates by the manifest's DOF map, into an ``exudyn.FEM.FEMinterface``.
The nodes carry translations only, which is what the ``FEMinterface`` takes,
so no RBE2 or rotation DOF stands between the two tools.

**The same interface conditions, the same modes.** symflex's rule holds the
hinge interface (node set ``hinge``, the two corners on the axis, master at
their centroid, the origin) in the revolute's five constrained directions:
both nodes fixed; the rotation about the axis is the one rigid mode left
(partial Buckens frame), the apex is free. Exudyn computes its own modes
with these conditions, ``FEMinterface.ComputeEigenModesWithBoundaryNodes``
with the two hinge nodes as its (fixed) boundary nodes; its lowest
eigenvector is that rigid rotation (:math:`\omega \approx 0`) and is dropped,
the next ``count`` are the mode basis. The frequencies of both are compared
(they agree to round-off), and with distinct frequencies the two bases span
the same space, so both tools integrate the same reduced model.

**The mechanism in Exudyn.** The floating frame is the object's
rigid-body node (Euler parameters) at the origin, rotated by
:math:`\varphi_0` about :math:`x`; the modes vanish at both hinge nodes, so
the frame moves as the hinge interface does, and the revolute is a
``GenericJoint`` between the ground and that node with the rotation about
:math:`x` free. Gravity on the mast is the nodal load :math:`m_j g` (a
``LoadForceVector`` :math:`(\sum m_j) g` on the mass-weighted
``MarkerSuperElementPosition`` of all nodes, as in :mod:`exudyn_ffrf`); the
bob is an ``ObjectRigidBody`` with ``LoadMassProportional`` gravity, its ball
joint a ``SphericalJoint`` to the apex node. All start at rest, undeformed.
Integration: generalised-:math:`\alpha` (spectral radius 1) at constant
steps (:func:`exudyn_models._settings`).

**The comparison.** The interface point ``mast.tip`` (the apex, where the
bob hangs) and the bob's centre of mass over :math:`[0, 0.5]` s on 101
output times, Exudyn at ``n`` and ``2n`` steps and their Richardson
extrapolation :math:`(4 r_{2n} - r_n)/3` (the method is second order),
against symflex (IDAS, ``reltol`` 1e-11). Errors are relative to the
apex's deflection peak :math:`\max_t |r_{tip} - R_x(\varphi)\, x_{tip}|`
(symflex's hinge angle :math:`\varphi`; the elastic displacement of the
apex from where the rigid mast would hold it). symflex's undamped run also
reports its energy drift.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "fe_truss.toml"
#: Exudyn step ladder (multiples of n_out - 1 = 100 keep the sensor times on the output grid).
STEPS = (6400, 12800, 25600, 51200)
QUICK_STEPS = (12800, 25600)
SYMFLEX_RELTOL = 1e-11
NEWTON_RTOL, NEWTON_ATOL = 1e-10, 1e-12


def _bodies(system):
    return {b.name: b for b in system.bodies}


def read_structure_files(manifest: Path):
    """The structure's own files in Exudyn's layout, read without symflex.

    Returns
    -------
    coords : (N, 3) node positions (node index = position in the manifest's sorted node ids)
    K, M : scipy.sparse (3N, 3N), rows node-major ``(x, y, z)``
    sets : dict name -> list of node indices
    """
    import scipy.io as sio
    import scipy.sparse as sps

    data = json.loads(manifest.read_text())
    ids = sorted(int(k) for k in data["nodes"])
    index = {nid: i for i, nid in enumerate(ids)}
    coords = np.array([data["nodes"][str(nid)] for nid in ids], dtype=float)
    rows = np.array([3 * index[int(n)] + int(c) for n, c in data["dofs"]])
    if np.any(np.array([c for _, c in data["dofs"]]) > 2) or len(rows) != 3 * len(ids):
        raise ValueError(f"{manifest}: Exudyn's FEMinterface needs three translations per node and nothing else")
    P = sps.csr_matrix((np.ones(len(rows)), (rows, np.arange(len(rows)))), shape=(len(rows), len(rows)))

    def matrix(key):
        return sps.csr_matrix(P @ sps.csr_matrix(sio.mmread(manifest.parent / data[key])) @ P.T)

    sets = {k: [index[int(i)] for i in v] for k, v in data["node_sets"].items()}
    return coords, matrix("K"), matrix("M"), sets


def exudyn_modes(fem, hinge_nodes, count: int):
    r"""Exudyn's eigenmodes with the hinge nodes fixed, the rigid rotation about their axis dropped.

    Returns ``(Psi (3N, count), omega (count,), omega_rigid)``; ``omega_rigid``
    is the dropped eigenvector's frequency relative to the first elastic one.
    """
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):      # it prints its progress
        fem.ComputeEigenModesWithBoundaryNodes(boundaryNodes=list(hinge_nodes), nEigenModes=count + 1,
                                               useSparseSolver=False)
    lam = np.sort(np.asarray(fem.eigenValues, dtype=float))[:count + 1]
    omega = np.sqrt(lam)
    return fem.modeBasis["matrix"][:, 1:count + 1], omega[1:], float(omega[0] / omega[1])


def _rot_x(phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def exudyn_truss(system, n_steps: int, n_out: int | None = None, t_end: float | None = None) -> dict:
    """The truss pendulum of ``system`` (``examples/fe_truss.toml``) in Exudyn; see the module docstring.

    Returns a dict: ``t``, ``tip`` and ``bob`` (n_out, 3) positions, ``omega``
    (Exudyn's frequencies), ``omega_rigid`` (the dropped mode's, relative),
    ``wall_s`` (the solve), ``n_steps``.
    """
    import exudyn as exu
    import exudyn.itemInterface as ii
    import scipy.sparse as sps
    from exudyn.FEM import FEMinterface, ObjectFFRFreducedOrderInterface
    from exudyn_models import _settings, _solve

    b = _bodies(system)
    mast, bob = b["mast"], b["bob"]
    hinge = next(j for j in system.joints if j.name == "hinge")
    ball = next(j for j in system.joints if j.name == "ball")
    if tuple(hinge.axis) != (1.0, 0.0, 0.0) or dict(system.initial).keys() - {"hinge.rz"}:
        raise ValueError("this Exudyn model has the hinge along x and only hinge.rz set initially")
    phi0 = float(dict(system.initial).get("hinge.rz", 0.0))
    n_out = system.simulation.n_out if n_out is None else n_out
    t_end = system.simulation.t_end if t_end is None else t_end
    gvec = np.asarray(system.gravity, dtype=float)

    coords, K, M, sets = read_structure_files(Path(mast.structure))
    points = dict(mast.points)
    tip_node = sets[points[ball.parent_point]][0]
    fem = FEMinterface()
    fem.nodes = {"Position": coords}
    fem.massMatrix, fem.stiffnessMatrix = M, K
    fem.surface, fem.postProcessingModes = [], {}
    Psi, omega, omega_rigid = exudyn_modes(fem, sets[points[hinge.child_point]], mast.modes.count)
    fem.modeBasis = {"matrix": Psi, "type": "NormalModes"}

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    R0 = _rot_x(phi0)
    cms = ObjectFFRFreducedOrderInterface(fem)
    # without user functions this adds Exudyn's C++ ObjectFFRFreducedOrder (its own FFRF terms from M and Psi)
    obj = cms.AddObjectFFRFreducedOrderWithUserFunctions(exu, mbs, positionRef=[0.0, 0.0, 0.0],
                                                         rotationMatrixRef=R0, gravity=[0.0, 0.0, 0.0])
    o_ffrf, n_rb = obj["oFFRFreducedOrder"], obj["nRigidBody"]
    # Nodal gravity m_j g: (sum m_j) g on the mass-weighted mean of all nodes (its virtual work gives node j m_j g);
    # the masses are the lumped M's diagonal.
    if abs(M - sps.diags(M.diagonal())).max() > 0:
        raise ValueError("the nodal gravity load here needs a lumped (diagonal) mass matrix")
    mnode = M.diagonal()[0::3]
    m_all = mbs.AddMarker(ii.MarkerSuperElementPosition(bodyNumber=o_ffrf, meshNodeNumbers=list(range(len(mnode))),
                                                        weightingFactors=list(mnode / mnode.sum())))
    mbs.AddLoad(ii.LoadForceVector(markerNumber=m_all, loadVector=list(gvec * mnode.sum())))

    # The revolute: ground -> the frame node (the hinge interface moves with it: the modes vanish there).
    ground = mbs.AddObject(ii.ObjectGround())
    m_g = mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    m_frame = mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=n_rb))
    mbs.AddObject(ii.GenericJoint(markerNumbers=[m_g, m_frame], constrainedAxes=[1, 1, 1, 0, 1, 1]))

    # The bob: a rigid body hanging at the apex by a ball joint at its point P.
    P = np.asarray(dict(bob.points)[ball.child_point], dtype=float) - np.asarray(bob.com, dtype=float)
    x_tip = coords[tip_node]
    I = np.asarray(bob.inertia, dtype=float)
    ep0 = [np.cos(0.5 * phi0), np.sin(0.5 * phi0), 0.0, 0.0]         # Euler parameters of R_x(phi0)
    n_bob = mbs.AddNode(ii.NodeRigidBodyEP(referenceCoordinates=list(R0 @ (x_tip - P)) + ep0))
    o_bob = mbs.AddObject(ii.ObjectRigidBody(physicsMass=bob.mass, nodeNumber=n_bob,
                                             physicsInertia=[I[0, 0], I[1, 1], I[2, 2], I[1, 2], I[0, 2], I[0, 1]]))
    mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=o_bob)),
                                        loadVector=list(gvec)))
    m_tip = mbs.AddMarker(ii.MarkerSuperElementPosition(bodyNumber=o_ffrf, meshNodeNumbers=[int(tip_node)],
                                                        weightingFactors=[1.0]))
    m_P = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_bob, localPosition=list(P)))
    mbs.AddObject(ii.SphericalJoint(markerNumbers=[m_tip, m_P]))

    s_tip = mbs.AddSensor(ii.SensorMarker(markerNumber=m_tip, storeInternal=True,
                                          outputVariableType=exu.OutputVariableType.Position))
    s_bob = mbs.AddSensor(ii.SensorNode(nodeNumber=n_bob, storeInternal=True,
                                        outputVariableType=exu.OutputVariableType.Position))
    settings = _settings(exu, t_end, n_steps, n_out, sparse=False)
    # Newton to 1e-10 (exudyn_models' 1e-6 let the modified Newton stop before the mast's 0.1 mm deflection
    # was resolved: the apex error grew as the steps shrank, 5.9e-4 / 1.2e-3 / 14 x the peak at
    # 12800 / 25600 / 51200 steps; at 1e-10 it falls at second order, 4.6e-4 / 1.2e-4 / 2.9e-5).
    settings.timeIntegration.newton.relativeTolerance = NEWTON_RTOL
    settings.timeIntegration.newton.absoluteTolerance = NEWTON_ATOL
    wall, _ = _solve(mbs, exu, settings)
    tip, bobp = mbs.GetSensorStoredData(s_tip), mbs.GetSensorStoredData(s_bob)
    return {"t": tip[:, 0], "tip": tip[:, 1:4], "bob": bobp[:, 1:4], "omega": omega, "omega_rigid": omega_rigid,
            "wall_s": wall, "n_steps": int(n_steps)}


def symflex_truss(system, reltol: float = SYMFLEX_RELTOL) -> dict:
    """symflex's run of the same model (IDAS, undamped): apex, bob, hinge interface, hinge angle, the apex's
    deflection, energy drift."""
    from symflex.simulate import simulate_system

    t0 = time.process_time()
    tr = simulate_system(system, reltol=reltol, abstol=reltol * 1e-2).trajectory
    cpu = time.process_time() - t0
    phi = np.asarray(tr.column("hinge.rz"))
    tip = np.asarray(tr.outputs["mast.tip.position"])
    x_tip = np.asarray(_tip_reference(system), dtype=float)
    rigid = np.einsum("tij,j->ti", np.array([_rot_x(p) for p in phi]), x_tip)
    return {"t": np.asarray(tr.t), "tip": tip, "bob": np.asarray(tr.outputs["bob.C.position"]),
            "hinge": np.asarray(tr.outputs["mast.hinge.position"]), "phi": phi,
            "deflection": tip - rigid, "energy_drift_rel": float(tr.energy_drift_rel), "cpu_s": cpu}


def _tip_reference(system):
    """The apex's undeformed position in the body frame (the tip point's master: its node)."""
    from symflex.flex.structure import load_structure

    mast = _bodies(system)["mast"]
    st = load_structure(mast.structure)
    ids = st.node_sets[dict(mast.points)["tip"]]
    return st.coords[[st.node_index(i) for i in ids]].mean(axis=0)


def compare(sym: dict, exu_runs: list[dict]) -> list[dict]:
    """Errors of Exudyn's runs and of each Richardson pair against symflex, relative to the deflection peak."""
    peak = float(np.linalg.norm(sym["deflection"], axis=1).max())

    def err(tip, bob):
        return {"tip_err_rel": float(np.linalg.norm(tip - sym["tip"], axis=1).max() / peak),
                "bob_err_rel": float(np.linalg.norm(bob - sym["bob"], axis=1).max() / peak)}

    rows = []
    for k, r in enumerate(exu_runs):
        if r["t"].shape != sym["t"].shape or not np.allclose(r["t"], sym["t"], rtol=0, atol=1e-9):
            raise ValueError("Exudyn's sensor times are not symflex's output times")
        rows.append({"n_steps": r["n_steps"], "richardson": False, "wall_s": r["wall_s"], **err(r["tip"], r["bob"])})
        if k:
            c, f = exu_runs[k - 1], r
            if f["n_steps"] == 2 * c["n_steps"]:
                rows.append({"n_steps": f["n_steps"], "richardson": True, "wall_s": c["wall_s"] + f["wall_s"],
                             **err((4 * f["tip"] - c["tip"]) / 3, (4 * f["bob"] - c["bob"]) / 3)})
    return rows


def run(quick: bool = False, steps=None) -> dict:
    """The fe_frame part: frequencies, deflection peak, the error ladder, symflex's energy drift."""
    from simulation import exudyn_missing
    from symflex.model import load_model

    reason = exudyn_missing()
    if reason:
        return {"skipped": reason}
    system = load_model(MODEL)
    sym = symflex_truss(system)
    steps = steps or (QUICK_STEPS if quick else STEPS)
    exu_runs = [exudyn_truss(system, n) for n in steps]
    omega_sym = _symflex_omega(system)
    omega_exu = exu_runs[0]["omega"]
    return {"model": str(MODEL.relative_to(ROOT)), "symflex_reltol": SYMFLEX_RELTOL,
            "omega_symflex": omega_sym.tolist(), "omega_exudyn": omega_exu.tolist(),
            "omega_rel_diff": float(np.abs(omega_exu / omega_sym - 1).max()),
            "omega_rigid_rel": exu_runs[0]["omega_rigid"],
            "deflection_peak_m": float(np.linalg.norm(sym["deflection"], axis=1).max()),
            "energy_drift_rel": sym["energy_drift_rel"], "symflex_cpu_s": sym["cpu_s"],
            "rows": compare(sym, exu_runs)}


def _symflex_omega(system) -> np.ndarray:
    """symflex's frequencies of the mast with the rule's conditions (what ``symflex modes`` prints)."""
    from symflex.pipeline import flexible_invariants

    return np.asarray(flexible_invariants(system)["mast"].omega)


def markdown(r: dict) -> list[str]:
    """The part's table."""
    out = [f"`{r['model']}`: frequencies symflex / Exudyn agree to {r['omega_rel_diff']:.1e} "
           f"(Exudyn's dropped rigid mode at {r['omega_rigid_rel']:.1e} of the first); apex deflection peak "
           f"{r['deflection_peak_m']:.3g} m; symflex (IDAS, reltol {r['symflex_reltol']:g}) energy drift "
           f"{r['energy_drift_rel']:.1e}.", "",
           "| Exudyn steps | Richardson | apex error / peak | bob error / peak | Exudyn solve s |",
           "| --- | --- | --- | --- | --- |"]
    for row in r["rows"]:
        out.append(f"| {row['n_steps']} | {'yes' if row['richardson'] else 'no'} | {row['tip_err_rel']:.2e} | "
                   f"{row['bob_err_rel']:.2e} | {row['wall_s']:.2f} |")
    return out
