r"""Part 3: symflex's wall time against the pure cost of the evaluations its integrators made.

IDAS (the runs of part 2 that met the 1e-6 target, over the VM and over
compiled C): the DAE residual ``F(x, z, xdot, t, p)`` and iteration matrix
``dF/dw + c_j dF/dxdot`` of the same formulation
(:func:`symflex.simulate.formulation.dae_functions`) are compiled and timed
per call by :mod:`ctiming` (at the consistent initial state, ``z = xdot =
0``, ``c_j = 1e3``). With the counts of the run (``n_res`` residuals,
``n_jac`` iteration matrices)

.. math::

    T_\text{limit} = n_\text{res}\,t_\text{res} + n_\text{jac}\,t_\text{jac},
    \qquad \text{ratio} = T_\text{wall} / T_\text{limit}

(the dense LU factorisations and IDAS's own work are not in the limit, so
the ratio also holds what any IDAS user pays).

dopri5 (its fastest runs of part 2 at 1e-4 and 1e-6): the library's own
functions (:func:`symflex.simulate.explicit.library_functions`): the
right-hand side ``ode`` (which contains the symbolic solve with :math:`M` or
the KKT matrix; ``t_Mh``: :math:`M, h` alone, for comparison), the
projection steps ``proj_pos`` / ``proj_vel`` and the output function
``post``, all timed by :mod:`ctiming` at the consistent initial state:

.. math::

    T_\text{limit} = n_\text{ode}\,t_\text{ode} + n_\text{pos}\,t_\text{pos}
    + n_\text{vel}\,t_\text{vel} + n_\text{out}\,t_\text{post},

against the whole ``run_model`` call (``ratio``) and the C call alone
(``ratio_c``: the library's ``run`` through ``ctypes``, no Python argument
handling, no consistent initial values).

Both sides are CPU time of this process: the evaluation costs from
:mod:`ctiming` (the thread's CPU clock), the runs' from part 2's ladders and
the C call's here (:func:`_env.median_times`, median of :data:`REPEAT`
calls). So the ratios do not depend much on how loaded the machine is; the
wall times of the same runs are kept as ``wall_s``.
"""

from __future__ import annotations

import numpy as np

from _env import median_times
from _env import cell as _g  # the reports' table cells
from ctiming import time_functions

CJ = 1e3   # IDAS's c_j in the timed iteration matrix: its value does not change the work
REPEAT = 5


def evaluation_costs(model, formulation: str, x0: np.ndarray) -> dict:
    """Seconds per residual and per iteration-matrix evaluation in compiled C."""
    from symflex.simulate.formulation import Formulation, dae_functions

    fns = dae_functions(model, Formulation.from_word(formulation))
    res = next(f for f in fns if f.name().endswith("_residual"))
    jac = next(f for f in fns if f.name().endswith("_residual_jac"))
    nx, nz = res.nnz_in(0), res.nnz_in(1)
    # The state x = (y, yd) of the formulation, zero-padded if it carries more.
    x = np.zeros(nx)
    x[:min(nx, len(x0))] = np.asarray(x0, float)[:nx]
    base = [x, np.zeros(nz), np.zeros(nx), 0.0, np.asarray(model.input_start, float), np.asarray(model.p_values, float)]
    cost = time_functions([res, jac], {res.name(): base, jac.name(): base + [CJ]}, name=f"{model.name}_dae")
    return {"t_res_s": cost[res.name()].median_s, "t_jac_s": cost[jac.name()].median_s}


def dopri5_costs(model, x0: np.ndarray) -> dict:
    """Seconds per evaluation of the dopri5 library's functions (and of M, h alone) in compiled C."""
    import casadi

    from simulation import BAUMGARTE

    from symflex.simulate.explicit import library_functions

    y, yd = np.asarray(x0[:model.ny], float), np.asarray(x0[model.ny:], float)
    t, u, p = 0.0, np.asarray(model.input_start, float), np.asarray(model.p_values, float)
    fns = {f.name(): f for f in library_functions(model)}
    fns["sfx_Mh"] = casadi.Function("sfx_Mh", [model.y, model.yd, model.t, model.u, model.p], [model.M, model.h])
    inputs = {"sfx_ode": [x0, t, u, p, BAUMGARTE], "sfx_post": [y, yd, t, u, p], "sfx_Mh": [y, yd, t, u, p],
              "sfx_proj_pos": [y, t, u, p], "sfx_proj_vel": [y, yd, t, u, p]}
    timed = [fns[k] for k in inputs if k in fns]
    cost = time_functions(timed, inputs, name="sfx_dopri5_timed")
    seconds = lambda k: cost[k].median_s if k in cost else 0.0
    return {"t_ode_s": seconds("sfx_ode"), "t_post_s": seconds("sfx_post"), "t_Mh_s": seconds("sfx_Mh"),
            "t_pos_s": seconds("sfx_proj_pos") if model.ng else 0.0,
            "t_vel_s": seconds("sfx_proj_vel") if model.ng else 0.0}


def dopri5_rows(simulation: dict, targets=(1e-4, 1e-6)) -> list[dict]:
    """Per model and target, the fastest dopri5 run of part 2 against its evaluation limit."""
    from simulation import BAUMGARTE, fastest_at

    from symflex.simulate.cache import model_setup

    rows = []
    for name, case in simulation["_cases"].items():
        ladder = simulation["ladders"][name]["symflex dopri5"]
        model = case.built.model
        cost = dopri5_costs(model, case.x0)
        lib = model_setup(model).explicit()
        grid = np.linspace(0.0, case.t_end, case.n_out)
        for target in targets:
            run_ = fastest_at(ladder, target)
            if run_ is None:
                continue
            st = run_["stats"]
            n_ode = st["dopri5_n_ode"] + st["dopri5_n_ode_samples"]
            limit_c = n_ode * cost["t_ode_s"] + st["dopri5_n_proj_pos"] * cost["t_pos_s"] \
                + st["dopri5_n_proj_vel"] * cost["t_vel_s"]
            limit = limit_c + grid.size * cost["t_post_s"]
            tol = run_["tol"]
            cpu_s = run_["cpu_s"]
            _, c_s, _ = median_times(lambda: lib.run(case.x0, grid, model.p_values, rtol=tol, atol=tol * 1e-2,
                                                     baumgarte=BAUMGARTE, project=bool(model.ng)), REPEAT)
            rows.append({"model": name, "symflex": "dopri5", "target_err": target, "tol": tol,
                         "wall_s": run_["wall_s"], "symflex_cpu_s": cpu_s, "c_call_cpu_s": c_s,
                         "steps": run_["steps"], "n_res": n_ode, "n_jac": 0, "n_proj_pos": st["dopri5_n_proj_pos"],
                         "n_proj_vel": st["dopri5_n_proj_vel"], "n_out": grid.size, **cost,
                         "t_res_s": cost["t_ode_s"], "t_jac_s": 0.0,
                         "eval_limit_s": limit, "eval_limit_c_s": limit_c, "ratio": cpu_s / limit,
                         "ratio_c": c_s / limit_c})
    return rows


def run(simulation: dict) -> list[dict]:
    """The IDAS rows (VM and compiled, the runs that met 1e-6 in part 2), then the dopri5 rows.

    The C evaluation costs are measured once per model at the consistent
    initial state of the reference run.
    """
    rows = []
    for name, case in simulation["_cases"].items():
        target = next((r for r in simulation["rows"] if r["model"] == name and r["target_err"] == 1e-6), None)
        if target is None:
            continue
        ladders = simulation["ladders"][name]
        cost = None
        for key, tol_key in (("symflex", "symflex_vm_tol"), ("symflex compiled", "symflex_idas_tol")):
            run_ = next((r for r in ladders[key] if r["tol"] == target[tol_key]), None)
            if run_ is None:
                continue
            if cost is None:
                cost = evaluation_costs(case.built.model, case.formulation, case.x0)
            compiled = key.endswith("compiled")
            cpu_s = run_["cpu_s"]
            limit = run_["n_res"] * cost["t_res_s"] + run_["n_jac"] * cost["t_jac_s"]
            rows.append({"model": name, "symflex": "IDAS compiled" if compiled else "IDAS VM",
                         "target_err": 1e-6, "tol": run_["tol"], "wall_s": run_["wall_s"], "symflex_cpu_s": cpu_s,
                         "n_res": run_["n_res"], "n_jac": run_["n_jac"], "steps": run_.get("steps"), **cost,
                         "eval_limit_s": limit, "ratio": cpu_s / limit})
    return rows + dopri5_rows(simulation)



def markdown(rows: list[dict]) -> list[str]:
    """The overhead table: CPU time of the call over the evaluation limit."""
    out = ["| model | integrator | target err [m] | tol | steps | evaluations | limit ms | call ms "
           "| call / limit | C call ms | C call / C limit |", "|" + "---|" * 11]
    for r in rows:
        c_ms = r.get("c_call_cpu_s")
        out.append(f"| {r['model']} | {r['symflex']} | {r['target_err']:.0e} | {r['tol']:.0e} | {r.get('steps', '-')} "
                   f"| {r['n_res'] + r['n_jac']} | {_g(1e3 * r['eval_limit_s'])} | {_g(1e3 * r['symflex_cpu_s'])} "
                   f"| {_g(r['ratio'])} | {_g(1e3 * c_ms if c_ms else None)} | {_g(r.get('ratio_c'))} |")
    return out
