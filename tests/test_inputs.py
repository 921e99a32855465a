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
from symflex.model import load_model, system_from_dict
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
    # the motor torque (the motion's multiplier) is the driver's
    assert np.max(np.abs(a.outputs["spin.reaction"][:, 0] - b.lam[:, 0])) < 1e-6 * np.abs(b.lam).max()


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
