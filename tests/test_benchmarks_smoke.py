"""Smoke test of the benchmarks: the modules import, part 1's cheapest case runs.

No timing is asserted (the machine is shared); the test checks that the
pipeline runs end to end and that the JSON has the keys the issue names.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))

import run as bench_run  # noqa: E402  (benchmarks/run.py; sets BLAS threads via _env)

# The issue's keys of a derivation row.
DERIVATION_KEYS = {"N", "n", "symflex_s", "peer", "peer_s", "ratio"}
TINY = {"N_sweep": (1,), "n_fixed": 1, "n_sweep": ()}


@pytest.fixture(scope="module")
def tiny_result():
    """Part 1 on one flexible link with one mode (both gcc levels), through run.measure and JSON."""
    result = bench_run.measure(True, 1, {"derivation"}, derivation_sweeps=TINY)
    return json.loads(json.dumps(result, default=float))


def test_benchmark_modules_import():
    import accuracy  # noqa: F401  (imports exudyn_models, which imports exudyn lazily)
    import derivation  # noqa: F401
    import integrators  # noqa: F401
    import overhead  # noqa: F401
    import simulation  # noqa: F401

    import memory  # noqa: F401

    assert set(bench_run.PARTS) == {"derivation", "simulation", "overhead", "integrators", "accuracy", "memory"}


def test_derivation_row_has_the_issue_keys(tiny_result):
    rows = tiny_result["derivation"]
    assert len(rows) == 1
    row = rows[0]
    assert DERIVATION_KEYS <= set(row)
    assert (row["N"], row["n"], row["ny"]) == (1, 1, 2)
    for key in ("symflex_s", "peer_s", "ratio", "compile_O2_s", "compile_O1_s", "M_eval_O2_s", "M_eval_O1_s"):
        assert math.isfinite(row[key]) and row[key] > 0, key
    # The total is the sum of its stages at the default level.
    stages = row["derive_s"] + row["casadi_s"] + row["generate_s"] + row["compile_O2_s"]
    assert row["symflex_s"] == pytest.approx(stages, rel=1e-9)
    assert row["ratio"] == pytest.approx(row["peer_s"] / row["symflex_s"], rel=1e-9)
    assert row["M_nodes"] > 0 and row["h_nodes"] > 0
    assert tiny_result["environment"]["threads"]["OPENBLAS_NUM_THREADS"] == "1"


def test_markdown_renders_the_derivation_table(tiny_result):
    text = bench_run.markdown(tiny_result)
    assert "### Derivation scale" in text
    assert "| 1 | 1 | 2 |" in text


def test_compiled_mass_matrix_evaluates_in_the_c_loop(tmp_path):
    """The C timing loop finds the exported M and returns a positive time per call."""
    import derivation

    row = derivation.symflex_pipeline(1, 1, tmp_path, levels=("O1",))
    assert set(row) >= {"compile_O1_s", "M_eval_O1_s", "symflex_O1_s"}
    assert "compile_O2_s" not in row
    assert 0.0 < row["M_eval_O1_s"] < 1e-3


def test_dopri5_evaluation_costs_and_mode_sweep_rows():
    """Part 3's C loop times the dopri5 functions; part 2b builds a 1-mode model and summarises rows."""
    import integrators
    import numpy as np
    import overhead

    cm, kw, key, t_end, omega_max = integrators.build("slider_crank", 1)
    assert key == "rod.r" and t_end == pytest.approx(0.084)
    # One pinned-pinned mode: omega_1 = (pi / L)^2 sqrt(EI / rhoA).
    assert omega_max == pytest.approx((math.pi / 0.304) ** 2 * math.sqrt(11.7 / 0.2), rel=1e-9)
    cost = overhead.dopri5_costs(cm, np.zeros(2 * cm.ny), n_loop=20000)
    assert all(0.0 < cost[k] < 1e-4 for k in ("t_ode_s", "t_post_s", "t_Mh_s", "t_pos_s", "t_vel_s"))
    rows = [{"model": "m", "n": 1, "ny": 3, "omega_max": 10.0, "h_stab": 0.33, "integrator": i, "wall_s": w,
             "steps": 5, "tol": 1e-3, "stiff": False} for i, w in (("dopri5", 0.5), ("idas", 2.0))]
    (entry,) = integrators.summary_rows(rows)
    assert entry["ratio"] == pytest.approx(4.0) and entry["stiff"] is False


def test_pydy_peer_generates_code(tiny_result):
    pytest.importorskip("pydy")
    assert "PyDy" in tiny_result["derivation"][0]["peer"]
    assert tiny_result["derivation"][0]["pydy_s"] > 0


def test_exudyn_peer_runs_the_double_pendulum():
    pytest.importorskip("exudyn")
    import exudyn_models
    import numpy as np

    from symflex.model import load_model

    system = load_model(BENCH.parent / "examples" / "double_pendulum.toml")
    res = exudyn_models.double_pendulum(system, 4, 100, 11, t_end=0.05)
    tip = res.points["B"]
    assert tip.shape == (len(res.t), 2) and np.all(np.isfinite(tip))
    # Released at rest from the horizontal: link 1's tip starts at (L, 0) and falls under gravity.
    assert tip[0] == pytest.approx([system.body("link1").length, 0.0], abs=1e-9)
    assert tip[-1, 1] < 0.0


def test_exudyn_ffrf_with_symflex_modes_matches_symflex():
    """ObjectFFRFreducedOrder carrying symflex's 3 pinned-free modes reproduces symflex's link-1 tip.

    Same reduced model in both codes, so the difference is Exudyn's step error
    (1.4e-5 m at 2000 steps, 2.2e-7 m at 16000; LoadMassProportional on the
    reduced body instead of the nodal gravity gives 5.6e-4 m).
    """
    pytest.importorskip("exudyn")
    import exudyn_ffrf
    import numpy as np

    from symflex.model import load_model
    from symflex.pipeline import flexible_invariants
    from symflex.build import with_modes
    from symflex.simulate.from_system import simulate_system

    system = with_modes(load_model(BENCH.parent / "examples" / "double_pendulum.toml"), 3)
    ref = simulate_system(system, reltol=1e-10, abstol=1e-12, n_out=201, samples=2)
    tip = ref.trajectory.outputs["link1.r"][:, 3:5]           # samples at x = 0 and x = L
    link1, inv = system.body("link1"), flexible_invariants(system)["link1"]
    x, m, Phi = exudyn_ffrf.stand_in_mesh(inv, link1.length, link1.section.rhoA, 40)
    assert np.einsum("i,iak,ial->kl", m, Phi, Phi) == pytest.approx(np.eye(3), abs=1e-10)
    res = exudyn_ffrf.double_pendulum(system, inv, 2000)
    assert res.points["A"] == pytest.approx(np.zeros_like(res.points["A"]), abs=1e-9)
    err = np.max(np.linalg.norm(res.points["B"] - tip, axis=1))
    assert err < 3e-5, err



def test_exudyn_ffrf_slider_crank_converges_to_symflex():
    """ObjectFFRFreducedOrder carrying symflex's 3 pinned-pinned rod modes converges to symflex's mid-point.

    Same reduced model in both codes, so the difference is Exudyn's step
    error, second order against symflex's reference (reltol 1e-11): 400 steps
    2.27e-4 m, 800: 5.65e-5, 1600: 1.43e-5, 3200: 3.76e-6, 6400: 1.03e-6,
    12800: 2.64e-7, 102400: 4.2e-9 (Richardson of the last two: 1.2e-10 m;
    the mid-point deflects up to 5.9 mm from the chord). Hence the bound
    7e-5 m at 800 steps (5.65e-5 measured) and the error ratio 400 -> 800
    steps of 4 (4.02 measured): a wrong frame, initial speed or modal mass
    would leave a step-independent error and the ratio would drop toward 1.
    """
    pytest.importorskip("exudyn")
    import exudyn_ffrf
    import numpy as np
    import simulation

    from symflex.model import load_model
    from symflex.pipeline import flexible_invariants

    case = simulation.build_case("slider_crank")
    _, ref = simulation.symflex_run(case, case.ref_tol)
    system = load_model(BENCH.parent / "examples" / "slider_crank.toml")
    inv = flexible_invariants(system)["rod"]
    coarse, fine = (exudyn_ffrf.slider_crank(system, inv, n) for n in (400, 800))
    assert fine.t == pytest.approx(np.linspace(0.0, case.t_end, case.n_out), abs=1e-12)
    # The rod's end A rides on the driven crank pin, its end B on the track y = 0.
    r, omega = 0.152, 150.0
    pin = np.c_[r * np.cos(omega * fine.t), r * np.sin(omega * fine.t)]
    assert fine.points["A"] == pytest.approx(pin, abs=1e-9)
    assert fine.points["B"][:, 1] == pytest.approx(np.zeros(fine.t.size), abs=1e-9)
    err = [float(np.max(np.linalg.norm(res.points["mid"] - ref[:, :2], axis=1))) for res in (coarse, fine)]
    assert err[1] < 7e-5, err
    assert 3.5 < err[0] / err[1] < 4.5, err

def test_memory_part_measures_a_fresh_process_per_case():
    """One tiny chain (1 link, 1 mode) against Kane + PyDy, through run.measure, JSON and Markdown."""
    pytest.importorskip("pydy")
    pairs = [{"part": "derivation", "case": "chain N=1 n=1",
              "symflex": [("symflex", {"kind": "symflex_derivation", "N": 1, "n": 1})],
              "peer": {"kind": "kane_pydy", "N": 1}}]
    result = json.loads(json.dumps(bench_run.measure(True, 1, {"memory"}, memory_pairs=pairs), default=float))
    (row,) = result["memory"]
    for side in ("symflex", "peer"):
        peak, base, own = row[f"{side}_MiB"], row[f"{side}_baseline_MiB"], row[f"{side}_self_MiB"]
        # An interpreter with numpy and sympy loaded holds tens of MiB; the case adds to its imports.
        assert 20.0 < base < peak < 4096.0, side
        assert own <= peak and row[f"{side}_net_MiB"] == pytest.approx(peak - base, rel=1e-12)
    assert row["ratio"] == pytest.approx(row["peer_MiB"] / row["symflex_MiB"], rel=1e-12)
    assert row["ratio_net"] == pytest.approx(row["peer_net_MiB"] / row["symflex_net_MiB"], rel=1e-12)
    text = bench_run.markdown(result)
    assert "### Peak memory" in text and "| derivation | chain N=1 n=1 | symflex |" in text
