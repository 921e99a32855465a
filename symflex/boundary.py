r"""The boundary conditions of every flexible body's mode shapes, from the topology.

The rule (Heckmann 2010, "Proposal I" and "Proposal II")
-------------------------------------------------------------------
A joint transmits no constraint force in the direction of its degrees of
freedom, so it imposes no kinematic condition there. At each point where a
joint attaches to a flexible body, and separately for each deformation kind
(axial ``u_x``; bending in the x-y plane ``u_y, theta_z``; bending in the x-z
plane ``u_z, theta_y``; torsion ``theta_x``):

* a body direction the joint **constrains** gets the kinematic (essential)
  condition (``w = 0`` or ``w' = 0``), a direction it **frees** the dynamic
  (natural) one. The joint-frame free translations and rotations are mapped
  into the body frame with :meth:`Joint.frame`; a body direction is
  constrained if it lies in the span of the constrained joint axes, free if it
  lies in the span of the free ones. An oblique joint axis makes a direction
  neither: that is a :class:`~symflex.errors.ModelError` asking for an
  override.
* **Which joints count** (Proposal I, tree): the joint toward the root gives
  the conditions of its DOF; every joint toward the leaves gives a free end,
  since the kinematics of the body do not rely on the bodies beyond it.
  (Proposal II, closed loops): every joint of a loop through the body gives
  the conditions of its DOF; a joint that leads to a branch off the loop gives
  a free end. A point without a joint is free.

Several counted joints at one point add their constrained subspaces. Bending
ends then take the names of ``docs/architecture.md``:

=====================  ==================  ===========
displacement fixed     rotation fixed      bending end
=====================  ==================  ===========
no                     no                  free
yes                    no                  pinned
yes                    yes                 clamped
no                     yes                 sliding
=====================  ==================  ===========

axial and torsion ends are free or fixed.

Reference frame implied by the conditions of one deformation kind
-----------------------------------------------------------------
With ``k`` kinematic conditions along the beam (a pin counts 1, a slide 1, a
clamp 2, a fixed axial/torsion end 1):

* bending: ``k = 0`` -> Buckens (mean axis); a clamped point -> tangent frame
  at it; pinned at two or more points -> chord frame through the first two;
  otherwise one pin, or slides only -> partial Buckens (the elastic modes are
  mass-orthogonal to the rigid mode left, the rotation about the pin or the
  translation); a pin with a slide elsewhere fixes the frame in none of the
  named ways -> none.
* axial, torsion: no fixed end -> Buckens; a fixed end -> tangent (the frame's
  origin along the axis, or its twist, is that of the fixed section).

Overrides
---------
``ModeRequest.overrides`` replaces the rule at a point, for one kind. An
override is accepted; it warns (:class:`BoundaryWarning`, also kept in
:attr:`BodyBoundary.warnings`) when it contradicts the rule, and when it makes
the body statically indeterminate with respect to its joints: more kinematic
conditions than the rigid-body modes of the kind (bending 2, axial 1,
torsion 1) need, i.e. conditions that are linearly dependent on the rigid
modes ``w = a + b x`` (bending) or ``w = a`` (axial, torsion).

Examples
--------
>>> from symflex.model import load_model
>>> choice = choose(load_model("examples/double_pendulum.toml"))  # doctest: +SKIP
>>> [e.bc.value for e in choice.body("link1").ends]                # doctest: +SKIP
['pinned', 'free']
"""

from __future__ import annotations

import dataclasses
import enum
import warnings
from pathlib import Path
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from symflex.errors import ModeError, ModelError, SymflexWarning
from symflex.flex.enums import AxialBC, BendingBC, ReferenceFrame
from symflex.flex.sid import SID, load_sid, sid_is_planar
from symflex.flex.structure import FEStructure, _Master, point_nodes, read_structure, rigid_analysis, rigid_left
from symflex.model.elements import FE_COMPONENTS, FEBody, FlexibleBeam, Joint
from symflex.model.kinds import ModeMethod
from symflex.model.kinds import DeformationKind
from symflex.model.system import System
from symflex.topology import Topology, analyse
from symflex.planar import check_declared_planar

__all__ = ["AxialBC", "BendingBC", "BodyBoundary", "BoundaryChoice", "BoundaryWarning", "EndCondition",
           "FEBoundary", "InterfaceCondition", "ReferenceFrame", "Rule", "choose", "joint_condition", "parse_bc"]

_TOL = 1e-9
_RIGID_MODES = {DeformationKind.AXIAL: 1, DeformationKind.BENDING_Y: 2, DeformationKind.BENDING_Z: 2,
                DeformationKind.TORSION: 1}


class BoundaryWarning(SymflexWarning):
    """A note on the choice: an accepted override that is likely to give worse modes than the rule,
    or a beam asked for no modes, which is treated as rigid."""


class Rule(enum.Enum):
    """Which part of the rule decided an end condition."""

    ROOT_JOINT = "root"        # Proposal I: joint toward the root, conditions of its DOF
    LEAF_JOINT = "leaf"        # Proposal I: joint toward the leaves, free
    LOOP_JOINT = "loop"        # Proposal II: joint on a closed loop, conditions of its DOF
    BRANCH_JOINT = "branch"    # Proposal II: joint to a branch off the loop, free
    NO_JOINT = "none"          # no joint at the point, free
    OVERRIDE = "override"      # the user's ModeRequest.overrides

    @property
    def proposal(self) -> str:
        return {Rule.ROOT_JOINT: "Proposal I", Rule.LEAF_JOINT: "Proposal I", Rule.LOOP_JOINT: "Proposal II",
                Rule.BRANCH_JOINT: "Proposal II", Rule.NO_JOINT: "no joint", Rule.OVERRIDE: "override"}[self]

    @property
    def counts_dof(self) -> bool:
        """Whether a joint in this role imposes the conditions of its DOF."""
        return self in (Rule.ROOT_JOINT, Rule.LOOP_JOINT)


BC = BendingBC | AxialBC


def parse_bc(word: str, kind: DeformationKind, *, source: str = "api", item: str = "bc") -> BC:
    """Map a boundary-condition word to :class:`BendingBC` or :class:`AxialBC`.

    Bending kinds accept ``free, pinned (supported), clamped, sliding``; axial
    and torsion accept ``free, fixed``.

    Raises
    ------
    ModelError
        For an unknown word, naming it and the accepted ones.
    """
    enum_cls = BendingBC if kind in (DeformationKind.BENDING_Y, DeformationKind.BENDING_Z) else AxialBC
    try:
        return enum_cls.parse(str(word))
    except ModeError as err:
        raise ModelError(f"unknown {kind.value} boundary condition {word!r}", source=source, item=item,
                         fix=err.fix) from None


@dataclass(frozen=True)
class EndCondition:
    """The condition of one deformation kind at one point of a flexible body.

    Parameters
    ----------
    point : str
        Point of the body.
    joint : str or None
        The joint at the point (several: their names joined by ``+``), None if
        there is none.
    kind : DeformationKind
    bc : BendingBC or AxialBC
    reason : str
        Why, in words: which joint, which DOF, which part of the rule.
    overridden : bool
        Whether the user's override set it.
    x : float
        Position of the point along the beam axis.
    rule : Rule
        The part of the rule (or the override) that decided.
    transmits : tuple of int
        The kind's directions every joint at the point constrains, counted by
        the rule or not (0: the displacement, 1: the rotation): where the
        joints pass loads to the beam (the unit loads of ``eigen+static``).
    """

    point: str
    joint: str | None
    kind: DeformationKind
    bc: BC
    reason: str
    overridden: bool = False
    x: float = 0.0
    rule: Rule = Rule.NO_JOINT
    transmits: tuple[int, ...] = ()

    @property
    def kinematic(self) -> tuple[int, ...]:
        """Orders of the essential conditions here: 0 for ``w = 0``, 1 for ``w' = 0``."""
        return self.bc.kinematic_derivatives


@dataclass(frozen=True)
class BodyBoundary:
    """The chosen conditions of one flexible body.

    Parameters
    ----------
    body : str
    ends : tuple of EndCondition
        Per deformation kind (enum order), per point along the axis.
    frames : tuple of (DeformationKind, ReferenceFrame)
        The reference frame each kind's condition set implies.
    warnings : tuple of str
        Why accepted overrides are likely worse than the rule.
    length : float
        Beam length (to tell the ends from interior points).
    """

    body: str
    ends: tuple[EndCondition, ...]
    frames: tuple[tuple[DeformationKind, ReferenceFrame], ...]
    warnings: tuple[str, ...] = ()
    length: float = 1.0

    @property
    def kinds(self) -> tuple[DeformationKind, ...]:
        """The deformation kinds with conditions."""
        return tuple(k for k, _ in self.frames)

    def frame(self, kind: DeformationKind) -> ReferenceFrame:
        """Reference frame implied by the conditions of ``kind``."""
        return dict(self.frames)[kind]

    def of_kind(self, kind: DeformationKind) -> tuple[EndCondition, ...]:
        """The conditions of ``kind``, along the axis."""
        return tuple(e for e in self.ends if e.kind is kind)

    def at(self, point: str, kind: DeformationKind) -> EndCondition:
        """The condition of ``kind`` at ``point``."""
        for e in self.ends:
            if e.point == point and e.kind is kind:
                return e
        raise KeyError((point, kind))

    def end_pair(self, kind: DeformationKind) -> tuple[BC, BC]:
        """Conditions at ``x = 0`` and ``x = length`` (free where no point is).

        Raises
        ------
        ModeError
            If a kinematic condition lies strictly inside the beam (a pair of
            end conditions cannot describe it; use FE modes).
        """
        free = BendingBC.FREE if kind in (DeformationKind.BENDING_Y, DeformationKind.BENDING_Z) else AxialBC.FREE
        left = right = free
        for e in self.of_kind(kind):
            if abs(e.x) <= _TOL * self.length:
                left = e.bc
            elif abs(e.x - self.length) <= _TOL * self.length:
                right = e.bc
            elif e.kinematic:
                raise ModeError(f"{e.bc.value} condition at interior point {e.point!r} (x = {e.x:g})",
                                item=f"bodies.{self.body}", fix="use FE modes (fem_elements) for interior supports")
        return left, right


@dataclass(frozen=True)
class InterfaceCondition:
    """The condition at one point (interface) of an FE body: the master directions its modes hold.

    Parameters
    ----------
    point : str
    joint : str or None
        The joint(s) at the point, names joined by ``+``.
    held : tuple of 6-tuples
        Orthonormal rows :math:`C` acting on the master motion :math:`(u, \\theta)` in body axes:
        the modes meet :math:`C (\\Phi_m, \\Psi_m) = 0` there.
    labels : tuple of str
        The held directions by name (``ux`` ... ``rz``, body axes; only the
        in-plane ones for a planar structure), or a description of oblique ones.
    reason : str
    overridden : bool
    rule : Rule
    position : 3-tuple
        The master point (the node set's centroid) in the body frame.
    nodes : tuple of int
        The structure's nodes tied to it.
    transmits : tuple of 6-tuples
        Orthonormal rows of the directions every joint at the point constrains,
        counted by the rule or not: where the joints pass loads to the body
        (the unit loads of ``eigen+static``).
    """

    point: str
    joint: str | None
    held: tuple[tuple[float, ...], ...]
    labels: tuple[str, ...]
    reason: str
    overridden: bool = False
    rule: Rule = Rule.NO_JOINT
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    nodes: tuple[int, ...] = ()
    transmits: tuple[tuple[float, ...], ...] = ()

    @property
    def rows(self) -> np.ndarray:
        """The held rows as a (k, 6) array."""
        return np.asarray(self.held, dtype=float).reshape(-1, 6)

    @property
    def bc(self) -> str:
        """The conditions in one word: ``free``, ``held ux, uy`` ..."""
        return "free" if not self.labels else "held " + ", ".join(self.labels)


@dataclass(frozen=True)
class FEBoundary:
    """The chosen interface conditions of one FE body.

    Parameters
    ----------
    body : str
    interfaces : tuple of InterfaceCondition
        One per point, in point order.
    frame : ReferenceFrame
        The frame the conditions imply (:func:`symflex.flex.structure.rigid_analysis`):
        Buckens without conditions, tangent at an interface that holds every
        rigid motion, chord for conditions at several interfaces that hold them
        all together, partial Buckens when rigid modes are left.
    rigid_modes : int
        Rigid-body modes the conditions leave (the mechanism's motion of the body).
    structure : str
        The structure file.
    planar : bool
        The structure has only in-plane DOF.
    warnings : tuple of str
    """

    body: str
    interfaces: tuple[InterfaceCondition, ...]
    frame: ReferenceFrame
    rigid_modes: int
    structure: str
    planar: bool = False
    warnings: tuple[str, ...] = ()

    def at(self, point: str) -> InterfaceCondition:
        """The condition at ``point``."""
        for c in self.interfaces:
            if c.point == point:
                return c
        raise KeyError(point)


@dataclass(frozen=True)
class BoundaryChoice:
    """Conditions of all flexible bodies of a system.

    Parameters
    ----------
    topology : Topology
    bodies : tuple of BodyBoundary or FEBoundary
        One per flexible body (beams and FE bodies), model order.
    """

    topology: Topology
    bodies: tuple[BodyBoundary | FEBoundary, ...]

    def body(self, name: str) -> "BodyBoundary | FEBoundary":
        """The conditions of the flexible body ``name``."""
        for b in self.bodies:
            if b.body == name:
                return b
        raise ModelError(f"no flexible body named {name!r}", source=self.topology.system.source, item=name,
                         fix=f"use one of: {', '.join(b.body for b in self.bodies) or '(none)'}")

    @property
    def warnings(self) -> tuple[str, ...]:
        """All warnings, body by body."""
        return tuple(w for b in self.bodies for w in b.warnings)


def choose(system: System, topology: Topology | None = None, *, kinds: Iterable[DeformationKind] | None = None,
           ) -> BoundaryChoice:
    """Choose the end conditions of every flexible body by the rule (module docstring).

    Parameters
    ----------
    system : System
    topology : Topology, optional
        The result of :func:`symflex.topology.analyse`; computed if not given.
    kinds : iterable of DeformationKind, optional
        The kinds to decide for every body. Default: the kinds a body requests
        modes of, and the kinds its overrides name.

    Returns
    -------
    BoundaryChoice

    Raises
    ------
    ModelError
        For an oblique joint axis without an override, an override at an
        unknown point, or an unknown boundary-condition word.

    Warns
    -----
    BoundaryWarning
        For an override that contradicts the rule or makes the body
        statically indeterminate.
    """
    topology = analyse(system) if topology is None else topology
    check_declared_planar(system, topology)
    chosen = tuple(_fe_boundary(system, topology, body) if isinstance(body, FEBody) else
                   _body_boundary(system, topology, body, None if kinds is None else tuple(kinds))
                   for body in system.elastic_bodies)
    for b in chosen:
        for text in b.warnings:
            warnings.warn(text, BoundaryWarning, stacklevel=2)
    return BoundaryChoice(topology=topology, bodies=chosen)


# ------------------------------------------------------------------------ one body
def _body_boundary(system: System, topology: Topology, body: FlexibleBeam,
                   kinds: tuple[DeformationKind, ...] | None) -> BodyBoundary:
    item = f"bodies.{body.name}.modes.override"
    points = dict(body.points)
    overrides = {}
    for point, kind, word in body.modes.overrides:
        if point not in points:
            raise ModelError(f"override at unknown point {point!r}", source=system.source, item=f"{item}.{point}",
                             fix=f"use one of: {', '.join(points) or '(none: add points to the body)'}")
        overrides[(point, kind)] = parse_bc(word, kind, source=system.source, item=f"{item}.{point}.{kind.value}")
    if kinds is None:
        wanted = {k for k in DeformationKind if body.modes.requests(k)} | {k for _, k in overrides}
        kinds = tuple(k for k in DeformationKind if k in wanted)
    role = topology.role(body.name)
    attached = {p: [j for j in system.joints_of(body.name) if _point_on(j, body.name) == p] for p in points}
    ordered = sorted(points, key=lambda p: (points[p], p))

    ends, frames, notes = [], [], []
    for kind in kinds:
        row, changed = [], False
        for p in ordered:
            rule_end = _rule_end(system, role, body, p, attached[p], kind)
            if (p, kind) in overrides:
                row.append(_overridden(rule_end, overrides[(p, kind)], body, notes))
                changed |= isinstance(rule_end, _Undecided) or rule_end.bc is not row[-1].bc
            elif isinstance(rule_end, _Undecided):
                raise ModelError(rule_end.problem, source=system.source, item=f"{item}.{p}",
                                 fix=f"set [bodies.modes.override] {p} = {{ {kind.value} = \"...\" }}")
            else:
                row.append(rule_end)
        frames.append((kind, _frame(kind, row, body.length)))
        if changed:  # the rule's own choice (e.g. a loop) is never warned about
            notes.extend(_indeterminate(kind, row, body))
        ends.extend(row)
    if body.modes.total == 0 and not kinds:
        notes.append(f"{body.name}: no elastic modes requested: the beam is treated as rigid (the mass, "
                     "centre of mass and inertia of the undeformed beam); ask for modes in [bodies.modes]")
    return BodyBoundary(body=body.name, ends=tuple(ends), frames=tuple(frames), warnings=tuple(notes),
                        length=body.length)


def _point_on(joint: Joint, body: str) -> str:
    return joint.child_point if joint.child == body else joint.parent_point


def _joint_rule(role, joint: Joint) -> Rule:
    if joint.name in role.loop_joints:
        return Rule.LOOP_JOINT
    if joint.name == role.root_joint:
        return Rule.ROOT_JOINT
    return Rule.BRANCH_JOINT if role.on_loop else Rule.LEAF_JOINT


def _rule_end(system: System, role, body: FlexibleBeam, point: str, joints: list[Joint],
              kind: DeformationKind) -> "EndCondition | _Undecided":
    """The rule's condition at ``point`` with the directions its joints transmit, or why it cannot decide."""
    end = _rule_end_only(system, role, body, point, joints, kind)
    if isinstance(end, _Undecided) or not joints:
        return end
    constrained = {"t": [], "r": []}
    for j in joints:
        frame = j.frame(on_child=(j.child == body.name))
        constrained["t"] += [frame[:, a] for a in range(3) if a not in j.kind.free_translations]
        constrained["r"] += [frame[:, a] for a in range(3) if a not in j.kind.free_rotations]
    transmits = tuple(order for order, (motion, axis) in enumerate(_directions(kind))
                      if _in_span(constrained[motion], axis) is True)
    return dataclasses.replace(end, transmits=transmits)


def _rule_end_only(system: System, role, body: FlexibleBeam, point: str, joints: list[Joint],
                   kind: DeformationKind) -> "EndCondition | _Undecided":
    """The rule's condition at ``point``, or why it cannot decide (an oblique joint axis)."""
    x = dict(body.points)[point]
    free_bc = BendingBC.FREE if _is_bending(kind) else AxialBC.FREE
    joint_label = "+".join(j.name for j in joints) or None
    if not joints:
        return EndCondition(point, None, kind, free_bc, f"no joint at point {point!r} -> free", x=x,
                            rule=Rule.NO_JOINT)
    rules = [(_joint_rule(role, j), j) for j in joints]
    active = [(r, j) for r, j in rules if r.counts_dof]
    if not active:
        r, j = rules[0]
        if r is Rule.LEAF_JOINT:
            why = "leads toward the leaves; the body's kinematics do not rely on what lies beyond"
        else:
            why = "leads to a branch off the loop"
        names = ", ".join(f"{jj.name!r} (to {_other(jj, body.name)!r})" for _, jj in rules)
        return EndCondition(point, joint_label, kind, free_bc,
                            f"{r.proposal}: joint {names} {why} -> free", x=x, rule=r)

    fixed, freed = [], []
    for motion, axis, state in _joint_states([j for _, j in active], body.name, kind):
        name = _direction_name(motion, axis)
        if state is None:
            who = ", ".join(f"{j.name!r} ({j.kind.value})" for _, j in active)
            return _Undecided(point, joint_label, kind, x,
                              f"joint {who} is oblique to beam {body.name!r} at point {point!r}: {name} is "
                              f"neither constrained nor free, so the rule cannot choose the {kind.value} condition")
        (fixed if state else freed).append((motion, name))
    bc = _bc_from(kind, {m for m, _ in fixed})
    proposal = "Proposal II" if any(r is Rule.LOOP_JOINT for r, _ in active) else "Proposal I"
    who = " and ".join(f"{_ROLE_WORDS[r]} joint {j.name!r} ({j.kind.value})" for r, j in active)
    verb_s = "" if len(active) > 1 else "s"
    parts = []
    if fixed:
        parts.append(f"constrain{verb_s} " + ", ".join(n for _, n in fixed))
    if freed:
        parts.append(f"free{verb_s} " + ", ".join(n for _, n in freed))
    reason = f"{proposal}: {who} {', '.join(parts)} -> {bc.value}"
    others = [j for r, j in rules if not r.counts_dof]
    if others:
        reason += " (" + ", ".join(repr(j.name) for j in others) + " at the same point give no condition)"
    rule = Rule.LOOP_JOINT if proposal == "Proposal II" else Rule.ROOT_JOINT
    return EndCondition(point, joint_label, kind, bc, reason, x=x, rule=rule)


def _joint_states(joints: list[Joint], body: str, kind: DeformationKind) -> list[tuple[str, int, bool | None]]:
    """Per body direction the kind moves: (motion, axis, constrained by the joints / free / oblique: None).

    The joints' constrained subspaces are added, in the body frame.
    """
    constrained = {"t": [], "r": []}
    for j in joints:
        frame = j.frame(on_child=(j.child == body))
        constrained["t"] += [frame[:, a] for a in range(3) if a not in j.kind.free_translations]
        constrained["r"] += [frame[:, a] for a in range(3) if a not in j.kind.free_rotations]
    return [(motion, axis, _in_span(constrained[motion], axis)) for motion, axis in _directions(kind)]


def joint_condition(system: System, body: FlexibleBeam, point: str, kind: DeformationKind) -> BC | None:
    """The condition of ``kind`` that the joints at ``point`` give by their DOF, whatever their role.

    The rule uses it for a counted joint (root or loop side); a study asks it
    of every joint to know which conditions a joint admits there (e.g. a
    revolute joint constrains ``u_y`` and frees ``theta_z``: pinned).

    Returns
    -------
    BendingBC or AxialBC, or None
        None where no joint attaches at ``point``.

    Raises
    ------
    ModelError
        For a joint axis oblique to the beam (neither constrained nor free).
    """
    joints = [j for j in system.joints_of(body.name) if _point_on(j, body.name) == point]
    if not joints:
        return None
    fixed = set()
    for motion, axis, state in _joint_states(joints, body.name, kind):
        if state is None:
            raise ModelError(f"the joints at point {point!r} are oblique to beam {body.name!r}: "
                             f"{_direction_name(motion, axis)} is neither constrained nor free",
                             source=system.source, item=f"bodies.{body.name}.points.{point}",
                             fix="align the joint axes with the beam's body axes")
        if state:
            fixed.add(motion)
    return _bc_from(kind, fixed)


@dataclass(frozen=True)
class _Undecided:
    """A point where the rule cannot decide (oblique joint axis): only an override can."""

    point: str
    joint: str | None
    kind: DeformationKind
    x: float
    problem: str


_ROLE_WORDS = {Rule.ROOT_JOINT: "root-side", Rule.LOOP_JOINT: "loop"}


def _other(joint: Joint, body: str) -> str:
    return joint.parent if joint.child == body else joint.child


def _is_bending(kind: DeformationKind) -> bool:
    return kind in (DeformationKind.BENDING_Y, DeformationKind.BENDING_Z)


def _directions(kind: DeformationKind) -> list[tuple[str, int]]:
    """Body-frame directions a kind moves: ('t', axis) displacement, ('r', axis) rotation."""
    out = []
    if kind.displacement_axis is not None:
        out.append(("t", kind.displacement_axis))
    if kind.rotation_axis is not None:
        out.append(("r", kind.rotation_axis))
    return out


def _direction_name(motion: str, axis: int) -> str:
    return ("u_" if motion == "t" else "theta_") + "xyz"[axis]


def _in_span(vectors: list[np.ndarray], axis: int) -> bool | None:
    """True if body axis ``axis`` lies in span(vectors), False if orthogonal to it, None if oblique."""
    if not vectors:
        return False
    u, s, _ = np.linalg.svd(np.column_stack(vectors), full_matrices=False)
    basis = u[:, s > _TOL * max(1.0, s.max())]
    share = float(np.linalg.norm(basis[axis, :]))  # length of the projection of e_axis
    if share > 1 - 1e-6:
        return True
    if share < 1e-6:
        return False
    return None


def _bc_from(kind: DeformationKind, fixed: set[str]) -> BC:
    if not _is_bending(kind):
        return AxialBC.FIXED if fixed else AxialBC.FREE
    return {frozenset(): BendingBC.FREE, frozenset("t"): BendingBC.PINNED, frozenset("r"): BendingBC.SLIDING,
            frozenset("tr"): BendingBC.CLAMPED}[frozenset(fixed)]


# ------------------------------------------------------------------- overrides
def _overridden(rule_end: "EndCondition | _Undecided", bc: BC, body: FlexibleBeam,
                notes: list[str]) -> EndCondition:
    e = rule_end
    if isinstance(e, _Undecided):  # the override is the decision; nothing to contradict
        return EndCondition(e.point, e.joint, e.kind, bc, f"override: {bc.value} (the rule cannot decide: "
                            f"{e.problem})", True, e.x, Rule.OVERRIDE)
    if bc is not e.bc:
        notes.append(_contradiction(e, bc, body.name))
    return EndCondition(e.point, e.joint, e.kind, bc, f"override: {bc.value} (the rule gives "
                        f"{e.bc.value}: {e.reason})", True, e.x, Rule.OVERRIDE, e.transmits)


def _kinematic_names(kind: DeformationKind, bc: BC) -> set[str]:
    """The body directions an end condition holds fixed, e.g. {'u_y'} for a bending pin."""
    dirs = dict((order, _direction_name(m, a)) for order, (m, a) in enumerate(_directions(kind)))
    if not _is_bending(kind):
        return {dirs[0]} if bc is AxialBC.FIXED else set()
    return {dirs[order] for order in bc.kinematic_derivatives}  # order 0: w, order 1: w' (the rotation)


def _contradiction(e: EndCondition, bc: BC, body: str) -> str:
    rule_fixed, new_fixed = _kinematic_names(e.kind, e.bc), _kinematic_names(e.kind, bc)
    order = [_direction_name(m, a) for m, a in _directions(e.kind)]
    added = [n for n in order if n in new_fixed - rule_fixed]
    dropped = [n for n in order if n in rule_fixed - new_fixed]
    why = []
    if added:
        why.append(f"it holds {', '.join(added)} = 0 where the joint transmits no reaction, so the modes cannot "
                   "show the motion the joint allows there and more of them are needed (Heckmann 2010, double "
                   "pendulum: clamped modes converge more slowly than supported ones)")
    if dropped:
        why.append(f"it frees {', '.join(dropped)} where the joint holds the body, so the constraint reaction "
                   "must be built from many shapes (Heckmann 2010, slider crank: free modes converge more slowly "
                   "than supported ones)")
    return (f"body {body!r} point {e.point!r} {e.kind.value}: override {bc.value} contradicts the rule "
            f"({e.bc.value}: {e.reason}); " + "; ".join(why))


def _conditions(kind: DeformationKind, row: list[EndCondition], length: float) -> np.ndarray:
    """Kinematic conditions acting on the rigid modes: rows of (w(x), w'(x)) of w = a + b x."""
    rows = []
    for e in row:
        for order in e.kinematic:
            if _is_bending(kind):
                rows.append([1.0, e.x / length] if order == 0 else [0.0, 1.0])
            else:
                rows.append([1.0])
    return np.array(rows).reshape(-1, _RIGID_MODES[kind])


def _indeterminate(kind: DeformationKind, row: list[EndCondition], body: FlexibleBeam) -> list[str]:
    """A warning if the conditions are more than the rigid modes need (linearly dependent on them)."""
    c = _conditions(kind, row, body.length)
    k = c.shape[0]
    rank = int(np.linalg.matrix_rank(c)) if k else 0
    if k <= rank:
        return []
    words = "-".join(e.bc.value for e in row)
    return [f"body {body.name!r} {kind.value}: with the overrides the modes carry {k} kinematic conditions "
            f"({words}) where {_RIGID_MODES[kind]} remove the rigid-body modes; the body is statically "
            f"indeterminate with respect to its joints, its modes are stiffer than the structure in the "
            f"mechanism and converge more slowly"]


def _frame(kind: DeformationKind, row: list[EndCondition], length: float) -> ReferenceFrame:
    """The reference frame a kind's condition set implies (module docstring)."""
    c = _conditions(kind, row, length)
    if c.shape[0] == 0:
        return ReferenceFrame.BUCKENS
    if not _is_bending(kind):
        return ReferenceFrame.TANGENT
    if any(e.bc is BendingBC.CLAMPED for e in row):
        return ReferenceFrame.TANGENT
    pins = {round(e.x / length, 9) for e in row if e.bc is BendingBC.PINNED}
    if len(pins) >= 2:
        return ReferenceFrame.CHORD
    if np.linalg.matrix_rank(c) == 1:
        return ReferenceFrame.PARTIAL_BUCKENS
    return ReferenceFrame.NONE


# --------------------------------------------------------------------- FE bodies
def is_sid(body: FEBody) -> bool:
    """The FE body's data come from a SID file (its modes are given)."""
    return Path(body.structure).suffix.lower() == ".sid"


def fe_structure(system: System, body: FEBody) -> "FEStructure | SID":
    """The structure (or SID file) of an FE body, read and checked once per file (errors name the file)."""
    return load_sid(body.structure) if is_sid(body) else read_structure(body.structure)


def _fe_boundary(system: System, topology: Topology, body: FEBody) -> FEBoundary:
    """The rule at an FE body's interfaces.

    At each point the counted joints (root-side in a tree, every loop joint)
    hold the master directions they constrain, mapped into the body frame by
    the joint frame; the other joints and points without a joint are free.
    """
    if is_sid(body):
        return _sid_boundary(system, topology, body)
    st = fe_structure(system, body)
    item = f"bodies.{body.name}"
    overrides = dict(body.modes.overrides)
    role = topology.role(body.name)
    conditions, masters, notes = [], {}, []
    changed = False
    for point, spec in body.points:
        try:
            nodes = point_nodes(st, spec, f"{item}.points.{point}")
        except ModeError as err:
            raise ModelError(f"{err.message} (structure {st.source})", source=system.source, item=err.item,
                             fix=err.fix) from None
        position = st.coords[[st.node_index(i) for i in nodes]].mean(axis=0)
        joints = [j for j in system.joints_of(body.name) if _point_on(j, body.name) == point]
        cond = _fe_rule(role, body, point, joints, st.planar)
        if point in overrides:
            cond, differs = _fe_overridden(cond, overrides[point], body.name, st.planar, notes)
            changed |= differs
        transmits = _row_basis(np.array([r for j in joints for r in _joint_rows(body.name, j)]).reshape(-1, 6))
        cond = InterfaceCondition(cond.point, cond.joint, cond.held, cond.labels, cond.reason, cond.overridden,
                                  cond.rule, tuple(float(v) for v in position), nodes,
                                  tuple(tuple(float(v) for v in row) for row in transmits))
        conditions.append(cond)
        masters[point] = _Master(position, cond.rows, ())
    ra = rigid_analysis(st, masters)
    if changed:
        notes.extend(_fe_indeterminate(body.name, ra, conditions, st.planar))
    return FEBoundary(body.name, tuple(conditions), ra.frame, ra.n_rigid, st.source, st.planar, tuple(notes))


def _fe_rule(role, body: FEBody, point: str, joints: list[Joint], planar: bool) -> InterfaceCondition:
    """The rule's condition at one point of an FE body (see :func:`_fe_boundary`)."""
    label = "+".join(j.name for j in joints) or None
    if not joints:
        return InterfaceCondition(point, None, (), (), f"no joint at point {point!r} -> free", rule=Rule.NO_JOINT)
    rules = [(_joint_rule(role, j), j) for j in joints]
    active = [(r, j) for r, j in rules if r.counts_dof]
    if not active:
        r, _ = rules[0]
        why = ("leads toward the leaves; the body's kinematics do not rely on what lies beyond"
               if r is Rule.LEAF_JOINT else "leads to a branch off the loop")
        names = ", ".join(f"{jj.name!r} (to {_other(jj, body.name)!r})" for _, jj in rules)
        return InterfaceCondition(point, label, (), (), f"{r.proposal}: joint {names} {why} -> free", rule=r)
    rows = []
    words = []
    for r, j in active:
        held_t = [a for a in range(3) if a not in j.kind.free_translations]
        held_r = [a for a in range(3) if a not in j.kind.free_rotations]
        rows += _joint_rows(body.name, j)
        held_names = [f"t{'xyz'[a]}" for a in held_t] + [f"r{'xyz'[a]}" for a in held_r]
        free_names = [c.label for c in j.kind.coordinates]
        text = f"{_ROLE_WORDS[r]} joint {j.name!r} ({j.kind.value})"
        parts = []
        if held_names:
            parts.append("holds " + ", ".join(held_names))
        if free_names:
            parts.append("frees " + ", ".join(free_names))
        words.append(f"{text} {' and '.join(parts)} (joint axes)")
    held = _row_basis(np.array(rows))
    labels = _held_labels(held, planar)
    proposal = "Proposal II" if any(r is Rule.LOOP_JOINT for r, _ in active) else "Proposal I"
    reason = f"{proposal}: {' and '.join(words)} -> {'held ' + ', '.join(labels) if labels else 'free'}"
    others = [j for r, j in rules if not r.counts_dof]
    if others:
        reason += " (" + ", ".join(repr(j.name) for j in others) + " at the same point give no condition)"
    rule = Rule.LOOP_JOINT if proposal == "Proposal II" else Rule.ROOT_JOINT
    return InterfaceCondition(point, label, tuple(tuple(float(v) for v in row) for row in held), labels, reason,
                              rule=rule)


def _joint_rows(body: str, joint: Joint) -> list[np.ndarray]:
    """Rows (on the master motion, body axes) of the directions ``joint`` constrains at its point on ``body``."""
    frame = joint.frame(on_child=(joint.child == body))
    rows = [np.concatenate([frame[:, a], np.zeros(3)]) for a in range(3) if a not in joint.kind.free_translations]
    rows += [np.concatenate([np.zeros(3), frame[:, a]]) for a in range(3) if a not in joint.kind.free_rotations]
    return rows


def _row_basis(rows: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the span of ``rows`` (k x 6), axis-aligned rows kept as they are."""
    if rows.size == 0:
        return np.zeros((0, 6))
    units = [np.eye(6)[i] for i in range(6) if _in_row_span(rows, np.eye(6)[i]) is True]
    u, s, vh = np.linalg.svd(rows, full_matrices=False)
    rank = int(np.sum(s > 1e-9 * max(s.max(), 1.0)))
    if len(units) == rank:
        return np.array(units).reshape(-1, 6)
    return vh[:rank]


def _in_row_span(rows: np.ndarray, e: np.ndarray) -> bool | None:
    """True if ``e`` lies in the span of ``rows``, False if orthogonal to it, None if oblique."""
    if rows.size == 0:
        return False
    u, s, vh = np.linalg.svd(rows, full_matrices=False)
    basis = vh[s > 1e-9 * max(s.max(), 1.0)]
    share = float(np.linalg.norm(basis @ e))
    return True if share > 1 - 1e-6 else False if share < 1e-6 else None


_PLANAR_LABELS = ("ux", "uy", "rz")


def _held_labels(held: np.ndarray, planar: bool) -> tuple[str, ...]:
    """Names of the held directions: body-axis components, or oblique rows counted."""
    states = [_in_row_span(held, np.eye(6)[i]) for i in range(6)]
    names = [FE_COMPONENTS[i] for i in range(6) if states[i] is True]
    if planar:
        names = [n for n in names if n in _PLANAR_LABELS]
    if any(s is None for s in states):
        k = held.shape[0] - sum(1 for s in states if s is True)
        names.append(f"{k} oblique direction{'s' if k != 1 else ''}")
    return tuple(names)


def _fe_overridden(rule_cond: InterfaceCondition, comps: tuple[str, ...], body: str, planar: bool,
                   notes: list[str]) -> tuple[InterfaceCondition, bool]:
    """The override's condition at a point, with a note when it differs from the rule's."""
    rows = np.array([np.eye(6)[FE_COMPONENTS.index(c)] for c in comps]).reshape(-1, 6)
    labels = _held_labels(rows, planar)
    rule_set, new_set = set(rule_cond.labels), set(labels)
    differs = rule_set != new_set
    if differs:
        added = [c for c in labels if c not in rule_set]
        dropped = [c for c in rule_cond.labels if c not in new_set]
        why = []
        if added:
            why.append(f"it holds {', '.join(added)} where the joint transmits no reaction, so the modes cannot "
                       "show the motion the joint allows there and more of them are needed")
        if dropped:
            why.append(f"it frees {', '.join(dropped)} where the joint holds the body, so the constraint reaction "
                       "must be built from many shapes")
        notes.append(f"body {body!r} point {rule_cond.point!r}: override {'held ' + ', '.join(labels) if labels else 'free'}"
                     f" contradicts the rule ({rule_cond.bc}: {rule_cond.reason}); " + "; ".join(why))
    word = "held " + ", ".join(labels) if labels else "free"
    return InterfaceCondition(rule_cond.point, rule_cond.joint, tuple(tuple(float(v) for v in r) for r in rows),
                              labels, f"override: {word} (the rule gives {rule_cond.bc}: {rule_cond.reason})",
                              True, Rule.OVERRIDE), differs


def _fe_indeterminate(body: str, ra, conditions: list[InterfaceCondition], planar: bool) -> list[str]:
    """A note when the conditions are more than the rigid motions need (statically indeterminate)."""
    cols = [0, 1, 5] if planar else list(range(6))   # master directions the structure has
    held = sum(int(np.linalg.matrix_rank(c.rows[:, cols])) if c.rows.size else 0 for c in conditions)
    removed = ra.present.shape[1] - ra.n_rigid
    if held <= removed:
        return []
    return [f"body {body!r}: with the overrides the modes carry {held} interface conditions where {removed} remove "
            "the rigid-body motions; the body is statically indeterminate with respect to its joints, its modes are "
            "stiffer than the structure in the mechanism and converge more slowly"]


def _sid_boundary(system: System, topology: Topology, body: FEBody) -> FEBoundary:
    """The rule at the nodes of a SID body: shown and checked against the file's modes, which are given.

    A held direction the modes do not meet, or a direction the joint frees
    that every mode holds, is noted (the file's modes then converge like an
    override of the rule would).
    """
    sid = fe_structure(system, body)
    item = f"bodies.{body.name}"
    if body.modes.overrides:
        raise ModelError("a SID file carries its modes: overrides cannot change them", source=system.source,
                         item=f"{item}.modes.override", fix="remove the override, or export the FE structure instead")
    if body.modes.method is not ModeMethod.EIGEN:
        raise ModelError(f"a SID file carries its modes: method {body.modes.method.value!r} needs K and M",
                         source=system.source, item=f"{item}.modes.method",
                         fix="remove the method, or give the FE structure (.json or .npz) instead")
    planar = sid_is_planar(sid)
    numbers = [nd.number for nd in sid.nodes]
    role = topology.role(body.name)
    conditions, masters, notes = [], {}, []
    for point, spec in body.points:
        if isinstance(spec, str):
            raise ModelError(f"a SID file has no node sets (node set {spec!r})", source=system.source,
                             item=f"{item}.points.{point}", fix=f"name a node of its frame: {point} = {{ node = 1 }}")
        if spec not in numbers:
            raise ModelError(f"the point lies on no node: the SID file has no node {spec} (structure {sid.source})",
                             source=system.source, item=f"{item}.points.{point}",
                             fix=f"use one of its nodes {min(numbers)}..{max(numbers)}")
        nd = sid.node(spec)
        position = nd.objects["origin"].M0[:, 0]
        joints = [j for j in system.joints_of(body.name) if _point_on(j, body.name) == point]
        cond = _fe_rule(role, body, point, joints, planar)
        shapes = np.vstack([nd.objects["phi"].M0, nd.objects["psi"].M0])
        scale = max(float(np.abs(shapes).max(initial=0.0)), 1e-300)
        missed = [lab for lab, row in zip(_unit_labels(cond.rows), cond.rows) if np.abs(row @ shapes).max(initial=0.0) > 1e-6 * scale]
        # a direction the joint frees that every mode holds here, though the modes move it at other nodes
        moved = np.max([np.abs(np.vstack([n.objects["phi"].M0, n.objects["psi"].M0])).max(axis=1, initial=0.0)
                        for n in sid.nodes if n.number != spec] + [np.zeros(6)], axis=0)
        extra = [FE_COMPONENTS[i] for i in range(6) if (not planar or FE_COMPONENTS[i] in _PLANAR_LABELS)
                 and _in_row_span(cond.rows, np.eye(6)[i]) is False and sid.nq
                 and np.abs(shapes[i]).max(initial=0.0) <= 1e-9 * _global_scale(sid)
                 and moved[i] > 1e-6 * _global_scale(sid)]
        reason = cond.reason + "; the modes are the SID file's"
        if missed:
            notes.append(f"body {body.name!r} point {point!r}: the SID file's modes do not hold {', '.join(missed)} "
                         "where the rule holds it: the constraint reaction must be built from many shapes")
        if extra and joints:
            notes.append(f"body {body.name!r} point {point!r}: the SID file's modes hold {', '.join(extra)} where "
                         "the joint frees it: more modes are needed to show the motion the joint allows")
        cond = InterfaceCondition(point, cond.joint, cond.held, cond.labels, reason, False, cond.rule,
                                  tuple(float(v) for v in position), (int(spec),))
        conditions.append(cond)
        masters[point] = _Master(position, cond.rows, ())
    present = np.eye(6)[:, [0, 1, 5]] if planar else np.eye(6)
    ra = rigid_left(present, masters)
    return FEBoundary(body.name, tuple(conditions), ra.frame, ra.n_rigid, sid.source, planar, tuple(notes))


def _unit_labels(rows: np.ndarray) -> list[str]:
    """A name per held row: its body-axis component when it is one, else 'oblique'."""
    out = []
    for row in rows:
        i = int(np.argmax(np.abs(row)))
        out.append(FE_COMPONENTS[i] if abs(abs(row[i]) - 1.0) < 1e-9 else "an oblique direction")
    return out


def _global_scale(sid) -> float:
    return max([float(np.abs(np.vstack([nd.objects["phi"].M0, nd.objects["psi"].M0])).max(initial=0.0))
                for nd in sid.nodes] + [1e-300])
