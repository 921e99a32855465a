r"""Part 2b: symflex's two compiled integrators against the mode count.

``integrator="dopri5"`` (explicit Dormand-Prince, the loop in C) is stable
only for steps :math:`h \lesssim 3.3/\omega_\text{max}`, where
:math:`\omega_\text{max}` is the highest modal frequency of the model; IDAS
(implicit BDF over the compiled DAE) is not bounded by it. With more modes
per body :math:`\omega_\text{max}` grows like :math:`n^2` (bending), so
there is a mode count above which IDAS is the faster choice. This part finds
it on both example models.

For each model and mode count ``n``: a converged IDAS reference
(``reltol = 1e-11``, the tracked point of part 2), then for each integrator
the fastest run of a tolerance ladder whose error is at most ``TARGET``;
reported: wall time (median), error, steps, :math:`\omega_\text{max}`,
:math:`h_\text{stab} = 3.3/\omega_\text{max}` and whether dopri5's stiffness
test fired.
"""

from __future__ import annotations

import time

import numpy as np

from _env import median_time
from simulation import EXAMPLES, error, fastest_at

TARGET = 1e-6
LADDERS = {"dopri5": (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8),
           "idas": (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)}
MODE_COUNTS = (1, 2, 3, 5, 8, 12)


def build(name: str, n: int):
    """The example with ``n`` modes per beam: (model, simulate kwargs, tracked key, t_end, omega_max)."""
    from symflex.eom import derive
    from symflex.model import load_model
    from symflex.numeric.model import casadi_model
    from symflex.pipeline import flexible_invariants
    from symflex.build import with_modes
    from symflex.simulate.from_system import initial_conditions

    system = with_modes(load_model(EXAMPLES / f"{name}.toml"), n)
    inv = flexible_invariants(system)
    body, x = ("link1", 1.0) if name == "double_pendulum" else ("rod", 0.5 * 0.304)
    cm = casadi_model(derive(system, inv), samples={body: inv[body].shape_samples(np.array([x]))})
    extra = {} if name == "double_pendulum" else {"baumgarte": (10.0, 10.0)}
    t_end = 1.0 if name == "double_pendulum" else system.simulation.t_end
    omega_max = float(np.max(inv[body].omega)) if len(inv[body].omega) else 0.0
    return cm, {**initial_conditions(system, cm), **extra}, f"{body}.r", t_end, omega_max


def run(quick: bool, repeat: int) -> list[dict]:
    """Rows ``{model, n, omega_max, h_stab, integrator, tol, wall_s, err, steps, stiff}`` (fastest at TARGET)."""
    from symflex.errors import SimulationError
    from symflex.simulate import simulate

    counts = MODE_COUNTS[::2] if quick else MODE_COUNTS
    rows = []
    for name in ("double_pendulum", "slider_crank"):
        for n in counts:
            t0 = time.perf_counter()
            cm, kw, key, t_end, omega_max = build(name, n)
            build_s = time.perf_counter() - t0
            form = {"formulation": "baumgarte"} if name == "slider_crank" else {}

            def sim(tol, integrator, **more):
                opts = form if integrator == "idas" else {}
                return simulate(cm, t_end, n_out=201, reltol=tol, abstol=tol * 1e-2, compiled=True,
                                integrator=integrator, **kw, **opts, **more)

            ref = sim(1e-11, "idas").outputs[key][:, :3]
            for integrator, ladder in LADDERS.items():
                runs = []
                for i, tol in enumerate(ladder):
                    try:
                        if i == 0:
                            sim(tol, integrator)  # the one-time gcc build (cached), not timed
                        wall, traj = median_time(lambda: sim(tol, integrator), repeat)
                    except SimulationError as exc:
                        runs.append({"tol": tol, "wall_s": None, "err": None, "failed": str(exc)})
                        continue
                    runs.append({"tol": tol, "wall_s": wall, "err": error(traj.outputs[key][:, :3], ref),
                                 "steps": int(traj.stats.get("nsteps", 0)), "stiff": traj.stats.get("stiff")})
                best = fastest_at(runs, TARGET)
                rows.append({"model": name, "n": n, "ny": cm.ny, "omega_max": omega_max,
                             "h_stab": 3.3 / omega_max if omega_max else None, "t_end": t_end,
                             "integrator": integrator, "build_s": build_s,
                             **({k: best[k] for k in ("tol", "wall_s", "err", "steps", "stiff")} if best else
                                {"tol": None, "wall_s": None, "err": None, "steps": None, "stiff": None}),
                             "ladder": runs})
    return rows


def summary_rows(rows: list[dict]) -> list[dict]:
    """One row per (model, n): both integrators' best times and ``idas_s / dopri5_s``."""
    out = {}
    for r in rows:
        entry = out.setdefault((r["model"], r["n"]), {"model": r["model"], "n": r["n"], "ny": r["ny"],
                                                      "omega_max": r["omega_max"], "h_stab": r["h_stab"]})
        entry[f"{r['integrator']}_s"] = r["wall_s"]
        entry[f"{r['integrator']}_steps"] = r["steps"]
        entry[f"{r['integrator']}_tol"] = r["tol"]
        if r["integrator"] == "dopri5":
            entry["stiff"] = r["stiff"]
    for e in out.values():
        a, b = e.get("idas_s"), e.get("dopri5_s")
        e["ratio"] = a / b if a and b else None
    return list(out.values())
