r"""Part 5: peak resident memory, symflex against its peers.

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

Cases: part 1's pipeline (derive + CasADi + generate + gcc at the default level) on the
N-link chain against Kane + PyDy (Cython) on the rigid chain; part 2's
settings at the 1e-4 target (symflex compiled C and VM, each with its
derivation, against that target's fastest peer).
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

# Part 1: the chain sizes (n = 4 modes, the goal's) at which memory is measured.
DERIVATION_N = (2, 5, 10)
DERIVATION_n = 4
# Part 2 at the 1e-4 target: symflex's tolerance and that target's fastest peer with its step count
# (the equal-accuracy rows of the last part-2 run: both runs are under 1e-4 there).
SIMULATION = {
    "double_pendulum": {"tol": 1e-4, "peer": "exudyn_ffrf", "steps": 1000},
    "slider_crank": {"tol": 1e-4, "peer": "exudyn_ancf", "steps": 1000},
}
PEER_LABELS = {"kane_pydy": "sympy.mechanics Kane + PyDy cython",
               "exudyn_ffrf": "Exudyn FFRF (ObjectFFRFreducedOrder, symflex's 3 modes)",
               "exudyn_ancf": "Exudyn ANCF (ObjectANCFCable2D, 16 el.)"}

SYMFLEX_IMPORTS = ("numpy", "scipy", "sympy", "casadi", "symflex.eom", "symflex.numeric.model",
                   "symflex.numeric.codegen", "symflex.simulate", "symflex.pipeline")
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

        derivation.symflex_pipeline(spec["N"], spec["n"], workdir, levels=("auto",), eval_m=False)
    elif kind == "kane_pydy":
        import derivation

        derivation.peer_pipeline(spec["N"], workdir)
    elif kind == "symflex_simulation":
        import simulation

        case = simulation.build_case(spec["model"])
        simulation.symflex_run(case, spec["tol"], compiled=spec["compiled"])
    elif kind == "exudyn_ffrf":
        import exudyn_ffrf

        from symflex.model import load_model
        from symflex.pipeline import flexible_invariants

        system = load_model(HERE.parent / "examples" / f"{spec['model']}.toml")
        exudyn_ffrf.double_pendulum(system, flexible_invariants(system)["link1"], spec["steps"], 201)
    elif kind == "exudyn_ancf":
        import exudyn_models

        from symflex.model import load_model

        system = load_model(HERE.parent / "examples" / f"{spec['model']}.toml")
        fn = exudyn_models.double_pendulum if spec["model"] == "double_pendulum" else exudyn_models.slider_crank
        fn(system, 16, spec["steps"], 201)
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
        _case(spec, Path(tmp))
    wall = time.perf_counter() - t0
    kib = lambda who: resource.getrusage(who).ru_maxrss  # Linux: KiB
    print(json.dumps({"wall_s": wall, "self_MiB": kib(resource.RUSAGE_SELF) / 1024,
                      "children_MiB": kib(resource.RUSAGE_CHILDREN) / 1024}))
    return 0


# Runs one case and prints its wait4 peak. It exists because a child's ru_maxrss starts at the
# resident size of the process that spawned it (Linux records the pre-exec address space's
# high-water mark): spawned from the benchmark process, which can hold hundreds of MiB after
# parts 1-4, every case would read at least that. This launcher is a bare interpreter (a few MiB),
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


def _available(kind: str) -> bool:
    import importlib.util

    need = {"kane_pydy": "pydy", "exudyn_ffrf": "exudyn", "exudyn_ancf": "exudyn"}.get(kind)
    return need is None or importlib.util.find_spec(need) is not None


def plan(derivation_N=DERIVATION_N, n=DERIVATION_n, simulation=SIMULATION) -> list[dict]:
    """The (symflex spec(s), peer spec) pairs of the run."""
    pairs = []
    for N in derivation_N:
        pairs.append({"part": "derivation", "case": f"chain N={N} n={n}",
                      "symflex": [("symflex", {"kind": "symflex_derivation", "N": N, "n": n})],
                      "peer": {"kind": "kane_pydy", "N": N}})
    for model, s in simulation.items():
        sf = [(label, {"kind": "symflex_simulation", "model": model, "tol": s["tol"], "compiled": c})
              for label, c in (("symflex compiled", True), ("symflex VM", False))]
        pairs.append({"part": "simulation", "case": f"{model} tol {s['tol']:.0e}", "symflex": sf,
                      "peer": {"kind": s["peer"], "model": model, "steps": s["steps"]}})
    return pairs


def run(pairs: list[dict] | None = None) -> list[dict]:
    """One row per symflex variant and case: raw and net peaks of symflex and the peer, ratios."""
    pairs = plan() if pairs is None else pairs
    baselines: dict[tuple, float] = {}

    def measured(spec):
        imports = IMPORTS[spec["kind"]]
        if imports not in baselines:
            baselines[imports] = peak({"kind": "baseline", "imports": list(imports)})["peak_MiB"]
        m = peak({**spec, "imports": list(imports)})
        return {**m, "baseline_MiB": baselines[imports], "net_MiB": m["peak_MiB"] - baselines[imports]}

    rows = []
    for pair in pairs:
        peer_kind = pair["peer"]["kind"]
        pr = measured(pair["peer"]) if _available(peer_kind) else None
        for label, spec in pair["symflex"]:
            sf = measured(spec)
            ratio = lambda key: (pr[key] / sf[key]) if pr and sf[key] > 0 else None
            rows.append({"part": pair["part"], "case": pair["case"], "symflex": label,
                         "symflex_MiB": sf["peak_MiB"], "symflex_baseline_MiB": sf["baseline_MiB"],
                         "symflex_net_MiB": sf["net_MiB"], "symflex_self_MiB": sf["self_MiB"],
                         "symflex_children_MiB": sf["children_MiB"], "symflex_wall_s": sf["wall_s"],
                         "peer": PEER_LABELS[peer_kind] + ("" if pr else " (not installed)"),
                         "peer_MiB": pr["peak_MiB"] if pr else None,
                         "peer_baseline_MiB": pr["baseline_MiB"] if pr else None,
                         "peer_net_MiB": pr["net_MiB"] if pr else None,
                         "peer_self_MiB": pr["self_MiB"] if pr else None,
                         "peer_children_MiB": pr["children_MiB"] if pr else None,
                         "peer_wall_s": pr["wall_s"] if pr else None,
                         "ratio": ratio("peak_MiB"), "ratio_net": ratio("net_MiB")})
    return rows


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        sys.exit(child_main(sys.argv[2]))
    print("usage: memory.py --child SPEC_JSON (run the part through run.py --only memory)", file=sys.stderr)
    sys.exit(2)
