r"""The comparison studies of a model file: what ``symflex study MODEL.toml`` runs.

:func:`studies_of` turns a :class:`~symflex.model.System` and its study
settings (the model file's ``[study]`` table, overridden by the command line)
into one :class:`~symflex.studies.comparison.ComparisonStudy` per studied
flexible body:

* the bodies: the given ones, or every flexible body in turn; the others are
  held at the rule's mode sets with the reference's mode count (and follow
  each run's stiffening setting);
* the mode sets: the given ones (each checked against what its joints admit,
  :mod:`symflex.studies.sets`), or every admissible, statically determinate
  set, the rule's first; the rule's set is always compared, as it gives the
  reference;
* the other set of tables A, B, C: the given one, or free-free (clamped-free
  where the rule gives free-free);
* the rule's set plus static (attachment) modes at the body's loaded points
  (``<rule>+static``, :func:`static_set`), by default where the loads give any
  static mode the rule's conditions leave free, compared at equal numbers of
  modal coordinates (``static = false`` or ``--no-static``: not);
* the scenario: the model's initial values, drivers, forces and
  ``[simulation]`` settings, with the study's ``t_end`` and ``n_out``;
* the common frame of the deformations, from the body's role: the chord
  through its loop joints for a body on a loop; for a tree body, by the rule's
  condition at its root joint, the pinned mean axis (pinned), the tangent
  frame (clamped) or the mean axis (free, sliding); or the one named.
"""

from __future__ import annotations

import dataclasses
from typing import Mapping, Sequence

import numpy as np

from symflex.boundary import BendingBC, BoundaryChoice, choose, is_sid
from symflex.errors import StudyError
from symflex.model import DeformationKind, FEBody, FlexibleBeam, ModeMethod, StudySettings, System
from symflex.model.system import MAX_REFERENCE_MODES
from symflex.studies.comparison import ComparisonStudy, StaticSet
from symflex.studies.metrics import CommonFrame
from symflex.studies.runner import (CRAIG_BAMPTON, Scenario, Variant, fe_static_loads, fe_variant_modes,
                                    static_loads, variant_modeset)
from symflex.studies.sets import (STATIC_SUFFIX, FEPointWords, FESet, Pair, admissible_sets, check_fe_set, check_set,
                                  fe_admissible_sets, fe_points, fe_rule_set, fe_set_name,
                                  loaded_points, parse_fe_set, parse_set, rule_pair, set_name)

__all__ = ["studies_of", "held_system", "default_other", "common_frame", "static_set"]


def _item(items: Mapping[str, str], key: str) -> str:
    return items.get(key, f"study.{key}")


def studies_of(system: System, settings: StudySettings | None = None, *,
               items: Mapping[str, str] | None = None) -> list[ComparisonStudy]:
    """One comparison study per studied flexible body of ``system`` (module docstring).

    Parameters
    ----------
    system : System
    settings : StudySettings, optional
        Default: the model's own ``[study]`` table, or the defaults.
    items : mapping of str to str, optional
        The item to name in an error for a setting (e.g. ``{"body": "--body"}`` for a value given on the
        command line); default ``study.<key>``.

    Raises
    ------
    StudyError
        For a model without flexible bodies, an unknown or rigid body, a mode set its joints do not admit,
        an other set equal to the rule's, reference counts not above the compared ones, an unknown probe
        point or angle-rate parameter.
    """
    items = dict(items or {})
    settings = settings or system.study or StudySettings()
    src = system.source
    flexible = {b.name: b for b in system.elastic_bodies}
    if not flexible:
        raise StudyError("the model has no flexible body to study", source=src, item="bodies",
                         fix='make a body a beam (type = "beam") with [bodies.modes], or an FE body (type = "fe")')
    # a SID file carries its modes: no set of conditions to compare (named: refused below)
    names = settings.body or tuple(n for n, b in flexible.items() if not (isinstance(b, FEBody) and is_sid(b)))
    if not names:
        names = tuple(flexible)
    for name in names:
        if name not in flexible:
            known = {b.name for b in system.bodies}
            kind = "the ground" if name == system.ground.name else "a rigid body"
            what = f"{name!r} is {kind}: a study compares the mode sets of a flexible body" \
                if name in known else f"no body {name!r} in the model"
            raise StudyError(what, source=src, item=_item(items, "body"), fix="name one of: " + ", ".join(flexible))
        if isinstance(flexible[name], FEBody) and is_sid(flexible[name]):
            raise StudyError(f"{name!r} comes from a SID file, which carries its modes: a study compares the "
                             "eigenmodes of boundary conditions", source=src, item=_item(items, "body"),
                             fix=f"give {name} the FE structure (.json, .npz), or study another body")
        if getattr(flexible[name].modes, "method", None) is ModeMethod.RITZ:
            raise StudyError(f"{name!r} has user Ritz functions: a study compares the eigenmode sets of "
                             "boundary conditions", source=src, item=_item(items, "body"),
                             fix=f'give {name} method = "eigen" for the study, or study another body')
    n_max = max(settings.modes)
    if min(settings.reference) <= n_max:
        raise StudyError(f"the reference counts {settings.reference[0]}, {settings.reference[1]} must exceed the "
                         f"largest compared count {n_max}", source=src, item=_item(items, "reference"),
                         fix=f"give e.g. --reference {n_max + 5},{min(n_max + 9, MAX_REFERENCE_MODES)} "
                             "(or fewer --modes)")
    choice = choose(system)
    studies = []
    for name in names:
        beam = flexible[name]
        if isinstance(beam, FEBody):
            studies.append(fe_study(system, beam, choice, settings, items, multiple=len(flexible) > 1))
            continue
        rule = rule_pair(choice, beam)
        sets = _sets(system, beam, choice, settings, items)
        other = _other(system, beam, choice, settings, items, rule, sets)
        if other is not None and other not in sets:
            sets = sets + (other,)
        static = static_set(system, beam, choice, settings, items)
        names = tuple(set_name(p) for p in sets)
        if static is not None:     # beside the rule's set, whose eigenmodes it extends
            names = names[:1] + (static.name,) + names[1:]
        frame, frame_x, probe = common_frame(system, beam, choice, settings, items)
        sim = system.simulation
        scenario = Scenario(t_end=settings.t_end if settings.t_end is not None else sim.t_end,
                            n_out=settings.n_out if settings.n_out is not None else sim.n_out,
                            reltol=sim.reltol, abstol=sim.abstol)
        label = settings.name or system.name
        pub = _published(system, beam, choice, settings, rule, sets, other)
        studies.append(ComparisonStudy(
            name=f"{label}-{name}" if len(flexible) > 1 else label,
            system=held_system(system, name, settings.reference[0]), body=name, rule_bc=set_name(rule),
            other_bc=None if other is None else set_name(other), bcs=names,
            static_sets=() if static is None else (static,),
            loaded_points=tuple((p, float(dict(beam.points)[p])) for p in loaded_points(system, beam, choice)),
            scenario=scenario, modes=tuple(settings.modes), reference_n=tuple(settings.reference),
            frame=frame, frame_x=frame_x, stiffening=(False, True) if settings.stiffening else (False,),
            threshold=settings.threshold, probe=probe, abscissa_speed=_angle_rate(system, settings, items),
            published_tables={} if pub is None else {k: list(v) for k, v in pub.tables},
            published_threshold=None if pub is None else pub.threshold,
            published_label="published" if pub is None else pub.label))
    return studies


def _sets(system: System, beam: FlexibleBeam, choice: BoundaryChoice, settings: StudySettings,
          items: Mapping[str, str]) -> tuple[Pair, ...]:
    """The given sets (checked, the rule's first) or every admissible one."""
    if not settings.sets:
        return admissible_sets(system, beam, choice)
    item = _item(items, "sets")
    given = [check_set(system, beam, parse_set(s, source=system.source, item=item), item=item)
             for s in settings.sets if not s.lower().endswith(STATIC_SUFFIX)]
    rule = rule_pair(choice, beam)
    return tuple(dict.fromkeys([rule] + given))


def _static_wanted(named: Sequence[str], system: System, settings: StudySettings,
                   items: Mapping[str, str]) -> bool:
    """Whether the rule's set with static modes is studied: when named in the sets, or by default (no sets
    given) with static modes on. Naming it with static modes switched off is refused in one line."""
    if named and not settings.static:
        raise StudyError(f"{named[0]} is asked for but static modes are switched off", source=system.source,
                         item=_item(items, "static"),
                         fix=f"drop {named[0]} from the sets, or switch static modes on (no --no-static)")
    return bool(named) or (not settings.sets and settings.static)


def static_set(system: System, beam: FlexibleBeam, choice: BoundaryChoice, settings: StudySettings,
               items: Mapping[str, str]) -> StaticSet | None:
    """The rule's set plus static modes at the loaded points (:func:`symflex.studies.sets.loaded_points`).

    By default (no ``sets`` given, ``static`` on) it is compared where the unit loads at those points give
    at least one static mode the rule's conditions leave free (a load on a held direction, the transverse
    force at a pinned end, gives none); with ``sets`` given, where they name ``<rule>+static``.

    Raises
    ------
    StudyError
        For ``+static`` on a set other than the rule's, with ``static = false``, or where it adds no static
        mode or more than the largest compared count.
    """
    item = _item(items, "sets")
    rule = set_name(rule_pair(choice, beam))
    named = [s for s in settings.sets if s.lower().endswith(STATIC_SUFFIX)]
    for s in named:
        base = s[: -len(STATIC_SUFFIX)]
        if set_name(parse_set(base, source=system.source, item=item)) != rule:
            raise StudyError(f"{s}: static modes are added to the rule's set only", source=system.source,
                             item=f"{item} ({beam.name})", fix=f"write {rule}{STATIC_SUFFIX}")
    if not _static_wanted(named, system, settings, items):
        return None
    points = loaded_points(system, beam, choice)
    n_static = len(static_loads(system, beam, rule, points)) if points else 0
    name = rule + STATIC_SUFFIX
    if n_static == 0 or n_static > max(settings.modes):
        if not named:
            return None   # nothing to add (the rule already holds every loaded direction) or no count to compare
        why = (f"the rule's {rule} set already holds every loaded direction"
               + (f" at {', '.join(points)}" if points else " (no point of it carries a load besides the root)")
               if n_static == 0 else f"its {n_static} static modes exceed the largest compared count")
        raise StudyError(f"{name}: {why}", source=system.source, item=f"{item} ({beam.name})",
                         fix=f"leave {name} out" if n_static == 0 else "compare more modes")
    # the set must have its count: a static mode the eigenmodes already hold is dropped (checked at the
    # largest count; the FE eigenproblem of a beam is quick)
    variant_modeset(system, Variant(beam.name, rule, max(settings.modes), static_points=points))
    return StaticSet(name, rule, points, n_static)


def _published(system: System, beam: FlexibleBeam, choice: BoundaryChoice, settings: StudySettings, rule: Pair,
               sets: tuple[Pair, ...], other: Pair | None):
    """The ``[study.published]`` tables, or None where the command line compares another set than the table's
    (published tables A, B, C belong to the table's own other set)."""
    pub = settings.published
    table = system.study
    if pub is None or table is None or settings.other == table.other:
        return pub
    try:
        own = _other(system, beam, choice, table, {}, rule, sets)
    except StudyError:
        return None
    return pub if own == other else None


def default_other(rule: Pair) -> Pair:
    """Free-free, or clamped-free where the rule gives free-free (Heckmann's comparisons)."""
    free_free = (BendingBC.FREE, BendingBC.FREE)
    return (BendingBC.CLAMPED, BendingBC.FREE) if rule == free_free else free_free


def _other(system: System, beam: FlexibleBeam, choice: BoundaryChoice, settings: StudySettings,
           items: Mapping[str, str], rule: Pair, sets: tuple[Pair, ...]) -> Pair | None:
    if settings.other is not None:
        item = _item(items, "other")
        other = check_set(system, beam, parse_set(settings.other, source=system.source, item=item), item=item)
        if other == rule:
            raise StudyError(f"{set_name(other)} is the rule's own set for {beam.name}: tables A, B, C compare "
                             "another set with it", source=system.source, item=item,
                             fix="name another set, e.g. free-free")
        return other
    admissible = admissible_sets(system, beam, choice)
    wanted = default_other(rule)
    if wanted in admissible:
        return wanted
    rest = [p for p in admissible if p != rule]
    return rest[0] if rest else None


def held_system(system: System, body: str, n_ref: int) -> System:
    """The model for the runs of ``body``'s study: the other flexible bodies with ``n_ref`` bending modes
    (FE bodies: ``n_ref`` modes of their method).

    Their mode sets stay the rule's (the runner builds them by the rule); their other deformation
    kinds keep the model's counts. The ``[study]`` table is dropped (it is no part of a run).
    """
    bodies = []
    for b in system.bodies:
        if isinstance(b, FEBody) and b.name != body and not is_sid(b):
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, count=n_ref))
        if isinstance(b, FlexibleBeam) and b.name != body:
            counts = dict(b.modes.counts)
            counts[DeformationKind.BENDING_Y] = n_ref
            ordered = tuple((k, counts[k]) for k in DeformationKind if k in counts)
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, counts=ordered))
        bodies.append(b)
    return dataclasses.replace(system, bodies=tuple(bodies), study=None)


def _point_x(beam: FlexibleBeam, joint_name: str, system: System) -> float:
    j = system.joint(joint_name)
    point = j.child_point if j.child == beam.name else j.parent_point
    return float(dict(beam.points)[point])


def common_frame(system: System, beam: FlexibleBeam, choice: BoundaryChoice, settings: StudySettings,
                 items: Mapping[str, str]) -> tuple[CommonFrame, tuple[float, float | None], float]:
    """The common frame, its axis positions :math:`(x_0, x_1)` and the probe (fraction of the length)."""
    role = choice.topology.role(beam.name)
    L = beam.length
    loop_x = sorted({_point_x(beam, j, system) for j in role.loop_joints}) if role.on_loop else []
    root_x = _point_x(beam, role.root_joint, system) if role.root_joint else 0.0
    if settings.frame is not None:
        frame = CommonFrame(settings.frame)
    elif len(loop_x) >= 2:
        frame = CommonFrame.CHORD
    else:
        root_bc = _root_bc(choice, beam, role.root_joint, system)
        frame = {BendingBC.PINNED: CommonFrame.PINNED_MEAN, BendingBC.CLAMPED: CommonFrame.TANGENT}.get(
            root_bc, CommonFrame.MEAN)
    if frame is CommonFrame.CHORD:
        x0, x1 = (loop_x[0], loop_x[-1]) if len(loop_x) >= 2 else (0.0, L)
        default_probe = 0.5 * (x0 + x1) / L
    else:
        x0, x1 = (root_x, None)
        default_probe = 1.0 if root_x <= 0.5 * L else 0.0
    frame_x = (x0, None if x1 is None or abs(x1 - L) <= 1e-12 * L else x1)
    return frame, frame_x, _probe(system, beam, settings, items, default_probe)


def _root_bc(choice: BoundaryChoice, beam: FlexibleBeam, root_joint: str | None, system: System):
    if root_joint is None:
        return BendingBC.FREE
    j = system.joint(root_joint)
    point = j.child_point if j.child == beam.name else j.parent_point
    try:
        return choice.body(beam.name).at(point, DeformationKind.BENDING_Y).bc
    except KeyError:
        return BendingBC.FREE


def _probe(system: System, beam: FlexibleBeam, settings: StudySettings, items: Mapping[str, str], default: float) -> float:
    p = settings.probe
    if p is None:
        return default
    if isinstance(p, str):
        points = dict(beam.points)
        if p not in points:
            raise StudyError(f"body {beam.name!r} has no point {p!r}", source=system.source, item=_item(items, "probe"),
                             fix="name one of: " + ", ".join(points) + ", or give a fraction of the length")
        return float(points[p]) / beam.length
    return float(p)


def _angle_rate(system: System, settings: StudySettings, items: Mapping[str, str]) -> float | None:
    rate = settings.angle_rate
    if isinstance(rate, str):
        params = dict(system.parameters)
        if rate not in params:
            raise StudyError(f"unknown parameter {rate!r}", source=system.source, item=_item(items, "angle_rate"),
                             fix="name one of: " + ", ".join(params) if params else "give a number in rad/s")
        return float(params[rate])
    return rate


# ------------------------------------------------------------------ FE bodies
def _scenario(system: System, settings: StudySettings) -> Scenario:
    sim = system.simulation
    return Scenario(t_end=settings.t_end if settings.t_end is not None else sim.t_end,
                    n_out=settings.n_out if settings.n_out is not None else sim.n_out,
                    reltol=sim.reltol, abstol=sim.abstol)


def fe_study(system: System, body: FEBody, choice: BoundaryChoice, settings: StudySettings,
             items: Mapping[str, str], *, multiple: bool = False) -> ComparisonStudy:
    """The comparison study of an FE body: its sets of interface conditions
    (:func:`symflex.studies.sets.fe_points`), the rule's first, the rule's set with ``eigen+static`` at the
    loaded points, evaluated at the structure's nodes; no stiffened runs (an FE body has no
    geometric-stiffening terms).

    Raises
    ------
    StudyError
        For a word a point's joints do not admit, an other set equal to the rule's, a probe or frame
        point that is not a point of the body.
    """
    item = _item(items, "sets")
    points = fe_points(system, body, choice)
    rule = fe_rule_set(points)
    name = lambda fs: fe_set_name(points, fs)  # noqa: E731
    if settings.sets:
        given = [check_fe_set(system, body, points, parse_fe_set(t, points, source=system.source,
                                                                 item=f"{item} ({body.name})"))
                 for t in settings.sets if not t.lower().endswith((STATIC_SUFFIX, CB_SUFFIX))]
        sets = tuple(dict.fromkeys([rule] + given))
    else:
        sets = fe_admissible_sets(points)
    other = _fe_other(system, body, points, settings, items, rule, sets)
    if other is not None and other not in sets:
        sets = sets + (other,)
    extra = [x for x in (_fe_static(system, body, choice, points, settings, items, rule),
                         _fe_craig_bampton(system, body, points, settings, items, rule)) if x is not None]
    names = tuple(name(fs) for fs in sets)
    names = names[:1] + tuple(x.name for x in extra) + names[1:]    # beside the rule's set, which they extend
    frame, frame_x, probe = fe_common_frame(system, body, choice, points, settings, items)
    return ComparisonStudy(
        name=f"{settings.name or system.name}-{body.name}" if multiple else (settings.name or system.name),
        system=held_system(system, body.name, settings.reference[0]), body=body.name, rule_bc=name(rule),
        other_bc=None if other is None else name(other), bcs=names,
        static_sets=tuple(extra), scenario=_scenario(system, settings),
        modes=tuple(settings.modes), reference_n=tuple(settings.reference), frame=frame, frame_x=frame_x,
        stiffening=(False,), threshold=settings.threshold, probe=probe,
        abscissa_speed=_angle_rate(system, settings, items))


def _fe_other(system: System, body: FEBody, points: tuple[FEPointWords, ...], settings: StudySettings,
              items: Mapping[str, str], rule: FESet, sets: tuple[FESet, ...]) -> FESet | None:
    """The other set of tables A, B, C: the given one, else every point free (the root's point clamped
    where the rule frees every point), else the first other admissible set."""
    if settings.other is not None:
        item = _item(items, "other")
        other = check_fe_set(system, body, points, parse_fe_set(settings.other, points, source=system.source,
                                                                item=item))
        if other == rule:
            raise StudyError(f"{fe_set_name(points, other)} is the rule's own set for {body.name}: tables A, B, C "
                             "compare another set with it", source=system.source, item=item,
                             fix="name another set, e.g. " + ",".join(f"{p.point}:free" for p in points))
        return other
    admissible = fe_admissible_sets(points)
    free = tuple((p.point, ()) for p in points)
    if free != rule and free in admissible:
        return free
    rest = [fs for fs in admissible if fs != rule]
    return rest[0] if rest else None


def _fe_loaded_points(system: System, body: FEBody, choice: BoundaryChoice) -> tuple[str, ...]:
    """The points that pass a load to the body besides the root-side joint's (as for a beam)."""
    root = choice.topology.role(body.name).root_joint
    points = {j.child_point if j.child == body.name else j.parent_point
              for j in system.joints_of(body.name) if j.name != root}
    points |= {f.point for f in system.forces if f.body == body.name}
    points |= {p for s in system.springs for b, p in ((s.body_a, s.point_a), (s.body_b, s.point_b))
               if b == body.name and p is not None}
    order = [p for p, _ in body.points]
    return tuple(sorted(points, key=order.index))


def _fe_static(system: System, body: FEBody, choice: BoundaryChoice, points, settings: StudySettings,
               items: Mapping[str, str], rule: FESet) -> StaticSet | None:
    """The rule's set with ``eigen+static`` at the loaded points (as :func:`static_set` for a beam)."""
    item = _item(items, "sets")
    rule_name = fe_set_name(points, rule)
    named = [t for t in settings.sets if t.lower().endswith(STATIC_SUFFIX)]
    for t in named:
        if parse_fe_set(t[: -len(STATIC_SUFFIX)], points, source=system.source, item=item) != rule:
            raise StudyError(f"{t}: static modes are added to the rule's set only", source=system.source,
                             item=f"{item} ({body.name})", fix=f"write {rule_name}{STATIC_SUFFIX}")
    if not _static_wanted(named, system, settings, items):
        return None
    loaded = _fe_loaded_points(system, body, choice)
    n_static = len(fe_static_loads(system, body, Variant(body.name, rule_name, 1, static_points=loaded))) \
        if loaded else 0
    if n_static == 0 or n_static > max(settings.modes):
        if not named:
            return None
        why = ("the rule's set already holds every loaded direction" if n_static == 0
               else f"its {n_static} static modes exceed the largest compared count")
        raise StudyError(f"{rule_name}{STATIC_SUFFIX}: {why}", source=system.source, item=f"{item} ({body.name})",
                         fix=f"leave {rule_name}{STATIC_SUFFIX} out" if n_static == 0 else "compare more modes")
    # the set must have its count (checked at the largest one): a static mode the eigenmodes hold is dropped
    variant_modeset(system, Variant(body.name, rule_name, max(settings.modes), static_points=loaded))
    return StaticSet(rule_name + STATIC_SUFFIX, rule_name, loaded, n_static)


#: The suffix of the rule's set as a Craig-Bampton set (an FE body): ``A:held,B:free+craig-bampton``.
CB_SUFFIX = "+" + CRAIG_BAMPTON


def _fe_craig_bampton(system: System, body: FEBody, points, settings: StudySettings, items: Mapping[str, str],
                      rule: FESet) -> StaticSet | None:
    """The rule's set as Craig-Bampton: fixed-interface modes and the constraint modes of the interface
    points with a joint, compared at equal coordinate count from the number of constraint modes on. By
    default where that number is within the compared counts (``static`` off: not); named, it must be."""
    item = _item(items, "sets")
    rule_name = fe_set_name(points, rule)
    named = [t for t in settings.sets if t.lower().endswith(CB_SUFFIX)]
    for t in named:
        if parse_fe_set(t[: -len(CB_SUFFIX)], points, source=system.source, item=item) != rule:
            raise StudyError(f"{t}: the Craig-Bampton set is the rule's set only", source=system.source,
                             item=f"{item} ({body.name})", fix=f"write {rule_name}{CB_SUFFIX}")
    if named and not settings.static:
        raise StudyError(f"{named[0]} is asked for but static and constraint modes are switched off",
                         source=system.source, item=_item(items, "static"),
                         fix=f"drop {named[0]} from the sets, or switch them on (no --no-static)")
    if not points or (not named and (settings.sets or not settings.static)):
        return None
    variant = Variant(body.name, rule_name, max(settings.modes), method=CRAIG_BAMPTON)
    modes = fe_variant_modes(system, body, variant)
    n_c = max(settings.modes) - modes.count
    if n_c < 1 or n_c > max(settings.modes):
        if not named:
            return None
        raise StudyError(f"{rule_name}{CB_SUFFIX}: its {n_c} constraint modes exceed the largest compared count",
                         source=system.source, item=f"{item} ({body.name})", fix="compare more modes")
    variant_modeset(system, variant)      # the count checked at the largest compared one
    return StaticSet(rule_name + CB_SUFFIX, rule_name, tuple(p.point for p in points), n_c, method=CRAIG_BAMPTON)


def fe_common_frame(system: System, body: FEBody, choice: BoundaryChoice, points, settings: StudySettings,
                    items: Mapping[str, str]) -> tuple[CommonFrame, tuple[str, str | None], str]:
    """The common frame of an FE body by its role, as for a beam (:func:`common_frame`), with its points
    named: the chord through its first two loop-joint points; at a tree body's root point the pinned mean
    axis (the rule holds its translations only), the tangent frame (it holds its rotation too) or the
    mean axis (free). The probe: the given point, else the point nearest the chord's middle, or the
    point farthest from the root's."""
    role = choice.topology.role(body.name)
    bound = choice.body(body.name)
    pos = {c.point: np.asarray(c.position, float) for c in bound.interfaces}

    def point_of(joint: str) -> str:
        j = system.joint(joint)
        return j.child_point if j.child == body.name else j.parent_point

    loop = list(dict.fromkeys(point_of(j) for j in role.loop_joints)) if role.on_loop else []
    root = point_of(role.root_joint) if role.root_joint else next(iter(pos))
    if settings.frame is not None:
        frame = CommonFrame(settings.frame)
    elif len(loop) >= 2:
        frame = CommonFrame.CHORD
    else:
        held = set(bound.at(root).labels) if role.root_joint else set()
        rot = {"rx", "ry", "rz"} & set(next((p.present for p in points), ()))
        frame = (CommonFrame.MEAN if not held else
                 CommonFrame.TANGENT if rot and rot <= held else CommonFrame.PINNED_MEAN)
    if frame is CommonFrame.CHORD:
        if len(loop) < 2:
            raise StudyError(f"{body.name} is on no loop: the chord frame needs two loop-joint points",
                             source=system.source, item=_item(items, "frame"), fix="give another --frame")
        frame_x, middle = (loop[0], loop[1]), 0.5 * (pos[loop[0]] + pos[loop[1]])
        default = min(pos, key=lambda p: (np.linalg.norm(pos[p] - middle), p in loop))
    else:
        frame_x = (root, None)
        default = max(pos, key=lambda p: np.linalg.norm(pos[p] - pos[root]))
    probe = settings.probe
    if probe is None:
        probe = default
    elif not isinstance(probe, str) or probe not in pos:
        raise StudyError(f"{probe!r} is not a point of the FE body {body.name!r}", source=system.source,
                         item=_item(items, "probe"), fix="name one of: " + ", ".join(pos))
    return frame, frame_x, probe
