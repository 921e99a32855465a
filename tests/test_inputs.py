"""Inputs and outputs of a model (``[[inputs]]``, ``[outputs]``), checked against independent answers.

Every input is compared with the same load or motion written the other way
(a ``[[forces]]`` expression, a ``[[drivers]]`` motion) or with an analytic
solution; reaction loads with Newton's law for the body, modal outputs with
the coordinates they name.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from symflex.build import build
from symflex.model import system_from_dict
from symflex.numeric.model import model_functions, parameter_index, parameter_vector
from symflex.simulate import simulate, simulate_system
from symflex.errors import SimulationError

ROOT = Path(__file__).resolve().parents[1]

GROUND = """
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }
"""

#: A cart on a track along x with a pendulum hanging from it (a tree of two rigid bodies).
CART = """
name = "cart"
gravity = [0.0, -9.81, 0.0]
[parameters]
F0 = 3.0
""" + GROUND + """[[bodies]]
name = "cart"
mass = 2.0
inertia = [0.01, 0.01, 0.01]
points = { P = [0.0, 0.0, 0.0] }
[[bodies]]
name = "arm"
mass = 0.5
com = [0.4, 0.0, 0.0]
inertia = [0.0, 0.02, 0.02]
points = { A = [0.0, 0.0, 0.0], T = [0.8, 0.0, 0.0] }
[[joints]]
name = "track"
kind = "prismatic"
parent = "ground.O"
child = "cart.P"
axis = [1.0, 0.0, 0.0]
axis2 = [0.0, 1.0, 0.0]
[[joints]]
name = "hinge"
kind = "revolute"
parent = "cart.P"
child = "arm.A"
[initial]
"hinge.rz" = -1.0
"""

STEP = 0.3   # the step of the loads, an output time of n_out = 11 over 1 s


def system(text: str, source: str = "api"):
    return system_from_dict(tomllib.loads(text), source=source)


def run(text: str, inputs=None, integrator: str = "idas", **kw):
    sysm = system(text)
    return simulate_system(sysm, t_end=1.0, n_out=11, reltol=1e-11, abstol=1e-13, integrator=integrator,
                           inputs=inputs, **kw).trajectory


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_step_joint_force_equals_force_expression(integrator):
    """A step of the generalised force on the track coordinate, given through u(t), is the same load as a
    [[forces]] entry at the cart's point along the track: where(t < T, 0, F0) (the track's axis is fixed in
    the world, so the point force's generalised force is exactly that coordinate's). 1e-8."""
    with_input = CART + """
[[inputs]]
name = "drive"
joint = "track"
coordinate = 0
"""
    with_force = CART + f"""
[[forces]]
name = "drive"
at = "cart.P"
components = ["where(t < {STEP}, 0, F0)", 0, 0]
"""
    a = run(with_input, inputs=lambda t: [3.0 if t >= STEP - 1e-12 else 0.0], integrator=integrator)
    b = run(with_force, integrator=integrator)
    assert a.stats["input_holds"] == 2                  # one restart, at the step
    assert np.max(np.abs(a.y - b.y)) < 1e-8 and np.max(np.abs(a.yd - b.yd)) < 1e-8
    assert np.max(np.abs(a.y - run(CART, integrator=integrator).y)) > 1e-2   # the step moved the cart
    assert np.allclose(a.outputs["u.drive"][:, 0], np.where(a.t >= STEP - 1e-12, 3.0, 0.0))


def test_point_force_input_equals_forces_entry():
    """A force input at the pendulum's tip (start values, constant) = the same components as [[forces]]: 1e-8."""
    with_input = CART + """
[[inputs]]
name = "push"
kind = "force"
at = "arm.T"
start = [1.5, -2.0, 0.0]
"""
    with_force = CART + """
[[forces]]
name = "push"
at = "arm.T"
components = [1.5, -2.0, 0]
"""
    a, b = run(with_input), run(with_force)
    assert np.max(np.abs(a.y - b.y)) < 1e-8
    assert np.max(np.abs(a.y - run(CART).y)) > 1e-2   # the force acts
    assert "inputs" in a.nonconservative               # its work is in no energy


def test_torque_input_spins_a_free_rotor_as_tau_t2_over_2J():
    """A constant torque input on a rotor without gravity: theta = tau t^2 / (2 J) exactly (1e-9); the same
    torque as a joint input on its hinge gives the same motion."""
    rotor = 'name = "rotor"' + GROUND + """[[bodies]]
name = "disc"
mass = 1.0
inertia = [0.1, 0.1, 0.25]
points = { C = [0.0, 0.0, 0.0], R = [0.3, 0.0, 0.0] }
[[joints]]
name = "axle"
kind = "revolute"
parent = "ground.O"
child = "disc.C"
"""
    torque = run(rotor + """
[[inputs]]
name = "tau"
kind = "torque"
at = "disc.R"
start = [0.0, 0.0, 0.7]
""")
    joint = run(rotor + """
[[inputs]]
name = "tau"
joint = "axle"
start = 0.7
""")
    exact = 0.7 * torque.t**2 / (2 * 0.25)
    assert np.max(np.abs(torque.y[:, 0] - exact)) < 1e-9
    assert np.max(np.abs(joint.y[:, 0] - exact)) < 1e-9


PLANAR_SLIDE = 'name = "spin"' + GROUND + """[[bodies]]
name = "hub"
mass = 1.0
inertia = [0.1, 0.1, 0.1]
points = { C = [0.0, 0.0, 0.0] }
[[bodies]]
name = "bead"
mass = 0.3
inertia = [0.001, 0.001, 0.001]
points = { P = [0.0, 0.0, 0.0] }
[[joints]]
name = "motor"
kind = "revolute"
parent = "ground.O"
child = "hub.C"
[[joints]]
name = "rail"
kind = "prismatic"
parent = "hub.C"
child = "bead.P"
axis = [1.0, 0.0, 0.0]
axis2 = [0.0, 1.0, 0.0]
[[springs]]
name = "tie"
joint = "rail"
stiffness = 5.0
rest = 0.2
[initial]
"rail.tz" = 0.2
"""


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_motion_input_equals_driver_expression(integrator):
    """A hub spun up by a motion input (position, speed, acceleration from the host) carries a bead on a
    sprung rail as the same motion written as a driver: piecewise-constant acceleration 4 rad/s^2 to t = 0.3,
    then 1 rad/s^2 (position and speed continuous). The host sets (q, qd, qdd) at the output times; the
    hold moves the position by the speed and acceleration, so the motion is exact: 1e-8 on the bead."""
    a1, a2 = 4.0, 1.0
    q1, w1 = 0.5 * a1 * STEP**2, a1 * STEP

    def motion(t):
        if t < STEP - 1e-12:
            return [0.5 * a1 * t**2, a1 * t, a1]
        tau = t - STEP
        return [q1 + w1 * tau + 0.5 * a2 * tau**2, w1 + a2 * tau, a2]

    driven = PLANAR_SLIDE + f"""
[[drivers]]
name = "spin"
joint = "motor"
motion = "where(t < {STEP}, {0.5 * a1}*t**2, {q1} + {w1}*(t - {STEP}) + {0.5 * a2}*(t - {STEP})**2)"
"""
    by_input = PLANAR_SLIDE + """
[[inputs]]
name = "spin"
kind = "motion"
joint = "motor"
[outputs]
reactions = ["spin"]
"""
    a = run(by_input, inputs=motion, integrator=integrator)
    b = run(driven, integrator=integrator)
    assert a.stats["input_holds"] == 2    # the parabola continues its hold to the step of the acceleration
    assert np.max(np.abs(a.y - b.y)) < 1e-8 and np.max(np.abs(a.yd - b.yd)) < 1e-8
    assert np.max(np.abs(a.y[:, 1] - 0.2)) > 1e-3      # the bead moved out
    # the motor torque (the motion's multiplier) is the driver's, and so is its work (-lam g_t: the hold's g_t)
    assert np.max(np.abs(a.outputs["spin.reaction"][:, 0] - b.lam[:, 0])) < 1e-6 * np.abs(b.lam).max()
    assert a.nonconservative == () and np.max(np.abs(a.constraint_work - b.constraint_work)) < 1e-8


def test_latex_names_the_inputs():
    """symflex derive --latex: the load inputs as Q_u in h, a motion input as its constraint row."""
    doc = build(system(PLANAR_SLIDE + """
[[inputs]]
name = "spin"
kind = "motion"
joint = "motor"
[[inputs]]
name = "nudge"
kind = "torque"
at = "bead.P"
""")).eom.latex()
    assert r"Q_s + Q_u" in doc and r"J_{\omega,P}\T (u_{4}, u_{5}, u_{6})" in doc
    assert r"g_{1} &= q_{\mathrm{motor},\mathrm{rz}} - u_{1}" in doc


def test_motion_input_start_values_move_as_a_parabola():
    """symflex simulate holds a motion input's start (q0, w0, a0): the motion q0 + w0 t + a0 t^2/2 (1e-9)."""
    text = PLANAR_SLIDE + """
[[inputs]]
name = "spin"
kind = "motion"
joint = "motor"
start = [0.1, 2.0, -1.0]
"""
    traj = run(text)
    t = traj.t
    assert np.max(np.abs(traj.y[:, 0] - (0.1 + 2.0 * t - 0.5 * t**2))) < 1e-9
    assert np.max(np.abs(traj.yd[:, 0] - (2.0 - t))) < 1e-9


PIN = """
name = "pin"
gravity = [0.0, -9.81, 0.0]
""" + GROUND + """[[bodies]]
name = "bob"
mass = 2.0
com = [0.8, 0.0, 0.0]
inertia = [0.0, 0.05, 0.05]
points = { A = [0.0, 0.0, 0.0] }
[[joints]]               # the tree joint: the body is free in the plane
name = "float"
kind = "planar"
parent = "ground.O"
child = "bob.A"
[[joints]]               # the cut joint: the pin, whose multipliers are its reaction
name = "pin"
kind = "revolute"
parent = "ground.O"
child = "bob.A"
[initial]
"float.rz" = 0.3
[initial_speeds]
"float.rz" = 1.5
[outputs]
reactions = ["pin"]
coordinates = true
speeds = ["float.rz"]
"""


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_pin_reaction_is_newtons_law(integrator):
    """The pin's reaction output on a swinging body: R = m (a_C - g), the centre of mass at l from the pin,
    a_C = l (-w^2 e_r + alpha e_t), alpha = -m g l cos(theta) / J_O (the pendulum's own equation), i.e. the
    tension along the arm m (l w^2 - g sin(theta)) (theta from the x axis, gravity along -y); within
    1e-7 of m g."""
    traj = run(PIN, integrator=integrator)
    m, l, g, J_O = 2.0, 0.8, 9.81, 0.05 + 2.0 * 0.8**2
    theta, w = traj.y[:, 2], traj.yd[:, 2]
    alpha = -m * g * l * np.cos(theta) / J_O
    e_r = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    e_t = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    a_c = l * (-(w**2)[:, None] * e_r + alpha[:, None] * e_t)
    R = m * (a_c - np.array([0.0, -g]))
    assert traj.outputs["pin.reaction"].shape == (11, 2)
    assert np.max(np.abs(traj.outputs["pin.reaction"] - R)) < 1e-7 * m * g
    tension = -np.sum(traj.outputs["pin.reaction"] * e_r, axis=1)   # the pull toward the pin
    assert np.max(np.abs(tension - m * (l * w**2 - g * np.sin(theta)))) < 1e-7 * m * g
    assert np.array_equal(traj.outputs["y.float.rz"][:, 0], traj.y[:, 2])
    assert np.array_equal(traj.outputs["yd.float.rz"][:, 0], traj.yd[:, 2])


def test_modal_outputs_are_the_eta_slice(example):
    """[outputs] modal = true on the double pendulum: output link1.eta is y's eta slice at every sample."""
    base = tomllib.loads((ROOT / "examples" / "double_pendulum.toml").read_text())
    base.pop("study")
    base["outputs"] = {"modal": True, "coordinates": ["link1.eta2"]}
    sysm = system_from_dict(base)
    run_ = simulate_system(sysm, t_end=0.05, n_out=6)
    traj, names = run_.trajectory, run_.model.coordinate_names
    sl = [i for i, n in enumerate(names) if n.startswith("link1.eta")]
    assert traj.outputs["link1.eta"].shape == (6, len(sl)) and len(sl) == 3
    assert np.array_equal(traj.outputs["link1.eta"], traj.y[:, sl])
    assert np.array_equal(traj.outputs["y.link1.eta2"][:, 0], traj.y[:, names.index("link1.eta2")])
    assert np.max(np.abs(traj.y[:, sl])) > 1e-6    # the link bends


def test_functions_take_u_after_t_also_without_inputs(example):
    """The contract of the generated functions: (..., t, u, p), u empty (0 x 1) when the model has no inputs."""
    cm = example("slider_crank").model
    assert cm.nu == 0 and cm.u.shape == (0, 1)
    for f in model_functions(cm):
        names = [f.name_in(i) for i in range(f.n_in())]
        assert names[names.index("t") + 1:names.index("t") + 3] == ["u", "p"], (f.name(), names)


def test_parameters_tunable_by_name():
    """p by name: the pendulum under four times the gravity swings as the original at twice the time,
    theta_4g(t) = theta_g(2 t) (1e-8)."""
    built = build(system(PIN))
    index = parameter_index(built.model)
    assert built.model.p_values[index["gravity_y"]] == -9.81 and "bob_m" in index
    fast = simulate(built.model, 0.5, n_out=6, p_values=parameter_vector(built.model, {"gravity_y": -4 * 9.81}),
                    y0={"float.rz": 0.3}, fixed=["float.rz"], reltol=1e-11, abstol=1e-13)
    slow = simulate(built.model, 1.0, n_out=6, y0={"float.rz": 0.3}, fixed=["float.rz"],
                    reltol=1e-11, abstol=1e-13)
    assert np.max(np.abs(fast.y[:, 2] - slow.y[:, 2])) < 1e-8
    with pytest.raises(Exception, match="no parameter named 'gravity_q'"):
        parameter_vector(built.model, {"gravity_q": 1.0})


def test_inputs_by_name_and_bad_values():
    text = CART + """
[[inputs]]
name = "push"
kind = "force"
at = "arm.T"
"""
    built = build(system(text))
    assert built.model.input_names == ("push.x", "push.y", "push.z")
    a = simulate(built.model, 0.2, n_out=3, inputs={"push.y": -1.0}, y0={"hinge.rz": -1.0})
    b = simulate(built.model, 0.2, n_out=3, inputs=[0.0, -1.0, 0.0], y0={"hinge.rz": -1.0})
    assert np.array_equal(a.y, b.y)
    with pytest.raises(SimulationError, match="no input named 'push.w'"):
        simulate(built.model, 0.2, n_out=3, inputs={"push.w": 1.0})
    with pytest.raises(SimulationError, match="has 2 values for 3 inputs"):
        simulate(built.model, 0.2, n_out=3, inputs=[1.0, 2.0])


BAD = {
    "no such coordinate": ("""
[[inputs]]
name = "tau"
joint = "hinge"
coordinate = 1
""", "inputs.tau.coordinate: joint 'hinge' (revolute) has no coordinate 1"),
    "output naming no point": ("""
[outputs]
points = ["arm.X"]
""", "outputs.points: body 'arm' has no point 'X'"),
    "unknown body": ("""
[[inputs]]
name = "push"
kind = "force"
at = "nobody.T"
""", "inputs.push.at: unknown body 'nobody'"),
    "tree joint reaction": ("""
[outputs]
reactions = ["hinge"]
""", "outputs.reactions: 'hinge' has no multipliers"),
    "bad kind": ("""
[[inputs]]
name = "u1"
kind = "wrench"
joint = "hinge"
""", "inputs.u1.kind: unknown input kind 'wrench'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_inputs_and_outputs_one_line_exit_2(case, tmp_path):
    extra, message = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(CART + extra)
    res = subprocess.run([sys.executable, "-m", "symflex", "simulate", str(path), "--t-end", "0.01"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert lines[0].startswith(f"symflex: {path}: ") and message in lines[0] and "(fix: " in lines[0], lines[0]


def test_python_api_equals_model_file():
    """The Python API builds the same System as the model file (inputs and outputs included)."""
    from symflex.model import Input, InputKind
    text = CART + """
[[inputs]]
name = "tau"
joint = "hinge"
start = 0.5
unit = "N.m"
[[inputs]]
name = "push"
kind = "force"
at = "arm.T"
[outputs]
coordinates = true
reactions = []
"""
    from_file = system(text)
    import dataclasses
    api = dataclasses.replace(system(CART), inputs=(Input("tau", InputKind.JOINT, joint="hinge", start=0.5, unit="N.m"),
                                                    Input("push", "force", body="arm", point="T")),
                              output_coordinates=True)
    assert from_file == api
    assert from_file.input_names == ("tau", "push.x", "push.y", "push.z")
    assert from_file.input_units() == ("N.m", "N", "N", "N")


@pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None, reason="no C compiler")
def test_c_closed_loop_pd_brings_the_pendulum_to_rest(tmp_path):
    """examples/c_driver/closed_loop.c: a PD controller in plain C on the shoulder of the double pendulum
    (examples/double_pendulum_torque.toml, generated here), built with cc -Wall -Wextra -Werror.

    Released from the horizontal, the uncontrolled pendulum keeps its energy (no damping anywhere:
    E - E_rest = 27.96 J for ever); with the loop (Kp = 10 N m/rad, Kd = 5 N m s/rad, 1 ms period) the
    only dissipation is the controller's Kd qd^2, which also drains the free elbow through the
    coupling. Measured at t = 20 s: E - E_rest = 5.0e-4 J (1.8e-5 of the start), shoulder 3.3e-3 rad
    from hanging. The bounds, 1e-3 of the start energy and 0.02 rad / 0.05 rad/s, are 50x and 6x
    above that and far below what an open loop or a sign error gives (27.96 J, an unstable loop).
    """
    out = tmp_path / "gen"
    subprocess.run([sys.executable, "-m", "symflex", "generate", str(ROOT / "examples" / "double_pendulum_torque.toml"),
                    "--out", str(out)], check=True, capture_output=True, cwd=ROOT, timeout=300)
    name = "double_pendulum_torque"
    folder = ROOT / "examples" / "c_driver"
    build_ = subprocess.run(["make", "-s", "-C", str(folder), f"MODEL={name}", f"DIR={out}", "CC=cc",
                             f"closed_loop_{name}"], capture_output=True, text=True, timeout=300)
    assert build_.returncode == 0, build_.stderr
    exe = tmp_path / "closed_loop"
    shutil.move(str(folder / f"closed_loop_{name}"), exe)
    res = subprocess.run([str(exe), "20", "10", "5", "0.001"], capture_output=True, text=True, check=True,
                         timeout=120)
    lines = res.stdout.splitlines()
    rows = np.array([ln.split() for ln in lines[:-1]], float)
    e_rest = float(lines[-1].split()[1])
    t, q1, qd, E = rows[:, 0], rows[:, 1], rows[:, 3:5], rows[:, 6]
    assert t[0] == 0.0 and t[-1] == pytest.approx(20.0)
    start = E[0] - e_rest
    assert start == pytest.approx(27.9585, rel=1e-3)      # m g h of both links from the horizontal
    assert E[-1] - e_rest < 1e-3 * start
    assert np.all(np.diff(E) <= 1e-9 * start)             # the loop only takes energy out (samples 0.5 s apart)
    assert abs(q1[-1] + np.pi / 2) < 0.02 and np.all(np.abs(qd[-1]) < 0.05)
    assert subprocess.run([str(exe), "1", "2"], capture_output=True).returncode == 2


def test_data_header_names_parameters_and_inputs():
    """<name>_data.h: NU, the inputs' names, units and start values, and <NAME>_P_<PARAMETER> = its index in p."""
    import re
    from symflex.commands.generate import data_header
    built = build(system(CART + """
[[inputs]]
name = "drive"
joint = "track"
start = 1.25
"""))
    text = data_header(built).decode()
    assert "#define CART_NU 1" in text and '"drive",' in text and '"N",' in text
    assert re.search(r"cart_u_start\[1\] = \{\s+1\.25,", text)
    macros = dict(re.findall(r"#define CART_P_(\w+) (\d+)", text))
    names = built.model.parameter_names
    assert len(macros) == len(names) == built.model.np
    assert int(macros["GRAVITY_Y"]) == names.index("gravity_y") and int(macros["F0"]) == names.index("F0")


def test_compiled_idas_with_inputs_equals_the_virtual_machine():
    """The compiled DAE takes the held inputs in its parameter vector: the same step response (1e-10)."""
    text = CART + """
[[inputs]]
name = "drive"
joint = "track"
"""
    step = lambda t: [3.0 if t >= STEP - 1e-12 else 0.0]   # noqa: E731
    a, b = run(text, inputs=step, compiled=True), run(text, inputs=step)
    assert np.max(np.abs(a.y - b.y)) < 1e-10 and a.stats["input_holds"] == 2


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_step_torque_on_the_double_pendulum_shoulder_equals_a_joint_force(integrator):
    """The issue's case: a step torque on the double pendulum's shoulder through the input shoulder_torque
    (examples/double_pendulum_torque.toml, one mode) = the same torque written in the model file as a force
    on the joint coordinate, value = "where(t < 0.3, 0, 2)": 1e-8 on every coordinate and speed."""
    base = tomllib.loads((ROOT / "examples" / "double_pendulum_torque.toml").read_text())
    base["bodies"][1]["modes"]["bending_y"] = 1
    by_force = {k: v for k, v in base.items() if k != "inputs"}
    by_force["forces"] = [{"name": "shoulder_torque", "joint": "shoulder", "coordinate": 0,
                           "value": f"where(t < {STEP}, 0, 2)"}]
    kw = dict(t_end=1.0, n_out=11, reltol=1e-11, abstol=1e-13, integrator=integrator)
    a = simulate_system(system_from_dict(base), inputs=lambda t: [2.0 if t >= STEP - 1e-12 else 0.0], **kw)
    b = simulate_system(system_from_dict(by_force), **kw)
    ta, tb = a.trajectory, b.trajectory
    assert ta.stats["input_holds"] == 2
    assert np.max(np.abs(ta.y - tb.y)) < 1e-8 and np.max(np.abs(ta.yd - tb.yd)) < 1e-8
    free = simulate_system(system_from_dict(base), **kw).trajectory
    assert np.max(np.abs(ta.y[:, 0] - free.y[:, 0])) > 1e-2      # the torque acts


def _pinned_beam(d: float, extra: str) -> str:
    """A beam pinned at A with three bending modes and points M = L/2 and M -+ d."""
    return 'name = "rodm"' + GROUND + f"""
[[bodies]]
name = "rod"
type = "beam"
length = 1.0
rhoA = 1.0
EI = 10.0
points = {{ A = 0.0, M = 0.5, M1 = {0.5 - d}, M2 = {0.5 + d} }}
[bodies.modes]
bending_y = 3
[[joints]]
name = "pin"
kind = "revolute"
parent = "ground.O"
child = "rod.A"
""" + extra


def test_torque_input_on_a_beam_is_the_limit_of_a_force_couple():
    """A torque input T_z = 1 at the beam's mid-point loads its modes by the section rotation Psi(c) (the
    generalised force J_w,P^T T): the limit of a couple of forces -+1/(2d) at c -+ d, whose generalised force is
    (Phi(c + d) - Phi(c - d)) / (2d), second order in d. Measured at the undeformed state: relative
    difference 5.1e-4 at d = 1e-2, 5.1e-6 at d = 1e-3 (ratio 100); the rigid rotation's entry is exact."""
    diffs = []
    for d in (1e-2, 1e-3):
        torque = build(system(_pinned_beam(d, """
[[inputs]]
name = "tq"
kind = "torque"
at = "rod.M"
start = [0.0, 0.0, 1.0]
"""))).model
        couple = build(system(_pinned_beam(d, f"""
[[forces]]
name = "a"
at = "rod.M2"
components = [0, {1 / (2 * d)}, 0]
[[forces]]
name = "b"
at = "rod.M1"
components = [0, {-1 / (2 * d)}, 0]
"""))).model
        zero = np.zeros(torque.ny)
        h_t = np.array(model_functions(torque)[1](zero, zero, 0.0, torque.input_start, torque.p_values)).ravel()
        h_c = np.array(model_functions(couple)[1](zero, zero, 0.0, [], couple.p_values)).ravel()
        assert abs(h_t[0] - 1.0) < 1e-12 and abs(h_c[0] - 1.0) < 1e-12   # the moment about the pin
        assert np.min(np.abs(h_t[1:])) > 1.0                            # the modes are loaded
        diffs.append(np.max(np.abs(h_t - h_c)) / np.max(np.abs(h_t)))
    assert diffs[1] < 1e-5 and 70 < diffs[0] / diffs[1] < 130


def test_exported_right_hand_side_of_a_motion_input_uses_its_speed_and_acceleration():
    """The exported index-1 right-hand side <name>_ode(x, t, u, p, ab), as a host calls it with u set at t:
    on a state consistent with the motion (q = u_pos, qd = u_speed) the driven coordinate accelerates by
    u_acc exactly (g_t = -u_speed, gamma = -u_acc by the input rates); off it, Baumgarte's terms pull back."""
    from symflex.simulate.explicit import explicit_functions
    model = build(system(PLANAR_SLIDE + """
[[inputs]]
name = "spin"
kind = "motion"
joint = "motor"
""")).model
    ode = explicit_functions(model, "x_")[0]
    assert [ode.name_in(i) for i in range(ode.n_in())] == ["x", "t", "u", "p", "ab"]
    u = np.array([0.4, 1.5, -2.0])
    x = np.array([0.4, 0.25, 1.5, 0.3])          # (motor.rz, rail.tz, their speeds)
    xdot, lam = (np.asarray(v, float).ravel() for v in ode(x, 0.7, u, model.p_values, [10.0, 10.0]))
    assert abs(xdot[2] - u[2]) < 1e-12 and np.array_equal(xdot[:2], x[2:])
    # the bead on the spinning rail: m (x'' - x w^2) = -k (x - rest)
    m, k, rest = 0.3, 5.0, 0.2
    assert abs(xdot[3] - (x[1] * u[1] ** 2 - k / m * (x[1] - rest))) < 1e-12
    off = np.asarray(ode(x + np.array([0.01, 0, 0, 0]), 0.7, u, model.p_values, [10.0, 10.0])[0], float).ravel()
    assert abs(off[2] - (u[2] - 10.0**2 * 0.01)) < 1e-12   # gamma + 2 alpha gdot + beta^2 g, gdot = 0 here


INCLINE = """
name = "incline"
gravity = [0.0, -9.81, 0.0]
""" + GROUND + f"""
[[bodies]]
name = "block"
mass = 1.5
inertia = [0.01, 0.01, 0.01]
points = {{ P = [0.0, 0.0, 0.0] }}
[[joints]]               # the tree joint: free in the plane
name = "float"
kind = "planar"
parent = "ground.O"
child = "block.P"
[[joints]]               # the cut joint: a frictionless slide down the incline, joint x axis its normal
name = "slide"
kind = "prismatic"
parent = "ground.O"
child = "block.P"
axis = [{float(np.cos(0.3))!r}, {float(np.sin(0.3))!r}, 0.0]
axis2 = [{-float(np.sin(0.3))!r}, {float(np.cos(0.3))!r}, 0.0]
[outputs]
reactions = ["slide"]
"""


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_block_on_an_incline_normal_force(integrator):
    """A block sliding down a frictionless incline at 0.3 rad: the slide's reaction in its parent joint frame
    is the normal force m g cos(alpha) along the joint's x axis (the incline's normal) and no moment about
    the out-of-plane axis; the block slides as s = -g sin(alpha) t^2 / 2. 1e-9 of m g."""
    run_ = simulate_system(system(INCLINE), t_end=1.0, n_out=11, integrator=integrator)
    assert run_.model.constraint_names == ("slide.tx", "slide.ry")
    traj = run_.trajectory
    m, g, alpha = 1.5, 9.81, 0.3
    R = traj.outputs["slide.reaction"]
    assert np.max(np.abs(R[:, 0] - m * g * np.cos(alpha))) < 1e-9 * m * g
    assert np.max(np.abs(R[:, 1])) < 1e-9 * m * g
    s = traj.y[:, 0] * np.cos(alpha) + traj.y[:, 1] * np.sin(alpha)
    assert np.max(np.abs(s + 0.5 * g * np.sin(alpha) * traj.t**2)) < 1e-8
