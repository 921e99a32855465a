"""``symflex bcs MODEL.toml``: the topology and the chosen boundary conditions.

Prints the spanning tree, the cut joints, the loops and, per flexible body
and deformation kind, the condition at each point with its reason and the
reference frame it implies. ``--json`` prints one JSON document instead::

    {"model": ..., "source": ..., "tree": [...], "cut_joints": [...], "loops": [...],
     "branches": [...], "bodies": [{"name": ..., "ends": [{"point", "x", "joint", "kind", "bc",
     "reason", "overridden", "rule"}], "frame": {kind: frame}, "warnings": [...]}]}

An FE body's entry has ``"type": "fe"``, ``"structure"``, ``"frame"`` (one
word), ``"rigid_modes"`` and ``"interfaces"``: per point ``{"point",
"position", "nodes", "joint", "held", "bc", "reason", "overridden", "rule"}``
with ``held`` the master directions (body axes) its modes hold.
"""

from __future__ import annotations

import argparse
import json
import warnings

from symflex.boundary import BoundaryChoice, BoundaryWarning, FEBoundary, choose
from symflex.model import DeformationKind, load_model
from symflex.topology import Topology, analyse


def register(subparsers) -> None:
    """Add the ``bcs`` subcommand."""
    p = subparsers.add_parser("bcs", help="show the topology and the boundary conditions the rule chooses",
                              description=__doc__.splitlines()[0])
    p.add_argument("model", help="model file (TOML, see docs/model_file.md)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--all-kinds", action="store_true",
                   help="decide every deformation kind, not only those with modes requested")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    system = load_model(args.model)
    topology = analyse(system)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundaryWarning)  # printed below from the result instead
        choice = choose(system, topology, kinds=tuple(DeformationKind) if args.all_kinds else None)
    print(json.dumps(as_dict(choice), indent=2) if args.json else as_text(choice))
    return 0


def as_dict(choice: BoundaryChoice) -> dict:
    """The JSON document of a choice."""
    topo = choice.topology
    return {
        "model": topo.system.name,
        "source": topo.system.source,
        "tree": [{"joint": t.joint, "parent": t.parent, "child": t.child, "reversed": t.reversed}
                 for t in topo.tree],
        "cut_joints": list(topo.cut_joints),
        "loops": [{"cut_joint": lp.cut_joint, "joints": list(lp.joints), "bodies": list(lp.bodies)}
                  for lp in topo.loops],
        "branches": [{"body": r.body, "branch_of": r.branch_of} for r in topo.roles if r.is_branch],
        "bodies": [fe_dict(b) if isinstance(b, FEBoundary) else {
            "name": b.body,
            "type": "beam",
            "ends": [{"point": e.point, "x": e.x, "joint": e.joint, "kind": e.kind.value, "bc": e.bc.value,
                      "reason": e.reason, "overridden": e.overridden, "rule": e.rule.value} for e in b.ends],
            "frame": {k.value: f.value for k, f in b.frames},
            "warnings": list(b.warnings),
        } for b in choice.bodies],
    }


def fe_dict(b: FEBoundary) -> dict:
    """The JSON entry of an FE body's interface conditions."""
    return {"name": b.body, "type": "fe", "structure": b.structure, "planar": b.planar, "frame": b.frame.value,
            "rigid_modes": b.rigid_modes,
            "interfaces": [{"point": c.point, "position": list(c.position), "nodes": list(c.nodes)[:20],
                            "n_nodes": len(c.nodes), "joint": c.joint, "held": list(c.labels), "bc": c.bc,
                            "reason": c.reason, "overridden": c.overridden, "rule": c.rule.value}
                           for c in b.interfaces],
            "warnings": list(b.warnings)}


def fe_lines(b: FEBoundary) -> list[str]:
    """Readable rows of an FE body's interface conditions."""
    lines = [f"  {b.body} (FE structure {b.structure}{', planar' if b.planar else ''}): frame {b.frame.value}, "
             f"{b.rigid_modes} rigid mode{'s' if b.rigid_modes != 1 else ''} left"]
    rows = [("point", "at", "nodes", "joint", "condition", "reason")]
    for c in b.interfaces:
        rows.append((c.point, "[" + ", ".join(f"{v:g}" for v in c.position) + "]", str(len(c.nodes)),
                     c.joint or "-", c.bc + ("*" if c.overridden else ""), c.reason))
    return lines + ["  " + r for r in _table(rows)]


def as_text(choice: BoundaryChoice) -> str:
    """The readable report of a choice."""
    topo = choice.topology
    lines = [f"model {topo.system.name!r} ({topo.system.source})", ""]
    lines += _topology_lines(topo)
    lines += ["", "boundary conditions:"]
    if not choice.bodies:
        lines.append("  (no flexible bodies)")
    rows = [("body", "kind", "frame", "point", "x", "joint", "bc", "reason")]
    for b in choice.bodies:
        if isinstance(b, FEBoundary):
            continue
        for kind in b.kinds:
            for i, e in enumerate(b.of_kind(kind)):
                head = (b.body, kind.value, b.frame(kind).value) if i == 0 else ("", "", "")
                rows.append(head + (e.point, f"{e.x:g}", e.joint or "-", e.bc.value + ("*" if e.overridden else ""),
                                    e.reason))
    if len(rows) > 1:
        lines += _table(rows)
    for b in choice.bodies:
        if isinstance(b, FEBoundary):
            lines += fe_lines(b)
    overridden = [e.overridden for b in choice.bodies for e in getattr(b, "ends", getattr(b, "interfaces", ()))]
    if any(overridden):
        lines.append("  (* set by an override)")
    if choice.warnings:
        lines += ["", "warnings:"] + [f"  - {w}" for w in choice.warnings]
    return "\n".join(lines)


def _topology_lines(topo: Topology) -> list[str]:
    lines = ["spanning tree (from the ground, parents first):"]
    rows = [("joint", "kind", "parent -> child", "")]
    for t in topo.tree:
        rows.append((t.joint, topo.system.joint(t.joint).kind.value, f"{t.parent} -> {t.child}",
                     "(traversed against its declared direction)" if t.reversed else ""))
    lines += _table(rows) if topo.tree else ["  (none)"]
    lines.append("cut joints: " + (", ".join(topo.cut_joints) or "(none: the system is a tree)"))
    lines.append(f"loops: {len(topo.loops) or '(none)'}")
    for k, lp in enumerate(topo.loops, 1):
        walk = "".join(f"{b} -{j}- " for b, j in zip(lp.bodies, lp.joints)) + lp.bodies[0]
        lines.append(f"  {k}: {walk}")
    branches = [f"{r.body} (off {r.branch_of})" for r in topo.roles if r.is_branch]
    lines.append("branches off a loop: " + (", ".join(branches) or "(none)"))
    return lines


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = []
    for r in rows:
        cells = [c.ljust(w) for c, w in zip(r[:-1], widths[:-1])] + [r[-1]]
        out.append(("  " + "  ".join(cells)).rstrip())
    return out
