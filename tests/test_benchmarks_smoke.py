"""Smoke test of the benchmark suite: the parts run end to end on their smallest cases.

No timing is asserted (the machine is shared); the tests check that every
part builds through the one chain, that the C timing harness times the
function it was given with the inputs it was given, that the measures the
parts compare are the right physical quantities, and that the JSON and
Markdown carry what the README reads.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))

import run as bench_run  # noqa: E402  (benchmarks/run.py; sets BLAS threads via _env)

TINY = {"N_sweep": (1,), "n_fixed": 1, "n_sweep": ()}


@pytest.fixture(scope="module")
def tiny_result():
    """The derivation part on one flexible link with one mode, through run.measure and JSON."""
    result = bench_run.measure(True, 1, {"derivation"}, derivation_sweeps=TINY)
    return json.loads(json.dumps(result, default=float))


def test_benchmark_modules_import_and_no_research_scripts_are_left():
    import accuracy  # noqa: F401  (imports exudyn_models, which imports exudyn lazily)
    import ctiming  # noqa: F401
    import derivation  # noqa: F401
    import fe_frame  # noqa: F401  (imports exudyn lazily)
    import integrators  # noqa: F401
    import memory  # noqa: F401
    import overhead  # noqa: F401
    import simulation  # noqa: F401

    import stiffened  # noqa: F401
    import stiffened_ancf  # noqa: F401

    assert bench_run.PARTS == ("derivation", "simulation", "overhead", "integrators", "accuracy", "fe_frame",
                               "memory", "stiffened", "stiffened_ancf")
    assert set(bench_run.RUNNERS) == set(bench_run.PARTS)
    assert not [p.name for p in BENCH.glob("*.py") if p.stem in ("accuracy_study", "compile_levels", "energy_from_m")]


def test_no_copy_of_the_chain_in_the_benchmarks():
    """Models come from symflex.build.build only: no benchmark derives or converts on its own."""
    for path in BENCH.glob("*.py"):
        text = path.read_text()
        for stage in ("import derive", "casadi_model(", "derive(system"):
            assert stage not in text, (path.name, stage)


def test_derivation_row_sums_its_stages(tiny_result):
    (row,) = tiny_result["derivation"]
    assert (row["N"], row["n"], row["ny"]) == (1, 1, 2)
    for key in ("symflex_s", "symflex_cpu_s", "peer_s", "peer_cpu_s", "ratio", "ratio_wall", "compile_s",
                "M_call_s", "h_call_s", "energy_call_s", "symflex_rigid_cpu_s", "ratio_rigid"):
        assert math.isfinite(row[key]) and row[key] > 0, key
    stages = row["derive_s"] + row["casadi_s"] + row["generate_s"] + row["compile_s"]
    assert row["symflex_s"] == pytest.approx(stages, rel=1e-12)
    assert row["ratio"] == pytest.approx(row["peer_cpu_s"] / row["symflex_cpu_s"], rel=1e-12)
    assert row["ratio_wall"] == pytest.approx(row["peer_s"] / row["symflex_s"], rel=1e-12)
    assert row["ratio_rigid"] == pytest.approx(row["peer_cpu_s"] / row["symflex_rigid_cpu_s"], rel=1e-12)
    # A 125-statement source is far below the threshold of the large-function flags.
    assert row["flags"].startswith("-O2") and row["M_nodes"] > 0 and row["h_nodes"] > 0
    assert tiny_result["environment"]["threads"]["OPENBLAS_NUM_THREADS"] == "1"
    assert tiny_result["failed"] == {} and set(tiny_result["part_s"]) == {"derivation"}


def test_derivation_row_has_both_assemblies(tiny_result):
    """Up to the plan's ``other_up_to`` the assembly build does not pick is measured in the same run."""
    (row,) = tiny_result["derivation"]
    assert row["assembly"] == "composite"   # one link: below the recursive threshold
    assert row["composite_cpu_s"] == row["symflex_cpu_s"]
    assert math.isfinite(row["recursive_cpu_s"]) and row["recursive_cpu_s"] > 0


def test_a_peer_over_its_limit_is_stopped_and_bounds_the_ratio(tmp_path):
    import derivation

    stopped = derivation.peer_limited(3, tmp_path, limit_s=0.01)
    assert stopped["timeout_s"] == 0.01 and "peer_cpu_s" not in stopped
    cols = derivation._against({"symflex_s": 0.002, "symflex_cpu_s": 0.001}, stopped)
    assert cols["ratio"] is None and cols["ratio_wall_at_least"] == pytest.approx(5.0)


def test_markdown_renders_the_derivation_table(tiny_result):
    text = bench_run.markdown(tiny_result)
    assert "### Derivation scale" in text
    assert "| 1 | 1 | 2 |" in text


def test_ctiming_evaluates_the_given_function_at_the_given_inputs(tmp_path):
    """The harness reads exactly the function's nonzeros and calls what it was given."""
    import casadi as ca
    import ctiming

    x, p = ca.SX.sym("x", 3), ca.SX.sym("p")
    f = ca.Function("sfx_probe", [x, p], [(x[0] + 10 * x[1] + 100 * x[2]) * p])
    library = ctiming.compile_functions([f], tmp_path, "probe")
    t = ctiming.time_call(library, "sfx_probe", [[1.0, 2.0, 3.0], 4.0], batch_s=1e-4, batches=3)
    # (1 + 20 + 300) * 4: every input read, in order.
    assert t.value == 1284.0
    assert 0.0 < t.min_s <= t.median_s and t.calls >= 1 and t.calls & (t.calls - 1) == 0 and t.batches == 3
    with pytest.raises(RuntimeError, match="fewer values"):
        ctiming.time_call(library, "sfx_probe", [[1.0, 2.0, 3.0]], batch_s=1e-4, batches=1)
    with pytest.raises(RuntimeError, match="more values"):
        ctiming.time_call(library, "sfx_probe", [[1.0, 2.0, 3.0], 4.0, 5.0], batch_s=1e-4, batches=1)
    with pytest.raises(RuntimeError, match="no symbol"):
        ctiming.time_call(library, "sfx_absent", [], batch_s=1e-4, batches=1)


def test_one_mode_slider_crank_case_tracks_the_rod_mid_point_and_times_dopri5():
    """The case built by the one chain: analytic first frequency, tracked point, dopri5 costs, summary."""
    import integrators
    import overhead
    import simulation

    case = simulation.build_case("slider_crank", modes=1)
    assert case.body == "rod" and case.x == pytest.approx(0.152) and case.t_end == pytest.approx(0.084)
    # One pinned-pinned mode: omega_1 = (pi / L)^2 sqrt(EI / rhoA).
    assert integrators.omega_max(case) == pytest.approx((math.pi / 0.304) ** 2 * math.sqrt(11.7 / 0.2), rel=1e-9)
    case.t_end = 1e-3
    traj, point = simulation.symflex_run(case, 1e-8, compiled=True, integrator="dopri5")
    # At t = 0 the loop lies straight along +x (crank pin at 0.152 m): the rod's mid-point at 0.304 m.
    assert point[0] == pytest.approx([0.152 + 0.152, 0.0, 0.0], abs=1e-12)
    # The crank turns at 150 rad/s: its pin, the rod's end A, is sample 0 of the output.
    pin = np.asarray(traj.outputs["rod.r"])[:, :2]
    assert pin == pytest.approx(np.c_[0.152 * np.cos(150 * traj.t), 0.152 * np.sin(150 * traj.t)], abs=1e-8)
    x0 = np.concatenate([traj.y[0], traj.yd[0]])
    cost = overhead.dopri5_costs(case.built.model, x0)
    assert all(0.0 < cost[k] < 1e-3 for k in ("t_ode_s", "t_post_s", "t_Mh_s", "t_pos_s", "t_vel_s"))
    rows = [{"model": "m", "n": 1, "ny": 3, "omega_max": 10.0, "h_stab": 0.33, "integrator": i, "cpu_s": c,
             "wall_s": 2 * c, "steps": 5, "tol": 1e-3, "stiff": False} for i, c in (("dopri5", 0.5), ("idas", 2.0))]
    (entry,) = integrators.summary_rows(rows)
    assert entry["ratio"] == pytest.approx(4.0) and entry["stiff"] is False


@pytest.mark.parametrize("stiff", [False, True])
def test_pin_tangent_deflection_matches_the_sampled_field(stiff):
    """The tip's deflection from the pin tangent, from the node's rotation shape, against the field itself.

    Independent answer: the deformed centre line r(x) = (x, 0) + u(x) from
    ``BodyData.shape_samples`` (with the foreshortening when stiffened), its
    tangent at the pin by the second-order one-sided difference over 1e-5 m.
    """
    import accuracy
    from symflex.build import build
    from symflex.model import load_model

    system = load_model(BENCH.parent / "examples" / "double_pendulum.toml")
    if stiff:
        system = accuracy.with_stiffening(system, "link1")
    data = build(system, modes=4).bodies["link1"]
    L = system.body("link1").length
    eta = np.random.default_rng(1).normal(scale=0.01, size=(5, data.n))

    def field(x):
        sample = data.shape_samples(np.asarray(x, float))
        u = np.einsum("iak,tk->tia", sample[1], eta)
        if stiff:
            u[:, :, 0] -= 0.5 * np.einsum("tk,ikl,tl->ti", eta, sample[2], eta)
        return u

    u = field([0.0, L / 2, L])
    got = accuracy.pin_tangent_deflection(data, L, u, eta)
    h = 1e-5
    r0, rh, r2h, rL = (np.array([x, 0.0]) + field([x])[:, 0, :2] for x in (0.0, h, 2 * h, L))
    want = accuracy.tangent_deflection(r0, (4 * rh - 3 * r0 - r2h) / (2 * h), rL)
    assert np.max(np.abs(want)) > 1e-3        # the test sees a deflection
    assert got == pytest.approx(want, abs=1e-9)


def test_pydy_peer_generates_code(tiny_result):
    pytest.importorskip("pydy")
    assert "PyDy" in tiny_result["derivation"][0]["peer"]
    assert tiny_result["derivation"][0]["pydy_s"] > 0


def test_exudyn_peer_runs_the_double_pendulum():
    pytest.importorskip("exudyn")
    import exudyn_models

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
    import simulation

    case = simulation.build_case("double_pendulum")
    _, tip = simulation.symflex_run(case, 1e-10)
    system, data = case.built.system, case.built.bodies["link1"]
    link1 = system.body("link1")
    x, m, Phi = exudyn_ffrf.stand_in_mesh(data, link1.length, link1.section.rhoA, 40)
    assert np.einsum("i,iak,ial->kl", m, Phi, Phi) == pytest.approx(np.eye(3), abs=1e-10)
    res = exudyn_ffrf.double_pendulum(system, data, 2000)
    assert res.points["A"] == pytest.approx(np.zeros_like(res.points["A"]), abs=1e-9)
    err = np.max(np.linalg.norm(res.points["B"] - tip[:, :2], axis=1))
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
    import simulation

    case = simulation.build_case("slider_crank")
    _, ref = simulation.symflex_run(case, case.ref_tol)
    system, data = case.built.system, case.built.bodies["rod"]
    coarse, fine = (exudyn_ffrf.slider_crank(system, data, n) for n in (400, 800))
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


def test_a_failing_part_is_recorded_and_the_run_goes_on(monkeypatch):
    """A part that raises is kept in ``failed`` with its error; the run does not stop."""
    def broken(out, quick, repeat, options):
        raise ValueError("measured nothing")

    monkeypatch.setitem(bench_run.RUNNERS, "integrators", broken)
    result = bench_run.measure(True, 1, {"integrators"})
    assert result["failed"] == {"integrators": "ValueError: measured nothing"}
    assert "integrators" not in result and "Failed: integrators" in bench_run.markdown(result)


def test_a_missing_peer_is_recorded_as_skipped(monkeypatch):
    """Without Exudyn the accuracy and fe_frame parts are skipped with the reason; without PyDy the peer is Kane alone."""
    import importlib.util

    import derivation
    import simulation

    monkeypatch.setattr(simulation, "exudyn_missing", lambda: "exudyn not installed (test)")
    result = bench_run.measure(True, 1, {"accuracy"})
    assert result["failed"] == {} and result["skipped"] == {"accuracy": "exudyn not installed (test)"}
    assert "accuracy" not in result and "Skipped: accuracy: exudyn not installed (test)." in bench_run.markdown(result)
    result = bench_run.measure(True, 1, {"fe_frame"})
    assert result["failed"] == {} and result["skipped"] == {"fe_frame": "exudyn not installed (test)"}
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pydy" else real(name, *a))
    label, why = derivation.peer_label()
    assert label == "sympy.mechanics Kane" and "pydy not installed" in why


def test_stiffened_part_compares_the_stiffened_link_with_its_linear_twin():
    """One mode, built and simulated both ways: the ratios are stiffened / linear of the same run."""
    result = bench_run.measure(True, 1, {"stiffened"}, plans={"stiffened_plan": {"modes": (1,), "simulate": (1,)}})
    result = json.loads(json.dumps(result, default=float))
    assert result["failed"] == {}
    (row,) = result["stiffened"]["rows"]
    lin, st = row["linear"], row["stiffened"]
    assert (lin["n"], lin["stiffening"], st["stiffening"], lin["ny"], st["ny"]) == (1, False, True, 3, 3)
    for key in ("c_bytes", "pipeline_cpu_s", "compiled_cpu_s", "vm_cpu_s"):
        assert row[f"{key}_ratio"] == pytest.approx(st[key] / lin[key], rel=1e-12), key
    # the stiffened DAE carries the foreshortening terms: more C; both runs conserve energy
    assert st["c_bytes"] > lin["c_bytes"] and st["compiled_residuals"] > 0
    assert lin["energy_drift_rel"] < 1e-6 and st["energy_drift_rel"] < 1e-6
    assert "### Stiffened link against the linear one" in bench_run.markdown(result)


def test_stiffened_ancf_part_measures_the_tip_against_one_reference():
    pytest.importorskip("exudyn")
    import stiffened_ancf

    bounded = "dopri5 hmax 1/4000"
    plan = {"sets": (("eigen", 2, None), ("eigen+static", 1, 0)), "integrators": ("idas", "dopri5", bounded),
            "tols": (1e-4,), "meshes": (4,), "steps": (200,), "reference": (8, 400)}
    result = stiffened_ancf.run(True, 1, plan)
    sf, (ex,) = result["symflex_runs"], result["exudyn_runs"]
    assert [(r["set"], r["integrator"]) for r in sf] == [(s, i) for s in ("eigen 2", "eigen+static 1, axial 0")
                                                         for i in ("idas", "dopri5", bounded)]
    # the step bound reaches dopri5: 1 s in 4000 steps of 1/4000 s (+1 for the last, shortened step),
    # where the eigen-2 model left to its controller takes far fewer
    by = {(r["set"], r["integrator"]): r for r in sf}
    assert 4000 <= by["eigen 2", bounded]["steps"] <= 4001 and by["eigen 2", "dopri5"]["steps"] < 2000
    # a pendulum link of 1 m: the tip of a reduced model and of a coarse ANCF mesh differ from the finer
    # ANCF run by less than a centimetre and more than round-off
    for r in sf + [ex]:
        assert 1e-9 < r["err"] < 1e-2
    # no damping, no input: both integrators keep T + V of the stiffened model (with the static bending
    # and axial modes too) to well within the tolerance's order of the kinetic energy
    for r in sf:
        assert r["energy_drift_rel"] < 1e-3, r
    assert 0 < ex["solve_cpu_s"] <= ex["cpu_s"] * 1.5
    for row in result["rows"]:
        if row.get("ratio_sim") is not None:
            assert row["ratio_sim"] == pytest.approx(row["exudyn"]["cpu_s"] / row["symflex"]["cpu_s"], rel=1e-12)
            lib = row["symflex"]["library"]
            assert row["symflex_build_s"] == result["symflex_builds"][row["symflex"]["set"]][f"{lib}_cpu_s"]
    for b in result["symflex_builds"].values():
        assert b["idas_cpu_s"] > b["derive_cpu_s"] > 0 and b["dopri5_cpu_s"] > b["derive_cpu_s"]
    # the joint angles, the bending eigenmode, the tip's static bending and static axial modes
    assert result["symflex_builds"]["eigen+static 1, axial 0"]["ny"] == 2 + 1 + 1 + 1
    assert "Reference: ANCF 8 elements" in "\n".join(stiffened_ancf.markdown(result))
