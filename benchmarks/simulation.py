r"""Part 2: simulation speed at equal accuracy.

Both examples (double pendulum: flexible first link, 3 pinned-free modes;
slider crank: flexible rod, 3 pinned-pinned modes, crank driven at
150 rad/s), built once by :func:`symflex.build.build`, are integrated

* by symflex through :func:`symflex.simulate.run_model`: IDAS over CasADi's
  SX virtual machine (``symflex``), IDAS over the compiled C of the DAE and
  its Jacobian (``symflex compiled``; the slider crank in Baumgarte's
  index-1 form) and Dormand-Prince 5(4) with the whole loop in compiled C
  (``symflex dopri5``, :mod:`symflex.simulate.explicit`); the one-time gcc
  builds are excluded (run once before the ladders, cached);
* by Exudyn: the ANCF models of :mod:`exudyn_models` (16 elements, a
  ladder of constant step counts; error against Exudyn's own converged run),
  and ``ObjectFFRFreducedOrder`` carrying symflex's own 3 modes
  (:mod:`exudyn_ffrf`; the same reduced model, so its error is against
  symflex's converged reference, as symflex's own);
* by sympy ``lambdify`` of the same ``eom.M, eom.h`` (and ``G``,
  :math:`\gamma` for the slider crank) with scipy ``solve_ivp`` (DOP853 and
  LSODA), as the ODE

  .. math::

      \begin{bmatrix} M & G^T \\ G & 0 \end{bmatrix}
      \begin{bmatrix} \ddot y \\ -\lambda \end{bmatrix} =
      \begin{bmatrix} h \\ -\gamma - 2\alpha\dot g - \beta^2 g \end{bmatrix}

at a ladder of tolerances (Exudyn: step counts). The error of a run is the
largest distance over the 201 output times of a tracked material point (the
tip of link 1 over 1 s, the rod's mid-point over two revolutions) from a
converged symflex reference (IDAS, ``reltol`` 1e-12 / 1e-11). At a target
error each code's fastest run with an error at or below the target is
compared by CPU time (:func:`_env.median_times`, the median of ``repeat``
calls; wall times are kept too): ``ratio = peer_s / symflex_s`` (> 1:
symflex faster), where symflex_s is the faster of the two compiled
integrators; ``ratio_idas`` and ``ratio_vm`` compare with IDAS compiled and
IDAS over the VM, ``ratio_wall`` is ``ratio`` in wall time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from _env import median_times
from _env import cell as _g  # the reports' table cells

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
# Dormand-Prince's error per unit tolerance is ~100x below IDAS's on these models, so its ladder starts looser.
DOPRI5_TOLERANCES = (1e-2, 1e-3) + TOLERANCES
# The symflex variants of the ladder: key -> (compiled, integrator).
SYMFLEX_VARIANTS = {"symflex": (False, "idas"), "symflex compiled": (True, "idas"),
                    "symflex dopri5": (True, "dopri5")}
# Baumgarte rates (alpha, beta) of the index-1 forms: symflex's default, given to the lambdify peer too.
BAUMGARTE = (10.0, 10.0)
# Per example: the body carrying the tracked point, the equally spaced samples of that body that
# become the output "<body>.r" (build's ``samples``), the index of the tracked one among them,
# and IDAS's formulation (the closed loop in Baumgarte's index-1 form).
TRACKED = {"double_pendulum": ("link1", 2, 1, "ggl"),     # x = 0, L: the tip of the flexible link
           "slider_crank": ("rod", 3, 1, "baumgarte")}    # x = 0, L/2, L: the rod's mid-point
# reltol of the converged reference. Slider crank 1e-11: the reference moves by 4.5e-11 m between
# 1e-10 and 1e-11.
REFERENCE_TOL = {"double_pendulum": 1e-12, "slider_crank": 1e-11}
N_OUT = 201


@dataclass
class Case:
    """One benchmark model: the chain's stages, what to track, the run settings."""

    name: str
    built: object       # symflex.build.Built
    body: str           # body carrying the tracked point
    index: int          # the tracked point among the samples of "<body>.r"
    formulation: str    # IDAS's formulation
    ref_tol: float      # reltol of the converged reference
    t_end: float
    n_out: int
    x0: np.ndarray | None = None  # consistent initial (y, yd) of the reference run

    @property
    def x(self) -> float:
        """Axis position of the tracked point."""
        _, samples, index, _ = TRACKED[self.name]
        return self.built.system.body(self.body).length * index / (samples - 1)

    @property
    def shape(self) -> tuple:
        """``(x, Phi[, G])`` of the tracked point (``BodyData.shape_samples``)."""
        return self.built.bodies[self.body].shape_samples(np.array([self.x]))


def build_case(name: str, modes: int | None = None) -> Case:
    """The example through :func:`symflex.build.build`, with the tracked body sampled.

    ``modes`` overrides the model's mode count of every beam. The runs start
    from :func:`symflex.simulate.from_system.initial_conditions` (through
    ``run_model``): the modal coordinates and speeds are held (the flexible
    body starts undeformed and at rest), only the rigid coordinates and
    speeds are made consistent; on the slider crank the driver sets the
    crank's angle and speed.
    """
    from symflex.build import build
    from symflex.model import load_model

    body, samples, index, formulation = TRACKED[name]
    built = build(load_model(EXAMPLES / f"{name}.toml"), modes=modes, samples=samples)
    # The double pendulum's 1 s; the slider crank's two revolutions of the model file.
    t_end = 1.0 if name == "double_pendulum" else built.system.simulation.t_end
    return Case(name, built, body, index, formulation, REFERENCE_TOL[name], t_end, N_OUT)


def tracked(case: Case, traj) -> np.ndarray:
    """The tracked point's absolute position over the output grid, (n_t, 3)."""
    return np.asarray(traj.outputs[f"{case.body}.r"])[:, 3 * case.index:3 * case.index + 3]


def symflex_run(case: Case, tol: float, compiled: bool = False, integrator: str = "idas"):
    """One symflex simulation through ``run_model``; returns (trajectory, tracked point (n_t, 3)).

    ``compiled=True``: IDAS over the compiled C of the DAE and its Jacobian
    (built once per model and cached; :func:`run` calls it once before
    timing, so the timings exclude the one-time gcc run).
    ``integrator="dopri5"``: Dormand-Prince 5(4) with the whole loop in
    compiled C (the index-1 ODE with Baumgarte's terms, every step projected
    on the slider crank's loop).
    """
    from symflex.simulate import run_model

    form = {"formulation": case.formulation} if integrator == "idas" else {}
    traj, _ = run_model(case.built.model, case.built.system, t_end=case.t_end, n_out=case.n_out, reltol=tol,
                        abstol=tol * 1e-2, integrator=integrator, compiled=compiled, **form)
    return traj, tracked(case, traj)


class LambdifyModel:
    """sympy ``lambdify`` of M, h (G, gamma, g, gdot) and the tracked point; scipy right-hand side."""

    def __init__(self, case: Case):
        import sympy as sm

        from symflex.numeric.model import material_points

        eom = case.built.eom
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
        expr = material_points(eom, {case.body: case.shape})[case.body]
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
    """The fastest run (least CPU time) whose error is at or below ``target``."""
    ok = [r for r in runs if r.get("err") is not None and r["err"] <= target]
    return min(ok, key=lambda r: r["cpu_s"]) if ok else None


def _symflex_ladder(case: Case, key: str, tols, ref, repeat: int) -> list[dict]:
    """One symflex variant's runs over ``tols``: wall and CPU time (medians), error, counts."""
    from symflex.errors import SimulationError
    from symflex.simulate.run import summary

    compiled, integrator = SYMFLEX_VARIANTS[key]
    out = []
    for tol in tols:
        try:
            wall, cpu, (traj, pts) = median_times(lambda: symflex_run(case, tol, compiled, integrator), repeat)
        except SimulationError as exc:
            out.append({"tol": tol, "wall_s": None, "cpu_s": None, "err": None, "failed": str(exc)})
            continue
        s = summary(traj)
        run_ = {"tol": tol, "wall_s": wall, "cpu_s": cpu, "err": error(pts, ref), "n_res": s["rhs_evals"],
                "n_jac": s["jac_evals"], "steps": s["steps"]}
        if integrator == "dopri5":
            run_["stats"] = {k: v for k, v in traj.stats.items() if k.startswith("dopri5_")}
            run_["stiff"] = bool(traj.stats.get("stiff"))
        out.append(run_)
    return out


def _lambdify_ladder(lm: LambdifyModel, case: Case, x0, tols, method: str, ref, repeat: int) -> list[dict]:
    out = []
    for tol in tols:
        wall, cpu, res = median_times(lambda: lambdify_run(lm, case, x0, tol, method), repeat)
        out.append({"tol": tol, "wall_s": wall, "cpu_s": cpu, "err": None if res is None else error(res[1], ref),
                    "n_rhs": None if res is None else res[0]})
    return out


def _row(name: str, target: float, ladder: dict, peer_keys: list[str]) -> dict:
    """The equal-accuracy row of one peer group at ``target``: fastest runs with error <= target.

    Times are CPU seconds (``*_s``; wall seconds in ``*_wall_s``), ratios peer / symflex of them.
    """
    def pick(keys):
        found = [(k, fastest_at(ladder[k], target)) for k in keys if k in ladder]
        found = [(k, r) for k, r in found if r is not None]
        return min(found, key=lambda kr: kr[1]["cpu_s"]) if found else (None, None)

    sf_key, sf = pick(["symflex compiled", "symflex dopri5"])   # the faster compiled integrator
    idas, vm = fastest_at(ladder["symflex compiled"], target), fastest_at(ladder["symflex"], target)
    peer, pr = pick(peer_keys)
    field = lambda r, k: r[k] if r else None
    ratio = lambda r: pr["cpu_s"] / r["cpu_s"] if (r and pr) else None
    row = {"model": name, "target_err": target,
           "symflex_integrator": {"symflex compiled": "idas", "symflex dopri5": "dopri5"}.get(sf_key),
           "peer": peer or peer_keys[0], "ratio": ratio(sf), "ratio_idas": ratio(idas), "ratio_vm": ratio(vm),
           "ratio_wall": pr["wall_s"] / sf["wall_s"] if (sf and pr) else None}
    for prefix, r in (("symflex", sf), ("symflex_idas", idas), ("symflex_vm", vm), ("peer", pr)):
        row.update({f"{prefix}_s": field(r, "cpu_s"), f"{prefix}_wall_s": field(r, "wall_s"),
                    f"{prefix}_err": field(r, "err"), f"{prefix}_tol": field(r, "tol")})
    return row


TARGETS = (1e-4, 1e-6)


def run(quick: bool, repeat: int) -> dict:
    """Tolerance ladders of every code on both models and the equal-accuracy rows.

    Quick: every other tolerance and step count, DOP853 only.
    """
    tols = TOLERANCES[::2] if quick else TOLERANCES
    dopri5_tols = DOPRI5_TOLERANCES[::2] if quick else DOPRI5_TOLERANCES
    methods = ("DOP853",) if quick else ("DOP853", "LSODA")
    exudyn_skip = exudyn_missing()
    rows, ladders, cases, compile_s, exudyn_ref = [], {}, {}, {}, {}
    for name in ("double_pendulum", "slider_crank"):
        case = build_case(name)
        ref_traj, ref = symflex_run(case, case.ref_tol)
        case.x0 = np.concatenate([ref_traj.y[0], ref_traj.yd[0]])
        for integrator in ("idas", "dopri5"):
            t0 = time.perf_counter()
            symflex_run(case, tols[0], True, integrator)   # the one-time gcc build (cached), not in the ladders
            compile_s[f"{name} {integrator}"] = time.perf_counter() - t0
        ladder = {key: _symflex_ladder(case, key, dopri5_tols if key == "symflex dopri5" else tols, ref, repeat)
                  for key in SYMFLEX_VARIANTS}
        lm = LambdifyModel(case)
        for method in methods:
            ladder[f"lambdify+solve_ivp {method}"] = _lambdify_ladder(lm, case, case.x0, tols, method, ref, repeat)
        if exudyn_skip is None:
            ladder[EXUDYN_PEER], exudyn_ref[name] = exudyn_ladder(case, quick, repeat)
            ladder[EXUDYN_FFRF_PEER] = exudyn_ffrf_ladder(case, ref, quick, repeat)
        ladders[name], cases[name] = ladder, case
        groups = [[f"lambdify+solve_ivp {m}" for m in methods], [EXUDYN_PEER], [EXUDYN_FFRF_PEER]]
        rows += [_row(name, target, ladder, keys) for target in TARGETS for keys in groups]
    return {"rows": rows, "ladders": ladders, "reference_tol": {k: c.ref_tol for k, c in cases.items()},
            "symflex_compile_s": compile_s, "exudyn_reference": exudyn_ref,
            "skipped": {EXUDYN_PEER: exudyn_skip, EXUDYN_FFRF_PEER: exudyn_skip} if exudyn_skip else {},
            "_cases": cases}


def exudyn_missing() -> str | None:
    """Why the Exudyn peers cannot run here (None: they can)."""
    try:
        import exudyn  # noqa: F401
    except ImportError as exc:
        return f"exudyn not installed ({exc}); pip install -e .[bench]"
    return None


EXUDYN_PEER = "Exudyn ANCF (ObjectANCFCable2D, 16 el.)"
EXUDYN_ELEMENTS = 16
# Step ladders (constant steps of generalised-alpha) and the converged reference's step count.
# Multiples of n_out - 1 = 200, so that Exudyn's sensor times fall on the 201-point output grid (with
# 250 or 500 steps they drift off it by up to 3 ms and the "error" is mostly that time shift).
EXUDYN_STEPS = {"double_pendulum": ((200, 400, 1000, 2000, 4000, 8000, 16000), 64000),
                "slider_crank": ((400, 1000, 2000, 4000, 8000), 32000)}
# Exudyn's name of the tracked point (link 1 tip, rod mid-point) in exudyn_models / exudyn_ffrf.
EXUDYN_POINT = {"double_pendulum": "B", "slider_crank": "mid"}


def exudyn_ladder(case: Case, quick: bool, repeat: int):
    """Exudyn's ANCF step ladder on the case's model; error of each run against Exudyn's own converged run.

    The ANCF model is not symflex's reduced model (the accuracy part measures
    that difference), so its equal-accuracy error is taken against its own
    converged solution (same mesh, 4x the finest ladder step count), as
    symflex's is against its own: both measure the integration error of the
    model each code solves. Timed: the whole call (model set-up and solve).
    """
    import exudyn_models

    system = case.built.system
    fn = getattr(exudyn_models, case.name)
    key = EXUDYN_POINT[case.name]
    steps, ref_steps = EXUDYN_STEPS[case.name]
    if quick:
        steps = steps[1::2]
    ref = fn(system, EXUDYN_ELEMENTS, ref_steps, case.n_out).points[key]
    out = []
    for n in steps:
        wall, cpu, res = median_times(lambda: fn(system, EXUDYN_ELEMENTS, n, case.n_out), repeat)
        out.append({"tol": 1.0 / n, "n_steps": n, "wall_s": wall, "cpu_s": cpu, "err": error(res.points[key], ref)})
    return out, {"n_el": EXUDYN_ELEMENTS, "n_steps": ref_steps}


EXUDYN_FFRF_PEER = "Exudyn FFRF (ObjectFFRFreducedOrder, symflex's 3 modes)"
# Constant-step ladders of generalised-alpha on the FFRF models (the reduced bodies have omega_3 = 449 rad/s,
# 7351 rad/s), multiples of 200 as EXUDYN_STEPS; 6600 because 6400 misses 1e-6 by 3 % on the slider crank.
EXUDYN_FFRF_STEPS = {"double_pendulum": (400, 1000, 2000, 4000, 8000, 16000),
                     "slider_crank": (400, 800, 1600, 3200, 6600, 12800)}


def exudyn_ffrf_ladder(case: Case, ref, quick: bool, repeat: int) -> list[dict]:
    """Exudyn's ``ObjectFFRFreducedOrder`` with symflex's modes; error against symflex's converged run.

    The body carries the same mode set, modal mass and stiffness as symflex's
    (:mod:`exudyn_ffrf`, from the case's ``BodyData``), so both codes solve
    the same equations of motion and the error of each run is taken against
    the same reference ``ref`` (symflex's tracked point at its reference
    tolerance). Timed: the whole call (model set-up and solve).
    """
    import exudyn_ffrf

    system, data = case.built.system, case.built.bodies[case.body]
    fn, key = getattr(exudyn_ffrf, case.name), EXUDYN_POINT[case.name]
    steps = EXUDYN_FFRF_STEPS[case.name][1::2] if quick else EXUDYN_FFRF_STEPS[case.name]
    out = []
    for n in steps:
        wall, cpu, res = median_times(lambda: fn(system, data, n, case.n_out), repeat)
        out.append({"tol": 1.0 / n, "n_steps": n, "wall_s": wall, "cpu_s": cpu,
                    "err": error(res.points[key], ref[:, :2])})
    return out



def markdown(rows: list[dict]) -> list[str]:
    """The equal-accuracy table: CPU seconds of symflex and of the peer, the ratios peer / symflex."""
    out = ["| model | target err [m] | peer | peer s | symflex s (integrator) | peer / symflex "
           "| peer / symflex IDAS | peer / symflex IDAS VM | wall-time ratio |", "|" + "---|" * 9]
    for r in rows:
        sf = f"{_g(r['symflex_s'])} ({r['symflex_integrator']})" if r["symflex_s"] else "-"
        out.append(f"| {r['model']} | {r['target_err']:.0e} | {r['peer']} | {_g(r['peer_s'])} | {sf} | "
                   f"{_g(r['ratio'])} | {_g(r['ratio_idas'])} | {_g(r['ratio_vm'])} | {_g(r['ratio_wall'])} |")
    return out
