r"""Part 1: derivation scale.

symflex on the chain of :func:`chain.flexible_chain` (N flexible beams with
n bending modes each): the time from the ``System`` to a loaded-ready shared
library,

* ``derive_s``: the body data and the sympy equations
  (:func:`symflex.build.build`'s ``bodies`` + ``derive`` stages),
* ``casadi_s``: the conversion to CasADi (``convert``) and the exported
  functions (:func:`symflex.numeric.model.model_functions`),
* ``generate_s``: the C source (:func:`symflex.numeric.codegen.generate_c`),
* ``compile_s``: gcc at the flags :func:`~symflex.numeric.codegen.compile_shared`
  picks by default (``flags``: -O2, or ``-O1 -ftree-vectorize`` for a source
  whose longest function exceeds ``LARGE_FUNCTION_STATEMENTS``),

``symflex_s`` their sum (wall seconds, the stages as ``Built.seconds`` and
``time.perf_counter`` give them) and ``symflex_cpu_s`` the CPU seconds of the
whole pipeline, gcc's included (:func:`_env.cpu_seconds`); and the cost of
one call of the compiled ``M``,
``h`` and ``energy`` (:mod:`ctiming`; every coordinate and speed 0.3, the
model's parameter values). The same chain without modes (rigid bars,
``symflex_rigid_s``) is the like-for-like case for the peer: Kane's method
of ``sympy.physics.mechanics`` on the rigid N-link pendulum, then PyDy's
code generation of its ODE right-hand side (Cython, C compiled; without
Cython, ``lambdify``), timed the same way (``peer_s``, ``peer_cpu_s``).
``ratio = peer_cpu_s / symflex_cpu_s`` and ``ratio_rigid = peer_cpu_s /
symflex_rigid_cpu_s`` (> 1: symflex faster): CPU time, so that other work on
a shared machine does not enter the ratio; ``ratio_wall`` is ``ratio`` in
wall time.

The growth exponents are least-squares slopes of

.. math:: \log T = a + k \log N \quad (\text{or } \log n)

over the points with ``N >= 2`` (resp. ``n >= 2``), where the fixed
start-up costs no longer dominate, and over ``N >= 5`` (``_tail``).
"""

from __future__ import annotations

import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from _env import cpu_seconds
from _env import cell as _g  # the reports' table cells
from chain import flexible_chain
from ctiming import time_call

# The exported functions whose call is timed, by the suffix of <name>_<fn>.
TIMED = ("M", "h", "energy")
STATE_VALUE = 0.3


def call_inputs(function, model) -> list:
    """The inputs of one exported function: y = yd = 0.3, t = 0, the inputs' start values, the model's
    parameter values."""
    values = {"y": np.full(model.ny, STATE_VALUE), "yd": np.full(model.ny, STATE_VALUE), "t": 0.0,
              "u": np.asarray(model.input_start, float), "p": np.asarray(model.p_values, float)}
    return [values[function.name_in(i)] for i in range(function.n_in())]


def symflex_pipeline(N: int, n: int, workdir: Path, *, time_calls: bool = True, assembly: str = "auto") -> dict:
    """Build, convert, generate and compile one chain; stage times in seconds, sizes, call costs.

    ``assembly``: the :class:`~symflex.eom.derive.Assembly` by value (``auto``, the default
    of ``build``: recursive from ``RECURSIVE_FROM_BODIES`` bodies on; ``composite``; ``recursive``).
    """
    from symflex.boundary import BoundaryWarning
    from symflex.build import build
    from symflex.eom.derive import Assembly, DeriveOptions
    from symflex.numeric.codegen import compile_shared, default_flags, largest_function_statements, generate_c
    from symflex.numeric.model import model_functions

    c0 = cpu_seconds()
    with warnings.catch_warnings():
        if n == 0:   # every link a rigid bar, as intended: the rule's note on each is no news here
            warnings.simplefilter("ignore", BoundaryWarning)
        built = build(flexible_chain(N, n), options=DeriveOptions(assembly=Assembly(assembly)))
    stem = built.model.name
    t0 = time.perf_counter()
    fns = model_functions(built.model)
    t1 = time.perf_counter()
    code = generate_c(fns, workdir / stem, name=stem)
    t2 = time.perf_counter()
    library = workdir / stem / f"{stem}.so"
    compile_shared(code.c_path, library)
    t3 = time.perf_counter()
    cpu = cpu_seconds() - c0
    source = code.c_path.read_bytes()
    M, h = fns[0], fns[1]
    row = {
        "N": N, "n": n, "ny": int(built.model.ny), "assembly": built.eom.options.assembly.value,
        "derive_s": built.seconds["bodies"] + built.seconds["derive"],
        "casadi_s": built.seconds["convert"] + (t1 - t0), "generate_s": t2 - t1, "compile_s": t3 - t2,
        "flags": " ".join(default_flags(source)),
        "M_nodes": int(M.n_nodes()), "h_nodes": int(h.n_nodes()), "c_bytes": len(source),
        "longest_function_statements": largest_function_statements(source),
    }
    row["symflex_s"] = row["derive_s"] + row["casadi_s"] + row["generate_s"] + row["compile_s"]
    row["symflex_cpu_s"] = cpu
    if time_calls:
        for fn, f in zip(TIMED, fns):
            row[f"{fn}_call_s"] = time_call(library, f.name(), call_inputs(f, built.model)).median_s
    return row


def chain_simulation(N: int, n: int, t_end: float) -> dict:
    r"""A short dopri5 run of the chain (built as ``build`` picks), from the first joint at 0.3 rad, at rest.

    ``first_s``: the first ``simulate`` call, gcc of the integrator's library included
    (an empty cache); ``run_cpu_s``: CPU seconds of a second call (the library kept);
    the energy drift :math:`\max_t |E - E_0|` absolute, relative to the trajectory's energy scale
    (``energy_drift_rel``: :math:`\max(|E_0|, \max T)`, here the potential) and to :math:`\max_t T`.
    """
    from symflex.build import build
    from symflex.simulate import simulate

    t0 = time.perf_counter()
    built = build(flexible_chain(N, n))
    t1 = time.perf_counter()
    y0 = np.zeros(built.model.ny)
    y0[0] = 0.3
    kw = {"y0": y0, "n_out": 21, "reltol": 1e-8, "abstol": 1e-10, "integrator": "dopri5"}
    traj = simulate(built.model, t_end, **kw)
    t2 = time.perf_counter()
    c0 = time.process_time()
    again = simulate(built.model, t_end, **kw)
    cpu = time.process_time() - c0
    drift = float(np.max(np.abs(again.energy - again.energy[0])))
    return {"N": N, "n": n, "t_end": t_end, "assembly": built.eom.options.assembly.value, "build_s": t1 - t0,
            "first_s": t2 - t1, "run_cpu_s": cpu, "steps": again.stats.get("nsteps"), "rhs_evaluations": again.stats.get("nfevals"),
            "energy_drift_abs": drift, "energy_drift_rel": again.energy_drift_rel,
            "energy_drift_per_kinetic": drift / float(np.max(again.kinetic)), "max_kinetic": float(np.max(again.kinetic)),
            "q1_end": float(again.y[-1, 0]), "eta_max": float(np.max(np.abs(again.y[:, N:]))),
            "same_as_first": bool(np.array_equal(traj.y, again.y))}


def kane_pendulum(N: int):
    r"""Rigid N-link pendulum of uniform bars by Kane's method (sympy.physics.mechanics).

    The geometry of :func:`chain.flexible_chain` without modes: bar ``i`` of
    mass ``m``, length ``l`` and central inertia ``m l^2/12`` hangs from the
    tip of bar ``i-1``, relative angles as coordinates as in symflex.

    Returns
    -------
    (KanesMethod, q, u, constants)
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


def peer_label() -> tuple[str, str | None]:
    """The peer this machine can run and why it is less than Kane + PyDy Cython (None: it is that)."""
    import importlib.util

    if importlib.util.find_spec("pydy") is None:
        return "sympy.mechanics Kane", "pydy not installed: Kane's method alone, no code generation"
    if importlib.util.find_spec("Cython") is None:
        return "sympy.mechanics Kane + PyDy lambdify", "Cython not installed: PyDy's lambdify generator"
    return "sympy.mechanics Kane + PyDy cython", None


def peer_pipeline(N: int, workdir: Path) -> dict:
    """Kane's method, then PyDy's code generation of the ODE right-hand side (C compiled with Cython)."""
    label, _ = peer_label()
    c0 = cpu_seconds()
    t0 = time.perf_counter()
    kane, q, u, constants = kane_pendulum(N)
    t1 = time.perf_counter()
    row = {"N": N, "peer": label, "kane_s": t1 - t0, "pydy_s": None, "peer_s": t1 - t0}
    if "PyDy" not in label:
        row["peer_cpu_s"] = cpu_seconds() - c0
        return row
    import pydy.codegen.ode_function_generators as gen

    kwargs = {"generator": "cython", "tmp_dir": str(workdir / f"pydy{N}")} if label.endswith("cython") \
        else {"generator": "lambdify"}
    t2 = time.perf_counter()
    gen.generate_ode_function(kane.forcing_full, q, u, mass_matrix=kane.mass_matrix_full, constants=constants,
                              **kwargs)
    row["pydy_s"] = time.perf_counter() - t2
    row["peer_s"] = (t1 - t0) + row["pydy_s"]
    row["peer_cpu_s"] = cpu_seconds() - c0
    return row


def _peer_child(N: int, workdir: str, queue) -> None:
    """Run :func:`peer_pipeline` in a child process and send its row (or its error) back."""
    try:
        queue.put(peer_pipeline(N, Path(workdir)))
    except Exception as exc:   # the parent records it; a peer failure must not hang the sweep
        queue.put({"error": f"{type(exc).__name__}: {exc}"})


def peer_limited(N: int, workdir: Path, limit_s: float | None) -> dict:
    """:func:`peer_pipeline` in a fresh process, stopped after ``limit_s`` wall seconds (None: no limit).

    A stopped case is ``{"N", "peer", "timeout_s"}`` without times: Kane's
    method grows faster than symflex, so the sweep runs no larger peer case
    after it (:func:`run`).
    """
    import multiprocessing as mp

    if limit_s is None:
        return peer_pipeline(N, workdir)
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_peer_child, args=(N, str(workdir), queue))
    proc.start()
    try:
        row = queue.get(timeout=limit_s)
    except Exception:   # queue.Empty: the limit passed
        row = {"N": N, "peer": peer_label()[0], "timeout_s": limit_s}
    proc.join(5)
    if proc.is_alive():
        proc.kill()
        proc.join()
    if "error" in row:
        raise RuntimeError(f"peer at N={N}: {row['error']}")
    return row


def growth_exponent(x, y, least: float = 2) -> float | None:
    """Slope of ``log y`` against ``log x`` over the points with ``x >= least``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = (x >= least) & (y > 0)
    if keep.sum() < 2:
        return None
    return float(np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)[0])


def _median_row(samples: list[dict], key: str) -> dict:
    """The sample whose ``key`` is the median (the lower one of an even count): one whole run."""
    return sorted(samples, key=lambda r: r[key])[(len(samples) - 1) // 2]


def _against(sf: dict, pr: dict | None) -> dict:
    """The peer's columns of a row: its times, ``ratio`` (CPU) and ``ratio_wall``.

    A peer stopped at its limit gives ``ratio_wall_at_least`` (limit / symflex wall seconds: the
    limit bounds the peer's wall time, not its CPU time); a peer not run (above the N where one was
    stopped) gives ``None`` everywhere.
    """
    if pr is None:
        return {"peer": None, "peer_s": None, "peer_cpu_s": None, "ratio": None, "ratio_wall": None}
    if "timeout_s" in pr:
        return {"peer": pr["peer"], "peer_s": None, "peer_cpu_s": None, "ratio": None, "ratio_wall": None,
                "peer_timeout_s": pr["timeout_s"], "ratio_wall_at_least": pr["timeout_s"] / sf["symflex_s"]}
    return {"peer": pr["peer"], "peer_s": pr["peer_s"], "peer_cpu_s": pr["peer_cpu_s"],
            "ratio": pr["peer_cpu_s"] / sf["symflex_cpu_s"], "ratio_wall": pr["peer_s"] / sf["symflex_s"]}


#: ``N_sweep``: chains of ``n_fixed`` modes per link; ``other_up_to``: up to this N the other assembly
#: than the one ``auto`` picks is built too (composite against recursive, measured in the same run;
#: the composite one's gcc time grows like N^3-4 past N = 10); ``peer_limit_s``: wall seconds after
#: which a peer case is stopped and no larger one is run (None: no limit).
PLANS = {"full": {"n_fixed": 4, "N_sweep": (*range(1, 11), 12, 14, 16, 20, 25, 30, 35, 40, 45, 50), "N_fixed": 3,
                  "n_sweep": tuple(range(1, 9)), "other_up_to": 12, "peer_limit_s": 300.0,
                  "simulate": (50, 0.1)},
         "quick": {"n_fixed": 2, "N_sweep": (1, 2, 3, 5), "N_fixed": 2, "n_sweep": (1, 2, 4), "other_up_to": 5,
                   "peer_limit_s": 300.0, "simulate": (5, 0.1)}}
OTHER = {"composite": "recursive", "recursive": "composite"}


def run(quick: bool, repeat: int, sweeps: dict | None = None) -> dict:
    """The rows of both sweeps and the growth exponents.

    Sweeps: N = 1..10, 12, 14, 16, 20, 25, ..., 50 at n = 4 modes, and n = 1..8
    at N = 3 (quick: N = 1, 2, 3, 5 at n = 2, n = 1, 2, 4 at N = 2), every
    case with the assembly ``build`` picks (``auto``); up to ``other_up_to``
    also with the other one (``composite_cpu_s``, ``recursive_cpu_s``). The
    peer is measured at every N of the N sweep until a case exceeds
    ``peer_limit_s``; ``simulate = (N, t_end)``: :func:`chain_simulation` of that
    chain (full: N = 50, 0.1 s; quick: N = 5). Cases up to N = 4 are run ``repeat`` times and the run
    with the median CPU time is kept; larger ones run once. ``sweeps``
    overrides the plan (keys of :data:`PLANS`).
    """
    plan = {**PLANS["quick" if quick else "full"], **(sweeps or {})}
    n_fixed, N_fixed = plan["n_fixed"], plan["N_fixed"]
    rows, n_rows, peers = [], [], {}
    peer_stopped = None
    with tempfile.TemporaryDirectory(prefix="symflex-bench-") as tmp:
        work = Path(tmp)
        for N in plan["N_sweep"]:
            reps = repeat if N <= 4 else 1
            sf = _median_row([symflex_pipeline(N, n_fixed, work) for _ in range(reps)], "symflex_cpu_s")
            both = {sf["assembly"]: sf}
            if N <= plan.get("other_up_to", 0) and sf["assembly"] in OTHER:
                other = OTHER[sf["assembly"]]
                both[other] = _median_row([symflex_pipeline(N, n_fixed, work, assembly=other) for _ in range(reps)],
                                          "symflex_cpu_s")
            rigid = _median_row([symflex_pipeline(N, 0, work, time_calls=False) for _ in range(reps)], "symflex_cpu_s")
            pr = None
            if peer_stopped is None:
                pr = _median_row([peer_limited(N, work, plan.get("peer_limit_s")) for _ in range(reps)],
                                 "peer_cpu_s") if reps > 1 else peer_limited(N, work, plan.get("peer_limit_s"))
                if "timeout_s" in pr:
                    peer_stopped = N
            peers[N] = pr
            timed = pr is not None and "timeout_s" not in pr
            rows.append({**sf, **_against(sf, pr), "symflex_rigid_s": rigid["symflex_s"],
                         "symflex_rigid_cpu_s": rigid["symflex_cpu_s"],
                         "kane_s": pr["kane_s"] if timed else None, "pydy_s": pr["pydy_s"] if timed else None,
                         "ratio_rigid": pr["peer_cpu_s"] / rigid["symflex_cpu_s"] if timed else None,
                         **{f"{a}_cpu_s": r["symflex_cpu_s"] for a, r in both.items()},
                         **{f"{a}_M_call_s": r.get("M_call_s") for a, r in both.items()}})
        for n in plan["n_sweep"]:
            if N_fixed == n_fixed and any(r["N"] == N_fixed for r in rows) and n == n_fixed:
                continue   # the N sweep has this case
            sf = symflex_pipeline(N_fixed, n, work)
            pr = peers.get(N_fixed) or peer_limited(N_fixed, work, plan.get("peer_limit_s"))
            n_rows.append({**sf, **_against(sf, pr)})
    n_line = sorted([r for r in rows + n_rows if r["N"] == N_fixed], key=lambda r: r["n"])
    growth = {"n_fixed": n_fixed, "N_fixed": N_fixed}
    for key in ("symflex_s", "symflex_cpu_s", "derive_s", "casadi_s", "generate_s", "compile_s", "M_call_s",
                "M_nodes", "symflex_rigid_cpu_s", "peer_cpu_s", "composite_cpu_s", "recursive_cpu_s"):
        have = [(r["N"], r[key]) for r in rows if r.get(key) is not None]
        xs, series = [h[0] for h in have], [h[1] for h in have]
        growth[f"{key}_in_N"] = growth_exponent(xs, series)
        growth[f"{key}_in_N_tail"] = growth_exponent(xs, series, least=5)
        growth[f"{key}_in_N_from10"] = growth_exponent(xs, series, least=10)
    growth["peer_stopped_at_N"] = peer_stopped
    for key in ("symflex_s", "symflex_cpu_s", "M_nodes"):
        growth[f"{key}_in_n"] = growth_exponent([r["n"] for r in n_line], [r[key] for r in n_line])
    return {"rows": rows + n_rows, "growth": growth, "peer_note": peer_label()[1]}


def _ratio_text(r: dict) -> str:
    """``ratio``, or ``> x`` (wall) for a peer stopped at its limit, or ``-`` (not run)."""
    if r.get("ratio") is not None:
        return _g(r["ratio"])
    if r.get("ratio_wall_at_least") is not None:
        return f"> {_g(r['ratio_wall_at_least'])} (wall; peer stopped at {r['peer_timeout_s']:.0f} s)"
    return "-"



def markdown(rows: list[dict], growth: dict, simulated: dict | None = None) -> list[str]:
    """The part's tables: one row per chain, then the growth exponents and the short simulation."""
    us = lambda v: None if v is None else 1e6 * v
    out = ["| N | n | ny | assembly | derive s | CasADi s | generate s | gcc s | gcc flags | total s | total CPU s "
           "| composite / recursive CPU s | M / h / energy us | peer CPU s | peer / symflex | symflex rigid CPU s "
           "| peer / symflex rigid |",
           "|" + "---|" * 17]
    for r in rows:
        flags = r["flags"].split(" -Wall")[0]
        calls = " / ".join(_g(us(r.get(f"{fn}_call_s"))) for fn in TIMED)
        pair = f"{_g(r.get('composite_cpu_s'))} / {_g(r.get('recursive_cpu_s'))}"
        out.append(f"| {r['N']} | {r['n']} | {r['ny']} | {r.get('assembly', '-')} | {_g(r['derive_s'])} | "
                   f"{_g(r['casadi_s'])} | {_g(r['generate_s'])} | {_g(r['compile_s'])} | {flags} | "
                   f"{_g(r['symflex_s'])} | {_g(r['symflex_cpu_s'])} | {pair} | {calls} | {_g(r['peer_cpu_s'])} | "
                   f"{_ratio_text(r)} | {_g(r.get('symflex_rigid_cpu_s'))} | {_g(r.get('ratio_rigid'))} |")
    e = lambda k: "N^" + _g(growth.get(k), "{:.2f}")
    out += ["", f"Growth in N at n = {growth['n_fixed']} (fit over N >= 2 / N >= 5 / N >= 10): total CPU "
            f"{e('symflex_cpu_s_in_N')} / {e('symflex_cpu_s_in_N_tail')} / {e('symflex_cpu_s_in_N_from10')}, wall "
            f"{e('symflex_s_in_N')} / {e('symflex_s_in_N_tail')} / {e('symflex_s_in_N_from10')}; composite CPU "
            f"{e('composite_cpu_s_in_N')}, recursive CPU {e('recursive_cpu_s_in_N')} / "
            f"{e('recursive_cpu_s_in_N_from10')}; derive {e('derive_s_in_N')}, CasADi {e('casadi_s_in_N')}, generate "
            f"{e('generate_s_in_N')}, gcc {e('compile_s_in_N')} / {e('compile_s_in_N_tail')}; M call "
            f"{e('M_call_s_in_N')}, M nodes {e('M_nodes_in_N')}; symflex rigid {e('symflex_rigid_cpu_s_in_N')}; "
            f"peer {e('peer_cpu_s_in_N')}. Growth in n at N = {growth['N_fixed']}: total CPU "
            f"n^{_g(growth.get('symflex_cpu_s_in_n'), '{:.2f}')}, M nodes n^{_g(growth.get('M_nodes_in_n'), '{:.2f}')}."]
    if simulated:
        sm = simulated
        out += ["", f"Simulation of the chain N = {sm['N']} x {sm['n']} modes ({sm['assembly']} assembly), dopri5 at "
                f"reltol 1e-8 over {sm['t_end']:g} s from the first joint at 0.3 rad: build {_g(sm['build_s'])} s, first run "
                f"{_g(sm['first_s'])} s (gcc of the integrator included), again {_g(sm['run_cpu_s'])} CPU s, "
                f"{sm['steps']} steps; energy drift {_g(sm['energy_drift_abs'])} J "
                f"({_g(sm['energy_drift_rel'])} of the energy scale, {_g(sm['energy_drift_per_kinetic'])} of the largest "
                f"kinetic energy, {_g(sm['max_kinetic'])} J); q1 {_g(sm['q1_end'])} rad at the end, largest |eta| "
                f"{_g(sm['eta_max'])}."]
    return out
