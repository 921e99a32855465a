r"""Part 3: symflex's wall time against the pure cost of the evaluations IDAS made.

The DAE residual ``F(x, z, xdot, t, p)`` and iteration matrix
``dF/dw + c_j dF/dxdot`` of the same formulation
(:func:`symflex.simulate.formulation.dae_functions`) are exported to C,
compiled with ``-O2`` and timed in a plain C loop. With the counts of the
run (``n_res`` residuals, ``n_jac`` Jacobians)

.. math::

    T_\text{limit} = n_\text{res}\,t_\text{res} + n_\text{jac}\,t_\text{jac},
    \qquad \text{ratio} = T_\text{wall} / T_\text{limit}

(the dense LU factorisations and IDAS's own work are not in the limit, so
the ratio also holds what any IDAS user pays).

For ``integrator="dopri5"`` the evaluations are the library's own functions
(:mod:`symflex.simulate.explicit`): the right-hand side ``ode`` (which
contains the symbolic solve of :math:`M` or of the KKT matrix; its cost is
reported next to that of :math:`M, h` alone), the projection steps
``proj_pos`` / ``proj_vel`` and the output function ``post``,

.. math::

    T_\text{limit} = n_\text{ode}\,t_\text{ode} + n_\text{pos}\,t_\text{pos}
    + n_\text{vel}\,t_\text{vel} + n_\text{out}\,t_\text{post},

against both the wall time of the whole ``simulate`` call and that of the C
call alone (``ratio_c``: no Python, no consistent initial values).
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

from _env import median_time

LOOP_C = r"""
#include <stdio.h>
#include <time.h>
#include "{stem}.h"
static double now(void) {{ struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }}
static casadi_real x[] = {{{x}}}, z[] = {{{z}}}, xdot[] = {{{xdot}}}, t = 0.0, p[] = {{{p}}}, cj = 1e3;
static casadi_real out[{nout}];
static casadi_real w[200000]; static casadi_int iw[20000];
static double bench(int (*f)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int),
                    const casadi_real** arg, long n) {{
  casadi_real* res[1] = {{out}};
  double t0 = now();
  for (long i = 0; i < n; ++i) {{ f(arg, res, iw, w, 0); x[0] += 1e-15 * out[0]; }}
  return (now() - t0) / n;
}}
int main(void) {{
  const casadi_real* a_res[5] = {{x, z, xdot, &t, p}};
  const casadi_real* a_jac[6] = {{x, z, xdot, &t, p, &cj}};
  long n = {n};
  printf("%.9e %.9e\n", bench({stem}_residual, a_res, n), bench({stem}_residual_jac, a_jac, n / 4 + 1));
  return 0;
}}
"""


def evaluation_costs(cm, formulation: str, x0: np.ndarray, n_loop: int = 200000) -> dict:
    """Seconds per residual and per iteration-matrix evaluation in compiled C."""
    from symflex.numeric.codegen import generate_c
    from symflex.simulate.formulation import Formulation, dae_functions

    fns = dae_functions(cm, Formulation.from_word(formulation))
    keep = [f for f in fns if f.name().endswith(("_residual", "_residual_jac"))]
    stem = cm.name
    res_f = keep[0]
    nx, nz = res_f.size1_in(0), res_f.size1_in(1)
    nout = max(f.nnz_out(0) for f in keep)
    # The state is x = (y, yd) of the formulation (zero-padded if it carries more).
    xv = np.zeros(nx)
    xv[:min(nx, len(x0))] = np.asarray(x0, float)[:nx]
    for f in keep:
        sz_arg, sz_res, sz_iw, sz_w = f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()
        if sz_w > 200000 or sz_iw > 20000 or sz_arg > 6 or sz_res > 1:
            raise RuntimeError(f"work arrays of {f.name()} exceed the loop's buffers")
    fmt = lambda v: ", ".join(f"{float(a):.17g}" for a in v) or "0"
    with tempfile.TemporaryDirectory(prefix="symflex-overhead-") as tmp:
        tmp = Path(tmp)
        generate_c(keep, tmp, name=stem)
        (tmp / "loop.c").write_text(LOOP_C.format(stem=stem, x=fmt(xv), z=fmt(np.zeros(nz)),
                                                  xdot=fmt(np.zeros(nx)), p=fmt(cm.p_values),
                                                  nout=nout, n=n_loop))
        subprocess.run(["gcc", "-O2", "-o", str(tmp / "loop"), str(tmp / "loop.c"), str(tmp / f"{stem}.c"), "-lm"],
                       check=True, capture_output=True)
        out = subprocess.run([str(tmp / "loop")], check=True, capture_output=True, text=True).stdout.split()
    return {"t_res_s": float(out[0]), "t_jac_s": float(out[1])}


DOPRI5_LOOP_C = r"""
#include <stdio.h>
#include <time.h>
#include "sfx_funcs.h"
static double now(void) {{ struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }}
static casadi_real x[] = {{{x}}}, t = 0.0, p[] = {{{p}}}, ab[2] = {{10.0, 10.0}};
static casadi_real out[{nout}], out2[{nout}];
static casadi_real w[200000]; static casadi_int iw[20000];
static volatile casadi_real sink;
typedef int (*fn_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
static double bench(fn_t f, const casadi_real** arg, long n) {{
  casadi_real* res[2] = {{out, out2}};
  double t0 = now();
  /* The calls live in another translation unit and write through res: gcc cannot drop or hoist them.
     The state is not perturbed (a perturbation of a zero entry makes subnormal numbers, 2x slower). */
  for (long i = 0; i < n; ++i) {{ f(arg, res, iw, w, 0); sink += out[0]; }}
  return (now() - t0) / n;
}}
int main(void) {{
  const casadi_real* a_ode[4] = {{x, &t, p, ab}};
  const casadi_real* a_pos[3] = {{x, &t, p}};
  const casadi_real* a_vel[4] = {{x, x + {ny}, &t, p}};
  long n = {n};
  printf("%.9e %.9e %.9e\n", bench(sfx_ode, a_ode, n), bench(sfx_post, a_vel, n), bench(sfx_Mh, a_vel, n));
  {proj}
  return 0;
}}
"""


def dopri5_costs(cm, x0: np.ndarray, n_loop: int = 200000) -> dict:
    """Seconds per evaluation of the dopri5 library's functions (and of M, h alone) in compiled C."""
    import casadi

    from symflex.numeric.codegen import generate_c
    from symflex.simulate.explicit import library_functions

    # The library's own functions (as compiled for simulate) and, for comparison, M and h alone.
    fns = library_functions(cm) + [casadi.Function("sfx_Mh", [cm.y, cm.yd, cm.t, cm.p], [cm.M, cm.h])]
    for f in fns:
        if f.sz_w() > 200000 or f.sz_iw() > 20000:
            raise RuntimeError(f"work arrays of {f.name()} exceed the loop's buffers")
    nout = max(max(f.nnz_out(i) for i in range(f.n_out())) for f in fns)
    fmt = lambda v: ", ".join(f"{float(a):.17g}" for a in v) or "0"
    proj = ('printf("%.9e %.9e\\n", bench(sfx_proj_pos, a_pos, n), bench(sfx_proj_vel, a_vel, n));'
            if cm.ng else 'printf("0 0\\n");')
    with tempfile.TemporaryDirectory(prefix="symflex-overhead-") as tmp:
        tmp = Path(tmp)
        generate_c(fns, tmp, name="sfx_funcs")
        (tmp / "loop.c").write_text(DOPRI5_LOOP_C.format(x=fmt(x0), p=fmt(cm.p_values), nout=nout, ny=cm.ny,
                                                         n=n_loop, proj=proj))
        subprocess.run(["gcc", "-O2", "-o", str(tmp / "loop"), str(tmp / "loop.c"), str(tmp / "sfx_funcs.c"), "-lm"],
                       check=True, capture_output=True)
        out = subprocess.run([str(tmp / "loop")], check=True, capture_output=True, text=True).stdout.split()
    t_ode, t_post, t_mh, t_pos, t_vel = (float(v) for v in out)
    return {"t_ode_s": t_ode, "t_post_s": t_post, "t_Mh_s": t_mh, "t_pos_s": t_pos, "t_vel_s": t_vel}


def dopri5_rows(simulation: dict, targets=(1e-4, 1e-6)) -> list[dict]:
    """Per model and target, the fastest dopri5 run of part 2 against its evaluation limit."""
    from simulation import fastest_at

    from symflex.simulate.cache import model_setup

    rows = []
    for name, (case, ladders) in simulation["_cases"].items():
        if "symflex dopri5" not in ladders:
            continue
        x0 = case.x0 if case.x0 is not None else np.zeros(2 * case.cm.ny)
        cost = dopri5_costs(case.cm, x0)
        lib = model_setup(case.cm).explicit()
        grid = np.linspace(0.0, case.t_end, case.n_out)
        for target in targets:
            run_ = fastest_at(ladders["symflex dopri5"], target)
            if run_ is None:
                continue
            st = run_["stats"]
            n_ode = st["dopri5_n_ode"] + st["dopri5_n_ode_samples"]
            limit_c = n_ode * cost["t_ode_s"] + st["dopri5_n_proj_pos"] * cost["t_pos_s"] \
                + st["dopri5_n_proj_vel"] * cost["t_vel_s"]
            limit = limit_c + grid.size * cost["t_post_s"]
            tol = run_["tol"]
            kw = case.sim_kwargs
            c_s, _ = median_time(lambda: lib.run(x0, grid, case.cm.p_values, rtol=tol, atol=tol * 1e-2,
                                                 baumgarte=kw.get("baumgarte", (10.0, 10.0)),
                                                 project=bool(case.cm.ng)), 5)
            rows.append({"model": name, "symflex": "dopri5", "target_err": target, "tol": tol,
                         "symflex_s": run_["wall_s"], "c_call_s": c_s, "steps": run_["steps"],
                         "n_res": n_ode, "n_jac": 0, "n_proj_pos": st["dopri5_n_proj_pos"],
                         "n_proj_vel": st["dopri5_n_proj_vel"], "n_out": grid.size, **cost,
                         "t_res_s": cost["t_ode_s"], "t_jac_s": 0.0,
                         "eval_limit_s": limit, "eval_limit_c_s": limit_c, "ratio": run_["wall_s"] / limit,
                         "ratio_c": c_s / limit_c})
    return rows


def run(simulation: dict) -> list[dict]:
    """Per model, the symflex runs (VM and compiled) that met the 1e-6 target in part 2.

    The C evaluation costs are measured once per model at the consistent
    initial state of the reference run.
    """
    rows = []
    for name, (case, ladders) in simulation["_cases"].items():
        target = next((r for r in simulation["rows"] if r["model"] == name and r["target_err"] == 1e-6), None)
        if target is None:
            continue
        cost = None
        for key, tol_key in (("symflex", "symflex_vm_tol"), ("symflex compiled", "symflex_idas_tol")):
            run_ = next((r for r in ladders[key] if r["tol"] == target[tol_key]), None)
            if run_ is None:
                continue
            if cost is None:
                x0 = case.x0 if case.x0 is not None else np.zeros(2 * case.cm.ny)
                cost = evaluation_costs(case.cm, case.sim_kwargs.get("formulation", "ggl"), x0)
            limit = run_["n_res"] * cost["t_res_s"] + run_["n_jac"] * cost["t_jac_s"]
            rows.append({"model": name, "symflex": "compiled C" if key.endswith("compiled") else "VM",
                         "tol": run_["tol"], "symflex_s": run_["wall_s"],
                         "n_res": run_["n_res"], "n_jac": run_["n_jac"], "steps": run_.get("steps"), **cost,
                         "eval_limit_s": limit, "ratio": run_["wall_s"] / limit})
    return rows + dopri5_rows(simulation)
