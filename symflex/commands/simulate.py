"""``symflex simulate MODEL.toml``: integrate the equations of motion (IDAS or compiled dopri5).

Initial values come from the model file's ``[initial]`` and
``[initial_speeds]`` tables (see :func:`initial_conditions` for what is held
during the consistent initialisation: the given coordinates, the elastic
coordinates and speeds, and without drivers the given coordinates' speeds).
End time, output grid, tolerances and the step limit per output interval
(``max_steps``) come from ``[simulation]`` unless given on the command line.

The formulation: ``ggl`` (stabilised index 2) by default; with cut joints
``auto`` first tries GGL and falls back to Baumgarte's index-1 form when IDAS
fails with GGL (the JSON says which one ran and why).

The integrator: ``idas`` (default) or ``dopri5`` (``--integrator`` or the
file's ``[simulation] integrator``): explicit Dormand-Prince 5(4) with the
whole loop in compiled C, every step projected onto the constraints; for
non-stiff models (few modes), where it is several times faster than IDAS.
The formulation does not apply to it.

Prints one JSON document (:func:`symflex.simulate.summary`: ``t_end, steps,
rhs_evals, wall_s, max_constraint_residual, energy_drift_rel,
energy_drift_note, driver_work, final, ...`` plus ``derive_s``,
``convert_s``); ``--out FILE.npz`` or ``FILE.csv`` saves the trajectory
(atomically), with the named points (``--points rod.M,link2.T`` or the model
file's ``[outputs] points``) as outputs ``<body>.<point>.position`` and
``<body>.<point>.velocity`` (CSV columns ``rod.M.position_0`` ... ``_2``,
world x, y, z); the JSON's ``final.points`` gives their last positions.

Refused before they start, with one line saying why and what to do: a run
whose output samples would not fit in memory (:mod:`symflex.simulate.limits`;
``SYMFLEX_MEMORY_LIMIT`` sets the cap) and a derivation estimated above
120 s (:mod:`symflex.eom.cost`; ``--force``).
"""

from __future__ import annotations

import argparse
import enum
import json
from pathlib import Path

from symflex.build import build
from symflex.commands.derive import add_force_argument
from symflex.errors import SimulationError, SymflexError
from symflex.model import load_model
from symflex.model.system import INTEGRATORS
from symflex.simulate import FormulationChoice, run_model, summary


class OutputFormat(enum.Enum):
    """Trajectory file formats, by suffix."""

    NPZ = ".npz"
    CSV = ".csv"


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser("simulate", help="simulate a model (IDAS or compiled Dormand-Prince) and print a JSON summary",
                              description=__doc__.splitlines()[0])
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--t-end", type=float, default=None, help="end time (default: [simulation] t_end)")
    p.add_argument("--n-out", type=int, default=None, help="output times (default: [simulation] n_out)")
    p.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="step limit per output interval; intervals longer than 1/200 of the run count as "
                        "several (default: [simulation] max_steps, 100000)")
    p.add_argument("--reltol", type=float, default=None)
    p.add_argument("--abstol", type=float, default=None)
    p.add_argument("--modes", type=int, default=None, metavar="N",
                   help="modes per requested deformation kind of every beam (overrides the file)")
    p.add_argument("--formulation", default=FormulationChoice.AUTO.value,
                   choices=[c.value for c in FormulationChoice])
    p.add_argument("--samples", type=int, default=0, metavar="N",
                   help="record the absolute positions of N points along every beam")
    p.add_argument("--points", action="append", default=None, metavar="BODY.POINT[,...]",
                   help="record the absolute positions and velocities of named points (comma-separated, "
                        "repeatable; default: the model file's [outputs] points)")
    p.add_argument("--compiled", action="store_true",
                   help="let IDAS call the DAE as compiled C (gcc once per model, cached in $SYMFLEX_CACHE "
                        "or ~/.cache/symflex)")
    p.add_argument("--integrator", default=None, choices=list(INTEGRATORS),
                   help="idas (default) or dopri5 (explicit, the loop in compiled C; for non-stiff models); "
                        "default: [simulation] integrator")
    add_force_argument(p)
    p.add_argument("--out", metavar="FILE", help="save the trajectory (.npz or .csv)")
    p.add_argument("--json", action="store_true",
                   help="print the JSON document (the default; kept for scripts that pass it)")
    p.set_defaults(func=run)


def output_format(path: str) -> OutputFormat:
    """The file format from the suffix of ``path``."""
    suffix = Path(path).suffix.lower()
    for fmt in OutputFormat:
        if fmt.value == suffix:
            return fmt
    raise SimulationError(f"unknown trajectory file type {suffix or '(none)'!r}", source=path, item="--out",
                          fix="end the file name in .npz or .csv")


def run(args: argparse.Namespace) -> int:
    fmt = output_format(args.out) if args.out else None
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise SimulationError("the directory of the output file does not exist", source=args.out,
                              item="--out", fix="create the directory or choose another path")
    points = None if args.points is None else [p.strip() for arg in args.points for p in arg.split(",") if p.strip()]
    built = build(load_model(args.model), modes=args.modes, samples=args.samples, points=points, force=args.force)
    system = built.system
    if not built.model.ny:
        # bcs and derive answer such a model (an empty tree, no equations); there is nothing to integrate
        raise SimulationError("the model has no coordinates to integrate (ny = 0: no body moves relative to "
                              "the ground)", source=system.source, item="bodies",
                              fix="attach a body to the ground with a joint that has a degree of freedom, "
                                  "e.g. kind = \"revolute\"")
    try:
        traj, fallback = run_model(built.model, system, t_end=args.t_end, n_out=args.n_out, reltol=args.reltol,
                                   abstol=args.abstol, integrator=args.integrator,
                                   formulation=FormulationChoice(args.formulation), compiled=args.compiled,
                                   **({} if args.max_steps is None else {"max_num_steps": args.max_steps}))
    except SymflexError as err:  # the simulation layer knows no file: name the model file
        raise (err.with_source(system.source) if err.source == "api" else err) from None
    if fmt is OutputFormat.NPZ:
        traj.save_npz(args.out)
    elif fmt is OutputFormat.CSV:
        traj.save_csv(args.out)
    unused = [k for k, _ in system.initial + system.initial_speeds if k not in built.model.coordinate_names]
    doc = {"model": system.name, "source": system.source, **summary(traj),
           "derive_s": built.seconds["bodies"] + built.seconds["derive"], "convert_s": built.seconds["convert"],
           "ggl_failed": fallback, "initial_not_coordinates": unused,
           "compiled": args.compiled, "integrator": traj.stats.get("integrator", "idas"),
           "stiff": traj.stats.get("stiff"), "out": args.out}
    print(json.dumps(doc, indent=2))
    return 0
