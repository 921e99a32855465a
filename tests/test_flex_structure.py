"""FE structures read from files, RBE2 interfaces with joints, invariants; the
examples/fe_frame space frame end to end."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from symflex.errors import ModeError
from symflex.flex import fem
from symflex.flex.enums import DeformationKind
from symflex.flex.modes import modes_for_bc
from symflex.flex.section import Section
from symflex.flex.structure import (Interface, invariants_from_structure, load_structure, save_structure,
                                    structure_from_mesh, structure_modes)
from symflex.model.kinds import JointKind

ROOT = Path(__file__).resolve().parents[1]
SEC = Section(rhoA=2.0, EA=400.0, EIy=5.0, EIz=3.0, GJ=1.5, rhoIp=0.05)
L, NE = 1.5, 12


def beam_structure(tmp_path, suffix):
    mesh = fem.line_mesh(L, NE, SEC)
    st = structure_from_mesh(mesh, {"root": [1], "tip": [NE + 1], "tipzone": [NE, NE + 1]})
    path = save_structure(st, tmp_path / ("beam.npz" if suffix == "npz" else "beam"))
    return mesh, st, load_structure(path)


@pytest.mark.parametrize("suffix", ["npz", "mtx"])
def test_roundtrip(tmp_path, suffix):
    mesh, st, back = beam_structure(tmp_path, suffix)
    assert abs(back.K - st.K).max() < 1e-12 * abs(st.K).max()
    assert abs(back.M - st.M).max() < 1e-12 * abs(st.M).max()
    np.testing.assert_array_equal(back.dof_comp, st.dof_comp)
    assert back.node_sets["tipzone"] == (NE, NE + 1)


def test_clamped_interface_gives_clamped_free_modes(tmp_path):
    _, _, st = beam_structure(tmp_path, "mtx")
    sm = structure_modes(st, [Interface("root", "root", None, JointKind.FIXED)], 8)
    assert sm.rigid.shape[1] == 0 and sm.frame == "tangent"
    expected = np.sort(np.concatenate([
        modes_for_bc(L, SEC, "clamped-free", 8, fem=NE).omega,
        modes_for_bc(L, SEC, "clamped-free", 8, kind=DeformationKind.BENDING_Z, fem=NE).omega,
        modes_for_bc(L, SEC, "fixed-free", 8, kind=DeformationKind.AXIAL, fem=NE).omega,
        modes_for_bc(L, SEC, "fixed-free", 8, kind=DeformationKind.TORSION, fem=NE).omega]))[:8]
    np.testing.assert_allclose(sm.omega, expected, rtol=1e-9)
    assert sm.frame_residuals()["held@root"] < 1e-14


def test_revolute_interface_leaves_one_rotation(tmp_path):
    _, _, st = beam_structure(tmp_path, "npz")
    sm = structure_modes(st, [Interface("root", "root", None, JointKind.REVOLUTE)], 3)
    assert sm.rigid.shape[1] == 1 and sm.frame == "partial_buckens"
    pf = modes_for_bc(L, SEC, "pinned-free", 3, fem=NE).omega
    # pinned-free x-y bending modes appear among the structure's modes
    for w in pf[:1]:
        assert np.min(np.abs(sm.omega / w - 1)) < 1e-9
    # the rigid mode is the rotation about z through the pin: u_y = x theta
    r = sm.rigid[:, 0]
    tip = st.dof(NE + 1, 1)
    assert abs(r[tip] / r[st.dof(NE + 1, 5)] - L) < 1e-10


def test_free_structure_buckens_and_invariants(tmp_path):
    _, _, st = beam_structure(tmp_path, "mtx")
    sm = structure_modes(st, [Interface("root", "root"), Interface("tip", "tip")], 4)
    assert sm.rigid.shape[1] == 6 and sm.frame == "buckens"
    res = sm.frame_residuals()
    assert res["Ct"] < 1e-10 and res["Cr"] < 1e-10
    inv = invariants_from_structure(sm, {"mid": NE // 2 + 1})
    m = SEC.rhoA * L
    assert inv.mass == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(inv.F[:, 0], [m * L / 2, 0, 0], rtol=1e-12, atol=1e-12)
    # the inertia about the root comes from M and the rigid fields: exact for the consistent mass
    # (rod m L^2 / 3 about y and z, the sections' polar inertia rhoIp L about x)
    np.testing.assert_allclose(inv.inertia_origin, np.diag([SEC.rhoIp * L, m * L**2 / 3, m * L**2 / 3]),
                               rtol=1e-12, atol=1e-12 * m * L**2)
    np.testing.assert_allclose(inv.Me, np.eye(4), atol=1e-10)
    # single-node interfaces do not stiffen: free-free beam modes
    ff = modes_for_bc(L, SEC, "free-free", 1, fem=NE).omega[0]
    assert np.min(np.abs(sm.omega / ff - 1)) < 1e-9
    np.testing.assert_allclose(inv.nodes["tip"].c, [L, 0, 0])
    tipdofs = [st.dof(NE + 1, c) for c in range(6)]
    np.testing.assert_allclose(inv.nodes["tip"].Phi, sm.vectors[tipdofs[:3]], atol=1e-12)


def test_rbe2_tie_is_rigid(tmp_path):
    _, _, st = beam_structure(tmp_path, "npz")
    sm = structure_modes(st, [Interface("root", "root", None, JointKind.FIXED),
                              Interface("tip", "tipzone", (L, 0.0, 0.0), None)], 3)
    a, b = NE, NE + 1
    for k in range(sm.n):
        v = sm.vectors[:, k]
        th = np.array([v[st.dof(b, c)] for c in (3, 4, 5)])
        th_a = np.array([v[st.dof(a, c)] for c in (3, 4, 5)])
        np.testing.assert_allclose(th, th_a, atol=1e-12)
        ua = np.array([v[st.dof(a, c)] for c in range(3)])
        ub = np.array([v[st.dof(b, c)] for c in range(3)])
        np.testing.assert_allclose(ub, ua + np.cross(th, [L / NE, 0, 0]), atol=1e-12)


def test_errors(tmp_path):
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ModeError, match="bad.json"):
        load_structure(tmp_path / "bad.json")
    _, _, st = beam_structure(tmp_path, "npz")
    with pytest.raises(ModeError, match="only"):
        structure_modes(st, [Interface("root", "root", None, JointKind.FIXED)], 1000)
    with pytest.raises(ModeError, match="two interfaces"):
        structure_modes(st, [Interface("a", "tip"), Interface("b", "tipzone")], 2)


def _example():
    spec = importlib.util.spec_from_file_location("make_fe_frame", ROOT / "examples" / "make_fe_frame.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_frame_end_to_end(tmp_path):
    ex = _example()
    assert ex.main([str(tmp_path)]) == 0
    committed = load_structure(ROOT / "examples" / "fe_frame")
    fresh = load_structure(tmp_path)
    assert abs(committed.K - fresh.K).max() <= 1e-12 * abs(fresh.K).max()
    # modes via the files equal the modes of the in-memory FE model
    mesh, sets = ex.frame_mesh()
    direct = structure_modes(structure_from_mesh(mesh, {k: [i + 1 for i in v] for k, v in sets.items()}),
                             ex.interfaces(), 6)
    via_file = structure_modes(committed, ex.interfaces(), 6)
    np.testing.assert_allclose(via_file.omega, direct.omega, rtol=1e-9)
    assert via_file.rigid.shape[1] == 1       # the revolute base leaves the rotation about z
    inv = invariants_from_structure(via_file)
    np.testing.assert_allclose(inv.Me, np.eye(6), atol=1e-10)
    assert inv.mass == pytest.approx(mesh.sections[0].rhoA *
                                     sum(np.linalg.norm(mesh.coords[b] - mesh.coords[a]) for a, b in mesh.elements),
                                     rel=1e-10)
