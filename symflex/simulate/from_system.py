"""The whole chain for a :class:`~symflex.model.System`: build, then simulate with its settings.

The integrator settings, initial values and held coordinates come from the
system (the model file's ``[simulation]``, ``[initial]``,
``[initial_speeds]`` and ``fixed_initial``); keyword arguments override them.
:func:`run_model` is the one place that decides the integrator (the model's
``[simulation] integrator`` unless told otherwise) and the formulation,
including the fallback from GGL to Baumgarte's index-1 form; ``symflex
simulate``, :func:`simulate_system` and the study runner all go through it.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass
from typing import Any

from symflex.build import Built, build
from symflex.errors import ModelError, SimulationError
from symflex.model import InputKind, System
from symflex.model.kinds import Motion
from symflex.model.system import INTEGRATORS
from symflex.numeric.model import CasadiModel
from symflex.simulate.formulation import Formulation
from symflex.simulate.run import simulate
from symflex.simulate.trajectory import Trajectory

__all__ = ["FormulationChoice", "SystemRun", "simulate_system", "initial_conditions", "run_model"]


class FormulationChoice(enum.Enum):
    """A fixed formulation, or ``AUTO``: GGL, falling back to Baumgarte when IDAS fails with GGL."""

    AUTO = "auto"
    GGL = "ggl"
    BAUMGARTE = "baumgarte"

    @classmethod
    def from_word(cls, word: "str | Formulation | FormulationChoice") -> "FormulationChoice":
        """Map ``"auto"`` or a word of :meth:`Formulation.from_word` (or the enums) to the enum."""
        if isinstance(word, cls):
            return word
        if isinstance(word, str) and word.strip().lower() == cls.AUTO.value:
            return cls.AUTO
        return cls(Formulation.from_word(word).value)


@dataclass(frozen=True)
class SystemRun:
    """A system taken through the chain and simulated.

    Attributes
    ----------
    built : Built
        The chain's stages (:func:`symflex.build.build`).
    trajectory : Trajectory
    fallback : str or None
        Why GGL was given up for Baumgarte (``formulation="auto"``), else None.
    simulate_s : float
        Wall time of the simulation in seconds.
    """

    built: Built
    trajectory: Trajectory
    fallback: str | None
    simulate_s: float

    @property
    def system(self) -> System:
        """The system simulated (after any ``modes`` override)."""
        return self.built.system

    @property
    def eom(self):
        return self.built.eom

    @property
    def model(self) -> CasadiModel:
        return self.built.model

    @property
    def derive_s(self) -> float:
        return self.built.seconds["bodies"] + self.built.seconds["derive"]

    @property
    def convert_s(self) -> float:
        return self.built.seconds["convert"]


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
    flexible = {b.name for b in system.elastic_bodies}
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
    # drivers and motion inputs prescribe their coordinates' speeds
    prescribed = [(d.joint, d.coordinate) for d in system.drivers]
    prescribed += [(i.joint, i.coordinate) for i in system.inputs if i.kind is InputKind.MOTION]
    held = [] if prescribed else chosen
    if prescribed:
        joints = {j.name: j for j in system.joints}
        driven = {joints[j].coordinate_names[c] for j, c in prescribed}
        given = [k for k in yd0 if k not in driven]
    else:
        given = list(yd0)
    fixed_speeds = list(dict.fromkeys(given + modal + held))
    angles = [name for j in system.joints for c, name in zip(j.kind.coordinates, j.coordinate_names)
              if c.motion is Motion.ROTATION and name in coords]
    return {"y0": y0, "yd0": yd0, "fixed": fixed, "fixed_speeds": fixed_speeds, "angles": angles}


def run_model(model: CasadiModel, system: System, *, t_end: float | None = None, n_out: int | None = None,
              reltol: float | None = None, abstol: float | None = None, integrator: str | None = None,
              formulation: "str | Formulation | FormulationChoice" = FormulationChoice.AUTO,
              **options: Any) -> tuple[Trajectory, str | None]:
    r"""Simulate ``model`` (built from ``system``) with the system's settings and initial values.

    .. math:: M(y)\,\ddot y = h(y, \dot y, t) + G^T \lambda, \qquad g(y, t) = 0

    Parameters
    ----------
    model : CasadiModel
    system : System
        Its ``[simulation]`` settings and initial values are the defaults.
    t_end, n_out, reltol, abstol : optional
        Override ``system.simulation``.
    integrator : str, optional
        ``"idas"`` or ``"dopri5"`` (default: ``system.simulation.integrator``).
    formulation : str, Formulation or FormulationChoice
        IDAS only: ``"auto"`` (default: GGL; on closed loops Baumgarte's
        index-1 form when IDAS fails with GGL), ``"ggl"`` or ``"baumgarte"``.
    **options
        Further keywords of :func:`~symflex.simulate.run.simulate` (``y0``,
        ``fixed``, ``compiled``, ``project``, ``max_num_steps`` (default the
        model's ``[simulation] max_steps``), ... replace the system's values).

    Returns
    -------
    (Trajectory, str or None)
        The trajectory and, when GGL was given up, why.

    Raises
    ------
    SimulationError
        A formulation asked of dopri5, an unknown integrator, or a failed run.
    """
    sim = system.simulation
    integrator = sim.integrator if integrator is None else integrator
    if integrator not in INTEGRATORS:
        raise SimulationError(f"unknown integrator {integrator!r}", source=system.source, item="integrator",
                              fix=f"use one of: {', '.join(INTEGRATORS)}")
    choice = FormulationChoice.from_word(formulation)
    kw = {"max_num_steps": sim.max_steps, **initial_conditions(system, model), **options}
    kw.update(n_out=sim.n_out if n_out is None else n_out, reltol=sim.reltol if reltol is None else reltol,
              abstol=sim.abstol if abstol is None else abstol)
    t_end = sim.t_end if t_end is None else t_end
    if integrator != "idas":
        if choice is not FormulationChoice.AUTO:
            raise SimulationError(f"formulation {choice.value} applies to IDAS only", source=system.source,
                                  item="--formulation", fix="drop the formulation, or use the integrator idas")
        return simulate(model, t_end, integrator=integrator, **kw), None
    if choice is FormulationChoice.AUTO:
        if not model.ng:
            return simulate(model, t_end, formulation=Formulation.GGL, **kw), None
        try:
            return simulate(model, t_end, formulation=Formulation.GGL, **kw), None
        except SimulationError as err:
            # GGL's index-2 Newton iteration can fail on stiff flexible loops at the
            # first step; the index-1 form with Baumgarte stabilisation is robust there.
            reason = " ".join(str(err).split())
            return simulate(model, t_end, formulation=Formulation.BAUMGARTE, **kw), reason
    return simulate(model, t_end, formulation=Formulation(choice.value), **kw), None


def simulate_system(system: System, *, t_end: float | None = None, n_out: int | None = None,
                    reltol: float | None = None, abstol: float | None = None, modes: int | None = None,
                    samples: int = 0, points: "tuple[str, ...] | None" = None, integrator: str | None = None,
                    formulation: "str | Formulation | FormulationChoice" = FormulationChoice.AUTO,
                    **options: Any) -> SystemRun:
    r"""Build and simulate ``system`` with its own settings.

    Runs :func:`symflex.build.build` -> :func:`run_model`, solving

    .. math::

        M(y)\,\ddot y = h(y, \dot y, t) + G^T \lambda, \qquad g(y, t) = 0

    from consistent initial values built by :func:`initial_conditions`.

    Parameters
    ----------
    system : System
    t_end, n_out, reltol, abstol : optional
        Override ``system.simulation``.
    modes : int, optional
        Modes per requested deformation kind of every beam (overrides the model).
    samples : int
        Equally spaced material points per flexible body whose absolute
        positions become outputs ``"<body>.r"`` (0: none).
    points : sequence of str, optional
        Named points ``"body.point"`` recorded as outputs
        ``"<body>.<point>.position"`` and ``".velocity"`` (default: the
        system's ``[outputs] points``).
    integrator : str, optional
        ``"idas"`` or ``"dopri5"``; default the model's ``[simulation] integrator``.
    formulation : str, Formulation or FormulationChoice
        See :func:`run_model`.
    **options
        Further keywords of :func:`~symflex.simulate.run.simulate`
        (``y0``, ``fixed``, ``compiled``, ``project``, ... replace the system's values).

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
    built = build(system, modes=modes, samples=samples, points=points)
    start = time.perf_counter()
    traj, fallback = run_model(built.model, built.system, t_end=t_end, n_out=n_out, reltol=reltol, abstol=abstol,
                               integrator=integrator, formulation=formulation, **options)
    return SystemRun(built, traj, fallback, time.perf_counter() - start)
