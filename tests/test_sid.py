"""SID files (standard input data, Wallrapp 1994): read as an FE body's data and written for any flexible
body, against welib's independent SID writer (``welib.yams.sid``, the ``sid`` extra) and read back."""

from __future__ import annotations

import dataclasses
import json
import warnings

import casadi
import numpy as np
import pytest

from symflex.build import build
from symflex.cli import main
from symflex.errors import ModeError, SymflexWarning
from symflex.flex.invariants import BodyData, NodeShapes
from symflex.flex.sid import body_data_from_sid, read_sid, sid_from_body_data, write_sid
from symflex.model import load_model
from symflex.pipeline import flexible_invariants
from symflex.simulate import simulate_system

from fe_common import ROOT

welib_sid = pytest.importorskip("welib.yams.sid", reason="welib (the independent SID writer) is not installed: "
                                                          "pip install '.[sid]'")

L, NODES, E = 1.0, 11, 7.0e10
RHOA, EIY, EIZ = 2.7, 50.0, 30.0
WELD = """name = "sid_beam"
[[bodies]]
name = "ground"
type = "ground"
points = {{ O = [0.0, 0.0, 0.0] }}
[[bodies]]
name = "beam"
{body}
[[joints]]
name = "weld"
kind = "fixed"
parent = "ground.O"
child = "beam.A"
"""


def welib_beam():
    """welib's SID of a clamped-free beam along x from its own FE (10 frame elements), first two modes:
    bending in x-y (EI_z = 30) and in x-z (EI_y = 50), normalised to a unit tip displacement."""
    x = np.linspace(0.0, L, NODES)
    one = np.ones(NODES)
    return welib_sid.Beam2SID(np.vstack([x, 0 * x, 0 * x]), [0, 1], RHOA * one, EIY / E * one, EIZ / E * one,
                              G=2.6e10, Kv=1e-8 * one, A=1e-3 * one, E=E)


@pytest.fixture(scope="module")
def welib_file(tmp_path_factory):
    sid = welib_beam()
    path = tmp_path_factory.mktemp("sid") / "welib_beam.sid"
    path.write_text(str(sid))            # welib's own text writer
    return sid, path


def test_welib_sid_read_simulated_frequencies_and_mass(welib_file, tmp_path):
    """The welib file as an FE body welded to the ground: the mass and the modal frequencies equal
    welib's (to its 7 printed digits), and the simulated free vibration from a first-mode start rings at
    welib's first frequency (zero crossings over 2 s, 1e-6) and conserves the energy (dopri5: 1e-8)."""
    sid, path = welib_file
    model = tmp_path / "weld.toml"
    model.write_text(WELD.format(body=f'type = "fe"\nstructure = "{path.as_posix()}"\n'
                                      "points = { A = { node = 1 }, B = { node = 11 } }"))
    system = load_model(model)
    with pytest.warns(SymflexWarning, match="first-order Oe is not a mass moment"):
        data = flexible_invariants(system)["beam"]
    assert data.mass == pytest.approx(sid.refmod.mass, rel=1e-12)
    np.testing.assert_allclose(data.omega / (2 * np.pi), sid.freq[:2], rtol=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SymflexWarning)
        run = simulate_system(system, t_end=2.0, n_out=4001, points=["beam.B"], y0={"beam.eta1": 0.01},
                              fixed=["beam.eta1", "beam.eta2"], reltol=1e-10, abstol=1e-13, integrator="dopri5")
    tr = run.trajectory
    y = np.asarray(tr.outputs["beam.B.position"])[:, 1]
    assert np.abs(y).max() == pytest.approx(0.01, rel=1e-6)      # welib's modes: unit tip displacement
    i = np.nonzero((y[:-1] > 0) & (y[1:] <= 0))[0]
    tz = tr.t[i] - y[i] * (tr.t[i + 1] - tr.t[i]) / (y[i + 1] - y[i])
    assert (len(tz) - 1) / (tz[-1] - tz[0]) == pytest.approx(sid.freq[0], rel=1e-6)
    assert tr.energy_drift_rel < 1e-8
    assert np.abs(np.asarray(tr.outputs["beam.B.position"])[:, 2]).max() < 1e-12   # the x-z mode stays at rest


def _scaled(data: BodyData, s: np.ndarray) -> BodyData:
    """The same body with mode k scaled by s_k (a change of the modal coordinates' units)."""
    z = np.concatenate([[1.0], s])
    J_rot = None if data.J_rot is None else data.J_rot * np.outer(np.r_[1, 1, 1, s], np.r_[1, 1, 1, s])
    nodes = {k: NodeShapes(v.c, v.Phi * s, v.Psi * s) for k, v in data.nodes.items()}
    S = np.outer(s, s)
    return dataclasses.replace(data, F=data.F * z, P=data.P * np.outer(z, z), Me=data.Me * S, Ke=data.Ke * S,
                               De=data.De * S, J_rot=J_rot, nodes=nodes)


def test_symflex_sid_carries_welib_objects_and_values(welib_file, tmp_path):
    """symflex's SID of the same beam (its own 10 frame elements, clamped by the weld, bending in both
    planes, the sections' polar inertia per length taken as welib's: the mass per length) carries the
    objects of welib's file with the same values, to welib's printed digits (relative to each object's
    largest entry: 2e-6), once the modes have welib's normalisation (unit tip displacement). welib's
    Beam2SID adds geometric-stiffening terms to the first orders of Ct and Oe (its ``GKg``): they are
    taken off its file's values before the comparison (symflex writes the inertia terms only)."""
    sid, path = welib_file
    model = tmp_path / "beam.toml"
    model.write_text(WELD.format(body=f'type = "beam"\nlength = {L}\nrhoA = {RHOA}\nEIz = {EIZ}\nEIy = {EIY}\n'
                                      f"rhoIp = {RHOA}\npoints = {{ A = 0.0, B = {L} }}\n[bodies.modes]\n"
                                      "bending_y = 1\nbending_z = 1\nfem_elements = 10"))
    data = flexible_invariants(load_model(model))["beam"]
    tip = data.nodes["B"].Phi
    ours = sid_from_body_data(_scaled(data, 1.0 / np.array([tip[1, 0], tip[2, 1]])), ["A", "B"])
    out = write_sid(_scaled(data, 1.0 / np.array([tip[1, 0], tip[2, 1]])), tmp_path / "ours.sid", ["A", "B"])
    theirs, mine = read_sid(path), read_sid(out)
    stiffening = {"Oe": [(i, sid.GKg[k]) for i, k in enumerate(("omxx", "omyy", "omzz", "omxy", "omxz", "omyz"))],
                  "Ct": [(0, sid.GKg["t_ax"])]}                     # Ct: along the beam axis x
    size = {name: max(np.abs(t.M0).max(), np.abs(t.M1).max(initial=0.0) if t.order else 0.0, 1e-300)
            for name, t in theirs.objects.items()}            # each object's size, before the subtraction
    for name, terms in stiffening.items():
        for i, G in terms:
            theirs.objects[name].M1[:, i, :] -= G
    assert [nd.number for nd in mine.nodes] == [1, 2] and mine.nq == theirs.nq == 2
    assert mine.mass == pytest.approx(theirs.mass, rel=1e-12)
    for name in ("mdCM", "J", "Ct", "Cr", "Me", "Gr", "Ge", "Oe", "ksigma", "Ke", "De"):
        a, b = mine.objects[name], theirs.objects[name]
        assert (a.nrow, a.ncol) == (b.nrow, b.ncol), name
        np.testing.assert_allclose(a.M0, b.M0, atol=2e-6 * size[name], err_msg=name)
        if b.order >= 1:
            np.testing.assert_allclose(a.M1, b.M1, atol=2e-6 * size[name], err_msg=name)
    tip_w = theirs.node(NODES).objects
    np.testing.assert_allclose(mine.node(2).objects["phi"].M0, tip_w["phi"].M0, atol=1e-6)
    np.testing.assert_allclose(mine.node(2).objects["psi"].M0, tip_w["psi"].M0, atol=2e-6)
    assert ours.objects["Ke"].M0[0, 0] == pytest.approx(sid.Ke.M0[0, 0], rel=1e-6)


def _eom_numbers(system, data):
    """M and h of the derived equations at a few random states (CasADi evaluation)."""
    built = build(system, bodies={"link1": data})
    cm = built.model
    f = casadi.Function("f", [cm.y, cm.yd, cm.t, cm.p], [cm.M, cm.h])
    rng = np.random.default_rng(3)
    out = []
    for _ in range(3):
        y, yd = rng.normal(size=cm.ny) * 0.3, rng.normal(size=cm.ny)
        M, h = f(y, yd, 0.1, cm.p_values)
        out.append((np.array(M), np.array(h)))
    return out


@pytest.mark.parametrize("source", ["beam", "fe"])
def test_own_sid_reads_back_to_round_off(tmp_path, source):
    """symflex writes a SID (17 digits) and reads it back: the same SID objects (1e-12) and the same
    equations of motion of the double pendulum (M and h at random states, 1e-12 of their size), for the
    analytic beam and for the FE body (24 in-plane elements) of link1."""
    from fe_common import LINK1, beam_structure, with_fe_body
    if source == "beam":
        system = load_model(ROOT / "examples" / "double_pendulum.toml")
    else:
        structure = beam_structure(tmp_path, **LINK1)
        (tmp_path / "m.toml").write_text(with_fe_body("double_pendulum.toml", "link1", structure))
        system = load_model(tmp_path / "m.toml")
    data = flexible_invariants(system)["link1"]
    path = write_sid(data, tmp_path / "link1.sid")
    sid = read_sid(path)
    back = body_data_from_sid(sid, {name: k for k, name in enumerate(sorted(data.nodes), start=1)})
    again = sid_from_body_data(back)
    first = sid_from_body_data(data)
    for name, obj in first.objects.items():
        for arr in ("M0", "M1"):
            a, b = getattr(again.objects[name], arr), getattr(obj, arr)
            np.testing.assert_allclose(a, b, atol=1e-12 * max(np.abs(b).max(initial=0.0), 1e-300), err_msg=name)
    for (M1, h1), (M2, h2) in zip(_eom_numbers(system, data), _eom_numbers(system, back)):
        np.testing.assert_allclose(M2, M1, atol=1e-12 * np.abs(M1).max())
        np.testing.assert_allclose(h2, h1, atol=1e-12 * np.abs(h1).max())


def test_modes_writes_a_sid_and_a_model_uses_it(tmp_path, capsys):
    """``symflex modes MODEL --sid OUT.sid``: the double pendulum's link1; a model with that SID as the
    link (nodes 1, 2 = points A, B) simulates the analytic model's motion (1e-9 rad)."""
    out = tmp_path / "link1.sid"
    assert main(["modes", str(ROOT / "examples" / "double_pendulum.toml"), "--sid", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["sid"]["nodes"] == {"A": 1, "B": 2} and doc["sid"]["nq"] == 3
    text = (ROOT / "examples" / "double_pendulum.toml").read_text()
    start, end = text.index('name = "link1"'), text.index("[[bodies]]", text.index('name = "link1"'))
    text = text[:start] + (f'name = "link1"\ntype = "fe"\nstructure = "{out.as_posix()}"\n'
                           "points = { A = { node = 1 }, B = { node = 2 } }\n") + text[end:]
    (tmp_path / "sid_model.toml").write_text(text)
    a = simulate_system(load_model(ROOT / "examples" / "double_pendulum.toml"), t_end=0.3, n_out=31).trajectory
    b = simulate_system(load_model(tmp_path / "sid_model.toml"), t_end=0.3, n_out=31).trajectory
    np.testing.assert_allclose(b.y[:, :2], a.y[:, :2], atol=1e-9)
    assert main(["modes", str(tmp_path / "sid_model.toml")]) == 0
    assert "the modes are the SID file's" in capsys.readouterr().out


def _sid_model(tmp_path, sid_path, points="{ A = { node = 1 }, B = { node = 11 } }", extra=""):
    model = tmp_path / "bad.toml"
    model.write_text(WELD.format(body=f'type = "fe"\nstructure = "{sid_path.as_posix()}"\npoints = {points}\n{extra}'))
    return model


@pytest.mark.parametrize("cut", [0.5, 0.97])
def test_sid_file_cut_short_is_one_line(welib_file, tmp_path, capsys, cut):
    _, path = welib_file
    text = path.read_text()
    short = tmp_path / "short.sid"
    short.write_text(text[:int(len(text) * cut)])
    assert main(["bcs", str(_sid_model(tmp_path, short))]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cut short" in err and "short.sid: line" in err and "(fix: " in err


@pytest.mark.parametrize("case, edit, what", [
    ("node set", lambda t: t, "a SID file has no node sets"),
    ("no node", lambda t: t, "has no node 40"),
    ("bad number", lambda t: t.replace("mass           = 2.7", "mass           = heavy"), "not a number: 'heavy'"),
    ("unknown object", lambda t: t.replace("\nMe\n", "\nMass\n", 1), "unknown SID object 'Mass'"),
    ("method", lambda t: t, "a SID file carries its modes"),
])
def test_bad_sid_input_is_one_line(welib_file, tmp_path, capsys, case, edit, what):
    _, path = welib_file
    target = tmp_path / "b.sid"
    target.write_text(edit(path.read_text()))
    points = {"node set": '{ A = "root", B = { node = 11 } }', "no node": "{ A = { node = 1 }, B = { node = 40 } }"}
    extra = '[bodies.modes]\nmethod = "craig-bampton"' if case == "method" else ""
    model = _sid_model(tmp_path, target, points.get(case, "{ A = { node = 1 }, B = { node = 11 } }"), extra)
    assert main(["bcs", str(model)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and what in err and "(fix: " in err


def test_read_sid_rejects_a_missing_object(welib_file, tmp_path):
    _, path = welib_file
    text = path.read_text()
    start = text.index("\nKe\n")
    end = text.index("end Ke\n") + len("end Ke\n")
    (tmp_path / "noKe.sid").write_text(text[:start + 1] + text[end:])
    with pytest.raises(ModeError, match="has no 'Ke'"):
        read_sid(tmp_path / "noKe.sid")


def test_welib_clamped_modes_on_a_hinge_are_noted_and_simulate(welib_file, tmp_path):
    """welib's clamped-free modes as a link on a revolute joint (gravity along -y): the rule would pin the
    root, the file's modes also hold r_z there: noted; the released pendulum conserves its energy."""
    _, path = welib_file
    text = WELD.replace('kind = "fixed"', 'kind = "revolute"').replace('name = "sid_beam"',
                                                                    'name = "sid_pendulum"\ngravity = [0.0, -9.81, 0.0]')
    model = tmp_path / "pendulum.toml"
    model.write_text(text.format(body=f'type = "fe"\nstructure = "{path.as_posix()}"\n'
                                      "points = { A = { node = 1 }, B = { node = 11 } }"))
    system = load_model(model)
    from symflex.boundary import choose
    with pytest.warns(UserWarning, match="hold rz where the joint frees it"):
        b = choose(system).body("beam")
    assert b.at("A").labels == ("ux", "uy", "uz", "rx", "ry")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = simulate_system(system, t_end=0.5, n_out=51, integrator="dopri5", reltol=1e-10, abstol=1e-12).trajectory
    assert tr.energy_drift_rel < 1e-8 and tr.column("weld.rz")[-1] < -0.5      # it swings down
