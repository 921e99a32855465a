r"""Part 6: peak resident memory, symflex against its peers.

Every case runs in a fresh Python process (``python benchmarks/memory.py
--child SPEC``), so no case inherits another's heap or caches. Its peak
resident set size is the ``ru_maxrss`` that :func:`os.wait4` returns for
that child: the largest resident set of the child *or* of any process it
waited for (gcc, PyDy's Cython build), not a sum. The child is spawned by a
bare launcher interpreter (:data:`LAUNCHER`), not by the benchmark process,
because a child's ``ru_maxrss`` starts at its spawner's resident size.
``resource.getrusage(RUSAGE_CHILDREN)`` would give the same number for the
first child only: it is the running maximum over *all* children, so for
cases run one after the other it can only grow; ``wait4`` gives each
child's own.

The baseline of a case is the peak of an interpreter that only imports the
modules the case imports (measured the same way), so

.. math:: \text{net} = \text{peak} - \text{baseline},\qquad
          \text{ratio} = \frac{\text{peer MiB}}{\text{symflex MiB}}

for the raw peaks and for the net ones (> 1: symflex uses less).

Cases: part 1's pipeline (build + CasADi + generate + gcc at the default
flags) on the N-link chain against Kane + PyDy (Cython) on the rigid chain;
part 2's settings at the 1e-4 target (symflex compiled IDAS and IDAS over
the VM, each with its derivation, against both Exudyn peers at the step
count that meets the target).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# Part 1: the chain sizes (n = 4 modes) at which memory is measured.
DERIVATION_N = (2, 5, 10)
DERIVATION_n = 4
# Part 2 at the 1e-4 target: symflex's compiled IDAS and IDAS over the VM at reltol 1e-4 (both under 1e-4
# there), against each Exudyn peer at the step count that meets 1e-4 (part 2's ladders).
SIMULATION_TOL = 1e-4
SIMULATION_PEERS = {"double_pendulum": {"exudyn_ffrf": 1000, "exudyn_ancf": 1000},
                    "slider_crank": {"exudyn_ffrf": 800, "exudyn_ancf": 1000}}
PEER_LABELS = {"kane_pydy": "sympy.mechanics Kane + PyDy cython",
               "exudyn_ffrf": "Exudyn FFRF (ObjectFFRFreducedOrder, symflex's 3 modes)",
               "exudyn_ancf": "Exudyn ANCF (ObjectANCFCable2D, 16 el.)"}

SYMFLEX_IMPORTS = ("numpy", "scipy", "sympy", "casadi", "symflex.build", "symflex.numeric.codegen",
                   "symflex.simulate")
# What each case kind imports (the baseline of the case imports exactly these).
IMPORTS = {
    "symflex_derivation": SYMFLEX_IMPORTS,
    "kane_pydy": ("numpy", "sympy", "sympy.physics.mechanics", "pydy.codegen.ode_function_generators"),
    "symflex_simulation": SYMFLEX_IMPORTS,
    "exudyn_ffrf": ("numpy", "scipy", "sympy", "symflex.pipeline", "exudyn"),
    "exudyn_ancf": ("numpy", "symflex.model", "exudyn"),
}


def _case(spec: dict, workdir: Path) -> None:
    """Run one case in this (child) process; the parent measures the peak."""
    kind = spec["kind"]
    if kind == "symflex_derivation":
        import derivation

        derivation.symflex_pipeline(spec["N"], spec["n"], workdir, time_calls=False)
    elif kind == "kane_pydy":
        import derivation

        derivation.peer_pipeline(spec["N"], workdir)
    elif kind == "symflex_simulation":
        import simulation

        case = simulation.build_case(spec["model"])
        simulation.symflex_run(case, spec["tol"], compiled=spec["compiled"])
    elif kind == "exudyn_ffrf":
        import exudyn_ffrf
        import simulation

        from symflex.model import load_model
        from symflex.pipeline import flexible_invariants

        # The peer needs symflex's mode set of the body only (its BodyData), not symflex's equations.
        system = load_model(HERE.parent / "examples" / f"{spec['model']}.toml")
        body = simulation.TRACKED[spec["model"]][0]
        getattr(exudyn_ffrf, spec["model"])(system, flexible_invariants(system)[body], spec["steps"], 201)
    elif kind == "exudyn_ancf":
        import exudyn_models

        from symflex.model import load_model

        system = load_model(HERE.parent / "examples" / f"{spec['model']}.toml")
        getattr(exudyn_models, spec["model"])(system, 16, spec["steps"], 201)
    elif kind != "baseline":
        raise ValueError(f"unknown memory case kind {kind!r}")


def child_main(spec_json: str) -> int:
    """Child entry: import, run the case, print one JSON line (wall time, own and children's peaks)."""
    import importlib
    import resource

    sys.path.insert(0, str(HERE))
    import _env  # noqa: F401  (BLAS threads to 1 before numpy)

    spec = json.loads(spec_json)
    for mod in spec["imports"]:
        importlib.import_module(mod)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="symflex-mem-") as tmp:
        # An empty library cache: a compiled case runs gcc, as a first run does.
        os.environ["SYMFLEX_CACHE"] = str(Path(tmp) / "cache")
        _case(spec, Path(tmp))
    wall = time.perf_counter() - t0
    kib = lambda who: resource.getrusage(who).ru_maxrss  # Linux: KiB
    print(json.dumps({"wall_s": wall, "self_MiB": kib(resource.RUSAGE_SELF) / 1024,
                      "children_MiB": kib(resource.RUSAGE_CHILDREN) / 1024}))
    return 0


# Runs one case and prints its wait4 peak. It exists because a child's ru_maxrss starts at the
# resident size of the process that spawned it (Linux records the pre-exec address space's
# high-water mark): spawned from the benchmark process, which can hold hundreds of MiB after
# the other parts, every case would read at least that. This launcher is a bare interpreter (a few MiB),
# so the cases it spawns start from its size, far below any case's imports.
LAUNCHER = r"""
import json, os, subprocess, sys
proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.PIPE)
out = proc.stdout.read()
proc.stdout.close()
_, status, usage = os.wait4(proc.pid, 0)
proc.returncode = os.waitstatus_to_exitcode(status)
print(json.dumps({"rc": proc.returncode, "maxrss_KiB": usage.ru_maxrss, "out": out.decode()}))
"""


def peak(spec: dict) -> dict:
    """Run ``spec`` in a fresh interpreter; its peak RSS in MiB (``wait4``, via :data:`LAUNCHER`)."""
    cmd = [sys.executable, "-S", "-c", LAUNCHER, sys.executable, str(HERE / "memory.py"), "--child",
           json.dumps(spec)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
    try:
        launched = json.loads(done.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        launched = {"rc": done.returncode or 1}
    if done.returncode != 0 or launched["rc"] != 0:
        tail = done.stderr.strip().splitlines()[-1:]
        raise RuntimeError(f"memory case {spec['kind']} failed: {' '.join(tail)}")
    report = json.loads(launched["out"].strip().splitlines()[-1])
    return {"peak_MiB": launched["maxrss_KiB"] / 1024, **report}


def _missing(kind: str) -> str | None:
    """Why a peer kind cannot run here (None: it can)."""
    import importlib.util

    need = {"kane_pydy": "pydy", "exudyn_ffrf": "exudyn", "exudyn_ancf": "exudyn"}.get(kind)
    return None if need is None or importlib.util.find_spec(need) is not None else f"{need} not installed"


def plan(derivation_N=DERIVATION_N, n=DERIVATION_n, peers=SIMULATION_PEERS, tol=SIMULATION_TOL) -> list[dict]:
    """The (symflex spec(s), peer spec) pairs of the run."""
    pairs = []
    for N in derivation_N:
        pairs.append({"part": "derivation", "case": f"chain N={N} n={n}",
                      "symflex": [("symflex", {"kind": "symflex_derivation", "N": N, "n": n})],
                      "peer": {"kind": "kane_pydy", "N": N}})
    for model, by_peer in peers.items():
        sf = [(label, {"kind": "symflex_simulation", "model": model, "tol": tol, "compiled": c})
              for label, c in (("symflex compiled", True), ("symflex VM", False))]
        for peer, steps in by_peer.items():
            pairs.append({"part": "simulation", "case": f"{model} tol {tol:.0e}", "symflex": sf,
                          "peer": {"kind": peer, "model": model, "steps": steps}})
    return pairs


def run(pairs: list[dict] | None = None) -> list[dict]:
    """One row per symflex variant and case: raw and net peaks of symflex and the peer, ratios."""
    pairs = plan() if pairs is None else pairs
    baselines: dict[tuple, float] = {}
    done: dict[str, dict] = {}

    def measured(spec):
        key = json.dumps(spec, sort_keys=True)
        if key not in done:       # a symflex case shared by several peers is measured once
            imports = IMPORTS[spec["kind"]]
            if imports not in baselines:
                baselines[imports] = peak({"kind": "baseline", "imports": list(imports)})["peak_MiB"]
            m = peak({**spec, "imports": list(imports)})
            done[key] = {**m, "baseline_MiB": baselines[imports], "net_MiB": m["peak_MiB"] - baselines[imports]}
        return done[key]

    rows = []
    for pair in pairs:
        peer_kind = pair["peer"]["kind"]
        skipped = _missing(peer_kind)
        pr = None if skipped else measured(pair["peer"])
        for label, spec in pair["symflex"]:
            sf = measured(spec)
            ratio = lambda key: (pr[key] / sf[key]) if pr and sf[key] > 0 else None
            rows.append({"part": pair["part"], "case": pair["case"], "symflex": label,
                         "symflex_MiB": sf["peak_MiB"], "symflex_baseline_MiB": sf["baseline_MiB"],
                         "symflex_net_MiB": sf["net_MiB"], "symflex_self_MiB": sf["self_MiB"],
                         "symflex_children_MiB": sf["children_MiB"], "symflex_wall_s": sf["wall_s"],
                         "peer": PEER_LABELS[peer_kind], "peer_skipped": skipped,
                         "peer_steps": pair["peer"].get("steps"),
                         "peer_MiB": pr["peak_MiB"] if pr else None,
                         "peer_baseline_MiB": pr["baseline_MiB"] if pr else None,
                         "peer_net_MiB": pr["net_MiB"] if pr else None,
                         "peer_self_MiB": pr["self_MiB"] if pr else None,
                         "peer_children_MiB": pr["children_MiB"] if pr else None,
                         "peer_wall_s": pr["wall_s"] if pr else None,
                         "ratio": ratio("peak_MiB"), "ratio_net": ratio("net_MiB")})
    return rows


def _g(v, fmt="{:.0f}") -> str:
    from _env import cell
    return cell(v, fmt)


def markdown(rows: list[dict]) -> list[str]:
    """The memory table: peaks and net peaks in MiB, ratios peer / symflex."""
    out = ["| part | case | symflex | symflex peak MiB | net MiB | peer | peer peak MiB | net MiB "
           "| peer / symflex peak | peer / symflex net |", "|" + "---|" * 10]
    for m in rows:
        peer = m["peer"] + (f", {m['peer_steps']} steps" if m.get("peer_steps") else "") \
            + (f" ({m['peer_skipped']})" if m.get("peer_skipped") else "")
        out.append(f"| {m['part']} | {m['case']} | {m['symflex']} | {_g(m['symflex_MiB'])} | "
                   f"{_g(m['symflex_net_MiB'])} | {peer} | {_g(m['peer_MiB'])} | {_g(m['peer_net_MiB'])} | "
                   f"{_g(m['ratio'], '{:.3g}')} | {_g(m['ratio_net'], '{:.3g}')} |")
    return out


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        sys.exit(child_main(sys.argv[2]))
    print("usage: memory.py --child SPEC_JSON (run the part through run.py --only memory)", file=sys.stderr)
    sys.exit(2)
