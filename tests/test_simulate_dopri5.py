"""simulate(integrator="dopri5"): Dormand-Prince 5(4) in compiled C (symflex.simulate.explicit).

Every bound below is a measured value (stated next to it) times a margin of
at most ~10x; the measurements are from this machine (gcc 12, x86_64).
"""

import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.special import ellipk

from symflex.errors import SimulationError
from symflex.simulate import CasadiModel, simulate, summary
from symflex.simulate import cache
from symflex.simulate.trajectory import Trajectory

from _models import GRAV, L, MASS, THETA0, blow_up, oscillator, pendulum, upward_crossings

OMEGA = np.sqrt(6.0 / 1.5)  # the oscillator's sqrt(k / m)
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
C_SOURCE = Path(__file__).resolve().parents[1] / "symflex" / "simulate" / "c" / "sfx_dopri5.c"


def oscillator_error(traj) -> np.ndarray:
    """Distance of (u, u') from the exact (cos wt, -w sin wt) per sample."""
    return np.hypot(traj.y[:, 0] - np.cos(OMEGA * traj.t), traj.yd[:, 0] + OMEGA * np.sin(OMEGA * traj.t))


def fixed_step(model, grid, h, **kw):
    """dopri5 at the constant step h: tolerances so loose that no step is rejected or shortened."""
    return simulate(model, None, t_grid=grid, reltol=1e3, abstol=1e3, integrator="dopri5",
                    integrator_options={"h0": h, "hmax": h}, **kw)


def observed_orders(h, err):
    """log2 of the error ratios between successive halvings of h."""
    err = np.asarray(err)
    assert np.allclose(np.asarray(h[:-1]) / np.asarray(h[1:]), 2.0)
    return np.log2(err[:-1] / err[1:])


def two_mass_chain() -> CasadiModel:
    """Mass 1 on a soft spring (k1 = 6) to ground, mass 2 on a spring k2 = 1e8 to mass 1 (m = 1.5 each).

    Started with both masses displaced equally, the motion is the slow mode
    (w = 1.41 rad/s); the stretch mode (w = sqrt(2 k2 / m) = 1.15e4 rad/s) is
    only excited at the error level, so at a loose tolerance the step is
    bounded by stability, not accuracy: the model is stiff for an explicit method.
    """
    y, v, t, p = ca.SX.sym("y", 2), ca.SX.sym("yd", 2), ca.SX.sym("t"), ca.SX.sym("p", 3)
    m, k1, k2 = p[0], p[1], p[2]
    h = ca.vertcat(-k1 * y[0] - k2 * (y[0] - y[1]), -k2 * (y[1] - y[0]))
    return CasadiModel(
        name="two_mass_chain", y=y, yd=v, t=t, p=p, p_values=np.array([1.5, 6.0, 1e8]), M=m * ca.SX.eye(2), h=h,
        g=ca.SX(0, 1), energy=0.5 * m * ca.dot(v, v) + 0.5 * k1 * y[0] ** 2 + 0.5 * k2 * (y[0] - y[1]) ** 2,
        coordinate_names=("u1", "u2"),
    )


# -- the oscillator --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def osc_model():
    return oscillator()


@pytest.fixture(scope="module")
def osc(osc_model):
    return simulate(osc_model, 10.0, y0=[1.0], yd0=[0.0], n_out=1001, reltol=1e-10, abstol=1e-12,
                    integrator="dopri5")


def test_oscillator_matches_cosine(osc):
    assert osc.lam.shape == (1001, 0)
    # Measured 1.69e-10 in u, 3.21e-10 in u' (w = 2), over 10 s at reltol 1e-10.
    assert np.max(np.abs(osc.y[:, 0] - np.cos(OMEGA * osc.t))) <= 1e-9
    assert np.max(np.abs(osc.yd[:, 0] + OMEGA * np.sin(OMEGA * osc.t))) <= 2e-9
    # Measured 3.61e-10.
    assert osc.energy_drift_rel <= 3e-9
    assert osc.max_constraint_residual == 0.0 and not osc.projected
    assert osc.formulation == "index1"
    assert osc.stats["integrator"] == "dopri5"


def test_oscillator_summary_counts(osc):
    import json

    s = summary(osc)
    json.dumps(s)
    # Measured 671 accepted steps and 5 rejected ones.
    assert 300 <= s["steps"] <= 1500 and s["steps"] == osc.stats["dopri5_n_accepted"]
    assert s["error_test_fails"] == osc.stats["dopri5_n_rejected"] <= 50
    # One evaluation at t0, one for the initial step size, six per attempted step (FSAL): measured 4058.
    assert s["rhs_evals"] == 2 + 6 * (s["steps"] + s["error_test_fails"])
    assert s["jac_evals"] == 0 and s["newton_iters"] == 0
    assert s["final"]["y"]["u"] == pytest.approx(np.cos(OMEGA * 10.0), abs=1e-9)


# -- order of the method and of the dense output ----------------------------------------------------


def test_fixed_step_global_error_is_fifth_order(osc_model):
    T, hs = 2.0, [0.1, 0.05, 0.025, 0.0125]
    errors = []
    for h in hs:
        n = int(round(T / h))
        traj = fixed_step(osc_model, np.linspace(0.0, T, n + 1), h, y0=[1.0], yd0=[0.0])
        assert traj.stats["nsteps"] == n and traj.stats["netfails"] == 0
        errors.append(oscillator_error(traj)[-1])
    # Measured errors at t = 2: 4.74e-7, 1.66e-8, 5.45e-10, 1.75e-11: orders 4.84, 4.92, 4.96.
    orders = observed_orders(hs, errors)
    assert np.all((orders >= 4.5) & (orders <= 5.5)), orders


def test_dense_output_between_steps_converges(osc_model):
    """Samples at 0.37 h and 0.81 h into every step come from the continuous extension alone."""
    T, hs = 2.0, [0.1, 0.05, 0.025, 0.0125]
    errors = []
    for h in hs:
        n = int(round(T / h))
        inside = (np.repeat(np.arange(n), 2) + np.tile([0.37, 0.81], n)) * h
        traj = fixed_step(osc_model, np.concatenate([[0.0], inside, [T]]), h, y0=[1.0], yd0=[0.0])
        assert traj.stats["nsteps"] == n
        errors.append(np.max(oscillator_error(traj)[1:-1]))
    # Measured 4.91e-7, 1.56e-8, 5.23e-10, 1.69e-11: orders 4.98, 4.90, 4.95 (the interpolation
    # error, O(h^5) per step for the order-4 extension, does not accumulate, so the global
    # error's h^5 shows). Without the D-term of the extension (a cubic Hermite) this measured 4.0.
    orders = observed_orders(hs, errors)
    assert np.all(orders >= 4.5), orders


def test_dense_output_local_error_is_order_four(osc_model):
    """One step of size h: the interpolant's error at inner points is O(h^5) (order 4), the step's O(h^6)."""
    hs, theta = [0.1, 0.05, 0.025], np.array([0.2, 0.37, 0.5, 0.63, 0.81])
    inner, end = [], []
    for h in hs:
        traj = fixed_step(osc_model, np.concatenate([[0.0], theta * h, [h]]), h, y0=[1.0], yd0=[0.0])
        assert traj.stats["nsteps"] == 1
        e = oscillator_error(traj)
        inner.append(np.max(e[1:-1]))
        end.append(e[-1])
    # Measured inner 1.95e-7, 6.10e-9, 1.91e-10: local orders 5.00, 5.00 (4.0 without the D-term);
    # end point 1.85e-8, 2.81e-10, 4.35e-12: 6.05, 6.01.
    assert np.all(np.abs(observed_orders(hs, inner) - 5.0) <= 0.5)
    assert np.all(np.abs(observed_orders(hs, end) - 6.0) <= 0.5)


# -- agreement with IDAS on the examples ---------------------------------------------------------


def build_example(name: str):
    """The example as benchmarks/simulation.py builds it: (system, model, initial-condition kwargs)."""
    from symflex.eom import derive
    from symflex.model import load_model
    from symflex.numeric.model import casadi_model
    from symflex.pipeline import flexible_invariants
    from symflex.simulate.from_system import initial_conditions

    system = load_model(EXAMPLES / f"{name}.toml")
    eom = derive(system, flexible_invariants(system))
    model = casadi_model(eom)
    return system, model, initial_conditions(system, model)


def run_example(name: str):
    """dopri5 at reltol 1e-10 and IDAS at reltol 1e-12 (the tightest that works on both; the slider
    crank in the Baumgarte form, as the benchmark) over the example's t_end, 201 samples."""
    system, model, kw = build_example(name)
    t_end = system.simulation.t_end
    dopri5 = simulate(model, t_end, n_out=201, reltol=1e-10, abstol=1e-12, integrator="dopri5",
                      baumgarte=(10.0, 10.0), **kw)
    extra = {"formulation": "baumgarte", "baumgarte": (10.0, 10.0)} if model.ng else {}
    idas = simulate(model, t_end, n_out=201, reltol=1e-12, abstol=1e-14, **kw, **extra)
    return system, dopri5, idas


@pytest.fixture(scope="module")
def double_pendulum():
    return run_example("double_pendulum")


@pytest.fixture(scope="module")
def slider_crank():
    return run_example("slider_crank")


# Measured max |y_dopri5 - y_idas| over the grid: double pendulum 6.53e-12, slider crank 8.99e-12
# (the rod's joint angle; IDAS at reltol 1e-11 is itself off by 8.3e-11 / 1.3e-10);
# max |yd_dopri5 - yd_idas|: 1.30e-9 (speeds up to 8.2 rad/s), 4.23e-8 (speeds up to 225 rad/s).
AGREEMENT = {"double_pendulum": (5e-11, 1e-8), "slider_crank": (5e-11, 3e-7)}


@pytest.mark.parametrize("name", sorted(AGREEMENT))
def test_agrees_with_idas(name, request):
    _, dopri5, idas = request.getfixturevalue(name)
    assert np.array_equal(dopri5.t, idas.t)
    bound_y, bound_yd = AGREEMENT[name]
    assert np.max(np.abs(dopri5.y - idas.y)) <= bound_y
    assert np.max(np.abs(dopri5.yd - idas.yd)) <= bound_yd
    assert dopri5.lam.shape == idas.lam.shape
    assert dopri5.stats["stiff"] is False


def test_double_pendulum_conserves_energy(double_pendulum):
    _, dopri5, _ = double_pendulum
    # Measured 1.94e-13 (IDAS at 1e-12: 6.6e-13).
    assert dopri5.energy_drift_rel <= 1.5e-12
    assert dopri5.lam.shape == (201, 0) and not dopri5.projected


def test_slider_crank_follows_driver_on_the_constraints(slider_crank):
    # Driven at constant speed: the energy is not conserved, so it is not tested.
    system, dopri5, _ = slider_crank
    omega = system.parameter_values()["Omega"]
    assert dopri5.coordinate_names[0] == "crank_pin.rz" and dopri5.projected
    # The rheonomic constraint crank angle = Omega t at every sample: measured 2.84e-14 (the
    # angle reaches 12.6 rad: 10 ulp).
    assert np.max(np.abs(dopri5.y[:, 0] - omega * dopri5.t)) <= 2.5e-13
    # Every constraint at every sample: measured 2.84e-14; velocity level 4.69e-13.
    assert dopri5.max_constraint_residual <= 2.5e-13
    assert dopri5.max_velocity_residual <= 4e-12


# -- the Cartesian pendulum: projection onto the constraint ------------------------------------------


@pytest.fixture(scope="module")
def pend_model():
    return pendulum()


def run_pendulum(model, **kw):
    return simulate(model, 10.0, y0=[L * np.sin(THETA0), -L], yd0=[0.0, 0.0], fixed=["x"], n_out=2001,
                    reltol=1e-10, abstol=1e-12, integrator="dopri5", **kw)


@pytest.fixture(scope="module")
def pend(pend_model):
    return run_pendulum(pend_model)


@pytest.fixture(scope="module")
def pend_free(pend_model):
    return run_pendulum(pend_model, project=False)


def test_pendulum_on_the_constraint(pend):
    assert pend.projected and pend.lam.shape == (2001, 1)
    # Newton stops at max|g| <= proj_tol = 1e-12 (measured max over the samples 9.97e-13);
    # the radius is then L to 3.83e-13; the velocity projection is exact: measured 4.99e-12.
    assert np.all(pend.position_residual <= 1e-12 + 1e-15)
    assert np.max(np.abs(pend.outputs["r"][:, 0] - L)) <= 1e-12
    assert pend.max_velocity_residual <= 3e-11
    # What the projections removed is the local error of a step: measured max|g| 5.80e-11, one Newton step.
    assert 0.0 < pend.stats["dopri5_proj_max_g"] <= 5e-10
    assert pend.stats["dopri5_proj_max_iter"] == 1


def test_pendulum_energy_and_period(pend):
    # Measured 4.21e-10 (unprojected 5.2e-11: see test_projection_off_drifts).
    assert pend.energy_drift_rel <= 3e-9
    exact = 4.0 * np.sqrt(L / GRAV) * ellipk(np.sin(THETA0 / 2) ** 2)
    up = upward_crossings(pend.t, pend.y[:, 0], pend.yd[:, 0])
    assert len(up) >= 3
    period = (up[-1] - up[0]) / (len(up) - 1)
    # Measured relative error 2.50e-11.
    assert period == pytest.approx(exact, rel=2e-10)


def test_pendulum_multiplier_is_rod_force(pend):
    # T = m g cos(theta) + m v^2 / L = -2 L lam: measured max deviation 8.62e-11 N (tension 7-45 N).
    v2 = np.sum(pend.yd**2, axis=1)
    tension = MASS * GRAV * (-pend.y[:, 1] / L) + MASS * v2 / L
    assert np.max(np.abs(-2 * L * pend.lam[:, 0] - tension)) <= 5e-10


def test_projection_off_drifts(pend, pend_free):
    assert not pend_free.projected and pend_free.stats["dopri5_n_proj_pos"] == 0
    assert pend.stats["dopri5_n_proj_pos"] > 0
    # Without projection the Baumgarte terms (10, 10) bound the drift at the integration level:
    # measured max|g| 6.08e-11 (projected 9.97e-13), max|G yd| 5.72e-10 (projected 4.99e-12).
    assert pend_free.max_constraint_residual <= 5e-10
    assert pend_free.max_constraint_residual > 10 * pend.max_constraint_residual
    assert pend_free.max_velocity_residual > 10 * pend.max_velocity_residual
    # Both are the same motion to the integration error: measured 2.3e-11 in the radius.
    assert np.max(np.abs(pend_free.outputs["r"][:, 0] - L)) <= 2e-10


def test_raw_residuals_are_those_before_the_sample_projection(pend):
    """summary's *_raw residuals: the interpolated samples before their projection (not zeros)."""
    s = summary(pend)
    # Measured: raw max|g| 5.80e-11 (= the largest a projection started from), projected 9.97e-13;
    # raw max|G yd| 4.68e-10 (after the position step), projected 4.99e-12.
    assert s["max_constraint_residual_raw"] == pytest.approx(pend.stats["dopri5_proj_max_g"], rel=1e-12)
    assert 10 * s["max_constraint_residual"] < s["max_constraint_residual_raw"] <= 5e-10
    assert 10 * s["max_velocity_residual"] < s["max_velocity_residual_raw"] <= 5e-9
    assert pend.position_residual_raw.shape == pend.t.shape and np.all(np.isfinite(pend.position_residual_raw))


def test_every_step_and_sample_projected_without_baumgarte(pend, pend_model):
    # One velocity projection per accepted step and per sample (t0 included: it records the start's
    # residuals): measured 2540 + 2001.
    assert pend.stats["dopri5_n_proj_vel"] == pend.stats["nsteps"] + pend.t.size
    # Without Baumgarte terms only the projection holds the constraint. Projected every step, the
    # drift a projection starts from is one step's error, measured 7.53e-11 over 1090 steps; free,
    # the drift accumulates to 1.50e-9 (and projecting only the samples would start from that).
    on = run_pendulum(pend_model, baumgarte=(0.0, 0.0))
    off = run_pendulum(pend_model, baumgarte=(0.0, 0.0), project=False)
    assert on.stats["dopri5_n_proj_vel"] == on.stats["nsteps"] + on.t.size
    assert 0.0 < on.stats["dopri5_proj_max_g"] <= 5e-10
    assert np.all(on.position_residual <= 1e-12 + 1e-15)  # measured 9.96e-13
    assert off.max_constraint_residual >= 10 * on.stats["dopri5_proj_max_g"]
    assert off.max_constraint_residual <= 1e-8


# -- stiffness test ---------------------------------------------------------------------------------


def test_stiffness_detected_on_a_stiff_model():
    # Run on past the detection (the default stops there, see tests/test_limits.py).
    traj = simulate(two_mass_chain(), 1.0, y0=[1.0, 1.0], yd0=[0.0, 0.0], n_out=11, reltol=1e-3, abstol=1e-3,
                    integrator="dopri5", integrator_options={"stop_stiff": False})
    # Measured: 10240 accepted steps (3187 rejected), 2244 of them with h |lambda| > 3.25.
    assert traj.stats["stiff"] is True
    assert traj.stats["dopri5_n_stiff"] >= 15
    # The step is bounded by stability, h w <= ~3.3 with w = 1.15e4 rad/s: at least 3500 steps for 1 s,
    # where the slow mode alone at reltol 1e-3 takes a few (the plain oscillator: 22 in 10 s).
    assert summary(traj)["steps"] >= np.sqrt(2 * 1e8 / 1.5) / 3.3


def test_plain_oscillator_is_not_stiff(osc, osc_model):
    # The same tolerance on the plain oscillator: 22 steps, the test never fired (measured n_stiff 0).
    # (A single oscillator of stiffness 1e8 is not flagged either: its step is bounded by accuracy,
    # h w = 0.36 < 3.3, and the test fired on 20 % of the steps but never 15 in a row.)
    loose = simulate(osc_model, 10.0, y0=[1.0], yd0=[0.0], n_out=11, reltol=1e-3, abstol=1e-3, integrator="dopri5")
    for traj in (osc, loose):
        assert traj.stats["stiff"] is False and traj.stats["dopri5_n_stiff"] == 0


# -- errors ----------------------------------------------------------------------------------------


def one_line(info) -> str:
    text = str(info.value)
    assert "\n" not in text and "fix:" in text and info.value.fix
    return text


def test_unknown_integrator(osc_model):
    with pytest.raises(SimulationError) as info:
        simulate(osc_model, 1.0, y0=[1.0], integrator="rk4")
    text = one_line(info)
    assert "unknown integrator 'rk4'" in text and "idas, dopri5" in text


def test_unknown_integrator_option(osc_model):
    with pytest.raises(SimulationError) as info:
        simulate(osc_model, 1.0, y0=[1.0], integrator="dopri5", integrator_options={"h0": 0.1, "max_order": 3})
    text = one_line(info)
    assert "'max_order'" in text and "h0, hmax, proj_tol, proj_maxit" in text
    assert "'h0'" not in text.split("(fix:")[0]


def test_step_limit(osc_model):
    # 2 steps per output interval, 200 intervals: 400 steps, where reltol 1e-10 needs 671 over 10 s.
    # (Fewer output times would not lower the limit: intervals longer than 1/200 of the run count
    # as several, see symflex.simulate.run.integration_grid.)
    with pytest.raises(SimulationError) as info:
        simulate(osc_model, 10.0, y0=[1.0], n_out=201, reltol=1e-10, abstol=1e-12, max_num_steps=2,
                 integrator="dopri5")
    text = one_line(info)
    assert "step limit" in text and "(400 steps" in text and "max_steps = 400" in text, text
    # It stops where the 400 steps end, before the end time.
    t_fail = float(re.search(r"stopped at t=(\S+):", text).group(1))
    assert 0.0 < t_fail < 10.0


def test_blow_up_names_the_time():
    # u = 1 / (1 - t) is infinite at t = 1: the step size collapses there.
    with pytest.raises(SimulationError) as info:
        simulate(blow_up(), 2.0, y0=[1.0], yd0=[1.0], n_out=201, integrator="dopri5")
    text = one_line(info)
    m = re.search(r"dopri5 stopped at t=(\S+): ", text)
    assert m, text
    # Measured t = 0.999999999 (printed to 9 digits) at the default reltol 1e-8.
    t_fail = float(m.group(1))
    assert abs(t_fail - 1.0) <= 1e-8, text
    assert "step size fell below round-off" in text


# -- the C source on its own, caching, files ---------------------------------------------------------


def test_integrator_source_compiles_without_warnings():
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found")
    res = subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-fsyntax-only",
                          f"-I{C_SOURCE.parent}", str(C_SOURCE)], capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr == "" and res.stdout == "", res.stderr


def test_equal_model_reuses_library_and_is_bit_identical(tmp_path, monkeypatch):
    from symflex.simulate import explicit

    monkeypatch.setenv("SYMFLEX_CACHE", str(tmp_path))
    first_model, second_model, third_model = pendulum(), pendulum(), pendulum()
    first_lib = cache.model_setup(first_model).explicit()
    assert first_lib.so_path.parent.parent == tmp_path and first_lib.so_path.exists()
    built = first_lib.so_path.stat().st_mtime_ns
    # An equal model object in the same process: the loaded library.
    second_lib = cache.model_setup(second_model).explicit()
    assert cache.model_setup(second_model) is not cache.model_setup(first_model)
    assert second_lib.so_path == first_lib.so_path
    # As in a fresh process (nothing loaded): found on disk, not rebuilt.
    monkeypatch.setattr(explicit, "_LOADED", {})
    third_lib = cache.model_setup(third_model).explicit()
    assert third_lib is not first_lib and third_lib.so_path == first_lib.so_path
    assert list(tmp_path.glob("dopri5-*/*.so")) == [first_lib.so_path]
    assert first_lib.so_path.stat().st_mtime_ns == built
    kw = dict(y0=[L * np.sin(THETA0), -L], fixed=["x"], n_out=201, integrator="dopri5")
    a = simulate(first_model, 2.0, **kw)
    for other in (simulate(first_model, 2.0, **kw), simulate(second_model, 2.0, **kw),
                  simulate(third_model, 2.0, **kw)):
        for field in ("t", "y", "yd", "lam", "position_residual", "velocity_residual", "energy", "kinetic"):
            assert np.array_equal(getattr(a, field), getattr(other, field)), field
        assert np.array_equal(a.outputs["r"], other.outputs["r"])
        assert a.stats == other.stats


def test_npz_round_trip(pend, tmp_path):
    path = tmp_path / "pendulum.npz"
    pend.save_npz(path)
    back = Trajectory.load_npz(path)
    for field in ("t", "y", "yd", "lam", "position_residual", "velocity_residual", "energy", "kinetic",
                  "position_residual_raw", "velocity_residual_raw"):
        assert np.array_equal(getattr(pend, field), getattr(back, field)), field
    assert back.outputs.keys() == pend.outputs.keys() and np.array_equal(back.outputs["r"], pend.outputs["r"])
    assert back.stats == dict(pend.stats)
    assert back.stats["integrator"] == "dopri5" and back.stats["stiff"] is False
    assert (back.name, back.formulation, back.projected) == ("pendulum", "index1", True)
    assert back.coordinate_names == pend.coordinate_names
