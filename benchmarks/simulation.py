r"""Part 2: simulation speed at equal accuracy.

Both models of the examples (double pendulum: flexible first link, 3
pinned-free modes; slider crank: flexible rod, 3 pinned-pinned modes, crank
driven at 150 rad/s) are integrated

* by symflex: ``simulate`` (IDAS over the CasADi SX functions, and with
  ``compiled=True`` over the compiled C of the DAE and its Jacobian, the
  one-time gcc build excluded; the slider crank in the Baumgarte index-1
  form), and ``simulate(integrator="dopri5")`` (Dormand-Prince 5(4), the
  whole loop in compiled C, :mod:`symflex.simulate.explicit`),
* by Exudyn: the ANCF models of :mod:`exudyn_models` (16 elements, a
  ladder of constant step sizes; error against Exudyn's own converged run),
  and ``ObjectFFRFreducedOrder`` carrying symflex's own 3 modes on both
  models (:mod:`exudyn_ffrf`; the same reduced model, so its error is
  against symflex's converged reference, as symflex's own),
* by sympy ``lambdify`` of the same ``eom.M, eom.h`` (and ``G``,
  :math:`\gamma` for the slider crank) with scipy ``solve_ivp`` (DOP853 and
  LSODA), as the ODE

  .. math::

      \begin{bmatrix} M & G^T \\ G & 0 \end{bmatrix}
      \begin{bmatrix} \ddot y \\ -\lambda \end{bmatrix} =
      \begin{bmatrix} h \\ -\gamma - 2\alpha\dot g - \beta^2 g \end{bmatrix}

at a ladder of tolerances. The error of a run is the largest distance over
the output grid of a tracked material point (the tip of link 1, the rod's
mid-point) from a converged symflex reference (``reltol = 1e-12``). At a
target error each code's fastest run with an error at or below the target is
compared; ``ratio = peer_s / symflex_s`` (> 1: symflex faster).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from _env import median_time

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
# Dormand-Prince's error per unit tolerance is ~100x below IDAS's on these models, so its ladder starts looser.
DOPRI5_TOLERANCES = (1e-2, 1e-3) + TOLERANCES
# The symflex variants of the ladder: key -> (compiled, integrator).
SYMFLEX_VARIANTS = {"symflex": (False, "idas"), "symflex compiled": (True, "idas"),
                    "symflex dopri5": (True, "dopri5")}
BAUMGARTE = (10.0, 10.0)


@dataclass
class Case:
    """One benchmark model: equations, numeric model and what to track."""

    name: str
    eom: object
    cm: object
    body: str           # body carrying the tracked point
    samples: tuple      # (x, Phi) of the tracked point
    ref_tol: float      # reltol of the converged reference
    t_end: float
    n_out: int
    sim_kwargs: dict
    x0: np.ndarray | None = None  # consistent initial (y, yd) of the reference run


def build_case(name: str) -> Case:
    """Load the example, derive it and sample the tracked point.

    Initial values from :func:`symflex.simulate.from_system.initial_conditions`:
    the modal coordinates and speeds are held (the flexible body starts
    undeformed and at rest), only the rigid coordinates and speeds are made
    consistent; on the slider crank the driver sets the crank's angle and speed.
    """
    from symflex.eom import derive
    from symflex.model import load_model
    from symflex.numeric.model import casadi_model
    from symflex.pipeline import flexible_invariants
    from symflex.simulate.from_system import initial_conditions

    system = load_model(EXAMPLES / f"{name}.toml")
    inv = flexible_invariants(system)
    eom = derive(system, inv)
    if name == "double_pendulum":
        body, x = "link1", 1.0                    # tip of the flexible link
        extra = {}
        t_end, ref_tol = 1.0, 1e-12
    else:
        body, x = "rod", 0.5 * 0.304              # mid-point of the rod
        extra = {"formulation": "baumgarte", "baumgarte": BAUMGARTE}
        # 1e-11: IDAS's error test failed at reltol 1e-12 on this closed loop in earlier versions (it runs now,
        # tests/test_simulate_dopri5.py); the reference changes by 4.5e-11 m between 1e-10 and 1e-11.
        t_end, ref_tol = system.simulation.t_end, 1e-11
    xs, Phi = inv[body].shape_samples(np.array([x]))
    cm = casadi_model(eom, samples={body: (xs, Phi)})
    kwargs = {**initial_conditions(system, cm), **extra}
    return Case(name, eom, cm, body, (xs, Phi), ref_tol, t_end, 201, kwargs)


def symflex_run(case: Case, tol: float, compiled: bool = False, integrator: str = "idas"):
    """One symflex simulation; returns (trajectory, tracked point (n_t, 3)).

    ``compiled=True``: IDAS over the compiled C of the DAE and its Jacobian
    (built once per model and cached; :func:`run` calls it once before
    timing, so the timings exclude the one-time gcc run).
    ``integrator="dopri5"``: Dormand-Prince 5(4) with the whole loop in
    compiled C (the index-1 ODE with the same Baumgarte rates, every step
    projected on the slider crank; ``formulation`` does not apply).
    """
    from symflex.simulate import simulate

    kwargs = dict(case.sim_kwargs)
    if integrator != "idas":
        kwargs.pop("formulation", None)
    traj = simulate(case.cm, case.t_end, n_out=case.n_out, reltol=tol, abstol=tol * 1e-2, compiled=compiled,
                    integrator=integrator, **kwargs)
    return traj, traj.outputs[f"{case.body}.r"][:, :3]


class LambdifyModel:
    """sympy ``lambdify`` of M, h (G, gamma, g, gdot) and the tracked point; scipy right-hand side."""

    def __init__(self, case: Case):
        import sympy as sm

        from symflex.numeric.model import material_points

        eom = case.eom
        y, yd, t, p = list(eom.y), list(eom.yd), eom.t, list(eom.p)
        args = (y, yd, t, p)
        self.p = np.asarray(eom.p_values, float)
        self.ny = len(y)
        self.M = sm.lambdify(args, eom.M, "numpy", cse=True)
        self.h = sm.lambdify(args, eom.h, "numpy", cse=True)
        self.ng = eom.g.shape[0]
        if self.ng:
            ym, ydm = sm.Matrix(y), sm.Matrix(yd)
            G = eom.g.jacobian(ym)
            gdot = G * ydm + eom.g.diff(t)
            gamma = gdot.jacobian(ym) * ydm + gdot.diff(t)
            self.G = sm.lambdify(args, G, "numpy", cse=True)
            self.rhs_c = sm.lambdify(args, -gamma - 2 * BAUMGARTE[0] * gdot - BAUMGARTE[1] ** 2 * eom.g,
                                     "numpy", cse=True)
        # The tracked material point from the same shape samples as symflex's output.
        expr = material_points(eom, {case.body: case.samples})[case.body]
        self.point = sm.lambdify(args, expr[:3, 0], "numpy")

    def rhs(self, t, x):
        """:math:`\\dot x = (\\dot y, \\ddot y)`."""
        y, yd = x[:self.ny], x[self.ny:]
        M = np.asarray(self.M(y, yd, t, self.p), float)
        h = np.asarray(self.h(y, yd, t, self.p), float).reshape(-1)
        if not self.ng:
            return np.concatenate([yd, np.linalg.solve(M, h)])
        G = np.asarray(self.G(y, yd, t, self.p), float).reshape(self.ng, self.ny)
        c = np.asarray(self.rhs_c(y, yd, t, self.p), float).reshape(-1)
        K = np.block([[M, G.T], [G, np.zeros((self.ng, self.ng))]])
        sol = np.linalg.solve(K, np.concatenate([h, c]))
        return np.concatenate([yd, sol[:self.ny]])


def lambdify_run(lm: LambdifyModel, case: Case, x0, tol: float, method: str):
    """One solve_ivp run; returns (wall, n_rhs, tracked point (n_t, 3))."""
    from scipy.integrate import solve_ivp

    grid = np.linspace(0.0, case.t_end, case.n_out)
    sol = solve_ivp(lm.rhs, (0.0, case.t_end), x0, method=method, t_eval=grid, rtol=tol, atol=tol * 1e-2)
    if not sol.success:
        return None
    pts = np.array([np.asarray(lm.point(sol.y[:lm.ny, k], sol.y[lm.ny:, k], grid[k], lm.p), float).reshape(-1)
                    for k in range(grid.size)])
    return sol.nfev, pts


def error(points, ref) -> float:
    """Largest distance of the tracked point from the reference over the grid."""
    return float(np.max(np.linalg.norm(points - ref, axis=1)))


def fastest_at(runs: list[dict], target: float) -> dict | None:
    """The fastest run whose error is at or below ``target``."""
    ok = [r for r in runs if r.get("err") is not None and r["err"] <= target]
    return min(ok, key=lambda r: r["wall_s"]) if ok else None


def run(quick: bool, repeat: int) -> dict:
    """Tolerance ladders of every code on both models and the equal-accuracy rows."""
    from symflex.errors import SimulationError
    from symflex.simulate.run import summary

    names = ("double_pendulum", "slider_crank")
    tols = TOLERANCES[::2] if quick else TOLERANCES
    methods = ("DOP853",) if quick else ("DOP853", "LSODA")
    rows, ladders, symflex_best, compile_s, exudyn_ref = [], {}, {}, {}, {}
    for name in names:
        case = build_case(name)
        ref_traj, ref = symflex_run(case, case.ref_tol)
        x0 = np.concatenate([ref_traj.y[0], ref_traj.yd[0]])
        lm = LambdifyModel(case)
        ladder = {key: [] for key in SYMFLEX_VARIANTS}
        for integrator in ("idas", "dopri5"):
            t0 = time.perf_counter()
            symflex_run(case, tols[0], True, integrator)   # one-time gcc build (cached)
            compile_s[f"{name} {integrator}"] = time.perf_counter() - t0
        for key, (compiled, integrator) in SYMFLEX_VARIANTS.items():
            key_tols = (DOPRI5_TOLERANCES[::2] if quick else DOPRI5_TOLERANCES) if integrator == "dopri5" else tols
            for tol in key_tols:
                try:
                    wall, (traj, pts) = median_time(lambda: symflex_run(case, tol, compiled, integrator), repeat)
                except SimulationError as exc:
                    ladder[key].append({"tol": tol, "wall_s": None, "err": None, "failed": str(exc)})
                    continue
                s = summary(traj)
                ladder[key].append({"tol": tol, "wall_s": wall, "err": error(pts, ref),
                                    "n_res": s["rhs_evals"], "n_jac": s["jac_evals"], "steps": s["steps"],
                                    **({"stats": {k: v for k, v in traj.stats.items() if k.startswith("dopri5_")},
                                        "stiff": bool(traj.stats.get("stiff"))} if integrator == "dopri5" else {})})
        for method in methods:
            key = f"lambdify+solve_ivp {method}"
            ladder[key] = []
            for tol in tols:
                t0 = time.perf_counter()
                out = lambdify_run(lm, case, x0, tol, method)
                wall = time.perf_counter() - t0
                if out is None:
                    ladder[key].append({"tol": tol, "wall_s": wall, "err": None, "n_rhs": None})
                    continue
                ladder[key].append({"tol": tol, "wall_s": wall, "err": error(out[1], ref), "n_rhs": out[0]})
        if exudyn_available():
            ladder[EXUDYN_PEER], exudyn_ref[name] = exudyn_ladder(name, quick, repeat)
            if name in EXUDYN_FFRF_STEPS:
                ladder[EXUDYN_FFRF_PEER] = exudyn_ffrf_ladder(name, ref, quick, repeat)
        ladders[name] = ladder
        lambdify_keys = [k for k in ladder if k.startswith("lambdify")]
        for target in (1e-4, 1e-6):
            # symflex's headline: the faster of its compiled integrators at the target.
            best = [(k, fastest_at(ladder[k], target)) for k in ("symflex compiled", "symflex dopri5")]
            best = [(k, r) for k, r in best if r is not None]
            sf_key, sf = min(best, key=lambda kr: kr[1]["wall_s"]) if best else (None, None)
            idas = fastest_at(ladder["symflex compiled"], target)
            vm = fastest_at(ladder["symflex"], target)
            groups = [lambdify_keys] + [[k] for k in (EXUDYN_PEER, EXUDYN_FFRF_PEER) if k in ladder]
            for keys in groups:
                peers = [(k, fastest_at(ladder[k], target)) for k in keys]
                peers = [(k, r) for k, r in peers if r is not None]
                peer, pr = min(peers, key=lambda kr: kr[1]["wall_s"]) if peers else (keys[0], None)
                rows.append({"model": name, "target_err": target,
                             "symflex_s": sf["wall_s"] if sf else None, "symflex_err": sf["err"] if sf else None,
                             "symflex_tol": sf["tol"] if sf else None,
                             "symflex_integrator": {"symflex compiled": "idas", "symflex dopri5": "dopri5"}.get(sf_key),
                             "symflex_idas_s": idas["wall_s"] if idas else None,
                             "symflex_idas_err": idas["err"] if idas else None,
                             "symflex_idas_tol": idas["tol"] if idas else None,
                             "symflex_vm_s": vm["wall_s"] if vm else None, "symflex_vm_err": vm["err"] if vm else None,
                             "symflex_vm_tol": vm["tol"] if vm else None,
                             "peer": peer, "peer_s": pr["wall_s"] if pr else None,
                             "peer_err": pr["err"] if pr else None, "peer_tol": pr["tol"] if pr else None,
                             "ratio": (pr["wall_s"] / sf["wall_s"]) if (sf and pr) else None,
                             "ratio_vm": (pr["wall_s"] / vm["wall_s"]) if (vm and pr) else None,
                             "ratio_idas": (pr["wall_s"] / idas["wall_s"]) if (idas and pr) else None})
        case.x0 = x0
        symflex_best[name] = (case, ladder)
    return {"rows": rows, "ladders": ladders,
            "reference_tol": {k: c.ref_tol for k, (c, _) in symflex_best.items()},
            "symflex_compile_s": compile_s, "exudyn_reference": exudyn_ref,
            "exudyn": EXUDYN_NOTE if exudyn_available() else "Exudyn not installed: peer not measured",
            "exudyn_ffrf": EXUDYN_FFRF_NOTE if exudyn_available() else None,
            "_cases": symflex_best}


EXUDYN_PEER = "Exudyn ANCF (ObjectANCFCable2D, 16 el.)"
EXUDYN_ELEMENTS = 16
# Step ladders (constant steps of generalised-alpha) and the converged reference's step count.
# Multiples of n_out - 1 = 200, so that Exudyn's sensor times fall on the 201-point output grid (with
# 250 or 500 steps they drift off it by up to 3 ms and the "error" is mostly that time shift).
EXUDYN_STEPS = {"double_pendulum": ((200, 400, 1000, 2000, 4000, 8000, 16000), 64000),
                "slider_crank": ((400, 1000, 2000, 4000, 8000), 32000)}


def exudyn_available() -> bool:
    try:
        import exudyn  # noqa: F401
    except ImportError:
        return False
    return True


def exudyn_ladder(name: str, quick: bool, repeat: int):
    """Exudyn's step ladder on ``name``; error of each run against Exudyn's own converged run.

    The ANCF model is not symflex's reduced model (part 4 measures that
    difference), so its equal-accuracy error is taken against its own
    converged solution (same mesh, 4x the finest ladder step count), as symflex's is
    against its own: both measure the integration error of the model each
    code solves. Tracked point as for symflex (link 1 tip, rod mid-point).
    """
    import exudyn_models
    from symflex.model import load_model

    system = load_model(EXAMPLES / f"{name}.toml")
    fn = exudyn_models.double_pendulum if name == "double_pendulum" else exudyn_models.slider_crank
    key = "B" if name == "double_pendulum" else "mid"
    steps, ref_steps = EXUDYN_STEPS[name]
    if quick:
        steps = steps[1::2]
    ref = fn(system, EXUDYN_ELEMENTS, ref_steps, 201).points[key]
    out = []
    for n in steps:
        wall, res = median_time(lambda: fn(system, EXUDYN_ELEMENTS, n, 201), repeat)
        out.append({"tol": 1.0 / n, "n_steps": n, "wall_s": wall,
                    "err": float(np.max(np.linalg.norm(res.points[key] - ref, axis=1)))})
    return out, {"n_el": EXUDYN_ELEMENTS, "n_steps": ref_steps}


EXUDYN_FFRF_PEER = "Exudyn FFRF (ObjectFFRFreducedOrder, symflex's 3 modes)"
# Constant-step ladders of generalised-alpha on the FFRF models (the reduced bodies have omega_3 = 449 rad/s,
# 7351 rad/s). Slider crank: 400 .. 12800 steps give 2.3e-4 .. 2.6e-7 m (6400: 1.03e-6), multiples of 200 so
# that the 201 outputs fall on steps.
# (multiples of 200, see EXUDYN_STEPS; 6600 because 6400 misses 1e-6 by 3 % on the slider crank)
EXUDYN_FFRF_STEPS = {"double_pendulum": (400, 1000, 2000, 4000, 8000, 16000),
                     "slider_crank": (400, 800, 1600, 3200, 6600, 12800)}
# Model function, flexible body and tracked point (symflex's tracked point: link 1 tip, rod mid-point).
EXUDYN_FFRF_MODELS = {"double_pendulum": ("double_pendulum", "link1", "B"),
                      "slider_crank": ("slider_crank", "rod", "mid")}


def exudyn_ffrf_ladder(name: str, ref, quick: bool, repeat: int) -> list[dict]:
    """Exudyn's ``ObjectFFRFreducedOrder`` with symflex's modes; error against symflex's converged run.

    The body carries the same mode set, modal mass and stiffness as symflex's
    (:mod:`exudyn_ffrf`), so both codes solve the same equations of motion and
    the error of each run is taken against the same reference ``ref`` (the
    tracked point of symflex at its reference tolerance: link 1's tip, the
    rod's mid-point). Timed: the whole call (the model is built in each, as
    for the ANCF ladder).
    """
    import exudyn_ffrf
    from symflex.model import load_model
    from symflex.pipeline import flexible_invariants

    system = load_model(EXAMPLES / f"{name}.toml")
    fn, body, key = EXUDYN_FFRF_MODELS[name]
    fn = getattr(exudyn_ffrf, fn)
    inertia = flexible_invariants(system)[body]
    steps = EXUDYN_FFRF_STEPS[name][1::2] if quick else EXUDYN_FFRF_STEPS[name]
    out = []
    for n in steps:
        wall, res = median_time(lambda: fn(system, inertia, n, 201), repeat)
        out.append({"tol": 1.0 / n, "n_steps": n, "wall_s": wall, "err": error(res.points[key], ref[:, :2])})
    return out


EXUDYN_NOTE = (
    "Exudyn peer: ObjectANCFCable2D, 16 elements, generalised-alpha at constant steps; a different model "
    "(nonlinear FE: finite rotations, axial stretch, 64-68 nodal DOF) than symflex's 3-mode reduced body, so its "
    "error is against its own converged run (64000 / 32000 steps), symflex's against its own (reltol 1e-12 / 1e-11); "
    "the model difference itself is part 4. ObjectFFRFreducedOrder with symflex's own 3 modes (both models): next "
    "note."
)

EXUDYN_FFRF_NOTE = (
    "Exudyn FFRF peer (both models): ObjectFFRFreducedOrder on a lumped stand-in mesh of the flexible body "
    "(double pendulum: link1, 3 pinned-free modes, frame tangent at the pin; slider crank: rod, 3 pinned-pinned "
    "modes, frame the chord) of 40 Gauss-Legendre stations with masses rhoA*w_i plus massless end stations (and "
    "the rod's mid-point), each doubled at z = +-1 mm; mode basis symflex's Phi(x_i), K = M Phi diag(omega^2) "
    "Phi^T M, so the modal mass is I and the modal stiffness diag(omega^2) as symflex's; planar by "
    "CoordinateConstraints on the frame's z, e1, e2, pins ObjectJointRevolute2D on MarkerSuperElementPosition; "
    "double pendulum gravity as nodal loads; slider crank: crank, drive and slider as the ANCF model's, the rod "
    "starting undeformed with the loop's rigid-body speeds; generalised-alpha at constant steps. The same reduced "
    "model as symflex's, so its error is against symflex's converged reference; it converges to it at second "
    "order (double pendulum link-1 tip, 16000 steps: 2.2e-7 m; slider crank rod mid-point, 6400 steps: 1.0e-6 m, "
    "12800: 2.6e-7 m)."
)
