"""Run the benchmarks of issue 6 and print JSON or a Markdown summary.

Usage::

    python benchmarks/run.py [--quick] [--json | --markdown] [--repeat K] [--only PART ...]
    python benchmarks/run.py --from last_run.json      # the Markdown tables of a saved run

Parts: ``derivation`` (scale of derive / CasADi / C compile, vs Kane + PyDy),
``simulation`` (speed at equal accuracy, vs lambdify + solve_ivp, Exudyn ANCF and Exudyn FFRF),
``overhead`` (wall time vs the pure C evaluation cost; needs ``simulation``),
``integrators`` (dopri5 against IDAS as the mode count, and so the highest frequency, grows),
``accuracy`` (converged symflex vs Exudyn's nonlinear ANCF beams),
``memory`` (peak resident memory of parts 1 and 2's cases, each in a fresh process, vs the peers).
``--merge FILE`` starts from a previous JSON and replaces only the parts run.
The peers come with the ``bench`` extra: ``pip install -e .[bench]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _env  # noqa: E402  (sets the BLAS thread variables before numpy is imported)

PARTS = ("derivation", "simulation", "overhead", "integrators", "accuracy", "memory")



def measure(quick: bool, repeat: int, parts, derivation_sweeps: dict | None = None,
            memory_pairs: list | None = None) -> dict:
    """All requested parts, with the environment and the total wall time.

    ``derivation_sweeps`` overrides the chain sweeps of part 1 (see :func:`derivation.run`),
    ``memory_pairs`` the cases of the memory part (see :func:`memory.plan`).
    """
    import derivation
    import overhead
    import simulation

    out = {"environment": _env.environment(), "quick": quick, "repeat": repeat}
    start = time.perf_counter()
    if "derivation" in parts:
        d = derivation.run(quick, repeat, derivation_sweeps)
        out["derivation"] = d["rows"]
        out["derivation_growth"] = d["growth"]
        out["derivation_goal"] = d["goal"]
    sim = None
    if "simulation" in parts or "overhead" in parts:
        sim = simulation.run(quick, repeat)
        out["simulation"] = sim["rows"]
        out["simulation_ladders"] = sim["ladders"]
        out["simulation_reference_tol"] = sim["reference_tol"]
        out["simulation_notes"] = [sim["exudyn"]] + ([sim["exudyn_ffrf"]] if sim.get("exudyn_ffrf") else [])
        out["simulation_symflex_compile_s"] = sim["symflex_compile_s"]
        out["simulation_exudyn_reference"] = sim["exudyn_reference"]
    if "overhead" in parts:
        out["overhead"] = overhead.run(sim)
    if "integrators" in parts:
        import integrators

        rows = integrators.run(quick, repeat)
        out["integrators"] = integrators.summary_rows(rows)
        out["integrators_ladders"] = rows
    if "accuracy" in parts:
        import accuracy

        a = accuracy.run(quick)
        out["accuracy"] = a["rows"]
        out["accuracy_exudyn_runs"] = a["exudyn"]
        out["accuracy_symflex_reltol"] = a["symflex_reltol"]
    if "memory" in parts:
        import memory

        out["memory"] = memory.run(memory_pairs)
    out["wall_s"] = time.perf_counter() - start
    return out


def _f(v, fmt="{:.3g}"):
    return "-" if v is None else fmt.format(v)


def markdown(r: dict) -> str:
    """The Markdown tables of a result."""
    env = r["environment"]
    lines = [f"Measured with python {env['python']}, " + ", ".join(f"{k} {v}" for k, v in env["versions"].items())
             + f"; {env['cpus']} CPUs, BLAS threads 1; {env['gcc']}; repeat {r['repeat']}"
             + (", quick mode" if r["quick"] else "") + f"; total {r['wall_s']:.0f} s.", ""]
    if r.get("merged_from"):
        lines[-1:-1] = [f"Kept from the previous run (--merge; its total {next(iter(r['merged_from'].values())):.0f} s): "
                        + ", ".join(r["merged_from"]) + "."]
    if "derivation" in r:
        lines += ["### Derivation scale (derive + CasADi + generate + C compile)", "",
                  "symflex -O2 / -O1: derive + CasADi + generate + gcc at that level (-O2: the C export's "
                  "default); M eval: one call of the compiled M in a plain C loop.", "",
                  "| N | n | ny | derive s | casadi s | generate s | gcc -O2 s | gcc -O1 s | symflex -O2 s "
                  "| symflex -O1 s | M eval -O2 us | M eval -O1 us | rigid symflex s | M nodes | h nodes "
                  "| peer | peer s | ratio peer/symflex |",
                  "|" + "---|" * 18]
        us = lambda v: None if v is None else v * 1e6
        for d in r["derivation"]:
            lines.append(f"| {d['N']} | {d['n']} | {d['ny']} | {_f(d['derive_s'])} | {_f(d['casadi_s'])} | "
                         f"{_f(d.get('generate_s'))} | {_f(d.get('compile_O2_s', d['compile_s']))} | "
                         f"{_f(d.get('compile_O1_s'))} | {_f(d['symflex_s'])} | {_f(d.get('symflex_O1_s'))} | "
                         f"{_f(us(d.get('M_eval_O2_s')))} | {_f(us(d.get('M_eval_O1_s')))} | "
                         f"{_f(d.get('symflex_rigid_s'))} | {d['M_nodes']} | {d['h_nodes']} | {d['peer']} | "
                         f"{_f(d['peer_s'])} | {_f(d['ratio'])} |")
        g, goal = r["derivation_growth"], r["derivation_goal"]
        e = lambda k: "N^" + _f(g.get(k), "{:.2f}")
        lines += ["", f"Growth exponents in N (n = {g['n_fixed']}, fit over N >= 2): total -O2 {e('symflex_O2_s_in_N')}, "
                  f"total -O1 {e('symflex_O1_s_in_N')}; derive {e('derive_s_in_N')}, CasADi {e('casadi_s_in_N')}, "
                  f"generate {e('generate_s_in_N')}, gcc -O2 {e('compile_O2_s_in_N')}, gcc -O1 {e('compile_O1_s_in_N')}; "
                  f"M eval -O2 {e('M_eval_O2_s_in_N')}, -O1 {e('M_eval_O1_s_in_N')}; M nodes {e('M_nodes_in_N')}, "
                  f"h nodes {e('h_nodes_in_N')}; peer {e('peer_in_N')}.",
                  f"Over N >= 5 only: total -O2 {e('symflex_O2_s_in_N_tail')}, -O1 {e('symflex_O1_s_in_N_tail')}, "
                  f"gcc -O2 {e('compile_O2_s_in_N_tail')}, gcc -O1 {e('compile_O1_s_in_N_tail')}, "
                  f"M nodes {e('M_nodes_in_N_tail')}.",
                  f"At N = {g['N_fixed']}: total -O2 n^{_f(g.get('symflex_O2_s_in_n'), '{:.2f}')}, "
                  f"-O1 n^{_f(g.get('symflex_O1_s_in_n'), '{:.2f}')}, M nodes n^{_f(g.get('M_nodes_in_n'), '{:.2f}')}."]
        for level in ("O2", "O1"):
            gl = goal.get(level)
            if gl and gl["measured_s"] is not None:
                lines.append(f"Goal (10 bodies x 4 modes <= 60 s, growth <= N^2) at -{level}: "
                             f"{gl['measured_s']:.3g} s, N^{_f(gl['growth'], '{:.2f}')}, met: {gl['met']}.")
        lines.append("")
    if "simulation" in r:
        lines += ["### Simulation at equal accuracy", "",
                  "symflex s: the faster compiled integrator (dopri5: Dormand-Prince with the loop in C; idas: IDAS "
                  "over the compiled DAE; one-time gcc builds excluded); IDAS s: compiled IDAS alone; VM: IDAS over "
                  "CasADi's SX virtual machine. Exudyn's tol column is its step size.", "",
                  "| model | target err [m] | symflex s | integrator | symflex err | symflex tol | IDAS s | VM s | peer "
                  "| peer s | peer err | peer tol | ratio peer/symflex | ratio peer/IDAS | ratio peer/VM |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for s in r["simulation"]:
            lines.append(f"| {s['model']} | {s['target_err']:.0e} | {_f(s['symflex_s'])} | "
                         f"{s.get('symflex_integrator', 'idas')} | {_f(s['symflex_err'])} | "
                         f"{_f(s['symflex_tol'])} | {_f(s.get('symflex_idas_s'))} | {_f(s.get('symflex_vm_s'))} | "
                         f"{s['peer']} | {_f(s['peer_s'])} | {_f(s['peer_err'])} | "
                         f"{_f(s['peer_tol'])} | {_f(s['ratio'])} | {_f(s.get('ratio_idas'))} | "
                         f"{_f(s.get('ratio_vm'))} |")
        if r.get("simulation_symflex_compile_s"):
            lines += ["", "One-time gcc builds (excluded above): "
                      + ", ".join(f"{k} {v:.2f} s" for k, v in r["simulation_symflex_compile_s"].items()) + "."]
        lines += [""] + [f"Note: {n}" for n in r["simulation_notes"]] + [""]
    if "overhead" in r:
        lines += ["### Overhead against the C evaluation cost", "",
                  "IDAS rows: n_res residuals and n_jac iteration matrices. dopri5 rows: n_res right-hand sides "
                  "(t_res: `ode`, which holds the solve with M or the KKT matrix; t_Mh: M and h alone), plus the "
                  "projection steps and one `post` per output in the limit; C s / ratio C: the C call alone.", "",
                  "| model | symflex | tol | symflex s | steps | n_res | n_jac | t_res us | t_jac us | t_Mh us "
                  "| eval limit s | ratio | C s | ratio C |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for o in r["overhead"]:
            t_mh = o.get("t_Mh_s")
            lines.append(f"| {o['model']} | {o.get('symflex', 'VM')} | {o['tol']:.0e} | {_f(o['symflex_s'])} | "
                         f"{o.get('steps', '-')} | {o['n_res']} | {o['n_jac']} | "
                         f"{o['t_res_s'] * 1e6:.3g} | {o['t_jac_s'] * 1e6:.3g} | "
                         f"{_f(t_mh * 1e6 if t_mh else None)} | {_f(o['eval_limit_s'])} | "
                         f"{_f(o['ratio'])} | {_f(o.get('c_call_s'))} | {_f(o.get('ratio_c'))} |")
        lines.append("")
    if "integrators" in r:
        lines += ["### dopri5 and IDAS against the mode count", "",
                  "Fastest compiled run with error <= 1e-6 (tracked point as in part 2); omega_max the highest "
                  "modal frequency, h_stab = 3.3 / omega_max dopri5's stability bound; ratio = IDAS s / dopri5 s.",
                  "", "| model | modes | ny | omega_max [rad/s] | h_stab [s] | dopri5 s | steps | tol | stiff "
                  "| IDAS s | steps | tol | ratio |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for e in r["integrators"]:
            lines.append(f"| {e['model']} | {e['n']} | {e['ny']} | {_f(e['omega_max'])} | {_f(e['h_stab'])} | "
                         f"{_f(e.get('dopri5_s'))} | {e.get('dopri5_steps', '-')} | {_f(e.get('dopri5_tol'))} | "
                         f"{e.get('stiff', '-')} | {_f(e.get('idas_s'))} | {e.get('idas_steps', '-')} | "
                         f"{_f(e.get('idas_tol'))} | {_f(e.get('ratio'))} |")
        lines.append("")
    if "accuracy" in r:
        lines += ["### Accuracy against Exudyn ANCF", "",
                  "| model | quantity | modes | stiffening | ANCF el. | symflex max [m] | max diff [m] | RMS diff [m] "
                  "| max diff / max | ANCF mesh diff | ANCF step diff | (w/L)^2 bound [m] | N/P_E | N/P_E bound [m] "
                  "| N L/EA [m] |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for a in r["accuracy"]:
            lines.append(f"| {a['model']} | {a['quantity']} | {a['modes']} | {a['stiffening']} | "
                         f"{a['exudyn_elements']} | {_f(a['symflex_max'])} | {_f(a['max_diff'])} | "
                         f"{_f(a['rms_diff'])} | {_f(a['rel_max_diff'])} | {_f(a['exudyn_mesh_diff'])} | "
                         f"{_f(a['exudyn_step_diff'])} | {_f(a['bound_geometric'])} | "
                         f"{_f(a['bound_axial_force_rel'])} | {_f(a['bound_axial_force'])} | "
                         f"{_f(a['axial_stretch'])} |")
        runs = r.get("accuracy_exudyn_runs", {})
        lines += ["", "Exudyn runs: " + "; ".join(
            f"{m}: " + ", ".join(f"{k} {v['n_el']} el. x {v['n_steps']} steps {v['wall_s']:.2f} s"
                                 for k, v in d.items()) for m, d in runs.items()) + ".", ""]
    if "memory" in r:
        lines += ["### Peak memory", "",
                  "Each case in a fresh Python process; peak: ru_maxrss of that process tree from wait4 (the "
                  "largest single process: the Python process or a compiler it ran), self: the Python process "
                  "alone; baseline: an interpreter that only imports the case's modules; net = peak - baseline. "
                  "Ratios are peer MiB / symflex MiB (> 1: symflex uses less).", "",
                  "| part | case | symflex | symflex peak MiB | self MiB | baseline MiB | net MiB | s | peer "
                  "| peer peak MiB | self MiB | baseline MiB | net MiB | s | ratio peak | ratio net |",
                  "|" + "---|" * 16]
        for m in r["memory"]:
            lines.append(f"| {m['part']} | {m['case']} | {m['symflex']} | {_f(m['symflex_MiB'], '{:.0f}')} | "
                         f"{_f(m['symflex_self_MiB'], '{:.0f}')} | {_f(m['symflex_baseline_MiB'], '{:.0f}')} | "
                         f"{_f(m['symflex_net_MiB'], '{:.0f}')} | {_f(m['symflex_wall_s'])} | {m['peer']} | "
                         f"{_f(m['peer_MiB'], '{:.0f}')} | {_f(m['peer_self_MiB'], '{:.0f}')} | "
                         f"{_f(m['peer_baseline_MiB'], '{:.0f}')} | {_f(m['peer_net_MiB'], '{:.0f}')} | "
                         f"{_f(m['peer_wall_s'])} | {_f(m['ratio'])} | {_f(m['ratio_net'])} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sweeps, one tolerance in two (a few minutes)")
    parser.add_argument("--json", action="store_true", help="print the JSON result (default)")
    parser.add_argument("--markdown", action="store_true", help="print the Markdown tables")
    parser.add_argument("--repeat", type=int, default=None, help="repetitions per timing (median); default 3, quick 1")
    parser.add_argument("--only", nargs="+", choices=PARTS, default=list(PARTS), help="parts to run")
    parser.add_argument("--out", help="also write the JSON to this file (atomically)")
    parser.add_argument("--merge", help="a previous JSON: keep its parts that are not run now")
    parser.add_argument("--from", dest="from_json", metavar="FILE",
                        help="measure nothing: print the Markdown tables of a saved JSON")
    args = parser.parse_args(argv)
    if args.from_json:
        try:
            with open(args.from_json) as fh:
                saved = json.load(fh)
        except (OSError, ValueError) as exc:
            print(f"run.py: cannot read {args.from_json}: {exc}", file=sys.stderr)
            return 2
        print(markdown(saved))
        return 0
    if args.repeat is not None and args.repeat < 1:
        print("run.py: --repeat must be >= 1", file=sys.stderr)
        return 2
    repeat = args.repeat or (1 if args.quick else 3)
    result = measure(args.quick, repeat, set(args.only))
    if args.merge:
        with open(args.merge) as fh:
            old = json.load(fh)
        # A part's keys share its prefix ("simulation", "simulation_notes", ...).
        kept = {k: v for k, v in old.items()
                if any(k == p or k.startswith(p + "_") for p in PARTS if p not in args.only)}
        result = {**kept, **result, "merged_from": {p: old.get("wall_s") for p in PARTS if p not in args.only
                                                     and p in old}}
    text = json.dumps(result, indent=1, default=float)
    if args.out:
        tmp = args.out + ".tmp"
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, args.out)
    print(markdown(result) if args.markdown and not args.json else text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
