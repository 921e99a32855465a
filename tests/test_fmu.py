"""The FMI 2.0 FMU of ``symflex generate --fmu`` in a real host (FMPy).

Each FMU is built once per module (through the command line) from an
example model with named output points added: the double pendulum (a tree)
with the tip ``link2.T`` of its rigid link, and the slider crank (a closed
loop with a driver) with the mid-point ``rod.M`` of its flexible rod. FMPy
validates the archives and runs them in Co-Simulation (the generated
Dormand-Prince integrator inside the FMU) and in Model Exchange (FMPy's own
CVode on the FMU's derivatives); both must reproduce ``symflex simulate``
(IDAS) of the same model file at the same tolerances.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from symflex import cli  # noqa: E402
from symflex.build import build  # noqa: E402
from symflex.fmu import archive, build_fmu  # noqa: E402
from symflex.model import load_model  # noqa: E402
from symflex.simulate import simulate_system  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: Tolerance of both sides of every comparison (relative and absolute: FMPy's CVode uses rtol * nominal, 1).
TOL = 1e-10


def _double_pendulum(text: str) -> str:
    text = text.replace("points = { A = [0.0, 0.0, 0.0] }\n\n[[joints]]",
                        "points = { A = [0.0, 0.0, 0.0], T = [1.0, 0.0, 0.0] }\n\n[[joints]]", 1)
    return text.replace("[simulation]", '[outputs]\npoints = ["link2.T"]\n\n[simulation]', 1)


def _slider_crank(text: str) -> str:
    text = text.replace("points = { A = 0.0, B = 0.304 }", "points = { A = 0.0, M = 0.152, B = 0.304 }", 1)
    return text.replace("[simulation]", '[outputs]\npoints = ["rod.M"]\nreactions = ["piston_pin", "motor"]\n\n'
                                        '[simulation]', 1)


def _double_pendulum_torque(text: str) -> str:
    text = text.replace("points = { A = [0.0, 0.0, 0.0] }\n\n[[joints]]",
                        "points = { A = [0.0, 0.0, 0.0], T = [1.0, 0.0, 0.0] }\n\n[[joints]]", 1)
    return text.replace("[outputs]\n", '[outputs]\npoints = ["link2.T"]\n', 1)


#: name -> (example, edit adding the output point, the point)
CASES = {"double_pendulum": ("double_pendulum", _double_pendulum, "link2.T"),
         "slider_crank": ("slider_crank", _slider_crank, "rod.M")}
#: The double pendulum with a torque input on its shoulder (examples/double_pendulum_torque.toml).
TORQUE = ("double_pendulum_torque", _double_pendulum_torque, "link2.T")


def _slider_crank_motion(text: str) -> str:
    """The slider crank with its motor driver replaced by a motion input of the same crank coordinate."""
    text = _slider_crank(text).replace('reactions = ["piston_pin", "motor"]', 'reactions = ["piston_pin", "spin"]')
    start, end = text.index("[[drivers]]"), text.index("[outputs]")
    motion = ('[[inputs]]\nname = "spin"\nkind = "motion"\njoint = "crank_pin"\ncoordinate = 0\n'
              'start = [0.0, 150.0, 0.0]\n\n')
    return text[:start] + motion + text[end:]


#: The slider crank driven through a motion input (position, speed, acceleration of the crank).
MOTION = ("slider_crank", _slider_crank_motion, "rod.M")


class _FMUs(dict):
    """``fmus[case] -> (model file, FMU path)``: each FMU written by ``symflex generate --fmu`` when first
    asked for, once per module (a build derives, generates and compiles: ~4 s)."""

    def __init__(self, folder: Path):
        super().__init__()
        self.folder = folder

    def __missing__(self, case: str) -> tuple[Path, Path]:
        example, edit, _ = {**CASES, "torque": TORQUE, "motion": MOTION}[case]
        toml = self.folder / f"{case}.toml"
        text = edit((ROOT / "examples" / f"{example}.toml").read_text())
        assert "T = [1.0" in text or "M = 0.152" in text  # the edit took
        toml.write_text(text)
        fmu = self.folder / f"{case}.fmu"
        assert cli.main(["generate", str(toml), "--fmu", str(fmu)]) == 0
        self[case] = (toml, fmu)
        return self[case]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return _FMUs(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="module")
def reference(fmus):
    """``symflex simulate`` (IDAS, the model file's grid) of each case at :data:`TOL`."""
    class Runs(dict):
        def __missing__(self, case):
            self[case] = simulate_system(load_model(fmus[case][0]), reltol=TOL, abstol=TOL).trajectory
            return self[case]

    return Runs()


def _run(fmu: Path, kind: str, traj, tol: float = TOL, **kw) -> np.ndarray:
    """FMPy's run of ``fmu`` on the reference's output grid (at an input's step FMPy records the time twice,
    before and after the event: the row after it is kept)."""
    t = traj.t
    result = fmpy.simulate_fmu(str(fmu), fmi_type=kind, relative_tolerance=tol, stop_time=t[-1],
                               output_interval=t[1] - t[0], **kw)
    rows = np.searchsorted(result["time"], t + 1e-12, side="right") - 1
    assert np.allclose(result["time"][rows], t, rtol=0, atol=1e-12)
    return result[rows]


def _point(result: np.ndarray, point: str) -> np.ndarray:
    return np.stack([result[f"{point}.position[{k}]"] for k in (1, 2, 3)], axis=1)


@pytest.mark.parametrize("case", list(CASES))
def test_fmpy_validation_passes(fmus, case):
    assert validate_fmu(str(fmus[case][1])) == []


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_fmu_reproduces_symflex_simulate(fmus, reference, case, kind):
    """Tip / rod mid-point positions of FMPy's run within 1e-6 m of ``symflex simulate``.

    Measured (load ~1): double pendulum 7.9e-10 m (CS), 8.1e-10 m (ME); slider crank 4.2e-10 m (CS),
    1.3e-9 m (ME).
    """
    traj = reference[case]
    point = CASES[case][2]
    result = _run(fmus[case][1], kind, traj)
    ref = traj.outputs[f"{point}.position"].reshape(traj.t.size, 3)
    # The point really moves (metres, tenths of metres): agreement is not that of two resting bodies.
    assert np.ptp(ref, axis=0).max() > 0.1
    assert np.abs(_point(result, point) - ref).max() < 1e-6
    # The states too: the coordinates of the FMU are symflex's y.
    y = np.stack([result[n] for n in traj.coordinate_names], axis=1)
    assert np.abs(y - traj.y).max() < 1e-6


def test_slider_crank_cosimulation_stays_on_the_constraints(fmus, reference):
    """CS projects every step onto g = 0: residuals below 1e-8 m (measured 8.5e-14); the driver holds
    the crank at Omega t."""
    traj = reference["slider_crank"]
    result = _run(fmus["slider_crank"][1], "CoSimulation", traj)
    residuals = [n for n in result.dtype.names if n.startswith("residual.")]
    assert sorted(residuals) == ["residual.driver.motor", "residual.piston_pin.tx", "residual.piston_pin.ty"]
    assert max(np.abs(result[n]).max() for n in residuals) < 1e-8
    assert np.abs(result["crank_pin.rz"] - 150.0 * result["time"]).max() < 1e-8


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_slider_crank_reactions_are_symflex_multipliers(fmus, reference, kind):
    """``[outputs] reactions``: the pin's force and the motor's torque (rows of lam) as outputs, within
    1e-5 of their peak of ``symflex simulate``'s (measured 8e-7 CS, 2.6e-6 ME: multipliers are accelerations,
    the modes' high frequencies make them the most sensitive outputs)."""
    traj = reference["slider_crank"]
    result = _run(fmus["slider_crank"][1], kind, traj)
    for item, n in (("piston_pin", 2), ("motor", 1)):
        ref = traj.outputs[f"{item}.reaction"].reshape(traj.t.size, n)
        got = np.stack([result[f"{item}.reaction[{k + 1}]"] for k in range(n)], axis=1)
        assert np.abs(ref).max() > 10.0   # tens of newtons, newton metres
        assert np.abs(got - ref).max() < 1e-5 * np.abs(ref).max()


#: The step of the shoulder torque: at STEP (an output time), from 0 to TAU0 N.m; both sides at STEP_TOL
#: (at 1e-10 the tip differs by 4.4e-9 m, too close to the required 1e-8 to be a safe test).
STEP, TAU0, STEP_TOL = 0.3, 2.0, 1e-11


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_step_torque_through_the_fmu_input(fmus, kind):
    """A step of the shoulder torque applied through FMPy's input signal gives the response of ``symflex
    simulate`` with the same step as ``u(t)`` (tip within 1e-8 m; measured 6.3e-11 CS, 8.1e-11 ME), and the
    work balance of the torque holds on the FMU's own outputs: E(t) - E(0) = TAU0 (q(t) - q(STEP)) after the
    step, E constant before (no damping), to 1e-8 of the energy swing (measured 1.9e-12 CS, 2.5e-10 ME)."""
    toml, fmu = fmus["torque"]
    u_of_t = lambda t: [TAU0 if t >= STEP - 1e-12 else 0.0]  # noqa: E731
    traj = simulate_system(load_model(toml), reltol=STEP_TOL, abstol=STEP_TOL, inputs=u_of_t).trajectory
    signal = np.array([(0.0, 0.0), (STEP, 0.0), (STEP, TAU0), (traj.t[-1], TAU0)],
                      dtype=[("time", float), ("shoulder_torque", float)])
    recorded = ["shoulder_torque", "shoulder.rz", "energy", *(f"link2.T.position[{k}]" for k in (1, 2, 3))]
    result = _run(fmu, kind, traj, tol=STEP_TOL, input=signal, output=recorded)
    ref = traj.outputs["link2.T.position"].reshape(traj.t.size, 3)
    still = simulate_system(load_model(toml), reltol=1e-8, abstol=1e-8).trajectory
    assert np.abs(ref - still.outputs["link2.T.position"].reshape(ref.shape)).max() > 1e-2   # the step acts
    assert np.abs(_point(result, "link2.T") - ref).max() < 1e-8
    # The FMU's input as the host set it (at the step time itself FMPy's CS recorder may read either value).
    t = result["time"]
    assert np.all(result["shoulder_torque"][t < STEP - 1e-9] == 0.0)
    assert np.all(result["shoulder_torque"][t > STEP + 1e-9] == TAU0)
    q, energy = result["shoulder.rz"], result["energy"]
    work = np.where(t >= STEP, TAU0 * (q - q[np.argmin(np.abs(t - STEP))]), 0.0)
    assert np.abs(energy - energy[0] - work).max() < 1e-8 * np.ptp(traj.kinetic)


def _torque_as_force(text: str) -> str:
    """The torque model with its input replaced by the same step written as a ``[[forces]]`` expression
    on the shoulder coordinate (the step at STEP, as the FMU's host sets it)."""
    text = _double_pendulum_torque(text)
    start = text.index("[[inputs]]")
    end = text.index("\n\n", start) + 2
    force = ('[[forces]]\nname = "shoulder_step"\njoint = "shoulder"\ncoordinate = 0\n'
             f'value = "where(t < {STEP}, 0, {TAU0})"\n\n')
    return text[:start] + force + text[end:]


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_step_torque_input_equals_the_torque_written_in_the_model_file(fmus, kind, tmp_path):
    """The issue's check: the step torque applied through FMPy's input gives the response of the same
    torque written as a force expression in the model file (``symflex simulate``, IDAS): tip within 1e-8 m
    (measured 4.6e-10 CS, 4.3e-10 ME)."""
    _, fmu = fmus["torque"]
    toml = tmp_path / "torque_as_force.toml"
    toml.write_text(_torque_as_force((ROOT / "examples" / "double_pendulum_torque.toml").read_text()))
    assert "[[inputs]]" not in toml.read_text() and "shoulder_step" in toml.read_text()
    traj = simulate_system(load_model(toml), reltol=STEP_TOL, abstol=STEP_TOL).trajectory
    signal = np.array([(0.0, 0.0), (STEP, 0.0), (STEP, TAU0), (traj.t[-1], TAU0)],
                      dtype=[("time", float), ("shoulder_torque", float)])
    result = _run(fmu, kind, traj, tol=STEP_TOL, input=signal,
                  output=[f"link2.T.position[{k}]" for k in (1, 2, 3)])
    ref = traj.outputs["link2.T.position"].reshape(traj.t.size, 3)
    assert np.abs(ref[-1] - ref[0]).max() > 1e-2   # the pendulum moves
    assert np.abs(_point(result, "link2.T") - ref).max() < 1e-8


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_motion_input_set_by_the_host_drives_the_slider_crank(fmus, reference, kind):
    """The crank's motion given by the host (position 150 t, speed 150, acceleration 0 at 9 times) gives the
    slider crank of the model file's driver ``Omega*t``: rod mid-point within 1e-6 m (measured 4.2e-10 CS,
    1.1e-9 ME); the motion's reaction is the motor torque (1e-5 of its peak); CS stays on g = 0 (< 1e-8)."""
    traj = reference["slider_crank"]
    times = np.linspace(0.0, traj.t[-1], 9)
    signal = np.array([(t, 150.0 * t, 150.0, 0.0) for t in times],
                      dtype=[("time", float), ("spin.position", float), ("spin.speed", float),
                             ("spin.acceleration", float)])
    result = _run(fmus["motion"][1], kind, traj, input=signal)
    ref = traj.outputs["rod.M.position"].reshape(traj.t.size, 3)
    assert np.abs(_point(result, "rod.M") - ref).max() < 1e-6
    torque = traj.outputs["motor.reaction"].reshape(-1)
    assert np.abs(result["spin.reaction[1]"] - torque).max() < 1e-5 * np.abs(torque).max()
    if kind == "CoSimulation":
        assert max(np.abs(result[n]).max() for n in result.dtype.names if n.startswith("residual.")) < 1e-8


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_double_pendulum_fmu_conserves_energy(fmus, reference, kind):
    """No damping, no applied force: the FMU's energy output stays at its start value (measured drift
    below 1e-9 of the energy swing), while kinetic energy of several joules is exchanged."""
    traj = reference["double_pendulum"]
    result = _run(fmus["double_pendulum"][1], kind, traj)
    energy = result["energy"]
    swing = np.ptp(traj.kinetic)
    assert swing > 1.0
    assert np.abs(energy - energy[0]).max() < 1e-6 * swing


def test_parameters_are_tunable_by_name(fmus, reference):
    """Without gravity the pendulum released at rest stays at rest (the exact answer); with the default
    gravity it falls. The parameter is set by its name through the host."""
    traj = reference["double_pendulum"]
    fmu = fmus["double_pendulum"][1]
    still = _run(fmu, "CoSimulation", traj, start_values={"gravity_y": 0.0})
    assert np.abs(_point(still, "link2.T") - [2.0, 0.0, 0.0]).max() < 1e-12
    falls = _run(fmu, "CoSimulation", traj, start_values={"gravity_y": -9.81})
    assert falls["link2.T.position[2]"].min() < -0.5


def test_model_description_maps_the_model(fmus):
    """States, derivatives, outputs and parameters with their causality, variability and units."""
    md = fmpy.read_model_description(str(fmus["slider_crank"][1]))
    by_name = {v.name: v for v in md.modelVariables}
    # x = (y, yd): the derivative of every coordinate is its speed, whose derivative is the acceleration.
    names = ["crank_pin.rz", "track.tz", "rod_pin.rz", "rod.eta1", "rod.eta2", "rod.eta3"]
    states = [d.variable.derivative.name for d in md.derivatives]
    assert states == names + [f"der({n})" for n in names]
    assert by_name["crank_pin.rz"].unit == "rad" and by_name["track.tz"].unit == "m"
    assert by_name["der(track.tz)"].unit == "m/s" and by_name["der(crank_pin.rz,2)"].unit == "rad/s2"
    assert by_name["rod.M.position[1]"].unit == "m" and by_name["energy"].unit == "J"
    # A closed loop's start values are projected onto g = 0 at initialization.
    assert {by_name[n].initial for n in names} == {"approx"}
    # Omega drives the crank (g reads it): fixed; the rod's mass only enters M: tunable.
    assert (by_name["Omega"].causality, by_name["Omega"].variability) == ("parameter", "fixed")
    assert (by_name["rod_m"].variability, by_name["rod_m"].unit) == ("tunable", "kg")
    assert float(by_name["Omega"].start) == 150.0
    assert md.coSimulation is not None and md.modelExchange is not None
    tree = fmpy.read_model_description(str(fmus["double_pendulum"][1]))
    assert {v.initial for v in tree.modelVariables if v.name in ("shoulder.rz", "der(shoulder.rz)")} == {"exact"}


def test_archive_holds_sources_and_the_binary(fmus):
    with zipfile.ZipFile(fmus["double_pendulum"][1]) as zf:
        names = zf.namelist()
        assert names == sorted(names)
        assert "binaries/linux64/double_pendulum.so" in names
        assert {"sources/sfx_fmi2.h", "sources/sfx_fmu.c", "sources/sfx_dopri5.c",
                "sources/double_pendulum_fmu.c"} <= set(names)
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        binary = zf.read("binaries/linux64/double_pendulum.so")
    # No path of the build directory in the binary.
    assert b"sfx-fmu-" not in binary and b"/tmp" not in binary


def test_wrapper_compiles_cleanly(fmus, tmp_path):
    """The FMI wrapper and the integrator build as strict C99 with every warning an error."""
    with zipfile.ZipFile(fmus["slider_crank"][1]) as zf:
        for name in zf.namelist():
            if name.startswith("sources/"):
                (tmp_path / name[len("sources/"):]).write_bytes(zf.read(name))
    for source in ("sfx_fmu.c", "sfx_dopri5.c"):
        proc = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-c", source,
                               "-o", f"{source}.o"], cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


def test_same_model_gives_the_same_archive_bytes(fmus):
    """A second build (fresh process state, another temporary build directory) is identical byte for byte."""
    toml, fmu = fmus["double_pendulum"]
    assert build_fmu(build(load_model(toml))) == fmu.read_bytes()


def test_fmu_in_a_missing_folder_is_one_line_and_exit_2(fmus, tmp_path, capsys):
    toml = fmus["double_pendulum"][0]
    target = tmp_path / "missing" / "dp.fmu"
    code = cli.main(["generate", str(toml), "--fmu", str(target)])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"symflex: {target}: --fmu: ") and "(fix: " in lines[0]
    assert "Traceback" not in err and not target.parent.exists()
    assert list(tmp_path.iterdir()) == []


def test_failed_build_leaves_an_existing_fmu_as_it_was(fmus, tmp_path, capsys, monkeypatch):
    """A compilation that fails (here: a flag gcc does not know) is one line, exit 2, and the FMU already
    at the target keeps its bytes; no temporary file is left beside it."""
    toml, fmu = fmus["double_pendulum"]
    target = tmp_path / "dp.fmu"
    target.write_bytes(fmu.read_bytes())
    monkeypatch.setattr(archive, "CFLAGS", (*archive.CFLAGS, "-fno-such-flag"))
    code = cli.main(["generate", str(toml), "--fmu", str(target)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "C compilation of the FMU failed" in err
    assert target.read_bytes() == fmu.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["dp.fmu"]


def test_fixed_and_tunable_parameters_and_the_guid(fmus, reference, tmp_path):
    """Omega (read by the driver's constraint) is set before initialization, and the projection at
    fmi2ExitInitializationMode makes the start consistent with it: the crank turns at 100 rad/s on the
    constraints. During the run it is refused (fixed); the rod's mass (tunable) is accepted. A binary
    asked for with another GUID refuses to instantiate."""
    traj = reference["slider_crank"]
    fmu = fmus["slider_crank"][1]
    slow = _run(fmu, "CoSimulation", traj, start_values={"Omega": 100.0})
    assert np.abs(slow["crank_pin.rz"] - 100.0 * slow["time"]).max() < 1e-8
    assert max(np.abs(slow[n]).max() for n in slow.dtype.names if n.startswith("residual.")) < 1e-8

    md = fmpy.read_model_description(str(fmu))
    folder = fmpy.extract(str(fmu), unzipdir=str(tmp_path / "unzipped"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="tunable")
    slave.instantiate()
    slave.setupExperiment(tolerance=1e-10, startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, 0.01)
    slave.setReal([vr["rod_m"]], [0.3])
    with pytest.raises(Exception, match="status 3"):
        slave.setReal([vr["Omega"]], [100.0])
    slave.freeInstance()
    other = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=folder,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="other")
    with pytest.raises(Exception, match="instantiate"):
        other.instantiate()
