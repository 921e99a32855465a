r"""Part 8: the stiffened double pendulum against Exudyn ANCF at equal accuracy (issue 14, item 4).

Both codes are geometrically consistent: symflex's link 1 with geometric
stiffening (the exact form with the quartic curvature energy) and Exudyn's
``ObjectANCFCable2D`` mesh (:func:`exudyn_models.double_pendulum`,
geometrically exact, with the axial stretch ``EA``). The answer both are
measured against is one converged ANCF run (:data:`REFERENCE`: a fine mesh and
small constant steps). The error of a run is the largest distance of link 1's
tip from the reference's over the 201 output times of 1 s; the targets are
:data:`TARGETS` times the link length.

Ladders:

* symflex: link 1's mode sets :data:`MODE_SETS` (pinned-free ``eigen`` modes,
  or ``eigen+static``: the eigenmodes and the static modes of unit loads at
  the tip, which carry the joint force of the second link; with or without
  ``axial`` modes, the stretch) x the integrators :data:`INTEGRATORS`, each with
  its ``reltol`` ladder (``abstol = reltol/100``): symflex's generated,
  compiled Dormand-Prince (``dopri5``), compiled IDAS, compiled IDAS at
  orders <= 2, and dopri5 with its largest step bounded (``hmax = 1 s / n``,
  n in :data:`DOPRI5_HMAX_STEPS`, a constant-step ladder like Exudyn's). Each run is the call a user makes, :func:`symflex.simulate.run_model`
  (initial values, the compiled run, the sampled outputs and energies). Per mode
  set the one-time build (body data, derivation, conversion) is measured once and,
  per library (IDAS's DAE and Jacobian, or dopri5's loop), the generated C and
  gcc with the first run, from an empty library cache (CPU seconds with gcc's,
  :func:`_env.cpu_seconds`);
* Exudyn: meshes :data:`MESHES` x constant step counts :data:`STEPS`
  (generalised-alpha without numerical damping). Each run is the whole call
  (the model built in Python, assembled, solved, the sensors read: ``cpu_s``),
  and the solve alone is recorded too (``solve_cpu_s``).

Plans (:data:`PLANS`): ``full`` (the part of ``benchmarks/run.py``), ``quick``, and ``1e-6``,
the 1e-6 target alone in a run of about a minute (the sets and ladders around the full
plan's fastest runs there, the same reference; ``python benchmarks/stiffened_ancf.py --plan
1e-6 --out FILE``, :func:`main`).

At each target the fastest run of each code with an error at or below it is
compared by CPU time (:func:`_env.median_times`): ``ratio_sim = exudyn_s /
symflex_sim_s`` (> 1: symflex faster; ``ratio_sim_solve_only`` with Exudyn's
solve alone, i.e. its model set-up not charged), ``ratio_build = exudyn_s /
symflex_build_s`` (the one-time build of the chosen run's library against one
Exudyn run) and ``ratio_total`` against build plus simulation. A target that
a code does not reach within its ladder has no row entry for it (``None``).

Why the 1e-6 target is dear for symflex (docs/stiffening.md has the numbers):
a tip accurate to 1e-6 m needs the stretch (~7.6e-7 m at the bottom of the
swing), i.e. the tip's static axial mode, and with it the model has an
undamped axial vibration (hardly excited by the release, <= 4.6e-10 m, but
its presence bounds both integrators' steps by their stability on the
imaginary axis: dopri5 to h omega ~ 1, IDAS's BDF5 to 0.71). With that mode alone (``axial = 0``; the
linearised model's largest eigenvalue 6.1e3 rad/s) dopri5 takes ~6000 steps
for 1 s at any tolerance and IDAS ~11000; with the axial eigenmode too
(``axial = 1``, 2.0e4 rad/s) ~21000 and ~40000, for the same error. dopri5's
~6000 steps are ~7800 tried (a quarter rejected at its stability bound); with
``hmax`` given it takes exactly 1 s / hmax steps and rejects none.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

from _env import cpu_seconds, median_times  # first: it sets the BLAS thread variables before numpy is imported
from _env import cell as _g  # the reports' table cells

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TARGETS = (1e-4, 1e-6)
#: link 1's mode sets: (method, bending modes, axial modes); ``eigen+static`` adds to the
#: eigenmodes the static (attachment) modes of unit loads at the tip B, one per requested kind;
#: axial ``None``: no axial kind, ``0`` (``eigen+static``): the tip's static axial mode only
MODE_SETS = (("eigen", 2, None), ("eigen", 4, None), ("eigen", 8, None), ("eigen", 12, None), ("eigen", 12, 1),
             ("eigen+static", 1, None), ("eigen+static", 2, None), ("eigen+static", 4, None),
             ("eigen+static", 4, 0), ("eigen+static", 5, 0), ("eigen+static", 6, 0), ("eigen+static", 8, 0),
             ("eigen+static", 5, 1), ("eigen+static", 6, 1))
#: dopri5 with its step bounded, hmax = 1 s / n: a ladder of constant step counts like Exudyn's
#: :data:`STEPS`. Dormand-Prince's stability function keeps |R(i y)| <= 1 + 1.4e-6 up to
#: y = h omega = 1 and grows beyond (1.003 at 1.5, 1.03 at 2), so an undamped vibration of
#: omega (the static axial mode's 6.1e3 .. 7.5e3 rad/s) bounds the step near 1/omega. Left to its
#: controller, dopri5 hunts along that bound (~25 % of its steps rejected); with the bound given
#: it rejects none
DOPRI5_HMAX_STEPS = (8000, 6000, 5000, 4000)
#: integrator ladders: name -> (library, run_model keywords, reltol ladder; abstol = reltol/100).
#: dopri5 runs on where its stiffness test fires (at the step its stability bounds; the error
#: against the reference decides whether the run counts); "idas-bdf2" is IDAS at orders 1..2,
#: A-stable on the undamped axial vibration of the static axial mode
INTEGRATORS = {
    "dopri5": ("dopri5", {"integrator": "dopri5", "integrator_options": {"stop_stiff": False}},
               (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)),
    "idas": ("idas", {"integrator": "idas", "compiled": True}, (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)),
    "idas-bdf2": ("idas", {"integrator": "idas", "compiled": True, "integrator_options": {"max_order": 2}},
                  (1e-5, 1e-6, 1e-7, 1e-8)),
    **{f"dopri5 hmax 1/{n}": ("dopri5", {"integrator": "dopri5",
                                         "integrator_options": {"stop_stiff": False, "hmax": 1.0 / n}},
                              (1e-3, 1e-5)) for n in DOPRI5_HMAX_STEPS},
}
MESHES = (4, 6, 8, 12, 16, 32)
STEPS = (200, 400, 600, 800, 1000, 2000, 4000, 6000, 8000, 16000)
REFERENCE = (64, 32000)
N_OUT = 201
PLANS = {"full": {"sets": MODE_SETS, "integrators": tuple(INTEGRATORS), "meshes": MESHES, "steps": STEPS,
                  "reference": REFERENCE},
         "quick": {"sets": (("eigen", 2, None), ("eigen+static", 2, None), ("eigen+static", 2, 0)),
                   "integrators": ("dopri5", "idas"), "tols": (1e-4, 1e-6), "meshes": (4, 8),
                   "steps": (400, 2000), "reference": (16, 4000)},
         # the 1e-6 L target alone, both codes in one run of minutes (the full plan: ~700 s): the
         # eigen+static 4..6 sets with the static axial mode on the bounded dopri5 ladders (the
         # fastest runs of the full plan at that target) and the ANCF meshes and steps around its
         # fastest runs below 1e-6 L; the full plan's reference
         "1e-6": {"sets": (("eigen+static", 4, 0), ("eigen+static", 5, 0), ("eigen+static", 6, 0)),
                  "integrators": tuple(f"dopri5 hmax 1/{n}" for n in DOPRI5_HMAX_STEPS), "meshes": (8, 12, 16),
                  "steps": (4000, 6000, 8000, 16000), "reference": REFERENCE, "targets": (1e-6,)}}


def mode_set_system(system, method: str, bending: int, axial: int | None):
    """``system`` with link 1's modes: ``bending`` bending_y modes by ``method`` and ``axial`` axial
    ones (``None``: no axial kind; ``0`` with ``eigen+static``: its static modes only)."""
    import dataclasses

    from symflex.model.kinds import DeformationKind, ModeMethod

    counts = ((DeformationKind.BENDING_Y, int(bending)),)
    if axial is not None:
        counts += ((DeformationKind.AXIAL, int(axial)),)
    mode = ModeMethod.parse(method, item="method")
    bodies = tuple(dataclasses.replace(b, modes=dataclasses.replace(b.modes, counts=counts, method=mode))
                   if b.name == "link1" else b for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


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


def symflex_ladder(system, plan: dict, ref, repeat: int) -> tuple[list[dict], dict]:
    """Per mode set: the one-time builds (CPU s, from an empty library cache) and the integrator ladders."""
    with _fresh_library_cache():
        return _symflex_ladder(system, plan, ref, repeat)


def _label(mode_set) -> str:
    method, nb, na = mode_set
    return f"{method} {nb}" + ("" if na is None else f", axial {na}")


def _symflex_ladder(system, plan, ref, repeat: int) -> tuple[list[dict], dict]:
    from symflex.build import build

    runs, builds = [], {}
    for mode_set in plan["sets"]:
        label = _label(mode_set)
        c0, w0 = cpu_seconds(), time.perf_counter()
        built = build(mode_set_system(system, *mode_set), samples=3)
        derive = cpu_seconds() - c0
        builds[label] = {"derive_cpu_s": derive, "wall_s": time.perf_counter() - w0, "ny": built.model.ny}
        for name in plan["integrators"]:
            library, kw, tols = INTEGRATORS[name]
            tols = plan.get("tols", tols)
            if f"{library}_cpu_s" not in builds[label]:
                # the library of this integrator (generated C, gcc) with its first run, in the empty cache
                c0 = cpu_seconds()
                _run(built, tols[0], kw)
                builds[label][f"{library}_cpu_s"] = derive + cpu_seconds() - c0
            for tol in tols:
                runs.append({"set": label, "method": mode_set[0], "bending": mode_set[1], "axial": mode_set[2],
                             "integrator": name, "tol": tol, "library": library,
                             **_measured(built, tol, kw, ref, repeat)})
    return runs, builds


def _run(built, tol, kw):
    """One run of 1 s through ``run_model`` (a failed run returns its SimulationError)."""
    from symflex.errors import SimulationError
    from symflex.simulate import run_model

    try:
        return run_model(built.model, built.system, t_end=1.0, n_out=N_OUT, reltol=tol, abstol=tol * 1e-2, **kw)[0]
    except SimulationError as exc:
        return exc


def _measured(built, tol, kw, ref, repeat) -> dict:
    r"""CPU per call (median), the tip's error against ``ref`` and the energy drift of one ladder run.

    The drift is :math:`\max_t |E(t) - E(0)| / \max_t T(t)` (no damping, no input: the exact
    equations conserve :math:`E = T + V`).
    """
    wall, cpu, traj = median_times(lambda: _run(built, tol, kw), repeat)
    if isinstance(traj, Exception):
        return {"err": None, "failed": " ".join(str(traj).split())}
    tip = np.asarray(traj.outputs["link1.r"])[:, 6:8]
    energy = np.asarray(traj.energy)
    drift = float(np.max(np.abs(energy - energy[0])) / np.max(np.asarray(traj.kinetic)))
    return {"wall_s": wall, "cpu_s": cpu, "err": _error(tip, ref), "steps": int(traj.stats["nsteps"]),
            "energy_drift_rel": drift, "stiff": bool(traj.stats.get("stiff", False))}


def exudyn_ladder(system, meshes, steps, ref, repeat: int) -> list[dict]:
    """The ANCF runs of the mesh x step ladder: CPU of the whole call (model set-up in Python,
    assembly, solve; ``cpu_s``) and of the solve alone (``solve_cpu_s``), medians."""
    import statistics

    import exudyn_models

    out = []
    for n_el in meshes:
        for n in steps:
            solves = []

            def once():
                res = exudyn_models.double_pendulum(system, n_el, n, N_OUT)
                solves.append(res.solve_cpu_s)
                return res
            wall, cpu, res = median_times(once, repeat)
            out.append({"n_el": n_el, "n_steps": n, "wall_s": wall, "cpu_s": cpu,
                        "solve_cpu_s": statistics.median(solves), "err": _error(res.points["B"], ref)})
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
    sf, builds = symflex_ladder(system, plan, ref, repeat)
    rows = []
    for target in plan.get("targets", TARGETS):
        s, e = _fastest(sf, target * L), _fastest(ex, target * L)
        row = {"target_rel": target, "target_m": target * L, "symflex": s, "exudyn": e}
        if s is not None:
            row["symflex_build_s"] = builds[s["set"]][f"{s['library']}_cpu_s"]
        if s is not None and e is not None:
            row["ratio_sim"] = e["cpu_s"] / s["cpu_s"]
            row["ratio_sim_solve_only"] = e["solve_cpu_s"] / s["cpu_s"]
            row["ratio_build"] = e["cpu_s"] / row["symflex_build_s"]
            row["ratio_total"] = e["cpu_s"] / (row["symflex_build_s"] + s["cpu_s"])
        rows.append(row)
    best = {_label(m): min((r["err"] for r in sf if r["set"] == _label(m) and r.get("err") is not None), default=None)
            for m in plan["sets"]}
    return {"rows": rows, "symflex_runs": sf, "symflex_builds": builds, "exudyn_runs": ex,
            "symflex_best_err_by_set": best, "reference": {"n_el": plan["reference"][0],
                                                           "n_steps": plan["reference"][1], "cpu_s": ref_cpu}}


def markdown(result: dict) -> list[str]:
    """One row per target: the fastest run of each code, the ratios."""
    out = ["| target (of L) | symflex run (link 1 modes, integrator, reltol) | error [m] | sim CPU s | build CPU s "
           "| Exudyn run (el., steps) | error [m] | CPU s (solve only) | Exudyn / symflex sim (solve only) "
           "| Exudyn / symflex build | Exudyn / (build + sim) |",
           "|" + "---|" * 11]
    for r in result["rows"]:
        s, e = r["symflex"], r["exudyn"]
        srun = f"{s['set']}, {s['integrator']}, {s['tol']:.0e}" if s else "not reached"
        erun = f"{e['n_el']}, {e['n_steps']}" if e else "not reached"
        ecpu = f"{_g(e['cpu_s'])} ({_g(e['solve_cpu_s'])})" if e else "-"
        ratio = f"{_g(r['ratio_sim'])} ({_g(r['ratio_sim_solve_only'])})" if r.get("ratio_sim") else "-"
        out.append(f"| {r['target_rel']:.0e} | {srun} | {_g(s and s['err'])} | {_g(s and s['cpu_s'])} | "
                   f"{_g(r.get('symflex_build_s'))} | {erun} | {_g(e and e['err'])} | {ecpu} | "
                   f"{ratio} | {_g(r.get('ratio_build'))} | {_g(r.get('ratio_total'))} |")
    ref = result["reference"]
    best = ", ".join(f"{k}: {_g(v)}" for k, v in result["symflex_best_err_by_set"].items())
    out += ["", f"Reference: ANCF {ref['n_el']} elements, {ref['n_steps']} steps ({_g(ref['cpu_s'])} CPU s). "
            f"symflex's smallest error by link-1 mode set [m]: {best}."]
    return out


def main(argv=None) -> int:
    """``python benchmarks/stiffened_ancf.py --plan 1e-6 --out FILE``: one plan of this part on its own, the
    result (with the environment and the load) as JSON to ``FILE`` (atomically) and its table on stdout."""
    import argparse
    import datetime
    import json

    import _env

    parser = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    parser.add_argument("--plan", choices=sorted(PLANS), default="1e-6")
    parser.add_argument("--repeat", type=int, default=3, help="runs per timing (median)")
    parser.add_argument("--out", help="write the JSON result here")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        print(f"stiffened_ancf.py: --repeat: {args.repeat} is not >= 1 (fix: give 1 or more)", file=sys.stderr)
        return 2

    def load():
        with open("/proc/loadavg") as fh:
            return [float(v) for v in fh.read().split()[:3]]

    started, load_start, w0 = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), load(), \
        time.perf_counter()
    result = run(args.plan == "quick", args.repeat, PLANS[args.plan])
    out = {"environment": _env.environment(), "plan": args.plan, "repeat": args.repeat, "started": started,
           "load_average_at_start": load_start, "load_average_at_end": load(), "wall_s": time.perf_counter() - w0,
           "command": " ".join(["python benchmarks/stiffened_ancf.py", *(argv if argv is not None else sys.argv[1:])]),
           "stiffened_ancf": result}
    if args.out:
        from symflex.atomic import write_text

        write_text(args.out, json.dumps(out, indent=1, default=float) + "\n")
    if "skipped" in result:
        print(f"skipped: {result['skipped']}")
        return 0
    print("\n".join(markdown(result)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
