"""FE bodies in motion: a beam written as an FE structure (24 in-plane frame elements) as the slider
crank's rod and the double pendulum's link reproduces the analytic-mode model; named point outputs;
IDAS, compiled IDAS, dopri5 and the exported C simulator with FE bodies."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from symflex.build import build
from symflex.cli import main
from symflex.model import load_model
from symflex.simulate import consistent_initial_values, simulate, simulate_system
from symflex.simulate.from_system import initial_conditions
from symflex.simulate.trajectory import Trajectory

from fe_common import LINK1, ROD, ROOT, analytic_with_midpoint, beam_structure, with_fe_body

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """Model files of the two examples with the FE link / rod (24 planar frame elements, 3 modes)."""
    folder = tmp_path_factory.mktemp("fe_models")
    out = {}
    for example, body, data in (("slider_crank.toml", "rod", ROD), ("double_pendulum.toml", "link1", LINK1)):
        structure = beam_structure(folder / body, **data)
        path = folder / f"fe_{example}"
        path.write_text(with_fe_body(example, body, structure.relative_to(folder)))
        out[body] = path
    return out


def _run(system, body, t_end, n_out, **kw):
    points = [f"{body}.A", f"{body}.B", f"{body}.M"]
    return simulate_system(system, t_end=t_end, n_out=n_out, points=points, **kw).trajectory


def _pos(traj, name):
    return np.asarray(traj.outputs[f"{name}.position"])[:, :2]


def _chord_deflection(traj, body):
    """Deflection of the mid point normal to the chord A-B, from the point outputs only."""
    a, b, m = _pos(traj, f"{body}.A"), _pos(traj, f"{body}.B"), _pos(traj, f"{body}.M")
    e = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    return np.einsum("ti,ti->t", m - 0.5 * (a + b), np.column_stack([-e[:, 1], e[:, 0]]))


def test_fe_rod_gives_the_analytic_slider_crank(models):
    """Slider crank, rod as an FE structure (loop rule: both pins hold u_x, u_y: the pinned-pinned modes):
    the mid-span deflection at t = 0.1 s within 1e-3 of the analytic-mode model's (measured 2e-5), the
    slider position within 1e-8 m over the run."""
    fe = _run(load_model(models["rod"]), "rod", 0.1, 101)
    an = _run(analytic_with_midpoint("slider_crank.toml", "rod"), "rod", 0.1, 101)
    assert fe.coordinate_names == an.coordinate_names
    d_fe, d_an = _chord_deflection(fe, "rod"), _chord_deflection(an, "rod")
    assert abs(d_an[-1]) > 1e-4                                   # the rod does bend (0.9 mm)
    assert abs(d_fe[-1] - d_an[-1]) < 1e-3 * abs(d_an[-1])
    np.testing.assert_allclose(d_fe, d_an, atol=1e-3 * np.abs(d_an).max())
    assert np.abs(fe.column("track.tz") - an.column("track.tz")).max() < 1e-8
    assert fe.max_constraint_residual < 1e-9


def test_fe_link_gives_the_analytic_double_pendulum(models):
    """Double pendulum, link1 as an FE structure (tree rule: pinned at the ground interface, free at the
    elbow): the mid-span deflection (normal to the body axis through A) at t = 0.1 s within 1e-3 of the
    analytic-mode model's, the joint angles within 1e-5 rad up to 0.5 s (measured 1.4e-6: the FE modes'
    frequencies are 2e-5 high); the undamped run conserves energy (drift < 1e-8)."""
    runs = {}
    for name, system in (("fe", load_model(models["link1"])),
                         ("an", analytic_with_midpoint("double_pendulum.toml", "link1"))):
        runs[name] = _run(system, "link1", 0.5, 51, reltol=1e-10, abstol=1e-12)
    defl = {}
    for name, tr in runs.items():
        q = tr.column("shoulder.rz")
        n = np.column_stack([-np.sin(q), np.cos(q)])
        defl[name] = np.einsum("ti,ti->t", _pos(tr, "link1.M") - _pos(tr, "link1.A"), n)
    k = 10                                                        # t = 0.1 s
    assert runs["fe"].t[k] == pytest.approx(0.1)
    assert abs(defl["an"][k]) > 1e-5
    assert abs(defl["fe"][k] - defl["an"][k]) < 1e-3 * abs(defl["an"][k])
    for joint in ("shoulder.rz", "elbow.rz"):
        assert np.abs(runs["fe"].column(joint) - runs["an"].column(joint)).max() < 1e-5
    assert runs["fe"].energy_drift_rel < 1e-8


def test_point_outputs_positions_velocities_and_files(models, tmp_path, capsys):
    """Named points: the elbow points of both links coincide, the velocity output is the time derivative
    of the position output (central differences, O(dt^2)), the deformation is in the flexible point, and
    --out files and the JSON carry the points by name."""
    path = models["link1"]
    system = load_model(path)
    tr = simulate_system(system, t_end=0.2, n_out=2001, points=["link1.B", "link2.A", "link1.M"],
                         reltol=1e-10, abstol=1e-12).trajectory
    np.testing.assert_allclose(tr.outputs["link1.B.position"], tr.outputs["link2.A.position"], atol=1e-14)
    r, v = np.asarray(tr.outputs["link1.M.position"]), np.asarray(tr.outputs["link1.M.velocity"])
    dt = tr.t[1] - tr.t[0]
    err = []
    for step in (2, 1):                 # central differences with 2 dt and dt: second order
        fd = (r[2 * step:] - r[:-2 * step]) / (2 * step * dt)
        err.append(np.abs(fd[::2 // step] - v[step:-step][::2 // step]).max())
    assert err[1] < 2e-6 * np.abs(v).max() and 3.5 < err[0] / err[1] < 4.5
    # the point moves with the deformation: off the rigid line from A at angle q1 by Phi_M eta
    q = tr.column("shoulder.rz")
    rigid = 0.5 * np.column_stack([np.cos(q), np.sin(q)])
    assert np.abs(r[:, :2] - rigid).max() > 1e-4
    out = tmp_path / "run.csv"
    assert main(["simulate", str(path), "--t-end", "0.02", "--points", "link1.M,link2.A", "--out", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["final"]["points"]) == {"link1.M", "link2.A"}
    header = out.read_text().splitlines()[0].split(",")
    assert "link1.M.position_1" in header and "link2.A.velocity_0" in header
    npz = tmp_path / "run.npz"
    text = path.read_text().replace("[simulation]", '[outputs]\npoints = ["link1.M"]\n\n[simulation]')
    (path.parent / "with_outputs.toml").write_text(text)
    assert main(["simulate", str(path.parent / "with_outputs.toml"), "--t-end", "0.02", "--out", str(npz)]) == 0
    capsys.readouterr()
    back = Trajectory.load_npz(npz)
    assert set(back.outputs) == {"link1.M.position", "link1.M.velocity"}
    assert back.outputs["link1.M.position"].shape == (back.t.size, 3)


def test_unknown_output_point_is_one_line(models, capsys):
    assert main(["simulate", str(models["link1"]), "--points", "link1.Q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--points: body 'link1' has no point 'Q'" in err


@pytest.fixture(scope="module")
def sc_built(models):
    built = build(load_model(models["rod"]), points=["rod.M"])
    return built, _sim(built, "idas")[0]


@pytest.mark.parametrize("kw", [{"integrator": "dopri5"}, {"integrator": "idas", "compiled": True}],
                         ids=["dopri5", "compiled-idas"])
def test_dopri5_and_compiled_idas_with_an_fe_body(sc_built, kw):
    """The FE slider crank with the compiled Dormand-Prince loop and with IDAS on compiled C: IDAS's
    trajectory to the tolerance (1e-9 m on the slider and at the rod's mid-span point, whose deflection
    is about 1e-3 m)."""
    built, ref = sc_built
    tr, _ = _sim(built, **kw)
    assert np.abs(tr.column("track.tz") - ref.column("track.tz")).max() < 1e-9
    dm = np.asarray(tr.outputs["rod.M.position"]) - np.asarray(ref.outputs["rod.M.position"])
    assert np.abs(dm).max() < 1e-9


def _sim(built, integrator="idas", **kw):
    from symflex.simulate import run_model
    return run_model(built.model, built.system, t_end=0.02, n_out=21, reltol=1e-10, abstol=1e-12,
                     integrator=integrator, **kw)


@needs_gcc
def test_exported_c_simulator_with_an_fe_body(models, tmp_path):
    """``symflex generate`` of the FE slider crank, compiled with examples/c_driver/simulate.c: the same
    trajectory as simulate(integrator="dopri5") (the same C, two compiler runs: round-off)."""
    gen = tmp_path / "gen"
    text = models["rod"].read_text().replace('name = "slider_crank"', 'name = "sc_fe"')
    path = models["rod"].parent / "sc_fe.toml"
    path.write_text(text)
    assert main(["generate", str(path), "--out", str(gen)]) == 0
    folder = ROOT / "examples" / "c_driver"
    subprocess.run(["make", "-s", "-C", str(folder), "MODEL=sc_fe", f"DIR={gen}", "sim_sc_fe"], check=True)
    exe = tmp_path / "sim_sc_fe"
    shutil.move(str(folder / "sim_sc_fe"), exe)
    prep = build(load_model(path))
    cm = prep.model
    kw = initial_conditions(prep.system, cm)
    iv = consistent_initial_values(cm, kw.get("y0"), kw.get("yd0"), fixed=kw.get("fixed"),
                                   fixed_speeds=kw.get("fixed_speeds"))
    t_end, n_out, rtol = 0.02, 11, 1e-9
    run = subprocess.run([str(exe), repr(t_end), str(n_out), repr(rtol), *(repr(float(v)) for v in
                                                                           np.concatenate([iv.y, iv.yd]))],
                         capture_output=True, text=True, check=True)
    rows = np.array([ln.split() for ln in run.stdout.splitlines()], float)
    traj = simulate(cm, t_end, y0=iv.y, yd0=iv.yd, fixed=range(cm.ny), fixed_speeds=range(cm.ny), n_out=n_out,
                    reltol=rtol, abstol=rtol * 1e-2, integrator="dopri5")
    ref = np.hstack([traj.y, traj.yd])
    assert rows.shape == (n_out, 1 + 2 * cm.ny)
    assert np.allclose(rows[:, 1:], ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_fe_tower_example(capsys):
    """examples/fe_tower.toml: the spatial FE frame on a hinge with a mass at its top simulates (IDAS),
    conserving the energy of the undamped run (< 1e-8), the top point recorded by [outputs] points: it
    follows the rigid rotation about the hinge (0, -sin q, cos q) up to the stiff frame's deflection
    (below 1e-5 m; measured 8e-7 m), and it does deflect (the bracing is chiral: x moves too)."""
    system = load_model(ROOT / "examples" / "fe_tower.toml")
    tr = simulate_system(system, reltol=1e-10, abstol=1e-12).trajectory
    assert tr.energy_drift_rel < 1e-8
    top = np.asarray(tr.outputs["tower.top.position"])
    q = tr.column("hinge.rz")
    rigid = np.column_stack([0 * q, -np.sin(q), np.cos(q)])
    assert 1e-8 < np.abs(top - rigid).max() < 1e-5
    assert q[-1] > 0.25 and np.all(np.diff(q) > 0)             # it tips over
