r"""Part 1: derivation scale.

symflex on a chain of N flexible beams with n modes each: time to derive
(sympy), to build the CasADi functions, to generate the C code and to
compile it with gcc at -O2, at -O1 and with the flags ``compile_shared``
picks by default (``auto``: -O2, or ``-O1 -ftree-vectorize`` for a source
whose longest function exceeds
``symflex.numeric.codegen.LARGE_FUNCTION_STATEMENTS``); the run time of the
compiled ``M``, ``h`` and ``energy`` at every level (plain C loop);
operation counts of ``M`` and ``h``. Peers at the same N:
sympy.physics.mechanics Kane's method on the rigid N-link pendulum (bars
hanging from revolute joints), and PyDy's code generation of that model.

The growth exponents are least-squares slopes of

.. math:: \log T = a + k \log N \quad (\text{or } \log n)

over the measured points with ``N >= 2`` (resp. ``n >= 2``), where the fixed
start-up costs no longer dominate.
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from chain import flexible_chain


# -O2 (the C export's default for short functions) and the cheaper -O1 (compile time against run
# time of the code). "auto" in symflex_pipeline's levels is compile_shared's own choice.
OPT_FLAGS = {"O2": ("-O2", "-Wall", "-fPIC", "-shared"), "O1": ("-O1", "-Wall", "-fPIC", "-shared")}

# The exported functions timed in the C loop, by the suffix of <name>_<fn>.
TIMED = ("M", "h", "energy")

# Times one exported function of a shared library in a plain C loop: dlopen, the CasADi C API
# (<fn>_work, <fn>_sparsity_in), inputs filled with 0.3, the median of 5 batches of calls.
EVAL_LOOP_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
typedef double casadi_real; typedef long long int casadi_int;
typedef int (*eval_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
typedef int (*work_t)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
typedef const casadi_int* (*sp_t)(casadi_int);
typedef casadi_int (*n_t)(void);
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }
static int cmp(const void* a, const void* b) { double d = *(const double*)a - *(const double*)b; return (d > 0) - (d < 0); }
static void* sym(void* lib, const char* fn, const char* suffix) {
  char name[256]; snprintf(name, sizeof name, "%s%s", fn, suffix);
  void* s = dlsym(lib, name); if (!s) { fprintf(stderr, "missing %s\n", name); exit(2); } return s;
}
/* CasADi's compressed sparsity: {nrow, ncol, 1} when dense, else {nrow, ncol, colind[0] = 0, ...}. */
static casadi_int nnz(const casadi_int* sp) { return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]]; }
int main(int argc, char** argv) {
  void* lib = dlopen(argv[1], RTLD_NOW); if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
  const char* fn = argv[2]; double budget = atof(argv[3]);
  eval_t f = (eval_t)sym(lib, fn, ""); work_t work = (work_t)sym(lib, fn, "_work");
  sp_t sp_in = (sp_t)sym(lib, fn, "_sparsity_in"), sp_out = (sp_t)sym(lib, fn, "_sparsity_out");
  casadi_int n_in = ((n_t)sym(lib, fn, "_n_in"))(), n_out = ((n_t)sym(lib, fn, "_n_out"))();
  casadi_int sz_arg, sz_res, sz_iw, sz_w; work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = calloc(sz_arg + 1, sizeof *arg); casadi_real** res = calloc(sz_res + 1, sizeof *res);
  casadi_int* iw = calloc(sz_iw + 1, sizeof *iw); casadi_real* w = calloc(sz_w + 1, sizeof *w);
  for (casadi_int i = 0; i < n_in; ++i) {
    casadi_int k = nnz(sp_in(i)); casadi_real* a = malloc((k + 1) * sizeof *a);
    for (casadi_int j = 0; j < k; ++j) a[j] = 0.3; arg[i] = a; }
  for (casadi_int i = 0; i < n_out; ++i) res[i] = calloc(nnz(sp_out(i)) + 1, sizeof(casadi_real));
  long n = 1; double t0 = now(); f(arg, res, iw, w, 0);
  while (now() - t0 < budget / 10) { for (long i = 0; i < n; ++i) f(arg, res, iw, w, 0); n *= 2; }
  double per[5];
  for (int b = 0; b < 5; ++b) { double s = now(); for (long i = 0; i < n; ++i) f(arg, res, iw, w, 0);
    per[b] = (now() - s) / n; }
  qsort(per, 5, sizeof *per, cmp);
  printf("%.9e %ld\n", per[2], n);
  return 0;
}
"""


def _eval_loop(workdir: Path) -> Path:
    """The compiled C timing loop (built once per work directory)."""
    exe = workdir / "eval_loop"
    if not exe.exists():
        src = workdir / "eval_loop.c"
        src.write_text(EVAL_LOOP_C)
        subprocess.run(["gcc", "-O2", "-o", str(exe), str(src), "-ldl"], check=True, capture_output=True)
    return exe


def eval_time(so_path: Path, fn_name: str, workdir: Path, budget_s: float = 0.2) -> float:
    """Seconds per call of ``fn_name`` in the shared library ``so_path`` (plain C loop, median of batches)."""
    out = subprocess.run([str(_eval_loop(workdir)), str(so_path), fn_name, str(budget_s)], check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0])


def symflex_pipeline(N: int, n: int, workdir: Path, *, levels=("O2", "O1", "auto"), eval_m: bool = True) -> dict:
    """Derive, convert, generate and compile one chain; timings in seconds and op counts.

    The generated C is compiled once per optimisation level of ``levels``
    (``compile_<level>_s``; ``symflex_<level>_s`` is derive + CasADi +
    generate + that compile; ``symflex_s`` the first level, -O2). Level
    ``auto`` is what :func:`symflex.numeric.codegen.compile_shared` runs
    without flags (``auto_flags``, ``auto_level``: ``"O2"`` or ``"O1v"``
    for ``-O1 -ftree-vectorize``); when those are the flags of a level
    already compiled, its numbers are reused instead of compiling again.
    With ``eval_m`` the compiled ``M``, ``h`` and ``energy`` of every level
    are timed in a C loop (``M_eval_<level>_s``, ``h_eval_<level>_s``,
    ``energy_eval_<level>_s`` per call).
    """
    from symflex.eom import derive
    from symflex.numeric.codegen import compile_shared, default_flags, generate_c
    from symflex.numeric.model import casadi_model, model_functions

    system = flexible_chain(N, n)
    t0 = time.perf_counter()
    eom = derive(system)
    t1 = time.perf_counter()
    cm = casadi_model(eom)
    fns = model_functions(cm)
    t2 = time.perf_counter()
    stem = f"chain{N}x{n}"
    code = generate_c(fns, workdir / stem, name=stem)
    t3 = time.perf_counter()
    M, h = fns[0], fns[1]
    auto_flags = default_flags(code.c_path.read_bytes())
    row = {
        "N": N, "n": n, "ny": int(cm.ny),
        "derive_s": t1 - t0, "casadi_s": t2 - t1, "generate_s": t3 - t2,
        "M_nodes": int(M.n_nodes()), "M_instructions": int(M.n_instructions()),
        "h_nodes": int(h.n_nodes()), "h_instructions": int(h.n_instructions()),
        "c_bytes": int(code.c_path.stat().st_size),
        "longest_function_statements": largest_statements(code.c_path),
        "auto_flags": " ".join(auto_flags), "auto_level": "O2" if auto_flags[0] == "-O2" else "O1v",
    }
    for level in levels:
        flags = auto_flags if level == "auto" else OPT_FLAGS[level]
        # auto with the flags of a level compiled already: the same build, so the same numbers.
        same = next((lv for lv in levels if level == "auto" and lv != "auto" and OPT_FLAGS[lv] == flags
                     and f"compile_{lv}_s" in row), None)
        if same is not None:
            for key in ("compile", "symflex", *([f"{fn}_eval" for fn in TIMED] if eval_m else [])):
                row[f"{key}_auto_s"] = row[f"{key}_{same}_s"]
            continue
        so = workdir / stem / f"{stem}_{level}.so"
        c0 = time.perf_counter()
        compile_shared(code.c_path, so, flags=flags)
        row[f"compile_{level}_s"] = time.perf_counter() - c0
        row[f"symflex_{level}_s"] = (t3 - t0) + row[f"compile_{level}_s"]
        if eval_m:
            for fn in TIMED:
                row[f"{fn}_eval_{level}_s"] = eval_time(so, f"{stem}_{fn}", workdir)
    row["compile_s"] = row[f"compile_{levels[0]}_s"]
    row["symflex_s"] = row[f"symflex_{levels[0]}_s"]
    return row


def largest_statements(c_path: Path) -> int:
    """Statements in the longest function of a generated source (what ``auto`` decides on)."""
    from symflex.numeric.codegen import largest_function_statements

    return largest_function_statements(Path(c_path).read_bytes())


def kane_pendulum(N: int):
    r"""Rigid N-link pendulum of uniform bars by Kane's method (sympy.physics.mechanics).

    The same geometry as :func:`chain.flexible_chain` with no modes: bar ``i``
    of mass ``m``, length ``l`` and central inertia ``m l^2/12`` hangs from
    the tip of bar ``i-1``; absolute angles as coordinates would change the
    problem, so relative angles are used as in symflex.

    Returns
    -------
    (KanesMethod, q, u, constants, loads-free) ready for PyDy.
    """
    import sympy as sm
    import sympy.physics.mechanics as me

    q = me.dynamicsymbols(f"q1:{N + 1}")
    u = me.dynamicsymbols(f"u1:{N + 1}")
    m, l, g = sm.symbols("m l g")
    N_frame = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N_frame, 0)
    bodies, loads = [], []
    parent_frame, joint_pt = N_frame, O
    for i in range(N):
        A = parent_frame.orientnew(f"A{i}", "Axis", (q[i], N_frame.z))
        A.set_ang_vel(parent_frame, u[i] * N_frame.z)
        G = joint_pt.locatenew(f"G{i}", l / 2 * A.x)
        G.v2pt_theory(joint_pt, N_frame, A)
        tip = joint_pt.locatenew(f"P{i}", l * A.x)
        tip.v2pt_theory(joint_pt, N_frame, A)
        inertia = me.inertia(A, 0, m * l**2 / 12, m * l**2 / 12)
        bodies.append(me.RigidBody(f"B{i}", G, A, m, (inertia, G)))
        loads.append((G, -m * g * N_frame.y))
        parent_frame, joint_pt = A, tip
    kane = me.KanesMethod(N_frame, q_ind=q, u_ind=u, kd_eqs=[qi.diff() - ui for qi, ui in zip(q, u)])
    kane.kanes_equations(bodies, loads)
    return kane, q, u, [m, l, g]


def peer_pipeline(N: int, workdir: Path) -> dict:
    """Kane's method, then PyDy's Cython code generation (C compiled) of the ODE right-hand side."""
    t0 = time.perf_counter()
    kane, q, u, constants = kane_pendulum(N)
    t1 = time.perf_counter()
    row = {"N": N, "kane_s": t1 - t0}
    try:
        import pydy.codegen.ode_function_generators as gen
    except ImportError:
        row.update(peer="sympy.mechanics Kane", pydy_s=None, peer_s=t1 - t0)
        return row
    generator = "cython"
    try:
        import Cython  # noqa: F401
    except ImportError:
        generator = "lambdify"
    kwargs = {"generator": generator, "constants": constants}
    if generator == "cython":
        kwargs["tmp_dir"] = str(workdir / f"pydy{N}")
    t2 = time.perf_counter()
    gen.generate_ode_function(kane.forcing_full, q, u, mass_matrix=kane.mass_matrix_full, **kwargs)
    t3 = time.perf_counter()
    row.update(peer=f"sympy.mechanics Kane + PyDy {generator}", pydy_s=t3 - t2, peer_s=(t1 - t0) + (t3 - t2))
    return row


def growth_exponent(x, y) -> float | None:
    """Slope of ``log y`` against ``log x`` (points with ``x >= 2``)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = (x >= 2) & (y > 0)
    if keep.sum() < 2:
        return None
    return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])


def run(quick: bool, repeat: int, sweeps: dict | None = None) -> dict:
    """The derivation rows, the growth exponents and the 10x4 goal check.

    Sweeps: N = 1..10 at the goal's n = 4 modes, and n = 1..8 at N = 3
    (quick: N in 1, 2, 3 at n = 2 and n in 1, 2, 4 at N = 2). The peers are
    measured at every N of the N sweep. ``sweeps`` overrides them: a dict
    with keys ``n_fixed, N_sweep, N_fixed, n_sweep`` (the smoke test runs
    ``N_sweep=(1,), n_fixed=1, n_sweep=()``).
    """
    if quick:
        plan = {"n_fixed": 2, "N_sweep": (1, 2, 3), "N_fixed": 2, "n_sweep": (1, 2, 4)}
    else:
        plan = {"n_fixed": 4, "N_sweep": tuple(range(1, 11)), "N_fixed": 3, "n_sweep": tuple(range(1, 9))}
    plan.update(sweeps or {})
    n_fixed, N_sweep, N_fixed, n_sweep = plan["n_fixed"], plan["N_sweep"], plan["N_fixed"], plan["n_sweep"]
    rows, n_rows, peers = [], [], {}
    with tempfile.TemporaryDirectory(prefix="symflex-bench-") as tmp:
        work = Path(tmp)
        for N in N_sweep:
            # The biggest cases are measured once: they take tens of seconds
            # each and the shared machine would make the sweep too long.
            reps = repeat if N <= 4 else 1
            samples = [symflex_pipeline(N, n_fixed, work) for _ in range(reps)]
            sf = {k: (float(np.median([s[k] for s in samples])) if k.endswith("_s") else v)
                  for k, v in samples[0].items()}
            rigid = symflex_pipeline(N, 0, work, levels=("O2",), eval_m=False)
            pr_samples = [peer_pipeline(N, work) for _ in range(reps)]
            pr = {k: (float(np.median([s[k] for s in pr_samples])) if k.endswith("_s") and v is not None else v)
                  for k, v in pr_samples[-1].items()}
            peers[N] = pr
            rows.append({**sf, "symflex_rigid_s": rigid["symflex_s"], "peer": pr["peer"],
                         "peer_s": pr["peer_s"], "kane_s": pr["kane_s"], "pydy_s": pr["pydy_s"],
                         "ratio": pr["peer_s"] / sf["symflex_s"],
                         "ratio_rigid": pr["peer_s"] / rigid["symflex_s"]})
        for n in n_sweep:
            if N_fixed == n_fixed and n == n_fixed and any(r["N"] == N_fixed for r in rows):
                continue
            sf = symflex_pipeline(N_fixed, n, work)
            pr = peers.get(N_fixed) or peer_pipeline(N_fixed, work)
            n_rows.append({**sf, "peer": pr["peer"], "peer_s": pr["peer_s"],
                           "ratio": pr["peer_s"] / sf["symflex_s"]})
    all_rows = rows + n_rows
    n_line = sorted([r for r in all_rows if r["N"] == N_fixed], key=lambda r: r["n"])
    Ns = [r["N"] for r in rows]
    growth = {"n_fixed": n_fixed, "N_fixed": N_fixed}
    for key in STAGE_KEYS:
        growth[f"{key}_in_N"] = growth_exponent(Ns, [r[key] for r in rows])
    # The slope over the upper half of the sweep (N >= 5), where the start-up costs are gone.
    tail = [r for r in rows if r["N"] >= 5]
    for key in ("symflex_O2_s", "symflex_O1_s", "symflex_auto_s", "compile_O2_s", "compile_O1_s",
                "compile_auto_s", "M_nodes"):
        growth[f"{key}_in_N_tail"] = growth_exponent([r["N"] for r in tail], [r[key] for r in tail])
    growth["peer_in_N"] = growth_exponent(Ns, [r["peer_s"] for r in rows])
    for key in ("symflex_O2_s", "symflex_O1_s", "symflex_auto_s", "M_nodes"):
        growth[f"{key}_in_n"] = growth_exponent([r["n"] for r in n_line], [r[key] for r in n_line])
    # The names of the earlier runs' JSON, kept for their readers.
    growth["symflex_total_in_N"] = growth["symflex_O2_s_in_N"]
    growth["symflex_derive_in_N"] = growth["derive_s_in_N"]
    growth["symflex_total_in_n"] = growth["symflex_O2_s_in_n"]
    goal_row = next((r for r in rows if r["N"] == 10 and r["n"] == 4), None)
    goal = {"target_s": 60.0, "target_growth": 2.0}
    for level in ("O2", "O1", "auto"):
        measured = goal_row[f"symflex_{level}_s"] if goal_row else None
        k = growth[f"symflex_{level}_s_in_N"]
        k_tail = growth[f"symflex_{level}_s_in_N_tail"]
        # Met: the 10x4 total within 60 s and the growth within N^2 over N = 2..10 and over N = 5..10.
        goal[level] = {"measured_s": measured, "growth": k, "growth_tail": k_tail,
                       "met": (measured is not None and measured <= 60.0 and k is not None and k <= 2.0
                               and (k_tail is None or k_tail <= 2.0))}
        if goal_row:
            for fn in TIMED:
                goal[level][f"{fn}_eval_s"] = goal_row.get(f"{fn}_eval_{level}_s")
    # The top-level goal is judged at the flags compile_shared uses by default.
    goal.update(measured_s=goal["auto"]["measured_s"], growth=goal["auto"]["growth"],
                growth_tail=goal["auto"]["growth_tail"], met=goal["auto"]["met"], level="auto")
    return {"rows": all_rows, "growth": growth, "goal": goal}


# Timed stages and sizes whose growth in N is fitted.
STAGE_KEYS = ("symflex_O2_s", "symflex_O1_s", "symflex_auto_s", "derive_s", "casadi_s", "generate_s",
              "compile_O2_s", "compile_O1_s", "compile_auto_s", "M_eval_O2_s", "M_eval_O1_s", "M_eval_auto_s",
              "M_nodes", "h_nodes")


def _g(v, fmt="{:.3g}") -> str:
    return "-" if v is None else fmt.format(v)


def markdown(result: dict) -> str:
    """The derivation tables of a ``run.py`` JSON (keys ``derivation``, ``derivation_growth``, ``derivation_goal``).

    One row per chain: stage times, gcc at -O2, -O1 and ``auto`` (the flags
    ``compile_shared`` picks), totals, the run time of ``M``, ``h`` and
    ``energy`` per call at the three levels; then the growth exponents and
    the goal at each level.
    """
    rows, g, goal = result["derivation"], result["derivation_growth"], result["derivation_goal"]
    lv = ("O2", "O1", "auto")
    us = lambda v: None if v is None else 1e6 * v
    head = (["N", "n", "ny", "derive s", "CasADi s", "generate s", "longest fn stmts", "auto"]
            + [f"gcc {x} s" for x in ("-O2", "-O1", "auto")] + [f"total {x} s" for x in ("-O2", "-O1", "auto")]
            + [f"{fn} us -O2 / -O1 / auto" for fn in TIMED] + ["M nodes", "peer s", "peer / total auto"])
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        auto = {"O2": "-O2", "O1v": "-O1 -ftree-vectorize"}.get(r.get("auto_level"), "-")
        cells = [r["N"], r["n"], r["ny"], _g(r["derive_s"]), _g(r["casadi_s"]), _g(r.get("generate_s")),
                 r.get("longest_function_statements", "-"), auto]
        cells += [_g(r.get(f"compile_{x}_s")) for x in lv] + [_g(r.get(f"symflex_{x}_s")) for x in lv]
        cells += [" / ".join(_g(us(r.get(f"{fn}_eval_{x}_s"))) for x in lv) for fn in TIMED]
        total_auto = r.get("symflex_auto_s")
        cells += [r["M_nodes"], _g(r.get("peer_s")),
                  _g(r["peer_s"] / total_auto if total_auto and r.get("peer_s") else None)]
        out.append("| " + " | ".join(map(str, cells)) + " |")
    e = lambda k: "N^" + _g(g.get(k), "{:.2f}")
    out += ["", f"Growth in N (n = {g['n_fixed']}), fit over the sweep's N >= 2 / N >= 5: "
            f"total -O2 {e('symflex_O2_s_in_N')} / {e('symflex_O2_s_in_N_tail')}, "
            f"-O1 {e('symflex_O1_s_in_N')} / {e('symflex_O1_s_in_N_tail')}, "
            f"auto {e('symflex_auto_s_in_N')} / {e('symflex_auto_s_in_N_tail')}; "
            f"gcc -O2 {e('compile_O2_s_in_N')} / {e('compile_O2_s_in_N_tail')}, "
            f"-O1 {e('compile_O1_s_in_N')} / {e('compile_O1_s_in_N_tail')}, "
            f"auto {e('compile_auto_s_in_N')} / {e('compile_auto_s_in_N_tail')}; "
            f"derive {e('derive_s_in_N')}, CasADi {e('casadi_s_in_N')}, generate {e('generate_s_in_N')}; "
            f"M nodes {e('M_nodes_in_N')} / {e('M_nodes_in_N_tail')}; peer {e('peer_in_N')}."]
    for x in lv:
        gl = goal.get(x)
        if gl and gl.get("measured_s") is not None:
            out.append(f"Goal (10 x 4 <= 60 s, growth <= N^2 over 2..10 and 5..10) at {x}: "
                       f"{gl['measured_s']:.3g} s, N^{_g(gl['growth'], '{:.2f}')} / "
                       f"N^{_g(gl.get('growth_tail'), '{:.2f}')}, met: {gl['met']}.")
    return "\n".join(out)


if __name__ == "__main__":
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(description="Render the derivation tables of a run.py JSON as Markdown.")
    ap.add_argument("json", type=Path, help="a run.py --out file with the derivation part")
    print(markdown(json.loads(ap.parse_args().json.read_text())))
    sys.exit(0)
