"""The derive, simulate, generate and modes commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from symflex.cli import main
from symflex.simulate import Trajectory

ROOT = Path(__file__).resolve().parents[1]
DP = str(ROOT / "examples" / "double_pendulum.toml")
SC = str(ROOT / "examples" / "slider_crank.toml")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_derive_json_sizes(capsys, tmp_path):
    tex = tmp_path / "sc.tex"
    code, out, _ = run(capsys, "derive", SC, "--json", "--latex", str(tex))
    assert code == 0
    doc = json.loads(out)
    assert doc["coordinates"] == ["crank_pin.rz", "track.tz", "rod_pin.rz", "rod.eta1", "rod.eta2", "rod.eta3"]
    assert (doc["ny"], doc["ng"]) == (6, 3) and doc["np"] == len(doc["parameters"]) > 0
    assert doc["n_nodes"]["M"] > 0 and doc["n_nodes"]["h"] > 0
    assert r"\section*{Equations of motion: slider\_crank}" in tex.read_text()


def test_derive_modes_option_changes_size(capsys):
    code, out, _ = run(capsys, "derive", DP, "--modes", "5")
    assert code == 0 and "ny = 7 coordinates" in out and "link1.eta5" in out
    code, _, err = run(capsys, "derive", DP, "--modes", "-1")
    assert code == 2 and err.startswith("symflex: ") and len(err.strip().splitlines()) == 1


def test_simulate_json_and_files(capsys, tmp_path):
    npz, csv = tmp_path / "dp.npz", tmp_path / "dp.csv"
    code, out, _ = run(capsys, "simulate", DP, "--t-end", "0.3", "--json", "--out", str(npz))
    assert code == 0
    doc = json.loads(out)
    for key in ("t_end", "steps", "rhs_evals", "wall_s", "max_constraint_residual", "energy_drift_rel", "final"):
        assert key in doc
    assert doc["t_end"] == pytest.approx(0.3) and doc["steps"] > 0 and doc["energy_drift_rel"] < 1e-6
    traj = Trajectory.load_npz(npz)
    assert np.allclose(traj.y[-1], list(doc["final"]["y"].values()))
    assert run(capsys, "simulate", DP, "--t-end", "0.1", "--out", str(csv))[0] == 0
    assert csv.read_text().splitlines()[0].startswith("t,shoulder.rz,elbow.rz")


def test_simulate_closed_loop_with_driver(capsys):
    code, out, _ = run(capsys, "simulate", SC, "--t-end", "0.02")
    doc = json.loads(out)
    assert code == 0 and doc["max_constraint_residual"] < 1e-9
    assert doc["final"]["yd"]["crank_pin.rz"] == pytest.approx(150.0, rel=1e-9)


def test_simulate_dopri5_agrees_with_idas(capsys):
    """``--integrator dopri5`` on the slider crank: same final state as IDAS, constraints at round-off."""
    code, out, _ = run(capsys, "simulate", SC, "--t-end", "0.02", "--integrator", "dopri5", "--reltol", "1e-10")
    assert code == 0
    d5 = json.loads(out)
    assert d5["integrator"] == "dopri5" and d5["formulation"] == "index1" and d5["stiff"] is False
    # Every accepted step and sample is projected: measured 2.7e-15.
    assert d5["max_constraint_residual"] < 1e-13
    code, out, _ = run(capsys, "simulate", SC, "--t-end", "0.02", "--reltol", "1e-10", "--abstol", "1e-12")
    idas = json.loads(out)
    assert idas["integrator"] == "idas"
    # IDAS (GGL, reltol 1e-10, abstol 1e-12) vs dopri5 (reltol 1e-10, the file's abstol 1e-10): measured
    # 1.4e-10 as the largest difference of a final coordinate.
    for name, value in idas["final"]["y"].items():
        assert d5["final"]["y"][name] == pytest.approx(value, abs=1e-9), name


def test_simulate_integrator_errors_are_one_line(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", SC, "--integrator", "dopri5", "--formulation", "ggl")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "slider_crank.toml" in err and "applies to IDAS only" in err and "fix:" in err
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(DP).read_text().replace("[simulation]", '[simulation]\nintegrator = "rk4"'))
    code, out, err = run(capsys, "simulate", str(bad))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "simulation.integrator" in err and "'rk4'" in err and "idas, dopri5" in err


def test_simulate_integrator_from_model_file(capsys, tmp_path):
    model = tmp_path / "dp.toml"
    model.write_text(Path(DP).read_text().replace("[simulation]", '[simulation]\nintegrator = "dopri5"'))
    code, out, _ = run(capsys, "simulate", str(model), "--t-end", "0.2")
    assert code == 0 and json.loads(out)["integrator"] == "dopri5"
    code, out, _ = run(capsys, "simulate", str(model), "--t-end", "0.2", "--integrator", "idas")
    assert code == 0 and json.loads(out)["integrator"] == "idas"


def test_simulate_bad_output_suffix_is_one_line(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", DP, "--out", str(tmp_path / "x.txt"))
    assert code == 2 and out == "" and "x.txt" in err and len(err.strip().splitlines()) == 1


def test_generate_is_deterministic_and_check_works(capsys, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run(capsys, "generate", DP, "--out", str(a))[0] == 0
    assert run(capsys, "generate", DP, "--out", str(b))[0] == 0
    names = sorted(p.name for p in a.iterdir())
    assert "double_pendulum.c" in names and "double_pendulum_data.h" in names
    assert all((a / n).read_bytes() == (b / n).read_bytes() for n in names)
    assert run(capsys, "generate", DP, "--out", str(a), "--check")[0] == 0
    (a / "double_pendulum.c").write_text("edited")
    code, _, err = run(capsys, "generate", DP, "--out", str(a), "--check")
    assert code == 1 and "double_pendulum.c" in err


def test_generate_check_takes_round_off_of_the_parameters(capsys, tmp_path):
    """``--check`` passes data whose last digits another CPU's LAPACK changed, not a changed parameter."""
    out = tmp_path / "dp"
    assert run(capsys, "generate", DP, "--out", str(out))[0] == 0
    data = out / "double_pendulum_data.h"
    text = data.read_text()
    lines = [ln for ln in text.splitlines() if ln.endswith("*/") and "link1_F_1_1" in ln]
    assert len(lines) == 1
    value = float(lines[0].split(",")[0])
    for factor, code in ((1 + 4e-16, 0), (1 + 1e-9, 1)):
        data.write_text(text.replace(lines[0], f"  {'%.17g' % (value * factor):>24}, /* link1_F_1_1 */"))
        assert data.read_text() != text
        result, _, err = run(capsys, "generate", DP, "--out", str(out), "--check")
        assert result == code and (code == 0) == ("double_pendulum_data.h" not in err)


def test_modes_model_form_and_bc_form(capsys):
    code, out, _ = run(capsys, "modes", SC, "--json")
    doc = json.loads(out)
    (rod,) = doc["bodies"]
    (bending,) = rod["mode_sets"]
    assert code == 0 and bending["bc"] == "pinned-pinned" and len(bending["omega"]) == 3
    assert [e["joint"] for e in bending["ends"]] == ["rod_pin", "piston_pin"]
    code, out, _ = run(capsys, "modes", "--bc", "clamped-free", "-n", "1", "--json")
    assert code == 0 and json.loads(out)["beta_l"][0] == pytest.approx(1.8751040687, rel=1e-9)
    code, _, err = run(capsys, "modes")
    assert code == 2 and "--bc" in err
