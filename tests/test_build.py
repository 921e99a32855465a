"""The one chain (symflex.build) and the one run policy (symflex.simulate.run_model)."""

import json
import pathlib

import casadi
import numpy as np
import pytest

import symflex.simulate.from_system as from_system
from symflex.build import build, with_modes
from symflex.cli import main
from symflex.eom import derive
from symflex.errors import ModelError, SimulationError
from symflex.model import load_model
from symflex.numeric.model import casadi_model
from symflex.simulate import run_model, simulate_system
from symflex.studies.runner import RunSpec, Scenario, Variant, execute

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def _dopri5_file(tmp_path, example="double_pendulum"):
    text = (EXAMPLES / f"{example}.toml").read_text()
    assert "[simulation]" in text
    path = tmp_path / f"{example}_dopri5.toml"
    path.write_text(text.replace("[simulation]", '[simulation]\nintegrator = "dopri5"', 1))
    return path


@pytest.fixture
def integrators_used(monkeypatch):
    """Record the integrator of every simulate() call made through run_model."""
    used = []
    real = from_system.simulate

    def spy(model, t_end, **kw):
        used.append(kw.get("integrator", "idas"))
        return real(model, t_end, **kw)

    monkeypatch.setattr(from_system, "simulate", spy)
    return used


def test_built_model_equals_the_stages_called_one_by_one():
    system = load_model(EXAMPLES / "slider_crank.toml")
    built = build(system)
    direct = casadi_model(derive(system))
    assert built.model.coordinate_names == direct.coordinate_names
    # the command line's models name their constraints too (assembly errors say which one)
    assert built.model.constraint_names == ("piston_pin.tx", "piston_pin.ty", "driver.motor")
    assert len(built.model.constraint_names) == built.model.ng
    rng = np.random.default_rng(3)
    y, yd = rng.normal(size=built.model.ny), rng.normal(size=built.model.ny)
    for attr in ("M", "h", "g"):
        args = [built.model.y, built.model.yd, built.model.t, built.model.p]
        f = casadi.Function("f", args, [getattr(built.model, attr)])
        g = casadi.Function("g", [direct.y, direct.yd, direct.t, direct.p], [getattr(direct, attr)])
        a = np.asarray(f(y, yd, 0.3, built.model.p_values))
        b = np.asarray(g(y, yd, 0.3, direct.p_values))
        assert np.allclose(a, b, rtol=1e-13, atol=1e-13)
    assert set(built.bodies) == {"rod"} and built.choice is not None
    assert set(built.seconds) == {"bodies", "derive", "convert"}


def test_samples_become_point_outputs_of_the_flexible_bodies():
    built = build(load_model(EXAMPLES / "double_pendulum.toml"), samples=4)
    assert "link1.r" in built.model.outputs and built.model.outputs["link1.r"].numel() == 12


@pytest.mark.parametrize("n", [-1, 1.5, True])
def test_with_modes_refuses_what_is_not_a_count(n):
    with pytest.raises(ModelError):
        with_modes(load_model(EXAMPLES / "double_pendulum.toml"), n)


def test_model_file_integrator_is_used_by_simulate_system_and_the_cli(tmp_path, capsys, integrators_used):
    path = _dopri5_file(tmp_path)
    run = simulate_system(load_model(path), t_end=0.05, n_out=3)
    assert integrators_used == ["dopri5"]
    assert run.trajectory.stats["integrator"] == "dopri5"
    assert main(["simulate", str(path), "--t-end", "0.05", "--n-out", "3"]) == 0
    assert json.loads(capsys.readouterr().out)["integrator"] == "dopri5"
    assert integrators_used == ["dopri5", "dopri5"]
    # the keyword still overrides the file
    simulate_system(load_model(path), t_end=0.05, n_out=3, integrator="idas")
    assert integrators_used[-1] == "idas"


def test_model_file_integrator_is_used_by_the_study_runner(tmp_path, integrators_used):
    system = load_model(_dopri5_file(tmp_path))
    result = execute(RunSpec(system, Variant("link1", "pinned-free", 2), Scenario(t_end=0.05, n_out=5)))
    assert result.error == ""
    assert integrators_used == ["dopri5"]
    idas = execute(RunSpec(load_model(EXAMPLES / "double_pendulum.toml"), Variant("link1", "pinned-free", 2),
                           Scenario(t_end=0.05, n_out=5)))
    assert integrators_used == ["dopri5", "idas"]
    # the same motion either way (dopri5 at its default tolerances)
    assert np.allclose(result.eta, idas.eta, rtol=0, atol=1e-6 * max(1e-12, np.abs(idas.eta).max()) + 1e-9)


def test_a_formulation_is_refused_for_dopri5_with_one_line(tmp_path, capsys):
    path = _dopri5_file(tmp_path)
    with pytest.raises(SimulationError) as err:
        run_model(build(load_model(path)).model, load_model(path), t_end=0.01, formulation="ggl")
    assert "IDAS only" in str(err.value)
    assert main(["simulate", str(path), "--formulation", "baumgarte", "--t-end", "0.01"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_run_model_falls_back_to_baumgarte_when_ggl_fails(monkeypatch):
    """The fallback lives in run_model, so simulate_system has it too (it was the CLI's only)."""
    system = load_model(EXAMPLES / "slider_crank.toml")
    built = build(system)
    real = from_system.simulate
    seen = []

    def ggl_fails(model, t_end, **kw):
        seen.append(kw["formulation"].value)
        if kw["formulation"].value == "ggl":
            raise SimulationError("IDAS failed at t = 0 (test)", item="integrator")
        return real(model, t_end, **kw)

    monkeypatch.setattr(from_system, "simulate", ggl_fails)
    run = simulate_system(system, t_end=0.01, n_out=3)
    assert seen == ["ggl", "baumgarte"] and "IDAS failed at t = 0 (test)" in run.fallback
    assert run.trajectory.max_constraint_residual < 1e-8
    traj, why = run_model(built.model, system, t_end=0.01, n_out=3, formulation="baumgarte")
    assert why is None and seen[-1] == "baumgarte"
