r"""Part 8: the stiffened double pendulum against Exudyn ANCF at equal accuracy (issue 14, item 4).

Both codes are geometrically consistent: symflex's link 1 with geometric
stiffening (the exact form with the quartic curvature energy, ``n``
pinned-free modes) and Exudyn's ``ObjectANCFCable2D`` mesh
(:func:`exudyn_models.double_pendulum`, geometrically exact). The answer both
are measured against is one converged ANCF run (:data:`REFERENCE`: a fine
mesh and small constant steps). The error of a run is the largest distance
of link 1's tip from the reference's over the 201 output times of 1 s; the
targets are :data:`TARGETS` times the link length.

Ladders:

* symflex: mode counts :data:`MODES` x IDAS tolerances :data:`TOLERANCES`
  (``reltol``, ``abstol = reltol/100``) on the compiled library
  (``simulate(compiled=True)`` through ``run_model``); per mode count the
  one-time build (body data, derivation, conversion, the C of the DAE and gcc,
  CPU seconds with gcc's, :func:`_env.cpu_seconds`) is measured once, from an
  empty library cache;
* Exudyn: meshes :data:`MESHES` x constant step counts :data:`STEPS`
  (generalised-alpha without numerical damping).

At each target the fastest run of each code with an error at or below it is
compared by CPU time (:func:`_env.median_times`): ``ratio_sim = exudyn_s /
symflex_sim_s`` (> 1: symflex faster), ``ratio_build = exudyn_s /
symflex_build_s`` (the one-time build against one Exudyn run) and
``ratio_total`` against build plus simulation. A target that a code does not
reach within its ladder has no row entry for it (``None``): symflex's reduced
model has no axial stretch, which ANCF has (:mod:`accuracy`), and that sets a
floor to its difference from any ANCF reference.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _env import cpu_seconds, median_times
from _env import cell as _g  # the reports' table cells

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TARGETS = (1e-4, 1e-6)
MODES = (2, 4, 6, 8, 12)
TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
MESHES = (4, 8, 16, 32)
STEPS = (200, 400, 1000, 2000, 4000, 8000, 16000)
REFERENCE = (64, 32000)
N_OUT = 201
PLANS = {"full": {"modes": MODES, "tols": TOLERANCES, "meshes": MESHES, "steps": STEPS, "reference": REFERENCE},
         "quick": {"modes": (2, 4), "tols": (1e-4, 1e-6), "meshes": (4, 8), "steps": (400, 2000),
                   "reference": (16, 4000)}}


def _system():
    from accuracy import with_stiffening
    from symflex.model import load_model

    return with_stiffening(load_model(EXAMPLES / "double_pendulum.toml"), "link1")


@contextlib.contextmanager
def _fresh_library_cache():
    """An empty ``SYMFLEX_CACHE`` for the block: the one-time gcc builds are measured, not found
    (another part of the same run may have compiled the same model)."""
    old = os.environ.get("SYMFLEX_CACHE")
    with tempfile.TemporaryDirectory(prefix="symflex-ancf-cache-") as tmp:
        os.environ["SYMFLEX_CACHE"] = tmp
        try:
            yield
        finally:
            if old is None:
                os.environ.pop("SYMFLEX_CACHE", None)
            else:
                os.environ["SYMFLEX_CACHE"] = old


def symflex_ladder(system, modes, tols, ref, repeat: int) -> tuple[list[dict], dict]:
    """Per mode count: the one-time build (CPU s, from an empty library cache) and the tolerance ladder."""
    with _fresh_library_cache():
        return _symflex_ladder(system, modes, tols, ref, repeat)


def _symflex_ladder(system, modes, tols, ref, repeat: int) -> tuple[list[dict], dict]:
    from symflex.build import build
    from symflex.errors import SimulationError
    from symflex.simulate import run_model

    runs, builds = [], {}
    for n in modes:
        c0, w0 = cpu_seconds(), time.perf_counter()
        built = build(system, modes=n, samples=3)
        # the compiled library (C of the DAE and its Jacobian, gcc), in the empty cache of the run
        run_model(built.model, built.system, t_end=1.0, n_out=N_OUT, reltol=tols[0], abstol=tols[0] * 1e-2,
                  integrator="idas", compiled=True)
        builds[n] = {"cpu_s": cpu_seconds() - c0, "wall_s": time.perf_counter() - w0, "ny": built.model.ny}
        for tol in tols:
            def once():
                traj, _ = run_model(built.model, built.system, t_end=1.0, n_out=N_OUT, reltol=tol,
                                    abstol=tol * 1e-2, integrator="idas", compiled=True)
                return traj
            try:
                wall, cpu, traj = median_times(once, repeat)
            except SimulationError as exc:
                runs.append({"n": n, "tol": tol, "err": None, "failed": " ".join(str(exc).split())})
                continue
            tip = np.asarray(traj.outputs["link1.r"])[:, 6:8]
            runs.append({"n": n, "tol": tol, "wall_s": wall, "cpu_s": cpu, "err": _error(tip, ref),
                         "steps": int(traj.stats["nsteps"])})
    return runs, builds


def exudyn_ladder(system, meshes, steps, ref, repeat: int) -> list[dict]:
    """The ANCF runs of the mesh x step ladder (whole call timed: set-up and solve)."""
    import exudyn_models

    out = []
    for n_el in meshes:
        for n in steps:
            wall, cpu, res = median_times(lambda: exudyn_models.double_pendulum(system, n_el, n, N_OUT), repeat)
            out.append({"n_el": n_el, "n_steps": n, "wall_s": wall, "cpu_s": cpu,
                        "err": _error(res.points["B"], ref)})
    return out


def _error(tip, ref) -> float:
    return float(np.max(np.linalg.norm(np.asarray(tip) - ref, axis=1)))


def _fastest(runs, target):
    ok = [r for r in runs if r.get("err") is not None and r["err"] <= target]
    return min(ok, key=lambda r: r["cpu_s"]) if ok else None


def run(quick: bool, repeat: int, plan: dict | None = None) -> dict:
    """The reference, both ladders and one row per target (see the module docstring)."""
    from simulation import exudyn_missing

    reason = exudyn_missing()
    if reason:
        return {"skipped": reason}
    import exudyn_models

    plan = {**PLANS["quick" if quick else "full"], **(plan or {})}
    system = _system()
    L = system.body("link1").length
    c0 = time.process_time()
    reference = exudyn_models.double_pendulum(system, *plan["reference"], N_OUT)
    ref_cpu = time.process_time() - c0
    ref = reference.points["B"]
    ex = exudyn_ladder(system, plan["meshes"], plan["steps"], ref, repeat)
    sf, builds = symflex_ladder(system, plan["modes"], plan["tols"], ref, repeat)
    rows = []
    for target in TARGETS:
        s, e = _fastest(sf, target * L), _fastest(ex, target * L)
        row = {"target_rel": target, "target_m": target * L, "symflex": s, "exudyn": e}
        if s is not None:
            row["symflex_build_s"] = builds[s["n"]]["cpu_s"]
        if s is not None and e is not None:
            row["ratio_sim"] = e["cpu_s"] / s["cpu_s"]
            row["ratio_build"] = e["cpu_s"] / row["symflex_build_s"]
            row["ratio_total"] = e["cpu_s"] / (row["symflex_build_s"] + s["cpu_s"])
        rows.append(row)
    best = {n: min((r["err"] for r in sf if r["n"] == n and r.get("err") is not None), default=None)
            for n in plan["modes"]}
    return {"rows": rows, "symflex_runs": sf, "symflex_builds": builds, "exudyn_runs": ex,
            "symflex_best_err_by_modes": best, "reference": {"n_el": plan["reference"][0],
                                                             "n_steps": plan["reference"][1], "cpu_s": ref_cpu}}



def markdown(result: dict) -> list[str]:
    """One row per target: the fastest run of each code, the ratios."""
    out = ["| target (of L) | symflex run (n, reltol) | error [m] | sim CPU s | build CPU s | Exudyn run (el., steps) "
           "| error [m] | CPU s | Exudyn / symflex sim | Exudyn / symflex build | Exudyn / (build + sim) |",
           "|" + "---|" * 11]
    for r in result["rows"]:
        s, e = r["symflex"], r["exudyn"]
        srun = f"{s['n']}, {s['tol']:.0e}" if s else "not reached"
        erun = f"{e['n_el']}, {e['n_steps']}" if e else "not reached"
        out.append(f"| {r['target_rel']:.0e} | {srun} | {_g(s and s['err'])} | {_g(s and s['cpu_s'])} | "
                   f"{_g(r.get('symflex_build_s'))} | {erun} | {_g(e and e['err'])} | {_g(e and e['cpu_s'])} | "
                   f"{_g(r.get('ratio_sim'))} | {_g(r.get('ratio_build'))} | {_g(r.get('ratio_total'))} |")
    ref = result["reference"]
    best = ", ".join(f"n = {n}: {_g(v)}" for n, v in result["symflex_best_err_by_modes"].items())
    out += ["", f"Reference: ANCF {ref['n_el']} elements, {ref['n_steps']} steps ({_g(ref['cpu_s'])} CPU s). "
            f"symflex's smallest error by mode count [m]: {best}."]
    return out
