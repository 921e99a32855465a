r"""The mode sets a study may compare for one flexible beam: which end conditions its joints admit.

A mode set is a pair of bending end conditions, ``"<at x=0>-<at x=L>"``
(e.g. ``"pinned-free"``), of the beam's ``bending_y`` modes. Its elastic
modes are expressed in the floating frame the conditions imply
(``docs/architecture.md``, reference frames), so a condition is a choice of
that frame, not a support, as long as the frame's rigid motion can take up
what the joints allow. Hence, at each end:

* with no joint there, only ``free`` is admitted (nothing holds the point);
* with joints there, giving the condition ``J`` by their degrees of freedom
  (:func:`symflex.boundary.joint_condition`; a revolute joint: ``pinned``),
  every condition whose kinematic conditions are among ``J``'s (``J`` itself,
  ``free``, for a clamp also ``pinned`` and ``sliding``), and ``clamped`` where
  the joints hold the point's displacement: the tangent frame at a joint,
  whose free rotation is then the frame's rotation (Heckmann's clamped-free
  comparison).

A set is *statically indeterminate* when its kinematic conditions on the
rigid modes :math:`w = a + b\,x` of the beam,

.. math:: w(x_e) = a + b\,x_e = 0 \ \text{(pin, clamp)}, \qquad w'(x_e) = b = 0 \ \text{(slide, clamp)},

are more than the two rigid modes, or dependent (rank below their number):
its modes then cannot show a motion the joints allow (e.g. clamped-pinned:
no end slope at the clamp relative to the chord). Such a set is left out of
the defaults and accepted, with a warning, only when asked for.

FE bodies (``type = "fe"``): a mode set is one condition per interface point with a joint, named
``"A:held,B:free"``. At such a point:

* ``held``: the master directions its joints constrain (all joints there, counted by the rule or not:
  :attr:`symflex.boundary.InterfaceCondition.transmits`), what the rule gives a counted joint;
* ``free``: no condition;
* ``clamped``: every master direction, where the joints hold the point's displacement (the tangent
  frame at a joint, as ``clamped`` at a beam's pinned end);
* components joined by ``+`` (``ux+uy``): some of the held directions.

A point without a joint is free in every set and not named. A point left out of a set takes the rule's
condition. A set is statically indeterminate when its held rows on the structure's rigid motions
:math:`u = a + \alpha\times c,\ \theta = \alpha` at the masters are dependent (rank below their
number), as for beams.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import numpy as np

from symflex.boundary import BendingBC, BoundaryChoice, _held_labels, joint_condition
from symflex.errors import ModeError, StudyError, SymflexWarning
from symflex.model import DeformationKind, FlexibleBeam, System
from symflex.model.elements import FE_COMPONENTS

#: Order in which the defaults list the words at an end.
_ORDER = (BendingBC.PINNED, BendingBC.FREE, BendingBC.CLAMPED, BendingBC.SLIDING)
_TOL = 1e-9


class StudyWarning(SymflexWarning):
    """A study request that is accepted but likely to mislead (a statically indeterminate mode set)."""


Pair = tuple[BendingBC, BendingBC]


def set_name(pair: Pair) -> str:
    """``(PINNED, FREE)`` -> ``"pinned-free"``."""
    return f"{pair[0].value}-{pair[1].value}"


def parse_set(text: str, *, source: str = "api", item: str = "sets") -> Pair:
    """``"pinned-free"`` (aliases allowed: ``supported``) -> the pair of :class:`BendingBC`.

    Raises
    ------
    StudyError
        For a word that is not two bending conditions joined by ``-``.
    """
    parts = str(text).strip().lower().split("-")
    if len(parts) != 2:
        raise StudyError(f"{text!r} is not a mode set '<at x=0>-<at x=L>'", source=source, item=item,
                         fix="write two bending conditions joined by '-', e.g. pinned-free")
    try:
        return BendingBC.parse(parts[0]), BendingBC.parse(parts[1])
    except ModeError as err:
        raise StudyError(f"{text!r}: {err.message}", source=source, item=item, fix=err.fix) from None


@dataclass(frozen=True)
class EndWords:
    """What the joints at one end of a beam admit.

    Parameters
    ----------
    x : float
        The end's axis position (0 or the length).
    points : tuple of str
        The body's points there.
    joints : tuple of str
        The joints attached there.
    joint_bc : BendingBC or None
        The condition the joints give by their DOF (None: no joint).
    words : tuple of BendingBC
        The admitted conditions (module docstring).
    """

    x: float
    points: tuple[str, ...]
    joints: tuple[str, ...]
    joint_bc: BendingBC | None
    words: tuple[BendingBC, ...]

    def describe(self) -> str:
        where = f"x = {self.x:g}" + (f" (point {', '.join(self.points)})" if self.points else "")
        if self.joint_bc is None:
            return f"{where} has no joint"
        return f"{where}: joint {', '.join(self.joints)} gives {self.joint_bc.value}"


def _admitted(joint_bc: BendingBC | None) -> tuple[BendingBC, ...]:
    if joint_bc is None:
        return (BendingBC.FREE,)
    held = set(joint_bc.kinematic_derivatives)          # 0: w held, 1: w' held
    ok = [w for w in _ORDER if set(w.kinematic_derivatives) <= held or (w is BendingBC.CLAMPED and 0 in held)]
    return tuple(ok)


def end_words(system: System, beam: FlexibleBeam) -> tuple[EndWords, EndWords]:
    """The admitted conditions at ``x = 0`` and at ``x = L`` of ``beam``'s ``bending_y`` modes."""
    ends = []
    for x_end in (0.0, beam.length):
        points = tuple(p for p, x in beam.points if abs(x - x_end) <= _TOL * beam.length)
        held: set[int] = set()
        joints: list[str] = []
        any_joint = False
        for p in points:
            bc = joint_condition(system, beam, p, DeformationKind.BENDING_Y)
            if bc is None:
                continue
            any_joint = True
            held |= set(bc.kinematic_derivatives)
            joints += [j.name for j in system.joints_of(beam.name)
                       if (j.child_point if j.child == beam.name else j.parent_point) == p]
        joint_bc = _bc_holding(held) if any_joint else None
        ends.append(EndWords(x_end, points, tuple(joints), joint_bc, _admitted(joint_bc)))
    return ends[0], ends[1]


def _bc_holding(held: set[int]) -> BendingBC:
    return {frozenset(): BendingBC.FREE, frozenset({0}): BendingBC.PINNED, frozenset({1}): BendingBC.SLIDING,
            frozenset({0, 1}): BendingBC.CLAMPED}[frozenset(held)]


def indeterminate(pair: Pair, length: float) -> bool:
    """Whether the set's kinematic conditions are more than, or dependent on, the two rigid modes."""
    rows = []
    for bc, x in zip(pair, (0.0, length)):
        for order in bc.kinematic_derivatives:
            rows.append([1.0, x / length] if order == 0 else [0.0, 1.0])
    if not rows:
        return False
    return int(np.linalg.matrix_rank(np.array(rows))) < len(rows)


def rule_pair(choice: BoundaryChoice, beam: FlexibleBeam) -> Pair:
    """The rule's ``bending_y`` end conditions of ``beam``."""
    return choice.body(beam.name).end_pair(DeformationKind.BENDING_Y)


def admissible_sets(system: System, beam: FlexibleBeam, choice: BoundaryChoice) -> tuple[Pair, ...]:
    """Every admissible, statically determinate set of ``beam``, the rule's first."""
    rule = rule_pair(choice, beam)
    left, right = end_words(system, beam)
    rest = [(a, b) for a in left.words for b in right.words
            if (a, b) != rule and not indeterminate((a, b), beam.length)]
    return (rule,) + tuple(rest)


def check_set(system: System, beam: FlexibleBeam, pair: Pair, *, item: str = "sets") -> Pair:
    """Refuse a set whose conditions the joints at its ends do not admit; warn if it is indeterminate.

    Raises
    ------
    StudyError
        Naming the end, its joints and the conditions they admit.

    Warns
    -----
    StudyWarning
        For a statically indeterminate set (module docstring).
    """
    for bc, end in zip(pair, end_words(system, beam)):
        if bc not in end.words:
            raise StudyError(f"{set_name(pair)}: {bc.value} at {end.describe()}, which does not admit it",
                             source=system.source, item=f"{item} ({beam.name})",
                             fix="use there one of: " + ", ".join(w.value for w in end.words))
    if indeterminate(pair, beam.length):
        warnings.warn(f"{beam.name}: mode set {set_name(pair)} is statically indeterminate with respect to the "
                      "joints (more kinematic conditions than the two rigid modes take): its modes cannot show a "
                      "motion the joints allow and will not converge to the reference", StudyWarning, stacklevel=2)
    return pair


#: The suffix of the rule's set plus static modes at the loaded points (``pinned-free+static``).
STATIC_SUFFIX = "+static"


def loaded_points(system: System, beam: FlexibleBeam, choice: BoundaryChoice) -> tuple[str, ...]:
    """The points of ``beam`` that carry a load other than the root's: a joint other than the root-side
    one, a force or a spring; along the axis.

    The root-side joint is where the body hangs (:meth:`symflex.topology.Topology.role`); every other
    joint passes the load of what it carries (the second link at the elbow, the slider at the pin).
    """
    root = choice.topology.role(beam.name).root_joint
    points = set()
    for j in system.joints_of(beam.name):
        if j.name != root:
            points.add(j.child_point if j.child == beam.name else j.parent_point)
    points |= {f.point for f in system.forces if f.body == beam.name}
    points |= {p for s in system.springs for b, p in ((s.body_a, s.point_a), (s.body_b, s.point_b))
               if b == beam.name and p is not None}
    where = dict(beam.points)
    return tuple(sorted(points, key=lambda p: (where[p], p)))



# ------------------------------------------------------------------ FE bodies


#: The words of an FE interface point, in the defaults' order after the rule's.
FE_WORDS = ("held", "free", "clamped")

FESet = tuple[tuple[str, tuple[str, ...]], ...]


@dataclass(frozen=True)
class FEPointWords:
    """What the joints at one interface point of an FE body admit.

    Parameters
    ----------
    point : str
    joints : tuple of str
    position : (3,) tuple
        The master point in the body frame.
    held : tuple of str
        The components its joints constrain (body axes; in-plane ones of a planar structure).
    present : tuple of str
        The components the structure has there (all six, or ux, uy, rz).
    rule : tuple of str
        The components the rule's (or the model's override's) condition holds.
    """

    point: str
    joints: tuple[str, ...]
    position: tuple[float, float, float]
    held: tuple[str, ...]
    present: tuple[str, ...]
    rule: tuple[str, ...]

    @property
    def words(self) -> tuple[str, ...]:
        """The admitted words (module section above)."""
        clamp = set(self.held) >= {c for c in ("ux", "uy", "uz") if c in self.present} and self.held
        return ("held", "free") + (("clamped",) if clamp and set(self.held) != set(self.present) else ())

    def components(self, word: str, *, source: str = "api", item: str = "sets", text: str = "") -> tuple[str, ...]:
        """The held components of ``word`` at this point; refuses a word the joints do not admit."""
        w = word.strip().lower()
        fix = f"use at {self.point} one of: " + ", ".join(self.words) + (
            " (or some of " + "+".join(self.held) + ")" if self.held else "")
        if w == "free":
            return ()
        if w == "held":
            return self.held
        if w == "clamped":
            if "clamped" not in self.words:
                raise StudyError(f"{text}: clamped at point {self.point} (joint {', '.join(self.joints)}), whose "
                                 "joints do not hold its displacement", source=source, item=item, fix=fix)
            return self.present
        comps = tuple(c.strip() for c in w.split("+"))
        if not all(c in FE_COMPONENTS for c in comps):
            raise StudyError(f"{text}: unknown condition {word!r} at point {self.point}", source=source, item=item,
                             fix=fix)
        extra = [c for c in comps if c not in self.held]
        if extra:
            raise StudyError(f"{text}: {', '.join(extra)} held at point {self.point}, where joint "
                             f"{', '.join(self.joints)} frees {'it' if len(extra) == 1 else 'them'}", source=source,
                             item=item, fix=fix)
        return tuple(c for c in FE_COMPONENTS if c in comps)

    def word(self, comps: tuple[str, ...]) -> str:
        """The name of a condition: ``free``, ``held``, ``clamped`` or its components joined by ``+``."""
        if not comps:
            return "free"
        if set(comps) == set(self.held):
            return "held"
        if set(comps) == set(self.present):
            return "clamped"
        return "+".join(comps)


def fe_points(system: System, body, choice: BoundaryChoice) -> tuple[FEPointWords, ...]:
    """The interface points of an FE body that carry a joint, with what they admit.

    Raises
    ------
    StudyError
        For joint axes oblique to the body axes (no body-axis condition says ``held`` there).
    """
    boundary = choice.body(body.name)
    present = ("ux", "uy", "rz") if boundary.planar else FE_COMPONENTS
    out = []
    for c in boundary.interfaces:
        if c.joint is None:
            continue
        held = _held_labels(np.asarray(c.transmits, float).reshape(-1, 6), boundary.planar)
        if any("oblique" in h for h in held + c.labels):
            raise StudyError(f"point {c.point} of {body.name}: joint axes oblique to the body axes", source=system.source,
                             item=f"bodies.{body.name}.points.{c.point}",
                             fix="a study names conditions by body-axis components: align the joint with the body axes")
        out.append(FEPointWords(c.point, tuple(c.joint.split("+")), c.position, held, present, c.labels))
    return tuple(out)


def fe_set_name(points: tuple[FEPointWords, ...], fe_set: FESet) -> str:
    """``(("A", ("ux", "uy")), ("B", ()))`` -> ``"A:held,B:free"``."""
    by = dict(fe_set)
    return ",".join(f"{p.point}:{p.word(by[p.point])}" for p in points)


def fe_rule_set(points: tuple[FEPointWords, ...]) -> FESet:
    """The rule's set (the model's overrides included)."""
    return tuple((p.point, p.rule) for p in points)


def parse_fe_set(text: str, points: tuple[FEPointWords, ...], *, source: str = "api", item: str = "sets") -> FESet:
    """``"A:held,B:free"`` -> the set; a point left out takes the rule's condition.

    Raises
    ------
    StudyError
        For a part that is not ``POINT:WORD``, a point without a joint or not of the body, a word the
        point's joints do not admit.
    """
    by = {p.point: p for p in points}
    chosen = {p.point: p.rule for p in points}
    fix_all = (f"write a condition per interface point, e.g. the rule's {fe_set_name(points, fe_rule_set(points))}"
               f" (conditions: {', '.join(FE_WORDS)} or held components joined by +)")
    for part in [w for w in str(text).split(",") if w.strip()]:
        if ":" not in part:
            raise StudyError(f"{text!r} is not an FE mode set 'POINT:CONDITION,...'", source=source, item=item,
                             fix=fix_all)
        name, word = (s.strip() for s in part.split(":", 1))
        if name not in by:
            raise StudyError(f"{text!r}: {name!r} is not an interface point with a joint", source=source,
                             item=item, fix="name some of: " + ", ".join(by) if by else "the body has no joint")
        chosen[name] = by[name].components(word, source=source, item=item, text=repr(text))
    return tuple((p.point, chosen[p.point]) for p in points)


def fe_indeterminate(points: tuple[FEPointWords, ...], fe_set: FESet) -> bool:
    r"""Whether the set's held rows on the rigid motions are dependent (module section above).

    A held component :math:`k` at the master :math:`c` is the row :math:`e_k^T [I, -\tilde c; 0, I]` on
    the rigid motion :math:`(a, \alpha)`, restricted to the directions the structure has.
    """
    rows = []
    by = dict(fe_set)
    for p in points:
        c = np.asarray(p.position, float)
        T = np.eye(6)
        T[:3, 3:] = -np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        rows += [T[FE_COMPONENTS.index(k)] for k in by[p.point]]
    if not rows:
        return False
    cols = [FE_COMPONENTS.index(k) for k in points[0].present] if points else list(range(6))
    A = np.array(rows)[:, cols]
    return int(np.linalg.matrix_rank(A, tol=1e-9 * max(np.abs(A).max(), 1.0))) < len(rows)


def fe_admissible_sets(points: tuple[FEPointWords, ...]) -> tuple[FESet, ...]:
    """Every statically determinate set of ``held``/``free`` (and ``clamped``) words, the rule's first."""
    rule = fe_rule_set(points)
    combos = itertools.product(*[[(p.point, p.components(w)) for w in p.words] for p in points])
    rest = [tuple(c) for c in combos if tuple(c) != rule and not fe_indeterminate(points, tuple(c))]
    return (rule,) + tuple(dict.fromkeys(rest))


def check_fe_set(system: System, body, points: tuple[FEPointWords, ...], fe_set: FESet) -> FESet:
    """Warn for a statically indeterminate FE set (the words are checked by :func:`parse_fe_set`)."""
    if fe_indeterminate(points, fe_set):
        warnings.warn(f"{body.name}: mode set {fe_set_name(points, fe_set)} is statically indeterminate with respect "
                      "to the joints (its held directions are dependent on the rigid motions): its modes cannot "
                      "show a motion the joints allow", StudyWarning, stacklevel=2)
    return fe_set
