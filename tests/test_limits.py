"""Requests that used to hang, run away or kill the machine: refused (exit 2, one line) or run.

1. A run whose samples would not fit in memory (symflex.simulate.limits).
2. A derivation too large to finish (symflex.eom.cost).
3. dopri5 on a stiff model: it stops at the stiffness detection and names IDAS.
4. A long run with a coarse output grid: the step limit max_steps is per 1/200 of the run at least.
5. The energy balance of driven models (the work of the driver reactions).
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.errors import StudyError
from symflex.simulate import limits

ROOT = Path(__file__).resolve().parents[1]
DP = ROOT / "examples" / "double_pendulum.toml"

#: Two point masses (1.5 kg) on prismatic joints: a soft spring (6 N/m) to ground and a stiff one
#: (1e8 N/m) between them. The stretch mode (w = sqrt(2 k2 / m) = 1.15e4 rad/s) is excited only at
#: the level k1 / k2 of the slow motion, so at a loose tolerance dopri5's step is bounded by
#: stability, not accuracy: the model is stiff for an explicit method.
STIFF_CHAIN = """\
name = "stiff_chain"

[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }

[[bodies]]
name = "m1"
mass = 1.5
points = { P = [0.0, 0.0, 0.0] }

[[bodies]]
name = "m2"
mass = 1.5
points = { P = [0.0, 0.0, 0.0] }

[[joints]]
name = "j1"
kind = "prismatic"
parent = "ground.O"
child = "m1.P"
axis = [1.0, 0.0, 0.0]
axis2 = [0.0, 1.0, 0.0]

[[joints]]
name = "j2"
kind = "prismatic"
parent = "m1.P"
child = "m2.P"
axis = [1.0, 0.0, 0.0]
axis2 = [0.0, 1.0, 0.0]

[[springs]]
name = "soft"
joint = "j1"
stiffness = 6.0

[[springs]]
name = "stiff"
joint = "j2"
stiffness = 1.0e8

[initial]
"j1.tz" = 1.0

[simulation]
t_end = 100.0
n_out = 201
reltol = 1e-3
abstol = 1e-3
integrator = "dopri5"
"""


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code: int, err: str) -> str:
    """The error line of a refused command (exit 2, one line, no traceback)."""
    assert code == 2, err
    assert err.startswith("symflex: ") and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "(fix: " in err, err
    return err.strip()


def model_file(tmp_path: Path, simulation: str, base: Path = DP, name: str = "model.toml") -> Path:
    """``base`` with its ``[simulation]`` table replaced by ``simulation``."""
    text = base.read_text()
    text = text[:text.index("[simulation]")] + "[simulation]\n" + textwrap.dedent(simulation)
    path = tmp_path / name
    path.write_text(text)
    return path


# -- 1. memory ------------------------------------------------------------------------------------


@pytest.fixture
def sixteen_gib(monkeypatch):
    """A machine with 16 GiB available (the limit is then 8 GiB), whatever this one has."""
    monkeypatch.delenv(limits.ENV_LIMIT, raising=False)
    monkeypatch.setattr(limits, "available_memory", lambda: 16 * 1024**3)


def test_huge_n_out_is_refused_before_allocating(capsys, sixteen_gib):
    code, _, err = run(capsys, "simulate", DP, "--n-out", "100000000")
    line = one_line_error(code, err)
    assert "n_out: 100000000 output times" in line and "limit of 8 GB" in line, line
    # 64 MiB + 8 n (3.5 q + 200) bytes with q = 46 doubles per sample (5 coordinates, 26 parameters):
    # 2.69e11 bytes, where the kernel killed the run at 23.5 GB before.
    per_sample = 8 * (3.5 * 46 + 200)
    need = float(re.search(r"would need about (\S+) GB", line).group(1)) * 1024**3
    assert need == pytest.approx(64 * 1024**2 + (100_000_000 + 200) * per_sample, rel=2e-3)
    fits = int(re.search(r"at most (\d+) output times", line).group(1))
    assert fits == pytest.approx((8 * 1024**3 - 64 * 1024**2) / per_sample - 200, abs=2)


def test_model_file_n_out_is_refused_too(capsys, tmp_path, sixteen_gib):
    path = model_file(tmp_path, "t_end = 1.0\nn_out = 100000000\n")
    line = one_line_error(*run(capsys, "simulate", path, "--integrator", "dopri5")[::2])
    assert line.startswith(f"symflex: {path}: n_out: ") and "with dopri5" in line, line


def test_environment_cap(capsys, monkeypatch):
    monkeypatch.setenv(limits.ENV_LIMIT, "1M")
    line = one_line_error(*run(capsys, "simulate", DP, "--n-out", "20001")[::2])
    assert "limit of 1 MB (SYMFLEX_MEMORY_LIMIT)" in line
    monkeypatch.setenv(limits.ENV_LIMIT, "lots")
    line = one_line_error(*run(capsys, "simulate", DP, "--n-out", "11")[::2])
    assert "SYMFLEX_MEMORY_LIMIT='lots' is not a size" in line


def test_study_n_out_is_refused_before_any_run(tmp_path, sixteen_gib):
    from symflex.studies.comparison import run_study
    from symflex.studies.heckmann2010 import study

    st = study("double-pendulum", (1, 2))
    huge = dataclasses.replace(st, scenario=dataclasses.replace(st.scenario, n_out=100_000_000))
    with pytest.raises(StudyError) as info:
        run_study(huge, tmp_path / "cache", backend="serial")
    assert "scenario.n_out" in str(info.value) and "Scenario.n_out" in info.value.fix
    assert not (tmp_path / "cache").exists()  # refused before the cache (and any run) was made


def test_available_memory_is_plausible():
    avail = limits.available_memory()
    total = limits.os.sysconf("SC_PHYS_PAGES") * limits.os.sysconf("SC_PAGE_SIZE")
    assert avail is not None and 0 < avail <= total


MEASURE = """
import sys
from symflex.build import build
from symflex.model import load_model
from symflex.simulate import initial_conditions, simulate
from symflex.simulate.limits import run_memory_bytes

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024

integrator, n = sys.argv[1], int(sys.argv[2])
prep = build(load_model(sys.argv[3]), samples=int(sys.argv[4]))
kw = initial_conditions(prep.system, prep.model)
simulate(prep.model, 0.05, n_out=11, integrator=integrator, **kw)   # builds the functions and the library
try:
    with open("/proc/self/clear_refs", "w") as fh:   # reset VmHWM to the current RSS
        fh.write("5")
except OSError:
    pass
base = status("VmRSS")
traj = simulate(prep.model, 0.05, n_out=n, integrator=integrator, **kw)
print(status("VmHWM") - base, run_memory_bytes(prep.model, n, integrator=integrator))
"""


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc")
@pytest.mark.parametrize("integrator, model, samples, n", [("idas", "double_pendulum", 0, 50_001),
                                                          ("dopri5", "double_pendulum", 10, 50_001),
                                                          ("idas", "slider_crank", 0, 20_001)])
def test_estimate_bounds_the_measured_peak(integrator, model, samples, n):
    """The estimate is above the peak memory a run takes, and not far above it."""
    path = ROOT / "examples" / f"{model}.toml"
    out = subprocess.run([sys.executable, "-c", MEASURE, integrator, str(n), str(path), str(samples)],
                         capture_output=True, text=True, check=True, timeout=120)
    measured, estimate = map(int, out.stdout.split())
    # Measured here: double pendulum, IDAS 1.28e8 bytes against the estimate 2.12e8; dopri5 with
    # 10 points per beam 5.5e7 against 1.39e8; slider crank (closed loop, projected; 2e4 samples,
    # the mapped projection is slow to build), IDAS 1.07e8 against 1.89e8.
    assert measured <= estimate <= 4 * measured, (measured, estimate)


# -- 3. dopri5 on a stiff model -------------------------------------------------------------------


def test_dopri5_stops_at_the_stiffness_detection(capsys, tmp_path):
    path = tmp_path / "stiff_chain.toml"
    path.write_text(STIFF_CHAIN)
    line = one_line_error(*run(capsys, "simulate", path)[::2])
    assert line.startswith(f"symflex: {path}: integrator: dopri5 stopped at t="), line
    assert "stiff for an explicit method" in line and "--integrator idas" in line, line
    m = re.search(r"fired on 15 steps from step (\d+); stopped at step (\d+)", line)
    first, stopped = int(m.group(1)), int(m.group(2))
    # Measured: first firing at step 4, stopped at step 51 (t = 0.0077 s). Running on, the 100 s take
    # 1.39e6 steps. The detection needs 15 firings with at most 5 quiet steps between any two.
    assert 15 <= stopped - first <= 15 + 14 * 5 + 30, line
    t_stop = float(re.search(r"stopped at t=(\S+):", line).group(1))
    assert 0.0 < t_stop < 1.0
    # IDAS, as the message says, runs the same file: measured 385 steps for the 100 s.
    code, out, err = run(capsys, "simulate", path, "--integrator", "idas")
    assert code == 0, err
    assert json.loads(out)["steps"] <= 5000


# -- 4. a long run with a coarse output grid ----------------------------------------------------


def test_coarse_output_grid_keeps_the_step_budget(capsys, tmp_path):
    # The one-mode double pendulum takes 1.4e3 steps per second: 10 s in two output intervals
    # of 5 s are ~7e3 steps each, above max_steps = 2000 per interval. Split into 200 intervals
    # of 0.05 s the run goes through, and on exactly the steps of the 201-point grid.
    path = model_file(tmp_path, "t_end = 10.0\nn_out = 3\nmax_steps = 2000\n")
    code, out, err = run(capsys, "simulate", path, "--modes", "1")
    assert code == 0, err
    coarse = json.loads(out)
    assert coarse["n_out"] == 3 and coarse["steps"] > 2 * 2000  # more than two intervals of max_steps
    code, out, err = run(capsys, "simulate", path, "--modes", "1", "--n-out", "201")
    assert code == 0, err
    fine = json.loads(out)
    assert coarse["steps"] == fine["steps"]
    for name, value in fine["final"]["y"].items():
        assert coarse["final"]["y"][name] == pytest.approx(value, rel=1e-12, abs=1e-14)
    # A conservative model: the energy is kept over the 10 s (measured drift 6.1e-8 on 201 samples).
    assert fine["energy_drift_rel"] <= 1e-6


def test_step_limit_is_named_when_reached(capsys, tmp_path):
    path = model_file(tmp_path, "t_end = 10.0\nn_out = 3\nmax_steps = 20\n")
    line = one_line_error(*run(capsys, "simulate", path, "--modes", "1")[::2])
    assert "IDA_TOO_MUCH_WORK: the step limit max_steps = 20 per output interval was reached" in line, line
    # The interval that failed is one of the 200 of 0.05 s, and the fix names the settings.
    assert "between t=0 and t=0.05 " in line and "--max-steps" in line and "[simulation] max_steps" in line
    assert line.index("max_steps") < line.index("blow-up")
    line = one_line_error(*run(capsys, "simulate", path, "--modes", "1", "--max-steps", "0")[::2])
    assert "max_steps: max_steps=0 must be at least 1" in line
    path = model_file(tmp_path, "max_steps = 0\n")
    line = one_line_error(*run(capsys, "simulate", path)[::2])
    assert f"{path}: simulation.max_steps: must be at least 1" in line


def test_dopri5_budget_counts_split_intervals():
    from symflex.simulate.run import MIN_INTERVALS, integration_grid

    grid = np.linspace(0.0, 100.0, 3)
    fine, rows = integration_grid(grid)
    assert fine.size == MIN_INTERVALS + 1 and np.array_equal(fine[rows], grid)
    assert np.allclose(np.diff(fine), 0.5, rtol=1e-12)
    # A grid already fine enough is returned as it is (no extra times, same object).
    for n in (201, 1001):
        g = np.linspace(0.0, 3.0, n)
        assert integration_grid(g)[0] is g
    # Uneven: each interval in ceil(200 * length / span) parts.
    g = np.array([0.0, 0.05, 0.1, 1.0])
    fine, rows = integration_grid(g)
    assert list(np.diff(rows)) == [10, 10, 180] and np.array_equal(fine[rows], g)


# -- 2. derivations too large to finish ---------------------------------------------------------


def test_derive_500_modes_is_refused_with_its_cost(capsys):
    line = one_line_error(*run(capsys, "derive", DP, "--modes", "500")[::2])
    assert line.startswith(f"symflex: {DP}: --modes: deriving 502 coordinates (500 modes of 'link1')"), line
    assert re.search(r"would take about \d+ min and build an M of ~\S+ operations \(~[\d.]+ GB\)", line), line
    # The asymptote of the roots, beta_500 ~ 500 pi: (500 pi)^2 sqrt(50 / 2.7) = 1.06e7 rad/s.
    assert "~1.1e+07 rad/s" in line and "--force" in line
    fits = int(re.search(r"use at most (\d+) modes", line).group(1))
    assert 50 <= fits < 500


def test_model_file_mode_counts_are_checked_too(capsys, tmp_path):
    path = tmp_path / "dp500.toml"
    path.write_text(DP.read_text().replace("bending_y = 3", "bending_y = 500"))
    for command in ("derive", "simulate", "generate"):
        extra = ("--out", tmp_path / "gen") if command == "generate" else ()
        line = one_line_error(*run(capsys, command, path, *extra)[::2])
        assert line.startswith(f"symflex: {path}: modes: deriving 502 coordinates"), line
    assert not (tmp_path / "gen").exists()


def test_suggested_mode_count_is_the_largest_within_the_limit():
    from symflex.build import with_modes
    from symflex.eom.cost import DERIVE_LIMIT_S, check_derivation, estimate_derivation
    from symflex.model import load_model

    system = load_model(DP)
    with pytest.raises(Exception) as info:
        check_derivation(with_modes(system, 500))
    fits = int(re.search(r"use at most (\d+) modes", info.value.fix).group(1))
    assert estimate_derivation(with_modes(system, fits)).seconds <= DERIVE_LIMIT_S
    assert estimate_derivation(with_modes(system, fits + 1)).seconds > DERIVE_LIMIT_S
    check_derivation(with_modes(system, fits))


@pytest.mark.parametrize("path, modes", [(DP, 20), (ROOT / "examples" / "slider_crank.toml", 20),
                                         (ROOT / "examples" / "spatial_beam.toml", 8),
                                         (ROOT / "examples" / "branched_tree.toml", 10)])
def test_size_estimate_bounds_the_derived_size(path, modes):
    """The estimated operation count of M is above the real one (CasADi n_nodes), by less than 3x."""
    from symflex.build import build, with_modes
    from symflex.commands.derive import n_nodes
    from symflex.eom.cost import estimate_derivation
    from symflex.model import load_model

    est = estimate_derivation(with_modes(load_model(path), modes))
    prep = build(load_model(path), modes=modes)
    cm = prep.model
    assert est.ny == cm.ny
    nodes = n_nodes(cm.M, cm.y, cm.t, cm.p)
    # Measured: double pendulum 2938 (estimate 4884), slider crank 4747 (4929), spatial beam 3162 (3076...).
    assert nodes <= est.nodes_M <= 3 * nodes, (nodes, est.nodes_M)


def test_force_derives_above_the_limit(capsys, monkeypatch):
    from symflex.eom import cost

    monkeypatch.setattr(cost, "DERIVE_LIMIT_S", 0.1)   # below even the smallest model's estimate
    line = one_line_error(*run(capsys, "derive", DP, "--json")[::2])
    assert "above the limit of 0 s" in line and "even without modes the estimate is above the limit" in line, line
    code, out, err = run(capsys, "derive", DP, "--json", "--force")
    assert code == 0, err
    assert json.loads(out)["ny"] == 5


# -- 5. the energy balance of driven models -------------------------------------------------------

#: A rigid arm (m = 2 kg, centre of mass at l = 0.4 m, J_C = 0.05 kg m^2) on a hub driven at
#: theta = Omega t + alpha t^2 / 2 in gravity g = 9.81 m/s^2.
ARM = """\
name = "driven_arm"
gravity = [0.0, -9.81, 0.0]

[parameters]
Omega = 3.0
alpha = 2.0

[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }

[[bodies]]
name = "arm"
mass = 2.0
com = [0.4, 0.0, 0.0]
inertia = [0.0, 0.05, 0.05]
points = { A = [0.0, 0.0, 0.0] }

[[joints]]
name = "hub"
kind = "revolute"
parent = "ground.O"
child = "arm.A"

[[drivers]]
name = "motor"
joint = "hub"
motion = "Omega*t + alpha*t**2/2"

[simulation]
t_end = 2.0
n_out = 401
"""
ARM_M, ARM_L, ARM_JO, ARM_OMEGA, ARM_ALPHA, GRAVITY = 2.0, 0.4, 0.05 + 2.0 * 0.4**2, 3.0, 2.0, 9.81


def arm_exact(t):
    """Angle, drive torque and the drive's work since t = 0 of the driven arm.

    The driver's reaction is the torque that turns the arm: tau = J_O theta'' + m g l cos(theta), and
    its work is the change of kinetic and potential energy,
    W = J_O (theta'(t)^2 - Omega^2) / 2 + m g l sin(theta).
    """
    theta = ARM_OMEGA * t + 0.5 * ARM_ALPHA * t**2
    rate = ARM_OMEGA + ARM_ALPHA * t
    torque = ARM_JO * ARM_ALPHA + ARM_M * GRAVITY * ARM_L * np.cos(theta)
    work = 0.5 * ARM_JO * (rate**2 - ARM_OMEGA**2) + ARM_M * GRAVITY * ARM_L * np.sin(theta)
    return theta, torque, work


@pytest.fixture(scope="module")
def arm_runs(tmp_path_factory):
    from symflex.build import build
    from symflex.model import load_model
    from symflex.simulate import initial_conditions, simulate

    path = tmp_path_factory.mktemp("arm") / "arm.toml"
    path.write_text(ARM)
    prep = build(load_model(path))
    kw = initial_conditions(prep.system, prep.model)
    return path, {i: simulate(prep.model, 2.0, n_out=401, integrator=i, **kw) for i in ("idas", "dopri5")}


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_driver_work_matches_the_analytic_work(arm_runs, integrator):
    traj = arm_runs[1][integrator]
    theta, torque, work = arm_exact(traj.t)
    assert np.max(np.abs(traj.y[:, 0] - theta)) <= 1e-12
    # The multiplier is the drive torque (G = [1]): measured errors 5e-14 (IDAS), 3e-11 (dopri5).
    # (IDAS's own interpolated multipliers were off by up to 10 N m on this run: a 1.5x error.)
    assert np.max(np.abs(traj.lam[:, 0] - torque)) <= 1e-9
    # The work of the spline quadrature on 401 samples: measured 9.5e-10 of max |W| (both).
    assert np.max(np.abs(traj.constraint_work - work)) <= 1e-8 * np.max(np.abs(work))
    # Balanced, the energy is kept to the quadrature: measured 9.5e-10; the plain drift of E is
    # the whole scale (measured 1.0: E grows by the work the drive puts in).
    assert traj.energy_drift_rel <= 1e-8
    plain = np.max(np.abs(traj.energy - traj.energy[0])) / traj.energy_scale()
    assert plain >= 0.5
    # The quadrature's own estimate (every second sample): measured 1.4e-8, above the true error.
    assert np.max(np.abs(traj.constraint_work - work)) / traj.energy_scale() <= traj.constraint_work_quadrature <= 1e-6
    assert traj.energy_drift_note is None


def test_summary_reports_the_balance(capsys, arm_runs):
    code, out, err = run(capsys, "simulate", arm_runs[0], "--integrator", "dopri5")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["driver_work"] == pytest.approx(arm_exact(2.0)[2], rel=1e-8)
    assert doc["energy_drift_rel"] <= 1e-8 and doc["energy_drift_note"] is None


def test_flexible_driven_slider_crank_balance(capsys):
    # The seed's slider crank: the crank driven at 150 rad/s, a flexible rod. E alone changes by
    # 74 % of its scale over the two revolutions; with the driver's work it is kept to 3.3e-6
    # (measured, IDAS and dopri5: the quadrature of the power on 401 samples, whose own estimate
    # is 6.3e-5 for every second sample).
    for integrator in ("idas", "dopri5"):
        code, out, err = run(capsys, "simulate", ROOT / "examples" / "slider_crank.toml", "--integrator", integrator)
        assert code == 0, err
        doc = json.loads(out)
        assert doc["energy_drift_rel"] <= 2e-5 and doc["driver_work"] > 0.1
        assert doc["driver_work_quadrature"] <= 5e-4


def test_balance_does_not_apply_with_dampers_or_forces(capsys, tmp_path):
    text = DP.read_text().replace("[simulation]", textwrap.dedent("""\
        [parameters]
        F0 = 2.0

        [[springs]]
        name = "elbow_spring"
        joint = "elbow"
        stiffness = 10.0
        damping = 0.1

        [[forces]]
        name = "push"
        at = "link2.A"
        components = ["0", "-F0*sin(2*pi*t)", 0]

        [simulation]"""))
    path = tmp_path / "damped.toml"
    path.write_text(text)
    code, out, err = run(capsys, "simulate", path, "--t-end", "0.2")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["energy_drift_rel"] is None
    assert doc["energy_drift_note"].startswith("does not apply: springs.elbow_spring.damping, forces.push do work")
    assert doc["driver_work"] == 0.0 and doc["driver_work_quadrature"] is None


def test_balance_survives_the_trajectory_file(arm_runs, tmp_path):
    from symflex.simulate import Trajectory

    traj = arm_runs[1]["idas"]
    traj.save_npz(tmp_path / "arm.npz")
    back = Trajectory.load_npz(tmp_path / "arm.npz")
    assert np.array_equal(back.constraint_power, traj.constraint_power)
    assert back.energy_drift_rel == traj.energy_drift_rel and back.nonconservative == ()
