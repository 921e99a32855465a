r"""The one chain from a described system to its numeric model.

.. code-block:: text

    System -> Topology -> BoundaryChoice -> BodyData -> EquationsOfMotion -> CasadiModel

:func:`build` is the single entry point every command, :func:`symflex.simulate
.simulate_system`, the study runner, the examples and the benchmarks use: a
new body type, output or option is added here once. Each stage is the pure
function of its module (:func:`symflex.topology.analyse`,
:func:`symflex.boundary.choose`, :func:`symflex.pipeline.flexible_invariants`,
:func:`symflex.eom.derive`, :func:`symflex.numeric.model.casadi_model`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

from symflex.boundary import BoundaryChoice, choose
from symflex.eom.cost import check_derivation
from symflex.eom.derive import Assembly, DeriveOptions, EquationsOfMotion, derive
from symflex.errors import ModelError
from symflex.flex.invariants import BodyData
from symflex.model import System
from symflex.model.system import with_modes
from symflex.numeric.model import CasadiModel, casadi_model
from symflex.pipeline import elastic_body_data
from symflex.topology import Topology, analyse

__all__ = ["Built", "build", "with_modes"]


@dataclass(frozen=True)
class Built:
    """A system taken through the chain.

    Attributes
    ----------
    system : System
        The system built (after any ``modes`` override).
    topology : Topology
    choice : BoundaryChoice or None
        The rule's boundary conditions (``None`` without flexible bodies, or
        when the flexible bodies' data were given).
    bodies : dict of str to BodyData
        Data of the flexible bodies, as the equations use them.
    eom : EquationsOfMotion
    model : CasadiModel
        With the constraint names and, with ``samples``, the outputs
        ``"<body>.r"``; with output points, ``"<body>.<point>.position"`` and
        ``"<body>.<point>.velocity"``.
    seconds : dict
        Wall times of the stages: ``bodies``, ``derive``, ``convert``.
    """

    system: System
    topology: Topology
    choice: BoundaryChoice | None
    bodies: dict
    eom: EquationsOfMotion
    model: CasadiModel
    seconds: dict = field(default_factory=dict)


def build(system: System, *, modes: int | None = None, samples: int = 0,
          bodies: Mapping[str, BodyData] | None = None, options: DeriveOptions = DeriveOptions(),
          name: str | None = None, points: Sequence[str] | None = None, force: bool = False,
          fused: bool = True) -> Built:
    r"""Derive and convert ``system``: the equations

    .. math:: M(y)\,\ddot y = h(y, \dot y, t) + G(y)^T\lambda, \qquad g(y, t) = 0

    as a :class:`~symflex.numeric.model.CasadiModel`.

    Parameters
    ----------
    system : System
    modes : int, optional
        Modes per requested deformation kind of every beam (overrides the model).
    samples : int
        Equally spaced material points along every beam whose absolute
        positions become outputs ``"<body>.r"`` (0: none); FE bodies are
        sampled at their named points (``[outputs] points``).
    bodies : mapping of str to BodyData, optional
        Data of the flexible bodies (default: by the rule's mode sets).
    options : DeriveOptions
    name : str, optional
        Name of the numeric model (default: the system's).
    points : sequence of str, optional
        Named points ``"body.point"`` whose absolute positions and velocities
        become outputs ``"<body>.<point>.position"`` and ``".velocity"``
        (default: the system's ``[outputs] points``).
    force : bool
        Derive even when :func:`symflex.eom.cost.check_derivation` estimates
        more than :data:`~symflex.eom.cost.DERIVE_LIMIT_S` (``--force``).
    fused : bool
        Build the dopri5 right-hand side's fused contraction calls too
        (:func:`~symflex.numeric.model.casadi_model`); ``False`` saves that conversion
        where dopri5 is never run.

    Returns
    -------
    Built

    Raises
    ------
    ModelError
        Without ``force``, for a derivation estimated above the limit (the
        message gives its time and size and the largest mode count within it).

    Examples
    --------
    >>> from symflex.model import load_model
    >>> built = build(load_model("examples/double_pendulum.toml"), samples=5)  # doctest: +SKIP
    >>> built.model.coordinate_names                                          # doctest: +SKIP
    ('shoulder.rz', 'elbow.rz', 'link1.eta1', 'link1.eta2', 'link1.eta3')
    """
    if int(samples) < 0:
        raise ModelError(f"samples={samples}: cannot be negative", source=system.source, item="--samples",
                         fix="give 0 (none) or more points per flexible body")
    system = with_modes(system, modes)
    if not force:  # before any mode is computed: a hopeless request is refused at once
        check_derivation(system, item="--modes" if modes is not None else "modes")
    start = time.perf_counter()
    topology = analyse(system)
    choice = None
    if bodies is None:
        choice = choose(system, topology) if system.elastic_bodies else None
        bodies = {b.name: elastic_body_data(system, b, choice, topology) for b in system.elastic_bodies}
    bodies = dict(bodies)
    prepared = time.perf_counter()
    if options.assembly is Assembly.AUTO and (samples or points):
        # sampled and named points come from the sympy kinematics, which the recursive assembly does not build
        options = replace(options, assembly=Assembly.COMPOSITE)
    eom = derive(system, bodies, options=options, topology=topology)
    derived = time.perf_counter()
    samples_at = {}
    for body, data in bodies.items():
        if samples and body in eom.eta_slices:
            sample = data.axis_samples(int(samples))
            if sample is not None:
                samples_at[body] = sample
    model = casadi_model(eom, name=name, samples=samples_at or None,
                         points=system.output_points if points is None else tuple(dict.fromkeys(points)),
                         fused=fused)
    return Built(system, topology, choice, bodies, eom, model,
                 {"bodies": prepared - start, "derive": derived - prepared, "convert": time.perf_counter() - derived})
