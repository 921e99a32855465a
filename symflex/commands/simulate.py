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
(atomically).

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

from symflex.commands.derive import Prepared, add_force_argument, prepare
from symflex.errors import SimulationError
from symflex.simulate.from_system import initial_conditions as system_initial_conditions
from symflex.simulate import Formulation, Trajectory, simulate, summary
from symflex.model.system import DEFAULT_MAX_STEPS, INTEGRATORS


class FormulationChoice(enum.Enum):
    """The ``--formulation`` words: a fixed formulation, or GGL with a Baumgarte fallback."""

    AUTO = "auto"
    GGL = "ggl"
    BAUMGARTE = "baumgarte"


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
                   help="record the absolute positions of N points along every flexible body")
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


def initial_conditions(prep: Prepared) -> dict:
    """Keyword arguments of :func:`symflex.simulate.simulate` for the initial values of the file.

    See :func:`symflex.simulate.from_system.initial_conditions` (the flexible
    bodies start undeformed and at rest unless the file says otherwise);
    ``unused`` lists initial values of coordinates the equations do not have
    (those of cut joints).
    """
    system = prep.system
    names = prep.model.coordinate_names
    kw = system_initial_conditions(system, prep.model)
    kw["unused"] = [k for k, _ in system.initial + system.initial_speeds if k not in names]
    return kw


def run_simulation(prep: Prepared, t_end: float, n_out: int, reltol: float, abstol: float,
                   choice: FormulationChoice, compiled: bool = False,
                   integrator: str = "idas", max_steps: int = DEFAULT_MAX_STEPS) -> tuple[Trajectory, str | None]:
    """Simulate; return the trajectory and, when GGL was given up for Baumgarte, why."""
    kw = dict(initial_conditions(prep), n_out=n_out, reltol=reltol, abstol=abstol, compiled=compiled,
              max_num_steps=max_steps)
    kw.pop("unused")
    if integrator != "idas":
        if choice is not FormulationChoice.AUTO:
            raise SimulationError(f"--formulation {choice.value} applies to IDAS only", source=str(prep.system.source),
                                  item="--formulation", fix="drop --formulation, or use --integrator idas")
        return simulate(prep.model, t_end, integrator=integrator, **kw), None
    if choice is FormulationChoice.AUTO:
        if not prep.model.ng:
            return simulate(prep.model, t_end, formulation=Formulation.GGL, **kw), None
        try:
            return simulate(prep.model, t_end, formulation=Formulation.GGL, **kw), None
        except SimulationError as err:
            # GGL's index-2 Newton iteration can fail on stiff flexible loops at the
            # first step; the index-1 form with Baumgarte stabilisation is robust there.
            reason = " ".join(str(err).split())
            return simulate(prep.model, t_end, formulation=Formulation.BAUMGARTE, **kw), reason
    return simulate(prep.model, t_end, formulation=Formulation(choice.value), **kw), None


def run(args: argparse.Namespace) -> int:
    fmt = output_format(args.out) if args.out else None
    if args.out and not Path(args.out).resolve().parent.is_dir():
        raise SimulationError("the directory of the output file does not exist", source=args.out,
                              item="--out", fix="create the directory or choose another path")
    prep = prepare(args.model, modes=args.modes, samples=args.samples, force=args.force)
    sim = prep.system.simulation
    try:
        traj, fallback = run_simulation(
            prep,
            t_end=sim.t_end if args.t_end is None else args.t_end,
            n_out=sim.n_out if args.n_out is None else args.n_out,
            reltol=sim.reltol if args.reltol is None else args.reltol,
            abstol=sim.abstol if args.abstol is None else args.abstol,
            choice=FormulationChoice(args.formulation),
            compiled=args.compiled,
            integrator=sim.integrator if args.integrator is None else args.integrator,
            max_steps=sim.max_steps if args.max_steps is None else args.max_steps,
        )
    except SimulationError as err:
        # The simulation API names no file; here the run is the model file's.
        raise (err.with_source(args.model) if err.source == "api" else err) from None
    if fmt is OutputFormat.NPZ:
        traj.save_npz(args.out)
    elif fmt is OutputFormat.CSV:
        traj.save_csv(args.out)
    doc = {"model": prep.system.name, "source": prep.system.source, **summary(traj),
           "derive_s": prep.derive_s, "convert_s": prep.convert_s,
           "ggl_failed": fallback, "initial_not_coordinates": initial_conditions(prep)["unused"],
           "compiled": args.compiled, "integrator": traj.stats.get("integrator", "idas"),
           "stiff": traj.stats.get("stiff"), "out": args.out}
    print(json.dumps(doc, indent=2))
    return 0
