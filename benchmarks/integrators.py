r"""Part 4: symflex's two compiled integrators against the mode count.

``integrator="dopri5"`` (explicit Dormand-Prince, the loop in C) is stable
only for steps :math:`h \lesssim 3.3/\omega_\text{max}`, where
:math:`\omega_\text{max}` is the highest modal frequency of the model; IDAS
(implicit BDF over the compiled DAE) is not bounded by it. With more modes
per body :math:`\omega_\text{max}` grows like :math:`n^2` (bending), so
there is a mode count above which IDAS is the faster choice. This part finds
it on both example models.

For each model and mode count ``n`` (built by :func:`simulation.build_case`
with ``modes=n``, run through ``run_model``): a converged compiled-IDAS
reference (``reltol = 1e-11``, the tracked point of part 2), then for each
integrator
the fastest run of a tolerance ladder whose error is at most ``TARGET``;
reported: CPU and wall time (medians, :func:`_env.median_times`), error, steps, :math:`\omega_\text{max}`,
:math:`h_\text{stab} = 3.3/\omega_\text{max}` and whether dopri5's stiffness
test fired.
"""

from __future__ import annotations

import time

import numpy as np

from _env import median_times
from _env import cell as _g  # the reports' table cells
from simulation import build_case, error, fastest_at, symflex_run, tracked

TARGET = 1e-6
REFERENCE_TOL = 1e-11
LADDERS = {"dopri5": (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8),
           "idas": (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)}
MODE_COUNTS = (1, 2, 3, 5, 8, 12)


def omega_max(case) -> float:
    """The highest modal frequency of the case's tracked (flexible) body, rad/s."""
    omega = case.built.bodies[case.body].omega
    return float(np.max(omega)) if len(omega) else 0.0


def _ladder(case, integrator: str, ref, repeat: int) -> list[dict]:
    from symflex.errors import SimulationError

    runs = []
    for i, tol in enumerate(LADDERS[integrator]):
        try:
            if i == 0:
                symflex_run(case, tol, True, integrator)   # the one-time gcc build (cached), not timed
            wall, cpu, (traj, pts) = median_times(lambda: symflex_run(case, tol, True, integrator), repeat)
        except SimulationError as exc:
            runs.append({"tol": tol, "wall_s": None, "cpu_s": None, "err": None, "failed": str(exc)})
            continue
        runs.append({"tol": tol, "wall_s": wall, "cpu_s": cpu, "err": error(pts, ref),
                     "steps": int(traj.stats.get("nsteps", 0)), "stiff": traj.stats.get("stiff")})
    return runs


def run(quick: bool, repeat: int) -> list[dict]:
    """Rows ``{model, n, omega_max, h_stab, integrator, tol, wall_s, cpu_s, err, steps, stiff}`` (fastest at TARGET)."""
    counts = MODE_COUNTS[::2] if quick else MODE_COUNTS
    rows = []
    for name in ("double_pendulum", "slider_crank"):
        for n in counts:
            t0 = time.perf_counter()
            case = build_case(name, modes=n)
            build_s = time.perf_counter() - t0
            ref = tracked(case, symflex_run(case, REFERENCE_TOL, True, "idas")[0])
            w = omega_max(case)
            for integrator in LADDERS:
                runs = _ladder(case, integrator, ref, repeat)
                best = fastest_at(runs, TARGET) or {}
                rows.append({"model": name, "n": n, "ny": case.built.model.ny, "omega_max": w,
                             "h_stab": 3.3 / w if w else None, "t_end": case.t_end, "integrator": integrator,
                             "build_s": build_s, **{k: best.get(k) for k in ("tol", "wall_s", "cpu_s", "err", "steps", "stiff")},
                             "ladder": runs})
    return rows


def summary_rows(rows: list[dict]) -> list[dict]:
    """One row per (model, n): both integrators' best CPU times and ``ratio = idas_s / dopri5_s``."""
    out = {}
    for r in rows:
        entry = out.setdefault((r["model"], r["n"]), {"model": r["model"], "n": r["n"], "ny": r["ny"],
                                                      "omega_max": r["omega_max"], "h_stab": r["h_stab"]})
        entry[f"{r['integrator']}_s"] = r["cpu_s"]
        entry[f"{r['integrator']}_wall_s"] = r["wall_s"]
        entry[f"{r['integrator']}_steps"] = r["steps"]
        entry[f"{r['integrator']}_tol"] = r["tol"]
        if r["integrator"] == "dopri5":
            entry["stiff"] = r["stiff"]
    for e in out.values():
        a, b = e.get("idas_s"), e.get("dopri5_s")
        e["ratio"] = a / b if a and b else None
    return list(out.values())



def markdown(summary: list[dict]) -> list[str]:
    """The table: per model and mode count, both integrators' fastest runs at TARGET and IDAS / dopri5."""
    out = ["| model | modes | omega_max [rad/s] | h_stab [s] | dopri5 CPU s | dopri5 steps | stiffness test fired "
           "| IDAS CPU s | IDAS steps | IDAS / dopri5 |", "|" + "---|" * 10]
    for e in summary:
        out.append(f"| {e['model']} | {e['n']} | {_g(e['omega_max'])} | {_g(e['h_stab'])} | {_g(e.get('dopri5_s'))} | "
                   f"{e.get('dopri5_steps') or '-'} | {e.get('stiff', '-')} | {_g(e.get('idas_s'))} | "
                   f"{e.get('idas_steps') or '-'} | {_g(e.get('ratio'))} |")
    return out
