r"""The pre-processing chain of a system's bodies, by the rule.

System -> Topology -> BoundaryChoice -> ModeSet per deformation kind ->
:class:`~symflex.flex.invariants.BodyData` of every body, which
:func:`symflex.eom.derive` consumes: one function per body kind
(:func:`rigid_body_data`, :func:`beam_body_data`, :func:`fe_body_data`),
:func:`body_data` for all bodies of a system.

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

from symflex.boundary import BoundaryChoice, FEBoundary, choose, fe_structure, is_sid
from symflex.errors import ModeError, ModelError
from symflex.flex.sid import body_data_from_sid
from symflex.flex.analytic import gauss_panels
from symflex.flex.invariants import (BodyData, NodeShapes, beam_bending, beam_fields, invariants_from_beam,
                                     modal_damping)
from symflex.flex.modes import ModeSet, modes_for_bc
from symflex.flex.reduction import ritz_modeset
from symflex.flex.section import Section
from symflex.flex.stiffening import stiffening_invariants
from symflex.flex.structure import Interface, StructureModes, invariants_from_structure, structure_modes
from symflex.model import DeformationKind, FEBody, FlexibleBeam, Ground, ModeMethod, RigidBody, System
from symflex.model.elements import RITZ_L, RITZ_X, ritz_function
from symflex.topology import Topology, analyse


_NOISE = 1e-11  # relative size below which a moment or node shape entry is round-off


def _clean(values: np.ndarray, scale: float) -> np.ndarray:
    """Set entries below ``_NOISE * scale`` to exact zeros."""
    return np.where(np.abs(values) < _NOISE * max(float(scale), 1e-300), 0.0, values)


def section_of(beam: FlexibleBeam):
    """The flex package's section from the model's section data: a :class:`Section`, or for a
    section that varies along the beam a function ``x -> Section``."""
    s = beam.section
    if s.uniform:
        return Section(rhoA=s.rhoA, EA=s.EA or 0.0, EIy=s.EIy, EIz=s.EIz, GJ=s.GJ or 0.0, rhoIp=s.rhoIp or 0.0)
    return _VaryingSection(beam)


class _VaryingSection:
    """``x -> Section`` of a beam whose section varies (expressions or pieces)."""

    def __init__(self, beam: FlexibleBeam):
        self.beam = beam

    def __call__(self, x: float) -> Section:
        v = self.beam.section.at(np.array([float(x)]), self.beam.length)
        get = lambda name: 0.0 if v[name] is None else float(v[name][0])  # noqa: E731
        return Section(rhoA=get("rhoA"), EA=get("EA"), EIy=get("EIy"), EIz=get("EIz"), GJ=get("GJ"),
                       rhoIp=get("rhoIp"))


#: FE beam elements of a Craig-Bampton or eigen+static beam set without ``fem_elements``.
RITZ_BEAM_ELEMENTS = 24


def beam_mode_sets(beam: FlexibleBeam, choice: BoundaryChoice, system: System | None = None) -> tuple[ModeSet, ...]:
    """Mode sets of a beam: per requested deformation kind, with the chosen end conditions.

    With ``method = "craig-bampton"`` the kind's DOF at every point with a
    joint are the interface; with ``"eigen+static"`` the unit loads act at
    :func:`static_points` in the directions their joints transmit (a force
    along the kind's displacement without a joint). Both are built on
    ``fem_elements`` (default :data:`RITZ_BEAM_ELEMENTS`) FE elements.
    """
    boundary = choice.body(beam.name)
    method = beam.modes.method
    sets = []
    for kind in DeformationKind:
        n = beam.modes.count(kind)
        if not beam.modes.requests(kind):
            continue
        pair = boundary.end_pair(kind)
        if method is ModeMethod.RITZ:
            sets.append(ritz_mode_set(beam, kind, pair, boundary.of_kind(kind), system))
            continue
        fem = beam.modes.fem_elements
        if fem is None and (method is not ModeMethod.EIGEN or not beam.section.uniform):
            fem = RITZ_BEAM_ELEMENTS     # the analytic modes are those of a uniform beam
        if method is ModeMethod.EIGEN:
            sets.append(modes_for_bc(beam.length, section_of(beam), pair, n, kind, fem=fem, nodes_at=beam.breaks))
            continue
        ends = boundary.of_kind(kind)
        interfaces = [e.x for e in ends if e.joint is not None]
        loads = []
        if method is ModeMethod.EIGEN_STATIC:
            where = dict(beam.points)
            for point in static_points(system, beam, ends):
                e = next((c for c in ends if c.point == point), None)
                orders = e.transmits if e is not None and e.joint is not None else (0,)
                loads += [(where[point], order) for order in orders]
        sets.append(modes_for_bc(beam.length, section_of(beam), pair, n, kind, fem=fem, method=method.value,
                                 interfaces=interfaces, loads=loads, nodes_at=beam.breaks))
    return tuple(sets)


def ritz_mode_set(beam: FlexibleBeam, kind: DeformationKind, pair, ends, system: System | None = None) -> ModeSet:
    """The user's Ritz functions of one kind of a beam, through the admissibility report
    (:func:`symflex.flex.reduction.ritz_modeset`: independence, the rule's kinematic conditions), made
    mass-orthogonal to the rigid modes the conditions leave and rotated onto the Ritz eigenvectors.

    A bad set is one :class:`ModeError` naming the model file and ``bodies.<beam>.modes.functions.<kind>``.
    """
    texts = beam.modes.functions_of(kind)
    item = f"bodies.{beam.name}.modes.functions.{kind.value}"
    exprs = [ritz_function(t, f"{item}[{i}]").subs(RITZ_L, beam.length) for i, t in enumerate(texts)]

    def end_name(x):
        here = [e for e in ends if abs(e.x - x) <= 1e-9 * beam.length]
        if not here:
            return f"x = {x:g}"
        e = here[0]
        return f"{e.point} (x = {x:g}" + (f", joint {e.joint!r})" if e.joint else ")")

    try:
        return ritz_modeset(exprs, RITZ_X, beam.length, section_of(beam), pair, kind, orthonormalize=True,
                            rigid=True, names=texts, ends=(end_name(0.0), end_name(beam.length)))
    except ModeError as err:
        raise ModeError(err.message, source=system.source if system is not None else "api", item=item,
                        fix=err.fix) from None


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
    r"""A beam asked for no modes: the rod's moments, the rigid limit.

    .. math:: F = (mL/2, 0, 0)^T,\quad P_{xx00} = mL^2/3,\quad J_{rot} = \mathrm{diag}(\rho I_p L, 0, 0)

    for a uniform beam; :math:`\int\rho A\,x^k dx` and :math:`\int\rho I_p dx` when the section varies.
    """
    m, L = beam.mass, beam.length
    F = np.array([[m * L / 2.0], [0.0], [0.0]])
    P = np.zeros((3, 3, 1, 1))
    P[0, 0, 0, 0] = m * L * L / 3.0
    rhoIp = beam.section.rhoIp or 0.0
    J_rot = np.diag([rhoIp * L, 0.0, 0.0]) if rhoIp else None
    if not beam.section.uniform:  # the moments of the varying line mass, int rhoA x^k dx
        x, w = beam.axis_rule()
        v = beam.section.at(x, L)
        F[0, 0] = w @ (v["rhoA"] * x)
        P[0, 0, 0, 0] = w @ (v["rhoA"] * x * x)
        J_rot = None if v["rhoIp"] is None else np.diag([float(w @ v["rhoIp"]), 0.0, 0.0])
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


def fe_modes(system: System, body: FEBody, boundary: FEBoundary) -> StructureModes:
    """Ritz vectors of an FE body with the interface conditions of ``boundary`` (the rule's).

    Every point is an interface: its nodes are tied to the master at their
    centroid; the held rows of its condition are eliminated. The vectors are
    checked against the frame the conditions imply
    (:meth:`~symflex.flex.structure.StructureModes.verify_frame`).
    """
    st = fe_structure(system, body)
    interfaces = [Interface(c.point, c.nodes, c.position, held=c.held) for c in boundary.interfaces]
    method = body.modes.method
    boundary_points = [c.point for c in boundary.interfaces if c.joint is not None]
    loads = []
    if method is ModeMethod.EIGEN_STATIC:
        loads = [(point, w) for point in static_points(system, body, boundary.interfaces)
                 for w in _load_directions(boundary.at(point))]
    sm = structure_modes(st, interfaces, body.modes.total, method.value,
                         boundary=boundary_points if method is ModeMethod.CRAIG_BAMPTON else (), loads=loads)
    sm.verify_frame()
    return sm


def static_points(system: System | None, body, ends) -> tuple[str, ...]:
    """Points of the attachment modes of ``eigen+static``: the body's ``static_points``, by default
    every point with a joint where the conditions are free (a loaded free interface) and every
    point a force or a spring acts at.

    ``ends``: the FE body's interface conditions, or a beam's end conditions of one kind.
    """
    if body.modes.static_points is not None:
        return tuple(body.modes.static_points)
    loaded = set()
    if system is not None:
        loaded = {f.point for f in system.forces if f.body == body.name}
        loaded |= {i.point for i in system.inputs if i.body == body.name}   # force and torque inputs
        loaded |= {p for s in system.springs for b, p in ((s.body_a, s.point_a), (s.body_b, s.point_b))
                   if b == body.name}
    out = []
    for e in ends:
        free = not e.labels if hasattr(e, "labels") else not e.kinematic
        if ((e.joint is not None and free) or e.point in loaded) and e.point not in out:
            out.append(e.point)
    return tuple(out)


def _load_directions(cond) -> list[np.ndarray]:
    """Unit loads at an FE interface: the directions its joints transmit, or the three forces without one."""
    if cond.transmits:
        return [np.asarray(r, dtype=float) for r in cond.transmits]
    return [np.eye(6)[k] for k in range(3)]


def fe_body_data(system: System, body: FEBody, boundary: FEBoundary) -> BodyData:
    r"""Body data of an FE body in the structure's frame (:func:`symflex.flex.structure.invariants_from_structure`).

    The undeformed body mass matrix :math:`[R, \Phi]^T M [R, \Phi]` is exact;
    round-off of exact zeros (in-plane modes, held interface directions) is
    made exact zeros, as for beams.
    """
    if is_sid(body):
        return sid_body_data(system, body)
    sm = fe_modes(system, body, boundary)
    inv = invariants_from_structure(sm, damping_ratio=body.modes.damping_ratio)
    if not inv.n:
        return replace(inv, J_rot=None, frame="rigid")
    phi_scale = max(float(np.abs(sm.vectors).max(initial=0.0)), 1e-300)
    nodes = {name: NodeShapes(node.c, _clean(node.Phi, phi_scale), _clean(node.Psi, phi_scale))
             for name, node in inv.nodes.items()}
    J_rot = _clean(inv.J_rot, max(np.abs(inv.J_rot).max(), np.abs(inv.P).max()))
    return replace(inv, F=_clean(inv.F, np.abs(inv.F).max()), P=_clean(inv.P, np.abs(inv.P).max()),
                   J_rot=J_rot if np.abs(J_rot).max(initial=0.0) > 0 else None,
                   De=_clean(inv.De, np.abs(inv.De).max(initial=0.0)), nodes=nodes)


def sid_body_data(system: System, body: FEBody) -> BodyData:
    """Body data of an FE body given by a SID file (:func:`symflex.flex.sid.body_data_from_sid`).

    ``count`` keeps the file's first modes (all by default); a damping ratio
    replaces the file's ``De`` by modal damping.
    """
    sid = fe_structure(system, body)
    data = body_data_from_sid(sid, dict(body.points))
    n = sid.nq if body.modes.count is None else body.modes.count
    if n > sid.nq:
        raise ModelError(f"{n} modes asked for but the SID file has {sid.nq}", source=system.source,
                         item=f"bodies.{body.name}.modes.count", fix=f"ask for at most {sid.nq}, or leave count out")
    if n < sid.nq:
        data = truncated(data, n)
    if body.modes.damping_ratio:
        data = replace(data, De=modal_damping(data.Me, data.Ke, ratio=body.modes.damping_ratio))
    return data


def truncated(data: BodyData, n: int) -> BodyData:
    """Body data with the first ``n`` modal coordinates only (a Ritz subset)."""
    keep = np.arange(n)
    J_rot = None if data.J_rot is None else data.J_rot[np.ix_(np.r_[0:3, 3 + keep], np.r_[0:3, 3 + keep])]
    ix = np.r_[0, 1 + keep]
    nodes = {k: NodeShapes(v.c, v.Phi[:, keep], v.Psi[:, keep]) for k, v in data.nodes.items()}
    Me, Ke = data.Me[np.ix_(keep, keep)], data.Ke[np.ix_(keep, keep)]
    lam = np.linalg.eigvals(np.linalg.solve(Me, Ke)).real if n else np.zeros(0)
    return replace(data, F=data.F[:, ix], P=data.P[:, :, ix][:, :, :, ix], Me=Me, Ke=Ke,
                   De=data.De[np.ix_(keep, keep)], omega=np.sqrt(np.maximum(np.sort(lam), 0.0)), nodes=nodes,
                   J_rot=J_rot if n else None)


def elastic_body_data(system: System, body, choice: BoundaryChoice, topology: Topology) -> BodyData:
    """Body data of one beam or FE body with the conditions of ``choice``."""
    if isinstance(body, FEBody):
        return fe_body_data(system, body, choice.body(body.name))
    return beam_body_data(body, beam_mode_sets(body, choice, system), anchor=anchor_of(body, system, topology))


def flexible_invariants(system: System, topology: Topology | None = None,
                        choice: BoundaryChoice | None = None) -> dict[str, BodyData]:
    """Body data of every flexible body (beams and FE bodies) with the modes the rule chooses."""
    topology = topology or analyse(system)
    choice = choice or choose(system, topology)
    return {b.name: elastic_body_data(system, b, choice, topology) for b in system.elastic_bodies}


def body_data(system: System, flexible: dict[str, BodyData] | None = None,
              topology: Topology | None = None) -> dict[str, BodyData]:
    """Body data of every body but the ground: rigid ones from their data, flexible ones as given
    (``flexible``) or by the rule (:func:`flexible_invariants`)."""
    if flexible is None:
        flexible = flexible_invariants(system, topology) if system.elastic_bodies else {}
    out = {}
    for b in system.bodies:
        if isinstance(b, Ground):
            continue
        out[b.name] = rigid_body_data(b) if isinstance(b, RigidBody) else flexible.get(b.name)
    return out
