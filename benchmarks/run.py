"""Run the symflex benchmark suite against its peers; print JSON or Markdown tables.

Usage::

    python benchmarks/run.py --out benchmarks/last_run.json   # the whole suite, the saved result
    python benchmarks/run.py --quick --markdown                # small sweeps, tables only
    python benchmarks/run.py --only simulation overhead        # some parts
    python benchmarks/run.py --from benchmarks/last_run.json   # the tables of a saved run, measuring nothing

Parts (in this order): ``derivation`` (derive / CasADi / C compile of the
N-link chain, vs Kane + PyDy), ``simulation`` (speed at equal accuracy, vs
lambdify + solve_ivp, Exudyn ANCF and Exudyn FFRF), ``overhead`` (wall time
vs the pure C evaluation cost; runs ``simulation`` first), ``integrators``
(dopri5 vs IDAS as the mode count grows), ``accuracy`` (converged symflex vs
Exudyn's nonlinear ANCF beams), ``fe_frame`` (an FE space truss on a hinge
vs Exudyn's ``ObjectFFRFreducedOrder`` with the same K, M and interface
conditions), ``memory`` (peak resident memory of the
derivation and simulation cases, each in a fresh process, vs the peers),
``stiffened`` (the geometrically stiffened link against the linear one at
1..16 modes: build, C size, gcc, the 1 s run on compiled IDAS and the VM),
``stiffened_ancf`` (the stiffened double pendulum vs Exudyn ANCF at equal
accuracy against a converged ANCF run: simulation and one-time build times).
The peers come with the ``bench`` extra (``pip install -e ".[bench]"``); a
peer that is not installed is recorded as skipped with the reason. A part
that fails is recorded with its error, the others still run, and the exit
status is 1.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import sys
import tempfile
import time
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _env  # noqa: E402  (sets the BLAS thread variables before numpy is imported)

PARTS = ("derivation", "simulation", "overhead", "integrators", "accuracy", "fe_frame", "memory", "stiffened",
         "stiffened_ancf")
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "last_run.json")


def _derivation(out, quick, repeat, options):
    import derivation

    d = derivation.run(quick, repeat, options.get("derivation_sweeps"))
    out["derivation"], out["derivation_growth"] = d["rows"], d["growth"]
    if d.get("simulation"):
        out["derivation_simulation"] = d["simulation"]
    if d["peer_note"]:
        out["skipped"]["derivation peer"] = d["peer_note"]


def _simulation(out, quick, repeat, options):
    import simulation

    sim = options["_simulation"] = simulation.run(quick, repeat)
    out["simulation"], out["simulation_ladders"] = sim["rows"], sim["ladders"]
    out["simulation_reference_tol"] = sim["reference_tol"]
    out["simulation_symflex_compile_s"] = sim["symflex_compile_s"]
    out["simulation_exudyn_reference"] = sim["exudyn_reference"]
    out["skipped"].update({f"simulation peer {k}": v for k, v in sim["skipped"].items()})


def _overhead(out, quick, repeat, options):
    import overhead

    if "_simulation" not in options:
        _simulation(out, quick, repeat, options)
    out["overhead"] = overhead.run(options["_simulation"])


def _integrators(out, quick, repeat, options):
    import integrators

    rows = integrators.run(quick, repeat)
    out["integrators"], out["integrators_ladders"] = integrators.summary_rows(rows), rows


def _accuracy(out, quick, repeat, options):
    import accuracy

    a = accuracy.run(quick)
    if "skipped" in a:
        out["skipped"]["accuracy"] = a["skipped"]
        return
    out["accuracy"], out["accuracy_exudyn_runs"] = a["rows"], a["exudyn"]
    out["accuracy_symflex_reltol"] = a["symflex_reltol"]


def _fe_frame(out, quick, repeat, options):
    import fe_frame

    f = fe_frame.run(quick)
    if "skipped" in f:
        out["skipped"]["fe_frame"] = f["skipped"]
        return
    out["fe_frame"] = f


def _memory(out, quick, repeat, options):
    import memory

    out["memory"] = memory.run(options.get("memory_pairs"))


def _stiffened(out, quick, repeat, options):
    import stiffened

    out["stiffened"] = stiffened.run(quick, repeat, options.get("stiffened_plan"))


def _stiffened_ancf(out, quick, repeat, options):
    import stiffened_ancf

    a = stiffened_ancf.run(quick, repeat, options.get("stiffened_ancf_plan"))
    if "skipped" in a:
        out["skipped"]["stiffened_ancf"] = a["skipped"]
        return
    out["stiffened_ancf"] = a


@contextlib.contextmanager
def _environ(name: str, value: str):
    """``os.environ[name] = value`` for the duration of the block."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


RUNNERS = {"derivation": _derivation, "simulation": _simulation, "overhead": _overhead,
           "integrators": _integrators, "accuracy": _accuracy, "fe_frame": _fe_frame,
           "memory": _memory, "stiffened": _stiffened, "stiffened_ancf": _stiffened_ancf}


def measure(quick: bool, repeat: int, parts, derivation_sweeps: dict | None = None,
            memory_pairs: list | None = None, plans: dict | None = None) -> dict:
    """All requested parts, with the environment, the wall time of each part and of the run.

    ``derivation_sweeps`` overrides the chain sweeps of the derivation part
    (see :func:`derivation.run`), ``memory_pairs`` the cases of the memory
    part (see :func:`memory.plan`), ``plans`` those of the stiffened parts
    (keys ``stiffened_plan``, ``stiffened_ancf_plan``; see their ``run``). A part that raises is recorded in
    ``failed`` (its error and traceback) and the others still run.
    """
    with open("/proc/loadavg") as fh:
        load_start = [float(v) for v in fh.read().split()[:3]]
    out = {"environment": _env.environment(), "quick": quick, "repeat": repeat,
           "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "load_average_at_start": load_start, "parts": [p for p in PARTS if p in parts],
           "part_s": {}, "skipped": {}, "failed": {}}
    options = {"derivation_sweeps": derivation_sweeps, "memory_pairs": memory_pairs, **(plans or {})}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="symflex-bench-cache-") as cache, _environ("SYMFLEX_CACHE", cache):
        # An empty library cache: the one-time gcc builds of the compiled integrators are measured, and no
        # library of an earlier checkout is run.
        for part in out["parts"]:
            t0 = time.perf_counter()
            try:
                RUNNERS[part](out, quick, repeat, options)
            except Exception as exc:   # record and go on: one broken part must not lose the others' results
                out["failed"][part] = f"{type(exc).__name__}: {exc}"
                traceback.print_exc(file=sys.stderr)
            out["part_s"][part] = time.perf_counter() - t0
    out["wall_s"] = time.perf_counter() - start
    with open("/proc/loadavg") as fh:
        out["load_average_at_end"] = [float(v) for v in fh.read().split()[:3]]
    return out


def markdown(r: dict) -> str:
    """The Markdown tables of a result (those of benchmarks/README.md)."""
    import accuracy
    import derivation
    import fe_frame
    import integrators
    import memory
    import overhead
    import simulation
    import stiffened
    import stiffened_ancf

    env = r["environment"]
    lines = [f"Measured {r.get('started', '')} with python {env['python']}, "
             + ", ".join(f"{k} {v}" for k, v in env["versions"].items())
             + f"; {env['cpus']} CPUs, BLAS threads 1; {env['gcc']}; repeat {r['repeat']}"
             + ("; quick mode" if r["quick"] else "") + f"; total {r['wall_s']:.0f} s"
             + (f"; load average {r['load_average_at_start'][0]:.1f} at the start, "
                f"{r['load_average_at_end'][0]:.1f} at the end" if "load_average_at_end" in r else "") + ".", ""]
    sections = (("derivation", "Derivation scale", lambda: derivation.markdown(r["derivation"], r["derivation_growth"],
                                                                              r.get("derivation_simulation"))),
                ("simulation", "Simulation at equal accuracy", lambda: simulation.markdown(r["simulation"])),
                ("overhead", "Overhead against the C evaluation cost", lambda: overhead.markdown(r["overhead"])),
                ("integrators", "dopri5 and IDAS against the mode count",
                 lambda: integrators.markdown(r["integrators"])),
                ("accuracy", "Accuracy against Exudyn ANCF", lambda: accuracy.markdown(r["accuracy"])),
                ("fe_frame", "An FE space frame against Exudyn's ObjectFFRFreducedOrder",
                 lambda: fe_frame.markdown(r["fe_frame"])),
                ("memory", "Peak memory", lambda: memory.markdown(r["memory"])),
                ("stiffened", "Stiffened link against the linear one",
                 lambda: stiffened.markdown(r["stiffened"])),
                ("stiffened_ancf", "Stiffened double pendulum against Exudyn ANCF at equal accuracy",
                 lambda: stiffened_ancf.markdown(r["stiffened_ancf"])))
    for key, title, table in sections:
        if key in r:
            lines += [f"### {title}", "", *table(), ""]
    for what, why in r.get("skipped", {}).items():
        lines.append(f"Skipped: {what}: {why}.")
    for part, error in r.get("failed", {}).items():
        lines.append(f"Failed: {part}: {error}")
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sweeps, every other tolerance (minutes)")
    parser.add_argument("--json", action="store_true", help="print the JSON result (the default)")
    parser.add_argument("--markdown", action="store_true", help="print the Markdown tables instead of the JSON")
    parser.add_argument("--repeat", type=int, default=None, help="runs per timing (median); default 3, quick 1")
    parser.add_argument("--only", nargs="+", choices=PARTS, default=list(PARTS), help="the parts to run")
    parser.add_argument("--out", help=f"also write the JSON to this file, atomically (the suite's: {DEFAULT_OUT})")
    parser.add_argument("--from", dest="from_json", metavar="FILE",
                        help="measure nothing: print the Markdown tables of a saved JSON")
    args = parser.parse_args(argv)
    if args.from_json:
        try:
            with open(args.from_json) as fh:
                saved = json.load(fh)
        except (OSError, ValueError) as exc:
            print(f"run.py: {args.from_json}: cannot read it: {exc} (fix: give a file written by run.py --out)",
                  file=sys.stderr)
            return 2
        print(markdown(saved), end="")
        return 0
    if args.repeat is not None and args.repeat < 1:
        print(f"run.py: --repeat: {args.repeat} is not >= 1 (fix: give 1 or more)", file=sys.stderr)
        return 2
    repeat = args.repeat or (1 if args.quick else 3)
    result = measure(args.quick, repeat, set(args.only))
    result["command"] = " ".join(["python benchmarks/run.py", *(argv if argv is not None else sys.argv[1:])])
    text = json.dumps(result, indent=1, default=float)
    if args.out:
        from symflex.atomic import write_text

        write_text(args.out, text + "\n")
    print(markdown(result) if args.markdown else text, end="" if args.markdown else "\n")
    return 1 if result["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
