"""``symflex derive MODEL.toml``: the coordinates and the sizes of the equations.

Derives :math:`M(y)\\,\\ddot y = h(y, \\dot y, t) + G^T\\lambda`, :math:`g(y, t) = 0`
for the model file (mode sets by the boundary-condition rule, or as overridden
in the file), converts them to CasADi and prints the coordinates ``y``, the
constraints, the parameters and the operation counts (CasADi ``n_nodes``) of
``M`` and ``h``. ``--latex FILE`` writes the equations as LaTeX (atomically);
A derivation whose estimated cost (:mod:`symflex.eom.cost`: the mode
counts squared, calibrated on the examples) exceeds 120 s is refused with
its estimated time and size and the largest mode count within the limit;
``--force`` derives it anyway.
``--json`` prints one JSON document instead of the table::

    {"model", "source", "ny", "ng", "np", "coordinates", "constraints", "parameters",
     "planar", "n_nodes": {"M", "h", "g"}, "derive_s", "convert_s"}

The helpers :func:`prepare` and :func:`with_modes` are shared by the
``simulate`` and ``generate`` commands.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from symflex.atomic import write_text
from symflex.eom import DeriveOptions, EquationsOfMotion, derive
from symflex.eom.cost import DERIVE_LIMIT_S, check_derivation
from symflex.errors import ModelError
from symflex.model import FlexibleBeam, System, load_model
from symflex.numeric.model import casadi_model
from symflex.pipeline import flexible_invariants
from symflex.simulate.model import CasadiModel


@dataclass(frozen=True)
class Prepared:
    """A model file taken through derivation and conversion, with timings."""

    system: System
    eom: EquationsOfMotion
    model: CasadiModel
    derive_s: float
    convert_s: float


def with_modes(system: System, n: int | None) -> System:
    """``system`` with every requested deformation kind of every beam set to ``n`` modes.

    ``None`` leaves the model file's counts as they are.
    """
    if n is None:
        return system
    if n < 0:
        raise ModelError(f"--modes {n}: the number of modes cannot be negative", source=system.source,
                         item="--modes", fix="give 0 or more")
    bodies = []
    for b in system.bodies:
        if isinstance(b, FlexibleBeam):
            counts = tuple((kind, n) for kind, _ in b.modes.counts)
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, counts=counts))
        bodies.append(b)
    return dataclasses.replace(system, bodies=tuple(bodies))


def prepare(path: str, modes: int | None = None, bake: bool = False, samples: int = 0,
            force: bool = False) -> Prepared:
    """Load, derive and convert a model file.

    Parameters
    ----------
    path : str
        Model file.
    modes : int, optional
        Number of modes per requested deformation kind (overrides the file).
    bake : bool
        Numbers in the expressions instead of parameters.
    samples : int
        Number of equally spaced material points per flexible body whose
        absolute positions become outputs ``"<body>.r"`` (0: none).
    force : bool
        Derive even when :func:`symflex.eom.cost.check_derivation` estimates
        more than :data:`~symflex.eom.cost.DERIVE_LIMIT_S` (``--force``).

    Raises
    ------
    ModelError
        For a malformed file, and (without ``force``) for a derivation
        estimated above the limit: the message says how long and how large
        it would be and the largest mode count within the limit.
    """
    system = with_modes(load_model(path), modes)
    if not force:
        # Before any mode shape is computed: --modes 500 seemed to hang (about 9 min by the estimate).
        check_derivation(system, item="--modes" if modes is not None else "modes")
    start = time.perf_counter()
    invariants = flexible_invariants(system)
    eom = derive(system, invariants, options=DeriveOptions(bake=bake))
    derived = time.perf_counter()
    points = {}
    for body, inertia in invariants.items():
        if samples and body in eom.eta_slices:
            points[body] = inertia.shape_samples(np.linspace(0.0, system.body(body).length, samples))
    model = casadi_model(eom, samples=points or None)
    return Prepared(system, eom, model, derived - start, time.perf_counter() - derived)


def n_nodes(expr: casadi.SX, *inputs: casadi.SX) -> int:
    """Operation count of ``expr``: nodes of the CasADi SX function graph."""
    return int(casadi.Function("count", list(inputs), [expr]).n_nodes())


def register(subparsers) -> None:
    """Add the ``derive`` subcommand."""
    p = subparsers.add_parser("derive", help="derive the equations of motion and show their sizes",
                              description=__doc__.splitlines()[0])
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--latex", metavar="FILE", help="write the equations as LaTeX to FILE")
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


def as_dict(prep: Prepared) -> dict:
    """The JSON document of ``symflex derive``."""
    eom, cm = prep.eom, prep.model
    return {
        "model": prep.system.name,
        "source": prep.system.source,
        "ny": eom.ny,
        "ng": int(eom.g.shape[0]),
        "np": len(eom.p),
        "coordinates": list(eom.coordinate_names),
        "constraints": list(eom.constraint_names),
        "parameters": {str(s): float(v) for s, v in zip(eom.p, eom.p_values)},
        "n_nodes": {"M": n_nodes(cm.M, cm.y, cm.t, cm.p), "h": n_nodes(cm.h, cm.y, cm.yd, cm.t, cm.p),
                    "g": n_nodes(cm.g, cm.y, cm.t, cm.p)},
        "derive_s": prep.derive_s,
        "convert_s": prep.convert_s,
    }


def as_text(doc: dict) -> str:
    """The readable report of ``symflex derive``."""
    lines = [f"model {doc['model']!r} ({doc['source']})",
             f"ny = {doc['ny']} coordinates, ng = {doc['ng']} constraints, np = {doc['np']} parameters", "",
             "coordinates y:"]
    lines += [f"  {i + 1:3d}  {name}" for i, name in enumerate(doc["coordinates"])]
    lines.append("constraints g:" + ("" if doc["constraints"] else " (none)"))
    lines += [f"  {i + 1:3d}  {name}" for i, name in enumerate(doc["constraints"])]
    n = doc["n_nodes"]
    lines += ["", f"operation counts (CasADi n_nodes): M {n['M']}, h {n['h']}, g {n['g']}",
              f"derived in {doc['derive_s']:.3f} s, converted in {doc['convert_s']:.3f} s"]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    prep = prepare(args.model, modes=args.modes, bake=args.bake, force=args.force)
    if args.latex:
        if not Path(args.latex).resolve().parent.is_dir():
            raise ModelError("the directory of the LaTeX file does not exist", source=args.latex,
                             item="--latex", fix="create the directory or choose another path")
        write_text(args.latex, prep.eom.latex())
    doc = as_dict(prep)
    print(json.dumps(doc, indent=2) if args.json else as_text(doc))
    return 0
