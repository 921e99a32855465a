r"""gcc time against run time of the chain's generated C: -O1 / -O2, ``M`` whole or split.

Part 1's compile stage grows faster than the rest of the pipeline (goal 2
of ``README.md``). This script measures the two candidate fixes on the
chain of :mod:`chain` (``N`` links, ``n`` modes each):

* the optimisation level: the generated source compiled at ``-O1`` and at
  ``-O2`` (median of ``--repeat`` gcc runs), and the run time of the
  exported ``<name>_M``, ``<name>_h`` and ``<name>_energy`` per call in a
  plain C loop (:func:`derivation.eval_time`: ``dlopen``, CasADi's C API,
  every input 0.3, median of 5 batches) at both levels;
* splitting ``<name>_M``: an MX function calling ``k`` SX functions, so gcc
  compiles ``k`` smaller functions instead of one straight-line function of
  ``nodes`` SX nodes (``k = ceil(nodes / block_nodes)``), in two ways:

  - ``columns``: function ``j`` computes a block of columns of ``M``
    (sub-expressions used by several blocks are computed in each);
  - ``sequential``: ``M``'s own instruction sequence cut into ``k``
    consecutive segments; the work-vector values live across a cut are
    passed from one segment to the next (no work repeated, same operations
    in the same order, so the result is bit for bit the same).

  The energy calls the split ``M`` as it calls the whole one
  (:func:`symflex.numeric.model._energy_function`).

Levels: ``O1``, ``O2`` and ``O1v`` (``-O1 -ftree-vectorize``, what
``compile_shared`` uses for a source with a very long function).
``--time-report`` prints the passes gcc spends most time in
(``-ftime-report``) for every source and level::

    python benchmarks/compile_levels.py --N 5 8 10 --split none columns sequential --repeat 3
    python benchmarks/compile_levels.py --N 5 8 10 --split none --levels O1 O2 O1v
    python benchmarks/compile_levels.py --N 10 --time-report --json /tmp/levels.json
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _env  # noqa: F401  (single-threaded BLAS before numpy)
import casadi as ca

from chain import flexible_chain
from derivation import OPT_FLAGS, eval_time
from symflex.numeric.codegen import LARGE_FUNCTION_FLAGS

#: The levels compared: derivation's -O2 and -O1, and ``O1v``, the flags ``compile_shared`` uses
#: for a source with a very long function (``-O1 -ftree-vectorize``).
LEVEL_FLAGS = {**OPT_FLAGS, "O1v": (*LARGE_FUNCTION_FLAGS, *OPT_FLAGS["O2"][1:])}

#: The exported functions timed in the C loop (suffixes of ``<name>_...``).
TIMED = ("M", "h", "energy")


def _mx_inputs(f: ca.Function) -> list:
    return [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]


def column_split(M_fn: ca.Function, k: int) -> tuple[ca.Function, list[ca.Function]]:
    """``M_fn`` as an MX function calling ``k`` SX functions, each a block of columns.

    Returns
    -------
    (casadi.Function, list of casadi.Function)
        The wrapper (same name, inputs and output as ``M_fn``) and the blocks.
    """
    args = M_fn.sx_in()
    M = M_fn.call(args)[0]
    bounds = [round(M.shape[1] * i / k) for i in range(k + 1)]
    blocks = [ca.Function(f"{M_fn.name()}_cols{j}", args, [M[:, a:b]])
              for j, (a, b) in enumerate(zip(bounds, bounds[1:]))]
    mx = _mx_inputs(M_fn)
    out = ca.horzcat(*[b(*mx) for b in blocks])
    return ca.Function(M_fn.name(), mx, [out], M_fn.name_in(), M_fn.name_out()), blocks


def _reads(f: ca.Function, i: int) -> list[int]:
    """Work-vector slots instruction ``i`` reads (inputs and constants read none)."""
    if f.instruction_id(i) in (ca.OP_INPUT, ca.OP_CONST, ca.OP_PARAMETER):
        return []
    return list(f.instruction_input(i))


def live_slots(f: ca.Function, cuts: list[int]) -> list[list[int]]:
    """Work-vector slots of SX function ``f`` live just before each instruction index of ``cuts``.

    A slot is live at a cut when an instruction at or after the cut reads it
    before any instruction at or after the cut writes it.
    """
    at_cut: dict[int, list[int]] = {}
    live: set[int] = set()
    # One backward pass: live before i = (live after i - slot written by i) | slots read by i.
    wanted = set(cuts)
    for i in range(f.n_instructions() - 1, -1, -1):
        if f.instruction_id(i) != ca.OP_OUTPUT:
            live.discard(f.instruction_output(i)[0])
        live.update(_reads(f, i))
        if i in wanted:
            at_cut[i] = sorted(live)
    return [at_cut.get(c, []) for c in cuts]


def sequential_split(M_fn: ca.Function, k: int) -> tuple[ca.Function, list[ca.Function]]:
    """``M_fn``'s instruction sequence cut into ``k`` SX functions chained by an MX wrapper.

    Segment ``s`` takes the original inputs and the values live across its
    first cut, replays its instructions and returns the values live across
    its last cut and the output nonzeros it writes.

    Returns
    -------
    (casadi.Function, list of casadi.Function)
        The wrapper (same name, inputs and output as ``M_fn``) and the segments.
    """
    n = M_fn.n_instructions()
    cuts = [round(n * i / k) for i in range(1, k)]
    lives = live_slots(M_fn, cuts)
    bounds = [0, *cuts, n]
    live_in, live_out = [[], *lives], [*lives, []]
    sx_in = M_fn.sx_in()
    mx = _mx_inputs(M_fn)
    carried, pieces, where, segments = ca.MX(0, 1), [], [], []
    for s in range(k):
        carried_sx = ca.SX.sym("w", len(live_in[s]))
        work = {slot: carried_sx[j] for j, slot in enumerate(live_in[s])}
        values, nz = [], []
        for i in range(bounds[s], bounds[s + 1]):
            op, a, o = M_fn.instruction_id(i), M_fn.instruction_input(i), M_fn.instruction_output(i)
            if op == ca.OP_INPUT:
                work[o[0]] = sx_in[a[0]].nz[a[1]]
            elif op == ca.OP_CONST:
                work[o[0]] = ca.SX(M_fn.instruction_constant(i))
            elif op == ca.OP_OUTPUT:
                values.append(work[a[0]])
                nz.append(o[1])
            elif len(a) == 1:
                work[o[0]] = ca.SX.unary(op, work[a[0]])
            elif len(a) == 2:
                work[o[0]] = ca.SX.binary(op, work[a[0]], work[a[1]])
            else:
                raise ValueError(f"instruction {i} of {M_fn.name()}: operation {op} not supported")
        out_live = ca.vertcat(*[work[slot] for slot in live_out[s]]) if live_out[s] else ca.SX(0, 1)
        seg = ca.Function(f"{M_fn.name()}_seg{s}", [*sx_in, carried_sx],
                          [out_live, ca.vertcat(*values) if values else ca.SX(0, 1)])
        segments.append(seg)
        carried, piece = seg(*mx, carried)
        pieces.append(piece)
        where += nz
    position = [0] * M_fn.nnz_out(0)
    for j, k_nz in enumerate(where):
        position[k_nz] = j
    if sorted(where) != list(range(M_fn.nnz_out(0))):
        raise ValueError(f"{M_fn.name()}: output nonzeros not written exactly once")
    out = ca.MX(M_fn.sparsity_out(0), ca.vertcat(*pieces)[position])
    return ca.Function(M_fn.name(), mx, [out], M_fn.name_in(), M_fn.name_out()), segments


SPLITTERS = {"columns": column_split, "sequential": sequential_split}


def chain_functions(N: int, n: int):
    """The chain's CasADi model and its exported functions (``model_functions``)."""
    from symflex.eom import derive
    from symflex.numeric.model import casadi_model, model_functions

    cm = casadi_model(derive(flexible_chain(N, n)))
    return cm, model_functions(cm)


def split_functions(cm, fns: list, split: str, block_nodes: int) -> tuple[list, int, list[int]]:
    """``fns`` with ``M`` replaced by its ``split`` version and the energy calling it.

    Returns
    -------
    (functions, k, nodes per part)
    """
    from symflex.numeric.model import _energy_function

    M_fn = fns[0]
    if split == "none":
        return fns, 1, [int(M_fn.n_nodes())]
    k = max(1, math.ceil(M_fn.n_nodes() / block_nodes))
    M_split, parts = SPLITTERS[split](M_fn, k)
    return [M_split, fns[1], _energy_function(cm, M_split), *fns[3:]], k, [int(p.n_nodes()) for p in parts]


def gcc_seconds(c_path: Path, so_path: Path, flags, repeat: int) -> float:
    """Median wall time of ``compile_shared(c_path, so_path, flags)`` over ``repeat`` runs."""
    from symflex.numeric.codegen import compile_shared

    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        compile_shared(c_path, so_path, flags=flags)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def time_report(c_path: Path, flags, top: int = 8) -> list[tuple[str, float]]:
    """The ``top`` passes of gcc's ``-ftime-report`` by user time (seconds), the total first."""
    with tempfile.TemporaryDirectory(prefix="symflex-ftime-") as tmp:
        proc = subprocess.run(["gcc", *flags, "-ftime-report", str(c_path), "-o", str(Path(tmp) / "x.so"), "-lm"],
                              capture_output=True, text=True, check=True)
    rows = []
    for line in proc.stderr.splitlines():
        m = re.match(r"^ (\S[^:]*?)\s*:\s*([0-9.]+)\s*\(", line)
        if m and not m.group(1).startswith("phase "):
            rows.append((m.group(1), float(m.group(2))))
    return sorted(rows, key=lambda r: -r[1])[:top]


def measure(N: int, n: int, split: str, workdir: Path, *, repeat: int = 3, levels=("O1", "O2"),
            block_nodes: int = 5000, report: bool = False, fns=None) -> dict:
    """gcc seconds per level and microseconds per call of ``M, h, energy`` per level, for one split."""
    from symflex.numeric.codegen import generate_c

    cm, base = fns or chain_functions(N, n)
    funcs, k, part_nodes = split_functions(cm, base, split, block_nodes)
    stem = f"chain{N}x{n}"
    folder = workdir / f"{stem}_{split}"
    code = generate_c(funcs, folder, name=stem)
    row = {"N": N, "n": n, "split": split, "k": k, "M_nodes": int(base[0].n_nodes()),
           "part_nodes": part_nodes, "c_bytes": code.c_path.stat().st_size}
    for level in levels:
        so = folder / f"{stem}_{level}.so"
        row[f"gcc_{level}_s"] = gcc_seconds(code.c_path, so, LEVEL_FLAGS[level], repeat)
        for fn in TIMED:
            # The median of 3 runs of the loop: one run is already a median of 5 batches.
            row[f"{fn}_{level}_us"] = 1e6 * statistics.median(
                eval_time(so, f"{stem}_{fn}", workdir) for _ in range(3))
        if report:
            row[f"ftime_{level}"] = time_report(code.c_path, LEVEL_FLAGS[level])
    return row


def table(rows: list[dict], levels=("O1", "O2")) -> str:
    """Markdown table of :func:`measure` rows."""
    head = ["N", "split", "k", "parts nodes", "C kB"] + [f"gcc -{lv} s" for lv in levels] + \
        [f"{fn} -{lv} us" for fn in TIMED for lv in levels]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["N"]), r["split"], str(r["k"]), "+".join(map(str, r["part_nodes"])),
                 f"{r['c_bytes'] / 1e3:.0f}"]
        cells += [f"{r[f'gcc_{lv}_s']:.2f}" for lv in levels]
        cells += [f"{r[f'{fn}_{lv}_us']:.3g}" for fn in TIMED for lv in levels]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--N", type=int, nargs="+", default=[5, 8, 10], help="chain lengths (default 5 8 10)")
    ap.add_argument("--n", type=int, default=4, help="modes per link (default 4)")
    ap.add_argument("--split", nargs="+", default=["none", "columns", "sequential"],
                    choices=["none", *SPLITTERS], help="ways of building M (default all)")
    ap.add_argument("--levels", nargs="+", default=["O1", "O2"], choices=list(LEVEL_FLAGS),
                    help="optimisation levels (default O1 O2)")
    ap.add_argument("--block-nodes", type=int, default=5000, help="SX nodes per part: k = ceil(nodes / this)")
    ap.add_argument("--repeat", type=int, default=3, help="gcc runs per source and level (median)")
    ap.add_argument("--time-report", action="store_true", help="also record gcc -ftime-report's top passes")
    ap.add_argument("--json", type=Path, help="write the rows to this file")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="symflex-levels-") as tmp:
        for N in args.N:
            fns = chain_functions(N, args.n)
            for split in args.split:
                row = measure(N, args.n, split, Path(tmp), repeat=args.repeat, levels=tuple(args.levels),
                              block_nodes=args.block_nodes, report=args.time_report, fns=fns)
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(f"load average after the run: {' '.join(load)}")
    print(table(rows, tuple(args.levels)))
    if args.time_report:
        for r in rows:
            for lv in args.levels:
                print(f"\nN = {r['N']}, {r['split']}, -{lv}: " +
                      ", ".join(f"{name} {s:.2f}" for name, s in r[f"ftime_{lv}"]))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
