"""The whole chain for a :class:`~symflex.model.System`: derive, convert, simulate.

The integrator settings, initial values and held coordinates come from the
system (the model file's ``[simulation]``, ``[initial]``,
``[initial_speeds]`` and ``fixed_initial``); keyword arguments override them.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from symflex.errors import ModelError
from symflex.model import FlexibleBeam, System
from symflex.model.kinds import Motion
from symflex.simulate.model import CasadiModel
from symflex.simulate.run import DEFAULT_FORMULATION, simulate
from symflex.simulate.trajectory import Trajectory

__all__ = ["SystemRun", "simulate_system", "initial_conditions", "with_mode_count"]


@dataclass(frozen=True)
class SystemRun:
    """A system taken through the chain.

    Attributes
    ----------
    system : System
        The system simulated (after any ``modes`` override).
    eom : symflex.eom.EquationsOfMotion
    model : CasadiModel
    trajectory : Trajectory
    derive_s, convert_s, simulate_s : float
        Wall times of the stages in seconds.
    """

    system: System
    eom: Any
    model: CasadiModel
    trajectory: Trajectory
    derive_s: float
    convert_s: float
    simulate_s: float


def with_mode_count(system: System, n: int | None) -> System:
    """``system`` with every requested deformation kind of every beam set to ``n`` modes (``None``: as is)."""
    if n is None:
        return system
    if int(n) < 0:
        raise ModelError(f"modes={n}: the number of modes cannot be negative", source=system.source,
                         item="modes", fix="give 0 or more")
    bodies = []
    for b in system.bodies:
        if isinstance(b, FlexibleBeam):
            counts = tuple((kind, int(n)) for kind, _ in b.modes.counts)
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, counts=counts))
        bodies.append(b)
    return dataclasses.replace(system, bodies=tuple(bodies))


def initial_conditions(system: System, model: CasadiModel) -> dict:
    """Keyword arguments of :func:`~symflex.simulate.run.simulate` for the system's initial values.

    The flexible bodies start as given (undeformed and at rest by default)
    and only the rigid coordinates and speeds are corrected onto the
    constraints. A minimum-norm correction that may also move the modal
    coordinates would close the loop partly by deforming the bodies: a unit of
    modal coordinate moves a joint far more than a unit of angle, so the
    correction would put spurious elastic speeds into the start, different for
    every mode count, and the mode sets would no longer be compared on the
    same motion.

    - ``y0``: the ``initial`` values of the model's coordinates. Values given
      for the coordinates of cut joints (not among ``y``; the loop closure
      fixes them) are left out.
    - ``fixed``: ``fixed_initial`` (default: the coordinates in ``y0``) and
      all modal coordinates.
    - ``yd0``: ``initial_speeds``; ``fixed_speeds``: the speeds given there,
      the modal speeds and, without drivers, the speeds of the held
      coordinates (with drivers the driver constraints set the rigid speeds;
      holding them too would over-determine them).
    - ``angles``: the rotation coordinates of the joints, which the assembly
      restarts may move.

    Raises
    ------
    ModelError
        ``fixed_initial`` names something that is not a coordinate of the
        equations (e.g. a cut joint's coordinate).
    """
    names = tuple(model.coordinate_names)
    coords = set(names)
    flexible = {b.name for b in system.flexible_bodies}
    modal = [n for n in names if n.rsplit(".", 1)[0] in flexible and n.rsplit(".", 1)[-1].startswith("eta")]
    y0 = {k: v for k, v in system.initial if k in coords}
    yd0 = {k: v for k, v in system.initial_speeds if k in coords}
    if system.fixed_initial is not None:
        unknown = [k for k in system.fixed_initial if k not in coords]
        if unknown:
            raise ModelError(f"fixed_initial names {', '.join(map(repr, unknown))}, not coordinates of the equations",
                             source=system.source, item="fixed_initial",
                             fix=f"hold some of: {', '.join(names)} (cut joints have none)")
        chosen = list(system.fixed_initial)
    else:
        chosen = list(y0)
    fixed = list(dict.fromkeys(chosen + modal))
    held = [] if system.drivers else chosen
    if system.drivers:
        joints = {j.name: j for j in system.joints}
        driven = {joints[d.joint].coordinate_names[d.coordinate] for d in system.drivers}
        given = [k for k in yd0 if k not in driven]
    else:
        given = list(yd0)
    fixed_speeds = list(dict.fromkeys(given + modal + held))
    angles = [name for j in system.joints for c, name in zip(j.kind.coordinates, j.coordinate_names)
              if c.motion is Motion.ROTATION and name in coords]
    return {"y0": y0, "yd0": yd0, "fixed": fixed, "fixed_speeds": fixed_speeds, "angles": angles}


def simulate_system(system: System, *, t_end: float | None = None, n_out: int | None = None,
                    reltol: float | None = None, abstol: float | None = None, modes: int | None = None,
                    samples: int = 0, formulation=DEFAULT_FORMULATION, project: bool | None = None,
                    **options: Any) -> SystemRun:
    """Derive, convert and simulate ``system`` with its own settings.

    Runs :func:`symflex.pipeline.flexible_invariants` ->
    :func:`symflex.eom.derive` -> :func:`symflex.numeric.model.casadi_model`
    -> :func:`~symflex.simulate.run.simulate`, solving

    .. math::

        M(y)\\,\\ddot y = h(y, \\dot y, t) + G^T \\lambda, \\qquad g(y, t) = 0

    from consistent initial values built by :func:`initial_conditions`.

    Parameters
    ----------
    system : System
    t_end, n_out, reltol, abstol : optional
        Override ``system.simulation`` (whose ``max_steps`` is passed as
        ``max_num_steps`` unless given in ``options``).
    modes : int, optional
        Modes per requested deformation kind of every beam (overrides the model).
    samples : int
        Equally spaced material points per flexible body whose absolute
        positions become outputs ``"<body>.r"`` (0: none).
    formulation : Formulation or str
        See :func:`~symflex.simulate.run.simulate`.
    project : bool, optional
        Project the output samples onto the constraints (default: with constraints).
    **options
        Further keywords of :func:`~symflex.simulate.run.simulate`
        (``y0``, ``fixed``, ... replace the system's values).

    Returns
    -------
    SystemRun

    Raises
    ------
    ModelError, ModeError, SimulationError

    Examples
    --------
    >>> from symflex.model import load_model
    >>> run = simulate_system(load_model("examples/four_bar.toml"), t_end=0.1)  # doctest: +SKIP
    >>> run.trajectory.max_constraint_residual < 1e-9                           # doctest: +SKIP
    True
    """
    # Imported here: symflex.numeric imports symflex.simulate.model, so a
    # module-level import would make the packages import each other.
    from symflex.eom import derive
    from symflex.numeric.model import casadi_model
    from symflex.pipeline import flexible_invariants

    system = with_mode_count(system, modes)
    sim = system.simulation
    start = time.perf_counter()
    invariants = flexible_invariants(system)
    eom = derive(system, invariants)
    derived = time.perf_counter()
    points = {}
    for body, inertia in invariants.items():
        if samples and body in eom.eta_slices:
            points[body] = inertia.shape_samples(np.linspace(0.0, system.body(body).length, int(samples)))
    model = casadi_model(eom, samples=points or None)
    model = dataclasses.replace(model, constraint_names=tuple(eom.constraint_names))
    converted = time.perf_counter()
    kw = {**initial_conditions(system, model), **options}
    traj = simulate(model, sim.t_end if t_end is None else t_end,
                    n_out=sim.n_out if n_out is None else n_out,
                    reltol=sim.reltol if reltol is None else reltol,
                    abstol=sim.abstol if abstol is None else abstol,
                    formulation=formulation, project=project, **{"max_num_steps": sim.max_steps, **kw})
    return SystemRun(system=system, eom=eom, model=model, trajectory=traj, derive_s=derived - start,
                     convert_s=converted - derived, simulate_s=time.perf_counter() - converted)
