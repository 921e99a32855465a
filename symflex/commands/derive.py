"""``symflex derive MODEL.toml``: the coordinates and the sizes of the equations.

Derives :math:`M(y)\\,\\ddot y = h(y, \\dot y, t) + G^T\\lambda`, :math:`g(y, t) = 0`
for the model file (mode sets by the boundary-condition rule, or as overridden
in the file), converts them to CasADi and prints the coordinates ``y``, the
constraints, the parameters and the operation counts (CasADi ``n_nodes``) of
``M`` and ``h``. ``--latex FILE`` writes the equations as a LaTeX document in
block form (:mod:`symflex.eom.latex`, compiles with pdflatex; atomically);
``--json`` prints one JSON document instead of the table::

    {"model", "source", "ny", "ng", "np", "coordinates", "constraints", "parameters",
     "planar", "n_nodes": {"M", "h", "g"}, "derive_s", "convert_s"}

The chain itself is :func:`symflex.build.build`, shared by every command.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import casadi

from symflex.atomic import write_text
from symflex.build import Built, build
from symflex.eom import Assembly, DeriveOptions
from symflex.eom.cost import DERIVE_LIMIT_S
from symflex.errors import ModelError
from symflex.model import load_model
from symflex.planar import is_planar


def n_nodes(expr: casadi.SX, *inputs: casadi.SX) -> int:
    """Operation count of ``expr``: nodes of the CasADi SX function graph."""
    return int(casadi.Function("count", list(inputs), [expr]).n_nodes())


def register(subparsers) -> None:
    """Add the ``derive`` subcommand."""
    p = subparsers.add_parser("derive", help="derive the equations of motion and show their sizes",
                              description=__doc__.splitlines()[0])
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--latex", metavar="FILE", help="write the equations as a LaTeX document (block form, pdflatex) to FILE")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--modes", type=int, default=None, metavar="N",
                   help="modes per requested deformation kind of every beam (overrides the file)")
    p.add_argument("--bake", action="store_true", help="numbers instead of parameter symbols")
    add_force_argument(p)
    p.set_defaults(func=run)


def add_force_argument(p) -> None:
    """``--force``: derive even a model whose estimated derivation exceeds the limit."""
    p.add_argument("--force", action="store_true",
                   help=f"derive even when the estimated derivation takes more than {DERIVE_LIMIT_S:.0f} s "
                        "(many modes; see symflex.eom.cost)")


def _sympy_form(args) -> dict:
    """The LaTeX document writes the sympy equations: the composite assembly has them (the recursive has none)."""
    return {"assembly": Assembly.COMPOSITE} if args.latex else {}


def as_dict(built: Built) -> dict:
    """The JSON document of ``symflex derive``."""
    eom, cm = built.eom, built.model
    return {
        "model": built.system.name,
        "source": built.system.source,
        "ny": eom.ny,
        "ng": int(eom.g.shape[0]),
        "np": len(eom.p),
        "coordinates": list(eom.coordinate_names),
        "constraints": list(eom.constraint_names),
        "parameters": {str(s): float(v) for s, v in zip(eom.p, eom.p_values)},
        "planar": is_planar(eom.system, eom.topology),
        "inputs": list(cm.input_names),
        "n_nodes": {"M": n_nodes(cm.M, cm.y, cm.t, cm.u, cm.p), "h": n_nodes(cm.h, cm.y, cm.yd, cm.t, cm.u, cm.p),
                    "g": n_nodes(cm.g, cm.y, cm.t, cm.u, cm.p)},
        "derive_s": built.seconds["bodies"] + built.seconds["derive"],
        "convert_s": built.seconds["convert"],
    }


def as_text(doc: dict) -> str:
    """The readable report of ``symflex derive``."""
    lines = [f"model {doc['model']!r} ({doc['source']})",
             f"ny = {doc['ny']} coordinates, ng = {doc['ng']} constraints, np = {doc['np']} parameters",
             "planar (motion in the x-y plane)" if doc["planar"] else "spatial", "",
             "coordinates y:"]
    lines += [f"  {i + 1:3d}  {name}" for i, name in enumerate(doc["coordinates"])]
    lines.append("constraints g:" + ("" if doc["constraints"] else " (none)"))
    lines += [f"  {i + 1:3d}  {name}" for i, name in enumerate(doc["constraints"])]
    n = doc["n_nodes"]
    lines += ["", f"operation counts (CasADi n_nodes): M {n['M']}, h {n['h']}, g {n['g']}",
              f"derived in {doc['derive_s']:.3f} s, converted in {doc['convert_s']:.3f} s"]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    built = build(load_model(args.model), modes=args.modes, options=DeriveOptions(bake=args.bake, **_sympy_form(args)),
                  force=args.force)
    if args.latex:
        if not Path(args.latex).resolve().parent.is_dir():
            raise ModelError("the directory of the LaTeX file does not exist", source=args.latex,
                             item="--latex", fix="create the directory or choose another path")
        write_text(args.latex, built.eom.latex())
    doc = as_dict(built)
    print(json.dumps(doc, indent=2) if args.json else as_text(doc))
    return 0
