"""FE bodies (``type = "fe"``): model file and Python API, the rule at their interfaces, exact
invariants from M and the rigid fields, bad structure files; checked against the analytic beam."""

from __future__ import annotations

import dataclasses
import json
import shutil
import numpy as np
import pytest
import scipy.io as sio

from symflex.boundary import FEBoundary, Rule, choose
from symflex.cli import main
from symflex.errors import ModelError, ModeError
from symflex.flex import fem
from symflex.flex.enums import ReferenceFrame
from symflex.flex.invariants import invariants_from_fe
from symflex.flex.modes import modes_for_bc
from symflex.flex.section import Section
from symflex.flex.structure import (Interface, invariants_from_structure, structure_from_mesh,
                                    structure_modes)
from symflex.model import FEBody, FEModes, Ground, Joint, JointKind, ModeMethod, RigidBody, System, load_model
from symflex.pipeline import fe_body_data, fe_modes

from fe_common import LINK1, ROD, beam_structure, with_fe_body


@pytest.fixture(scope="module")
def link1(tmp_path_factory):
    """The double pendulum's link1 as a planar FE beam of 24 frame elements."""
    return beam_structure(tmp_path_factory.mktemp("link1"), **LINK1)


def dp_fe(tmp_path, structure, **kw):
    path = tmp_path / "dp_fe.toml"
    path.write_text(with_fe_body("double_pendulum.toml", "link1", structure, **kw))
    return path


# ------------------------------------------------------------------ model file and API
def test_model_file_equals_python_api(tmp_path, link1):
    """The model file's FE body (path relative to the model file) builds the same System as the API."""
    folder = tmp_path / "models"
    folder.mkdir()
    shutil.copytree(link1.parent, folder / "link1")
    text = with_fe_body("double_pendulum.toml", "link1", (folder / "link1" / "structure.json").relative_to(folder),
                        extra='damping_ratio = 0.02\nmethod = "eigen"\noverride = { B = "free" }')
    (folder / "m.toml").write_text(text)
    from_file = load_model(folder / "m.toml")
    body = FEBody("link1", str(folder / "link1" / "structure.json"), points={"A": "A", "B": "B", "M": "M"},
                  modes=FEModes(count=3, method=ModeMethod.EIGEN, damping_ratio=0.02, overrides={"B": "free"}))
    api = dataclasses.replace(from_file, bodies=tuple(body if b.name == "link1" else b for b in from_file.bodies))
    assert from_file == api
    assert from_file.elastic_bodies == (body,) and from_file.flexible_bodies == ()
    # the path is taken from the model file's folder, not the working directory
    assert from_file.body("link1").structure == str(folder / "link1" / "structure.json")


def test_points_by_node_id_and_node_set(tmp_path, link1):
    system = load_model(dp_fe(tmp_path, link1))
    body = dataclasses.replace(system.body("link1"), points={"A": "A", "B": {"node": 25}, "M": 13})
    system = dataclasses.replace(system, bodies=tuple(body if b.name == "link1" else b for b in system.bodies))
    b = choose(system).body("link1")
    assert [c.nodes for c in b.interfaces] == [(1,), (25,), (13,)]
    np.testing.assert_allclose([c.position for c in b.interfaces], [[0, 0, 0], [1, 0, 0], [0.5, 0, 0]])


# ------------------------------------------------------------------------------ the rule
def test_tree_rule_pins_the_root_interface_frees_the_elbow(tmp_path, link1):
    """Double pendulum (tree): the shoulder holds u_x, u_y at A, the elbow and M are free; one rigid
    mode (the rotation about A) is left, so the frame is partial Buckens."""
    b = choose(load_model(dp_fe(tmp_path, link1))).body("link1")
    assert isinstance(b, FEBoundary) and b.planar
    conds = {c.point: c for c in b.interfaces}
    assert conds["A"].labels == ("ux", "uy") and conds["A"].rule is Rule.ROOT_JOINT
    assert "root-side joint 'shoulder'" in conds["A"].reason
    assert conds["B"].labels == () and conds["B"].rule is Rule.LEAF_JOINT
    assert conds["M"].labels == () and conds["M"].rule is Rule.NO_JOINT
    assert b.rigid_modes == 1 and b.frame is ReferenceFrame.PARTIAL_BUCKENS


def test_loop_rule_holds_both_pins(tmp_path):
    """Slider crank (loop): both pins hold u_x, u_y (Proposal II); no rigid mode is left: chord frame."""
    rod = beam_structure(tmp_path, **ROD)
    path = tmp_path / "sc.toml"
    path.write_text(with_fe_body("slider_crank.toml", "rod", rod))
    b = choose(load_model(path)).body("rod")
    conds = {c.point: c for c in b.interfaces}
    assert conds["A"].labels == conds["B"].labels == ("ux", "uy")
    assert conds["A"].rule is conds["B"].rule is Rule.LOOP_JOINT
    assert b.rigid_modes == 0 and b.frame is ReferenceFrame.CHORD


def test_fe_link_modes_are_the_analytic_pinned_free_modes(tmp_path, link1):
    """The rule's FE modes of link1 are the pinned-free bending modes: the frequencies of the analytic
    beam within the discretisation error of 24 cubic elements (mode k: about (beta_k h)^4 / 1400, 2.3e-5
    for the third), and those of the same elements as a pinned-free FE beam to 1e-9."""
    system = load_model(dp_fe(tmp_path, link1))
    sm = fe_modes(system, system.body("link1"), choose(system).body("link1"))
    sec = Section(rhoA=LINK1["section"].rhoA, EIz=LINK1["section"].EIz)
    exact = modes_for_bc(1.0, sec, "pinned-free", 3)
    np.testing.assert_allclose(sm.omega, modes_for_bc(1.0, sec, "pinned-free", 3, fem=24).omega, rtol=1e-9)
    assert np.all(np.abs(sm.omega / exact.omega - 1) < (exact.beta_l / 24) ** 4 / 1400)
    assert np.all(sm.omega > exact.omega)   # a conforming FE model is stiffer
    check = sm.verify_frame()
    assert check["frame"] == "partial_buckens" and check["held"] < 1e-14 and check["rigid"] < 1e-13


def test_override_frees_a_held_interface_with_a_warning(tmp_path, link1):
    system = load_model(dp_fe(tmp_path, link1, extra='override = { A = "free" }'))
    with pytest.warns(UserWarning, match="frees ux, uy where the joint holds the body"):
        b = choose(system).body("link1")
    assert b.at("A").overridden and b.at("A").labels == () and b.frame is ReferenceFrame.BUCKENS
    assert b.rigid_modes == 3
    # free-free modes: the first is the analytic free-free frequency
    sm = fe_modes(system, system.body("link1"), b)
    ff = modes_for_bc(1.0, Section(rhoA=2.7, EIz=50.0), "free-free", 1, fem=24).omega[0]
    assert sm.omega[0] == pytest.approx(ff, rel=1e-9)
    assert sm.verify_frame()["Ct"] < 1e-12


# ------------------------------------------------------------------------- invariants
def _spatial_beam(elements=24):
    sec = Section(rhoA=2.7, EA=7.0e7, EIy=50.0, EIz=30.0, GJ=20.0, rhoIp=0.01)
    mesh = fem.line_mesh(1.0, elements, sec)
    return sec, mesh, structure_from_mesh(mesh, {"A": [1], "B": [elements + 1]})


def _Cr0(d):
    P = d.P
    out = np.array([P[1, 2, 0, 1:] - P[2, 1, 0, 1:], P[2, 0, 0, 1:] - P[0, 2, 0, 1:], P[0, 1, 0, 1:] - P[1, 0, 0, 1:]])
    return out + (d.J_rot[:3, 3:] if d.J_rot is not None else 0.0)


def test_mass_com_inertia_exact_from_M_and_rigid_fields():
    """A spatial beam of 24 frame elements pinned at A (revolute about z): mass, first moment and the
    inertia about A equal the analytic rod (rhoA L, rhoA L^2 / 2, rhoA L^3 / 3, polar rhoIp L) to round-off;
    C_t, C_r0 and M_e equal the consistent-mass quadrature of the same FE fields (their element shape
    functions, :func:`invariants_from_fe`) to round-off. The deformation-dependent second moments are the
    approximated (lumped) ones: within 1 % of the consistent values on this mesh."""
    sec, mesh, st = _spatial_beam()
    sm = structure_modes(st, [Interface("A", "A", None, JointKind.REVOLUTE), Interface("B", "B")], 6)
    inv = invariants_from_structure(sm)
    m, L = sec.rhoA, 1.0
    assert inv.mass == pytest.approx(m * L, rel=1e-14)
    np.testing.assert_allclose(inv.F[:, 0], [m * L ** 2 / 2, 0, 0], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(inv.inertia_origin, np.diag([sec.rhoIp * L, m * L ** 3 / 3, m * L ** 3 / 3]),
                               rtol=1e-13, atol=1e-14)
    ref = invariants_from_fe(mesh, sm.vectors, np.diag(sm.omega ** 2), sm.omega, {"A": 0, "B": 24})
    np.testing.assert_allclose(inv.F[:, 1:], ref.F[:, 1:], atol=1e-13 * np.abs(ref.F).max())
    np.testing.assert_allclose(_Cr0(inv), _Cr0(ref), atol=1e-13 * np.abs(_Cr0(ref)).max())
    Me_eom = np.einsum("iikl->kl", inv.P[:, :, 1:, 1:]) + inv.J_rot[3:, 3:]
    np.testing.assert_allclose(Me_eom, ref.Me, atol=1e-13)
    np.testing.assert_allclose(Me_eom, np.eye(6), atol=1e-12)
    # approximated: P_kl and the symmetric part of P_0k (HRZ lumping), measured against the consistent ones
    Pkl = np.abs(inv.P[:, :, 1:, 1:] - ref.P[:, :, 1:, 1:]).max() / np.abs(ref.P[:, :, 1:, 1:]).max()
    sym = lambda P: P[:, :, 0, 1:] + P.transpose(1, 0, 2, 3)[:, :, 0, 1:]  # noqa: E731
    P0k = np.abs(sym(inv.P) - sym(ref.P)).max() / np.abs(sym(ref.P)).max()
    assert 1e-5 < Pkl < 1e-2 and 1e-5 < P0k < 1e-2       # approximated, and by how much (docs/model_file.md)


def test_planar_body_data_match_the_analytic_beam(tmp_path, link1):
    """The FE link's body data against the analytic pinned-free beam's (the same rule, 3 modes):
    mass and in-plane inertia exact, the modal mass and the node shapes at the pin and the tip within
    the FE discretisation of the third mode (1e-4; the signs of the modes are the analytic ones after scaling)."""
    system = load_model(dp_fe(tmp_path, link1))
    d = fe_body_data(system, system.body("link1"), choose(system).body("link1"))
    analytic = load_model("examples/double_pendulum.toml")
    from symflex.pipeline import flexible_invariants
    a = flexible_invariants(analytic)["link1"]
    assert d.mass == pytest.approx(a.mass, rel=1e-14)
    np.testing.assert_allclose(d.F[:, 0], a.F[:, 0], atol=1e-14)
    assert d.inertia_origin[2, 2] == pytest.approx(a.inertia_origin[2, 2], rel=1e-14)
    # int c c^T dm stays a (positive semi-definite) second moment of a line mass on the x axis
    assert np.linalg.eigvalsh(d.P[:, :, 0, 0]).min() >= 0.0 and d.P[1, 1, 0, 0] == d.P[2, 2, 0, 0] == 0.0
    scale = np.sign(a.nodes["B"].Phi[1] / d.nodes["B"].Phi[1]) * np.sqrt(np.diag(a.Me) / np.diag(d.Me))
    np.testing.assert_allclose(d.nodes["B"].Phi[1] * scale, a.nodes["B"].Phi[1], rtol=1e-4)
    np.testing.assert_allclose(d.nodes["B"].Psi[2] * scale, a.nodes["B"].Psi[2], rtol=1e-4)
    assert np.all(d.nodes["A"].Phi == 0.0)
    np.testing.assert_allclose(d.F[1, 1:] * scale, a.F[1, 1:], rtol=1e-5)
    assert d.frame == "partial_buckens"


# ------------------------------------------------------------------------------ bad input
def _bad(tmp_path, link1, edit_structure=None, edit_model=None):
    folder = tmp_path / "s"
    shutil.copytree(link1.parent, folder)
    if edit_structure:
        edit_structure(folder)
    text = with_fe_body("double_pendulum.toml", "link1", folder / "structure.json")
    if edit_model:
        text = edit_model(text)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def _nonsymmetric(d):
    K = sio.mmread(d / "K.mtx").tocsr().tolil()
    K[3, 7] += 1e3
    sio.mmwrite(d / "K.mtx", K.tocoo())


def _indefinite(d):
    M = sio.mmread(d / "M.mtx").tocsr().tolil()
    M[5, 5] = -1.0
    sio.mmwrite(d / "M.mtx", M.tocoo(), symmetry="symmetric")


def _manifest(edit):
    def apply(d):
        data = json.loads((d / "structure.json").read_text())
        edit(data)
        (d / "structure.json").write_text(json.dumps(data))
    return apply


BAD = {
    "missing node set": (None, lambda t: t.replace('B = "B"', 'B = "tip"'), "bodies.link1.points.B",
                         "no node set 'tip'"),
    "point on no node": (None, lambda t: t.replace('M = "M"', "M = { node = 99 }"), "bodies.link1.points.M",
                         "lies on no node"),
    "non-symmetric K": (_nonsymmetric, None, ": K:", "K is not symmetric"),
    "indefinite M": (_indefinite, None, ": M:", "M is indefinite"),
    "DOF map shorter than K": (_manifest(lambda d: d.update(dofs=d["dofs"][:-1])), None, ": K:",
                               "the DOF map has 74 entries"),
    "DOF map component": (_manifest(lambda d: d["dofs"][0].__setitem__(1, 7)), None, "dofs", "not 0..5"),
    "node set of unknown nodes": (_manifest(lambda d: d["node_sets"].__setitem__("M", [400])), None,
                                  "node_sets.M", "unknown nodes"),
    "matrix outside the folder": (_manifest(lambda d: d.update(K="../../K.mtx")), None, ": K:",
                                  "outside the manifest's folder"),
    "missing file": (None, lambda t: t.replace("structure.json", "nothere.json"), "bodies.link1.structure",
                     "does not exist"),
    "a directory": (None, lambda t: t.replace("/structure.json", ""), "bodies.link1.structure", "is a directory"),
    "supported structure": (lambda d: (lambda K: sio.mmwrite(d / "K.mtx", K, symmetry="symmetric"))(
        (sio.mmread(d / "K.mtx").tocsr() + 1e6 * _e00(75)).tocoo()), None, ": K:", "not free"),
}


def _e00(n):
    import scipy.sparse as sps
    return sps.csr_matrix(([1.0], ([0], [0])), shape=(n, n))


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_structure_input_is_one_line_exit_2(tmp_path, link1, case, capsys):
    edit_structure, edit_model, item, what = BAD[case]
    path = _bad(tmp_path, link1, edit_structure, edit_model)
    assert main(["bcs", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("symflex: ") and "Traceback" not in err
    assert item in err and what in err and "(fix: " in err


def test_structure_errors_name_the_file_in_python(tmp_path, link1):
    path = _bad(tmp_path, link1, _indefinite)
    with pytest.raises(ModeError, match="indefinite") as info:
        choose(load_model(path))
    assert info.value.source.endswith("structure.json")
    with pytest.raises(ModelError, match="does not exist"):
        FEBody("x", str(tmp_path / "none.json"))
    with pytest.raises(ModelError, match="unknown structure file type"):
        FEBody("x", str(path))


# ------------------------------------------------------------------------ the rule, shown
def test_bcs_and_modes_show_the_interface_conditions(tmp_path, link1, capsys):
    path = dp_fe(tmp_path, link1)
    assert main(["bcs", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    body = doc["bodies"][0]
    assert body["type"] == "fe" and body["frame"] == "partial_buckens" and body["rigid_modes"] == 1
    held = {c["point"]: c["held"] for c in body["interfaces"]}
    assert held == {"A": ["ux", "uy"], "B": [], "M": []}
    assert "root-side joint 'shoulder' (revolute)" in body["interfaces"][0]["reason"]
    assert main(["bcs", str(path)]) == 0
    text = capsys.readouterr().out
    assert "frame partial_buckens, 1 rigid mode left" in text and "held ux, uy" in text
    assert main(["modes", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    body = doc["bodies"][0]
    assert body["method"] == "eigen" and body["n"] == 3
    assert body["frame_check"]["held"] < 1e-14 and body["frame_check"]["rigid"] < 1e-13
    assert body["omega"][0] == pytest.approx(66.3494, rel=1e-5)   # pinned-free: (3.9266)^2 sqrt(EI / rhoA)
    assert main(["modes", str(path)]) == 0
    assert "frame: partial_buckens (verified: held" in capsys.readouterr().out


def test_clamped_override_gives_the_tangent_frame_and_clamped_free_modes(tmp_path, link1):
    """Overriding the rule with a clamp at A (u_x, u_y and r_z held): tangent frame, no rigid mode,
    clamped-free modes; warned, since the joint frees r_z."""
    system = load_model(dp_fe(tmp_path, link1, extra='override = { A = ["ux", "uy", "rz"] }'))
    with pytest.warns(UserWarning, match="holds rz where the joint transmits no reaction"):
        b = choose(system).body("link1")
    assert b.frame is ReferenceFrame.TANGENT and b.rigid_modes == 0
    sm = fe_modes(system, system.body("link1"), b)
    cf = modes_for_bc(1.0, Section(rhoA=2.7, EIz=50.0), "clamped-free", 3, fem=24).omega
    np.testing.assert_allclose(sm.omega, cf, rtol=1e-9)
    assert sm.verify_frame()["held"] < 1e-14


def test_override_that_makes_the_body_indeterminate_is_warned(tmp_path, link1):
    system = load_model(dp_fe(tmp_path, link1, extra='override = { B = "pinned" }'))
    with pytest.warns(UserWarning) as record:
        b = choose(system).body("link1")
    texts = " ".join(str(w.message) for w in record)
    assert "statically indeterminate" in texts and "holds ux, uy where the joint transmits no reaction" in texts
    assert b.frame is ReferenceFrame.CHORD and b.rigid_modes == 0


def _frame_system(axis=(0.0, 0.0, 1.0), count=4, top_joint=False):
    bodies = [Ground("ground", points={"O": (0.0, 0.0, 0.0), "T": (0.0, 0.0, 1.0)}),
              FEBody("tower", "examples/fe_frame/structure.json", points={"base": "base", "top": "top"},
                     modes=FEModes(count=count))]
    joints = [Joint("hinge", JointKind.REVOLUTE, "ground", "O", "tower", "base", axis=axis,
                    axis2=(0.0, 1.0, 0.0) if abs(axis[0]) > 0.5 else (1.0, 0.0, 0.0))]
    if top_joint:
        bodies.append(RigidBody("mass", 1.0, points={"P": (0.0, 0.0, 0.0)}))
        joints.append(Joint("ball", JointKind.SPHERICAL, "tower", "top", "mass", "P"))
    return System("tower", bodies=bodies, joints=joints)


def test_spatial_frame_on_a_revolute_joint():
    """The examples/fe_frame tower on a revolute joint about z at its base (4 feet tied to the base
    centre): the base holds ux, uy, uz, rx, ry, one rigid mode (about z) is left, the top is free."""
    b = choose(_frame_system()).body("tower")
    assert b.at("base").labels == ("ux", "uy", "uz", "rx", "ry") and b.at("top").labels == ()
    assert b.rigid_modes == 1 and b.frame is ReferenceFrame.PARTIAL_BUCKENS and not b.planar
    assert len(b.at("base").nodes) == 4
    np.testing.assert_allclose(b.at("top").position, [0.0, 0.0, 1.0], atol=1e-15)


def test_oblique_joint_axis_holds_oblique_directions():
    """A hinge axis along x + y (body axes): it holds the rotation about z and one about x - y, oblique to
    the body axes and named so; the held rows are orthonormal and leave the rotation about the axis free."""
    a = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    b = choose(_frame_system(axis=tuple(a))).body("tower")
    c = b.at("base")
    assert c.labels == ("ux", "uy", "uz", "rz", "1 oblique direction") and b.rigid_modes == 1
    rows = c.rows
    np.testing.assert_allclose(rows @ rows.T, np.eye(5), atol=1e-12)
    assert np.abs(rows[:, 3:] @ a).max() < 1e-12        # the rotation about the axis stays free
    sm = fe_modes(_frame_system(axis=tuple(a)), _frame_system().body("tower"), b)
    assert sm.verify_frame()["held"] < 1e-12
