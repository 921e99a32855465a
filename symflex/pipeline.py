r"""The pre-processing chain of a system's bodies, by the rule.

System -> Topology -> BoundaryChoice -> ModeSet per deformation kind ->
:class:`~symflex.flex.invariants.BodyData` of every body, which
:func:`symflex.eom.derive` consumes: one function per body kind
(:func:`rigid_body_data`, :func:`beam_body_data`), :func:`body_data` for
all bodies of a system.

For a beam with the elastic fields :math:`\Phi(x)` of all its mode sets side
by side, the mass moments are computed by
:func:`symflex.flex.invariants.invariants_from_beam` (composite Gauss
quadrature along the axis),

.. math::

    F = \int_0^L \rho A\, S(x)\,dx, \qquad
    P_{ij\alpha\beta} = \int_0^L \rho A\, S_{i\alpha} S_{j\beta}\,dx,
    \qquad S = [c, \Phi],

plus the polar inertia of the sections, :math:`J_{rot}`, for torsion. Here the
entries that are round-off of exact zeros (kinematic end conditions, planar
modes) are made exact zeros, the modal damping is added and, for stiffened
beams, the foreshortening invariants.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from symflex.boundary import BoundaryChoice, choose
from symflex.flex.analytic import gauss_panels
from symflex.flex.invariants import (BodyData, NodeShapes, beam_bending, beam_fields, invariants_from_beam,
                                     modal_damping)
from symflex.flex.modes import ModeSet, modes_for_bc
from symflex.flex.section import Section
from symflex.flex.stiffening import stiffening_invariants
from symflex.model import DeformationKind, FlexibleBeam, Ground, RigidBody, System
from symflex.topology import Topology, analyse


_NOISE = 1e-11  # relative size below which a moment or node shape entry is round-off


def _clean(values: np.ndarray, scale: float) -> np.ndarray:
    """Set entries below ``_NOISE * scale`` to exact zeros."""
    return np.where(np.abs(values) < _NOISE * max(float(scale), 1e-300), 0.0, values)


def section_of(beam: FlexibleBeam) -> Section:
    """The flex package's section from the model's section data."""
    s = beam.section
    return Section(rhoA=s.rhoA, EA=s.EA or 0.0, EIy=s.EIy, EIz=s.EIz, GJ=s.GJ or 0.0, rhoIp=s.rhoIp or 0.0)


def beam_mode_sets(beam: FlexibleBeam, choice: BoundaryChoice) -> tuple[ModeSet, ...]:
    """Mode sets of a beam: per requested deformation kind, with the chosen end conditions."""
    boundary = choice.body(beam.name)
    sets = []
    for kind in DeformationKind:
        n = beam.modes.count(kind)
        if n == 0:
            continue
        pair = boundary.end_pair(kind)
        sets.append(modes_for_bc(beam.length, section_of(beam), pair, n, kind, fem=beam.modes.fem_elements))
    return tuple(sets)


def rigid_body_data(body: RigidBody) -> BodyData:
    r"""Body data of a rigid body (n = 0), from its mass, centre of mass and inertia about it.

    .. math:: F = m\,d_C, \qquad P_{00} = m\,d_C d_C^T + \tfrac12 \mathrm{tr}(J_C) I - J_C
    """
    return BodyData.rigid(body.mass, body.com, body.inertia, dict(body.points))


def beam_body_data(beam: FlexibleBeam, modesets: tuple[ModeSet, ...], panels: int | None = None,
                   anchor: float = 0.0) -> BodyData:
    """Mass moments of a beam by composite Gauss quadrature (converged: 16 points per panel).

    With ``beam.modes.stiffening`` the foreshortening invariants
    (:func:`symflex.flex.stiffening.stiffening_invariants`) measured from the
    axis point ``anchor`` are added.
    """
    n = sum(ms.n for ms in modesets)
    if not modesets:
        return _rigid_beam(beam)
    inv = invariants_from_beam(modesets, dict(beam.points), check_quadrature=False)
    De = modal_damping(inv.Me, inv.Ke, ratio=beam.modes.damping_ratio)
    # Kinematic end conditions hold exactly; what quadrature or root-finding leaves
    # there (~1e-16 of the field's size) is noise that would otherwise turn into
    # spurious parameters and couplings.
    x, _ = gauss_panels(beam.length, 32, 4)
    Phi, Psi = beam_fields(modesets, x)
    phi_scale = max(float(np.abs(Phi).max(initial=0.0)), 1e-300)
    psi_scale = max(float(np.abs(Psi).max(initial=0.0)), 1e-300)
    nodes = {name: NodeShapes(node.c, _clean(node.Phi, phi_scale), _clean(node.Psi, psi_scale))
             for name, node in inv.nodes.items()}
    F = _clean(inv.F, np.abs(inv.F).max())
    P = _clean(inv.P, np.abs(inv.P).max())
    J_rot = None if inv.J_rot is None else _clean(inv.J_rot, np.abs(inv.J_rot).max())
    stiff = None
    if beam.modes.stiffening and n:
        stiff = stiffening_invariants(lambda xs: beam_fields(modesets, xs), beam.length, beam.section.rhoA, anchor,
                                      beam.points, panels=panels or 32, bending=lambda xs: beam_bending(modesets, xs),
                                      EI=(beam.section.EIz, beam.section.EIy))
    # the mass is rhoA L exactly, not the quadrature's sum of weights (1 ulp apart)
    return replace(inv, mass=beam.mass, F=F, P=P, De=_clean(De, np.abs(De).max(initial=0.0)), nodes=nodes,
                   J_rot=J_rot, stiffening=stiff, modesets=tuple(modesets))


def _rigid_beam(beam: FlexibleBeam) -> BodyData:
    r"""A beam asked for no modes: the uniform rod's moments, the rigid limit.

    .. math:: F = (mL/2, 0, 0)^T,\quad P_{xx00} = mL^2/3,\quad J_{rot} = \mathrm{diag}(\rho I_p L, 0, 0)
    """
    m, L = beam.mass, beam.length
    F = np.array([[m * L / 2.0], [0.0], [0.0]])
    P = np.zeros((3, 3, 1, 1))
    P[0, 0, 0, 0] = m * L * L / 3.0
    rhoIp = beam.section.rhoIp or 0.0
    J_rot = np.diag([rhoIp * L, 0.0, 0.0]) if rhoIp else None
    nodes = {name: NodeShapes(np.array([x, 0.0, 0.0]), np.zeros((3, 0)), np.zeros((3, 0)))
             for name, x in beam.points}
    empty = np.zeros((0, 0))
    return BodyData(m, F, P, empty, empty, empty, np.zeros(0), nodes, J_rot, "rigid")


def anchor_of(beam: FlexibleBeam, system: System, topology: Topology) -> float:
    """Axis position of the beam's point at its joint toward the root (0 without one).

    That end's kinematic condition holds the axial field, so the foreshortening
    is measured from it.
    """
    for tj in topology.tree:
        if tj.child == beam.name:
            joint = system.joint(tj.joint)
            point = joint.parent_point if tj.reversed else joint.child_point
            return float(dict(beam.points)[point])
    return 0.0


def flexible_invariants(system: System, topology: Topology | None = None,
                        choice: BoundaryChoice | None = None) -> dict[str, BodyData]:
    """Body data of every flexible body with the mode sets the rule chooses."""
    topology = topology or analyse(system)
    choice = choice or choose(system, topology)
    return {b.name: beam_body_data(b, beam_mode_sets(b, choice), anchor=anchor_of(b, system, topology))
            for b in system.flexible_bodies}


def body_data(system: System, flexible: dict[str, BodyData] | None = None,
              topology: Topology | None = None) -> dict[str, BodyData]:
    """Body data of every body but the ground: rigid ones from their data, flexible ones as given
    (``flexible``) or by the rule (:func:`flexible_invariants`)."""
    if flexible is None:
        flexible = flexible_invariants(system, topology) if system.flexible_bodies else {}
    out = {}
    for b in system.bodies:
        if isinstance(b, Ground):
            continue
        out[b.name] = rigid_body_data(b) if isinstance(b, RigidBody) else flexible.get(b.name)
    return out
