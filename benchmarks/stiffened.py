r"""Part 7: the geometrically stiffened link against the linear one (issue 14's acceptance figures).

The double pendulum of ``examples/double_pendulum.toml`` (flexible aluminium
link 1, pinned at the ground, rigid link 2, released horizontal under
gravity) with ``n`` pinned-free bending modes in link 1, with and without
geometric stiffening (the exact form with the quartic curvature energy,
``Contractions.CALLED``: the contractions are calls of small MX functions,
:mod:`symflex.numeric.contractions`). For each ``n`` and both settings, in
one process, one after the other:

* ``build_s``: body data, sympy derivation and CasADi conversion
  (:func:`symflex.build.build`; wall seconds of its stages),
* ``generate_s``: the C of the compiled IDAS library (the GGL DAE and its
  Jacobian, :func:`symflex.simulate.compiled._oracle` rendered by
  :func:`~symflex.numeric.codegen.render_c`), ``c_bytes`` its size,
* ``compile_s``: gcc at the flags ``simulate(compiled=True)`` uses
  (:func:`~symflex.numeric.codegen.optimisation_flags`, the helpers of
  :func:`~symflex.numeric.codegen.fast_helpers`),
* ``pipeline_cpu_s``: CPU seconds of these three, gcc's included
  (:func:`_env.cpu_seconds`; the figure the 10 s target is checked on),
* ``compiled_cpu_s`` / ``vm_cpu_s``: CPU seconds of a 1 s simulation with IDAS
  on the compiled library and on CasADi's virtual machine
  (``simulate(model, 1.0, compiled=..., reltol=1e-8, abstol=1e-10)``, the
  model file's tolerances; the median of ``repeat`` runs after one warm-up
  run that builds the integrator), with IDAS's counters of the run (steps,
  residual evaluations, Jacobian evaluations = linear-solver setups, Newton
  iterations and convergence failures, error-test failures),
* ``residual_call_s`` / ``jacobian_call_s``: CPU seconds of one call of the
  compiled library's DAE function and of its Jacobian (:mod:`ctiming`), at
  the state of the compiled run at ``t = 0.5 s`` (accelerations from
  ``M a = h`` there).

The ratios ``stiffened / linear`` of the same ``n`` (source size,
pipeline CPU, both simulations) are what the issue's targets are on: at
n = 12 the pipeline <= 10 s, the source <= 3x and the compiled 1 s run <= 2x.
CPU times, not wall times: on a shared machine the time a process waits
for a CPU would otherwise enter them (wall seconds are kept too).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from _env import cpu_seconds, median_times
from _env import cell as _g  # the reports' table cells
from ctiming import time_call

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RELTOL, ABSTOL = 1e-8, 1e-10
PLANS = {"full": {"modes": tuple(range(1, 17)), "simulate": (4, 8, 12, 16), "vm": True},
         "quick": {"modes": (2, 4), "simulate": (4,), "vm": True}}


def pendulum(n: int, stiffening: bool):
    """The example double pendulum with ``n`` bending modes in link 1, stiffened or not."""
    import dataclasses

    from symflex.model import load_model
    from symflex.model.system import with_modes

    system = with_modes(load_model(EXAMPLES / "double_pendulum.toml"), n)
    bodies = tuple(dataclasses.replace(b, modes=dataclasses.replace(b.modes, stiffening=stiffening))
                   if b.name == "link1" else b for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


def pipeline(n: int, stiffening: bool, workdir: Path, *, simulate: bool = True, repeat: int = 1,
             vm: bool = True) -> dict:
    """Build, generate and compile one case; then, with ``simulate``, the 1 s runs on compiled IDAS and
    (with ``vm``) on IDAS over the VM."""
    from symflex.build import build
    from symflex.numeric.codegen import (compile_shared, fast_helpers, largest_function_statements,
                                         load_external, optimisation_flags, render_c)
    from symflex.simulate import simulate as run
    from symflex.simulate.compiled import _oracle
    from symflex.simulate.formulation import build_dae

    c0, w0 = cpu_seconds(), time.perf_counter()
    built = build(pendulum(n, stiffening))
    w1 = time.perf_counter()
    name = f"dp{n}{'s' if stiffening else 'l'}_dae"
    dae = build_dae(built.model)
    oracle = _oracle(dae, name)
    source = render_c([oracle, oracle.jacobian()], name=name)[f"{name}.c"]
    flags = (*optimisation_flags(source), "-fPIC", "-shared")
    source = fast_helpers(source)
    c_path, so_path = workdir / f"{name}.c", workdir / f"{name}.so"
    c_path.write_bytes(source)
    w2 = time.perf_counter()
    compile_shared(c_path, so_path, flags)
    load_external(name, so_path)
    w3 = time.perf_counter()
    row = {"n": n, "stiffening": stiffening, "ny": built.model.ny, "build_s": sum(built.seconds.values()),
           "build_wall_s": w1 - w0, "generate_s": w2 - w1, "compile_s": w3 - w2, "pipeline_wall_s": w3 - w0,
           "pipeline_cpu_s": cpu_seconds() - c0, "c_bytes": len(source), "flags": " ".join(flags[:-2]),
           "longest_function_statements": largest_function_statements(source)}
    if simulate:
        for key, compiled in (("compiled", True), ("vm", False))[:2 if vm else 1]:
            kw = {"compiled": compiled, "reltol": RELTOL, "abstol": ABSTOL}
            run(built.model, 1.0, **kw)              # warm-up: the integrator (and the compiled library) built
            wall, cpu, traj = median_times(lambda: run(built.model, 1.0, **kw), repeat)
            row.update({f"{key}_s": wall, f"{key}_cpu_s": cpu,
                        **{f"{key}_{c}": int(traj.stats[stat]) for c, stat in COUNTERS.items()}})
            if compiled:
                row["energy_drift_rel"] = traj.energy_drift_rel
                row.update(call_times(so_path, name, oracle, dae, traj, built.model.p_values))
    return row


#: IDAS's counters kept per run: steps, residuals, Jacobians (linear-solver setups), Newton
#: iterations, Newton convergence failures, error-test failures.
COUNTERS = {"steps": "nsteps", "residuals": "nfevals", "jacobians": "nlinsetups", "newton_iterations": "nniters",
            "newton_failures": "nncfails", "error_test_failures": "netfails"}
RATIOS = ("c_bytes", "pipeline_cpu_s", "compiled_cpu_s", "vm_cpu_s", "residual_call_s", "jacobian_call_s")


def call_times(so_path: Path, name: str, oracle, dae, traj, p) -> dict:
    """CPU seconds of one call of the compiled DAE function ``name`` and of ``jac_<name>``.

    At the trajectory's state nearest ``t = 0.5`` s, with the accelerations ``z`` that solve the
    dynamics there (one Newton step of the linear ``alg(z) = M z - h``, exact).
    """
    import casadi
    import numpy as np

    p = np.asarray(p, float)
    k = int(np.argmin(np.abs(traj.t - 0.5)))
    x = np.concatenate([traj.y[k], traj.yd[k]])
    alg = casadi.Function("alg", [dae.x, dae.z, dae.up], [dae.alg, casadi.jacobian(dae.alg, dae.z)])
    r0, J = (np.asarray(v) for v in alg(x, np.zeros(dae.z.numel()), p))
    z = -np.linalg.solve(J, r0.ravel())
    inputs = [0.0, x, z, p, np.zeros(0)]
    jac = oracle.jacobian()
    jac_inputs = [*inputs, *(np.zeros(jac.nnz_in(i)) for i in range(len(inputs), jac.n_in()))]
    return {"residual_call_s": time_call(so_path, name, inputs).median_s,
            "jacobian_call_s": time_call(so_path, f"jac_{name}", jac_inputs).median_s}


def run(quick: bool, repeat: int, plan: dict | None = None) -> dict:
    """Every mode count of the plan, linear and stiffened; the stiffened / linear ratios.

    Plan (``plan`` overrides): ``modes`` 1..16 built, generated and compiled; ``simulate`` the mode
    counts also simulated (4, 8, 12, 16; quick: 2 and 4 built, 4 simulated); ``vm`` whether they are
    also run on IDAS over CasADi's virtual machine (default yes).
    """
    plan = {**PLANS["quick" if quick else "full"], **(plan or {})}
    rows = []
    with open("/proc/loadavg") as fh:
        load_start = float(fh.read().split()[0])
    with tempfile.TemporaryDirectory(prefix="symflex-stiffened-") as tmp:
        for n in plan["modes"]:
            pair = {s: pipeline(n, s, Path(tmp), simulate=n in plan["simulate"], repeat=repeat, vm=plan["vm"])
                    for s in (False, True)}
            row = {"n": n, "linear": pair[False], "stiffened": pair[True]}
            for key in RATIOS:
                if key in pair[True] and pair[False].get(key):
                    row[f"{key}_ratio"] = pair[True][key] / pair[False][key]
            rows.append(row)
    with open("/proc/loadavg") as fh:
        load_end = float(fh.read().split()[0])
    return {"rows": rows, "load": [load_start, load_end], "reltol": RELTOL, "abstol": ABSTOL}



def markdown(result: dict) -> list[str]:
    """One row per mode count: the stiffened case, its linear twin, the ratios."""
    out = ["| n | build s (lin / stiff) | gcc s | pipeline CPU s | C kB | C ratio | compiled 1 s CPU s "
           "| ratio | VM 1 s CPU s | ratio | residuals | Jacobians | residual call us | ratio | Jacobian call us |",
           "|" + "---|" * 15]
    for r in result["rows"]:
        lin, st = r["linear"], r["stiffened"]
        scaled = lambda row, k, scale: row.get(k) if row.get(k) is None or scale == 1 else row[k] * scale  # noqa: E731
        pair = lambda k, f="{:.3g}", scale=1: f"{_g(scaled(lin, k, scale), f)} / {_g(scaled(st, k, scale), f)}"  # noqa: E731
        out.append(f"| {r['n']} | {pair('build_s')} | {pair('compile_s')} | {pair('pipeline_cpu_s')} | "
                   f"{_g(lin['c_bytes'] / 1e3, '{:.0f}')} / {_g(st['c_bytes'] / 1e3, '{:.0f}')} | "
                   f"{_g(r.get('c_bytes_ratio'), '{:.2f}')} | {pair('compiled_cpu_s')} | "
                   f"{_g(r.get('compiled_cpu_s_ratio'), '{:.2f}')} | {pair('vm_cpu_s')} | "
                   f"{_g(r.get('vm_cpu_s_ratio'), '{:.2f}')} | {pair('compiled_residuals', '{}')} | "
                   f"{pair('compiled_jacobians', '{}')} | {pair('residual_call_s', '{:.3g}', 1e6)} | "
                   f"{_g(r.get('residual_call_s_ratio'), '{:.1f}')} | {pair('jacobian_call_s', '{:.3g}', 1e6)} |")
    load = result.get("load")
    if load:
        out += ["", f"Load average {load[0]:.1f} at the start, {load[1]:.1f} at the end."]
    return out
