"""The frozen, validated description of a multibody system."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Iterable

import sympy

from symflex.errors import ModelError
from symflex.model.expressions import check_parameter_name, parse_expression
from symflex.model.elements import (Body, Driver, FEBody, FlexibleBeam, Force, Ground, Input, InputKind, Joint,
                                    SpringDamper, _vec3)
from symflex.model.kinds import ModeMethod, Motion


#: The integrators of :func:`symflex.simulate.simulate` (and the model file's ``[simulation] integrator``).
INTEGRATORS = ("idas", "dopri5")


#: Default step limit per output interval (IDAS's ``max_num_steps``; see :data:`SimulationSettings.max_steps`).
DEFAULT_MAX_STEPS = 100000


@dataclass(frozen=True)
class SimulationSettings:
    """Integrator settings a model file may carry (all optional).

    ``max_steps`` is the step limit per output interval; an interval longer
    than 1/200 of the run counts as several (see :func:`symflex.simulate.simulate`),
    so a coarse output grid does not shrink the budget of a long run.
    """

    t_end: float = 1.0
    n_out: int = 201
    reltol: float = 1e-8
    abstol: float = 1e-10
    integrator: str = "idas"   # one of INTEGRATORS (see symflex.simulate.simulate)
    max_steps: int = DEFAULT_MAX_STEPS


#: Common frames a study may measure deformations in (``[study] frame``; symflex.studies.metrics.CommonFrame).
STUDY_FRAMES = ("chord", "pinned-mean", "tangent", "mean")

#: Largest mode count a study compares, and largest reference count.
MAX_STUDY_MODES = 20
MAX_REFERENCE_MODES = 40


@dataclass(frozen=True)
class PublishedTables:
    """Published values of tables A, B, C to print beside a study's (``[study.published]``).

    Parameters
    ----------
    label : str
        Who published them, e.g. ``"Heckmann 2010"``.
    threshold : float or None
        The publication's V of the threshold, in 1e-4 m^2 s.
    tables : tuple of (str, tuple of float)
        ``("A", (V_1, V_2, ...))`` ... in 1e-4 m^2 s.
    """

    label: str = "published"
    threshold: float | None = None
    tables: tuple[tuple[str, tuple[float, ...]], ...] = ()


@dataclass(frozen=True)
class StudySettings:
    """A boundary-condition comparison study of the model (``[study]``; ``symflex study MODEL.toml``).

    Every field is optional; ``None`` or ``()`` means the study's default
    (docs/studies.md). The command line overrides each one.

    Parameters
    ----------
    name : str or None
        Name of the study's files and headings (default: the model's name).
    body : tuple of str
        The flexible bodies to study (default: every one, in turn).
    sets : tuple of str
        Mode sets ``"<at x=0>-<at x=L>"`` to compare (default: every admissible set, the rule's first).
    other : str or None
        The set of tables A, B, C compared with the rule's (default: free-free, or clamped-free where
        the rule gives free-free).
    modes : tuple of int
        Mode counts compared, ``1..N``.
    t_end : float or None
        Simulated time (default: ``[simulation] t_end``).
    n_out : int or None
        Output times of each run (default: ``[simulation] n_out``).
    threshold : float
        Relative error that counts as accurate enough (0.05: 5 %).
    stiffening : bool
        Also compare with geometric stiffening.
    static : bool
        Also rank the rule's set plus static (attachment) modes at the body's loaded points,
        ``<rule>+static`` (``eigen+static``), where it adds any, at equal numbers of modal coordinates.
    probe : float, str or None
        Point whose deflection is plotted: a fraction of the length or a point name of the body.
    reference : (int, int)
        Mode counts of the reference (the rule's set) and of its convergence check.
    frame : str or None
        Common frame of the deformations (one of :data:`STUDY_FRAMES`; default: from the body's role).
    angle_rate : float, str or None
        Plot over the angle ``angle_rate * t`` (a number in rad/s or a parameter name) instead of time.
    published : PublishedTables or None
    """

    name: str | None = None
    body: tuple[str, ...] = ()
    sets: tuple[str, ...] = ()
    other: str | None = None
    modes: tuple[int, ...] = tuple(range(1, 8))
    t_end: float | None = None
    n_out: int | None = None
    threshold: float = 0.05
    stiffening: bool = True
    static: bool = True
    probe: float | str | None = None
    reference: tuple[int, int] = (12, 16)
    frame: str | None = None
    angle_rate: float | str | None = None
    published: PublishedTables | None = None


def mode_range(value, item: str = "study.modes") -> tuple[int, ...]:
    """Mode counts ``1..N`` from ``"1-N"``, ``"N"`` or the whole number ``N``.

    Raises
    ------
    ModelError
        Unless the range starts at 1 and ends at 1 to :data:`MAX_STUDY_MODES`
        (tables B and C compare with one mode).
    """
    if isinstance(value, int) and not isinstance(value, bool):
        nums = [1, value]
    else:
        parts = str(value).split("-")
        try:
            nums = [int(p) for p in parts]
        except ValueError:
            nums = []
        if len(nums) == 1:
            nums = [1, nums[0]]
    if len(nums) != 2 or nums[0] != 1 or not 1 <= nums[1] <= MAX_STUDY_MODES:
        raise ModelError(f"{value!r} is not a range 1-N with N from 1 to {MAX_STUDY_MODES} (tables B and C "
                         "compare with one mode, so the range starts at 1)", item=item, fix="give e.g. 1-7")
    return tuple(range(1, nums[1] + 1))


def study_value(key: str, value, item: str | None = None):
    """One ``[study]`` value (or the command-line flag that overrides it), checked and normalised.

    Raises
    ------
    ModelError
        Naming ``item`` (default ``study.<key>``), what is wrong and how to fix it.
    """
    item = item or f"study.{key}"
    if key == "modes":
        return mode_range(value, item)
    if key in ("name", "other", "frame"):
        if not isinstance(value, str) or not value.strip():
            raise ModelError(f"expected a non-empty string, got {value!r}", item=item, fix=f'write {key} = "..."')
        value = value.strip()
        if key == "frame" and value not in STUDY_FRAMES:
            raise ModelError(f"unknown common frame {value!r}", item=item, fix="use one of: " + ", ".join(STUDY_FRAMES))
        return value
    if key in ("body", "sets"):
        words = [value] if isinstance(value, str) else value
        if not isinstance(words, (list, tuple)) or not words or not all(isinstance(w, str) and w.strip()
                                                                         for w in words):
            raise ModelError(f"expected a name or a list of names, got {value!r}", item=item,
                             fix=f'write {key} = "..." or {key} = ["...", "..."]')
        return tuple(dict.fromkeys(w.strip() for w in words))
    if key == "threshold":
        x = _study_number(value, item)
        if not 0.0 < x < 1.0:
            raise ModelError(f"threshold {x:g} is not a relative error between 0 and 1", item=item,
                             fix="give e.g. 0.05 for 5 %")
        return x
    if key == "t_end":
        x = _study_number(value, item)
        if not x > 0.0:
            raise ModelError(f"t_end {x:g} must be positive", item=item, fix="give the simulated time in seconds")
        return x
    if key == "n_out":
        if isinstance(value, bool) or not isinstance(value, int) or value < 5:
            raise ModelError(f"n_out {value!r} must be a whole number of at least 5", item=item,
                             fix="give e.g. 1001 output times")
        return value
    if key in ("stiffening", "static"):
        if not isinstance(value, bool):
            raise ModelError(f"expected true or false, got {value!r}", item=item, fix=f"write {key} = true or false")
        return value
    if key == "probe":
        if isinstance(value, str) and value.strip():
            return value.strip()
        x = _study_number(value, item)
        if not 0.0 <= x <= 1.0:
            raise ModelError(f"probe {x:g} is not a fraction of the length", item=item,
                             fix="give a number from 0 to 1, or the name of a point of the body")
        return x
    if key == "reference":
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                or value[0] == value[1] or not all(1 <= v <= MAX_REFERENCE_MODES for v in value)):
            raise ModelError(f"reference {value!r} is not two different mode counts from 1 to {MAX_REFERENCE_MODES}",
                             item=item, fix="give the reference's count and its check's, e.g. [12, 16]")
        return (int(value[0]), int(value[1]))
    if key == "angle_rate":
        if isinstance(value, str) and value.strip():
            return value.strip()
        return _study_number(value, item)
    raise ModelError(f"unknown key {key!r}", item=item, fix="see docs/model_file.md, [study]")


def _study_number(value, item: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or abs(value) == float("inf"):
        raise ModelError(f"expected a number, got {value!r}", item=item, fix="write a finite number")
    return float(value)


@dataclass(frozen=True)
class System:
    """A multibody system as the user described it.

    Parameters
    ----------
    name : str
    bodies : sequence of Ground, RigidBody, FlexibleBeam, FEBody
        Exactly one Ground.
    joints : sequence of Joint
    gravity : 3-vector
        Gravitational acceleration in the world frame.
    drivers, springs, forces : sequences
    parameters : mapping of str to float
        Named constants usable in driver and force expressions.
    initial : mapping of str to float
        Initial joint coordinates by name (``"joint.rz"``); others start at 0.
    initial_speeds : mapping of str to float
    fixed_initial : sequence of str
        Coordinates the consistent initialisation must keep as given
        (default: the ones in ``initial``).
    planar : bool or None
        Force (True/False) or let symflex detect (None) a planar model.
    simulation : SimulationSettings
    study : StudySettings or None
        The model file's ``[study]`` table (``symflex study``); no part of the
        equations or of a simulation.
    output_points : sequence of str
        Points ``"body.point"`` whose absolute positions and velocities are
        recorded (the model file's ``[outputs] points``).
    inputs : sequence of Input
        The model's inputs (``[[inputs]]``): loads and motions the host sets.
    output_coordinates, output_speeds : True or sequence of str
        Coordinates ``y`` / speeds ``yd`` recorded as outputs ``"y.<name>"`` /
        ``"yd.<name>"`` (``True``: all of them; ``[outputs] coordinates``, ``speeds``).
    output_reactions : sequence of str
        Cut joints, drivers and motion inputs whose reaction loads (their
        multipliers ``lam``) are outputs ``"<name>.reaction"``.
    output_modal : True or sequence of str
        Elastic bodies whose modal coordinates are outputs ``"<body>.eta"`` (``True``: every one).
    source : str
        The model file, or ``"api"``; used in error messages.
    """

    name: str
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drivers: tuple[Driver, ...] = ()
    springs: tuple[SpringDamper, ...] = ()
    forces: tuple[Force, ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()
    initial: tuple[tuple[str, float], ...] = ()
    initial_speeds: tuple[tuple[str, float], ...] = ()
    fixed_initial: tuple[str, ...] | None = None
    planar: bool | None = None
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    study: StudySettings | None = None
    output_points: tuple[str, ...] = ()
    inputs: tuple[Input, ...] = ()
    output_coordinates: bool | tuple[str, ...] = ()
    output_speeds: bool | tuple[str, ...] = ()
    output_reactions: tuple[str, ...] = ()
    output_modal: bool | tuple[str, ...] = ()
    source: str = field(default="api", compare=False)  # where it came from is not part of the model

    def __post_init__(self):
        object.__setattr__(self, "bodies", tuple(self.bodies))
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "drivers", tuple(self.drivers))
        object.__setattr__(self, "springs", tuple(self.springs))
        object.__setattr__(self, "forces", tuple(self.forces))
        object.__setattr__(self, "parameters", tuple(sorted(dict(self.parameters).items())))
        object.__setattr__(self, "initial", tuple(sorted(dict(self.initial).items())))
        object.__setattr__(self, "initial_speeds", tuple(sorted(dict(self.initial_speeds).items())))
        if self.fixed_initial is not None:
            object.__setattr__(self, "fixed_initial", tuple(self.fixed_initial))
        object.__setattr__(self, "output_points", tuple(dict.fromkeys(self.output_points)))
        object.__setattr__(self, "inputs", tuple(self.inputs))
        for key in ("output_coordinates", "output_speeds", "output_modal"):
            value = getattr(self, key)
            object.__setattr__(self, key, True if value is True else tuple(dict.fromkeys(value or ())))
        object.__setattr__(self, "output_reactions", tuple(dict.fromkeys(self.output_reactions)))
        try:
            object.__setattr__(self, "gravity", _vec3(self.gravity, "gravity"))
            self._validate()
        except ModelError as err:
            raise err.with_source(self.source) from None

    # ------------------------------------------------------------------ queries
    @property
    def ground(self) -> Ground:
        """The ground body."""
        return next(b for b in self.bodies if isinstance(b, Ground))

    def body(self, name: str) -> Body:
        """The body called ``name``."""
        for b in self.bodies:
            if b.name == name:
                return b
        raise ModelError(f"no body named {name!r}", source=self.source, item=name,
                         fix=f"use one of: {', '.join(b.name for b in self.bodies)}")

    def joint(self, name: str) -> Joint:
        """The joint called ``name``."""
        for j in self.joints:
            if j.name == name:
                return j
        raise ModelError(f"no joint named {name!r}", source=self.source, item=name,
                         fix=f"use one of: {', '.join(j.name for j in self.joints)}")

    @property
    def flexible_bodies(self) -> tuple[FlexibleBeam, ...]:
        """The flexible beams, in model order."""
        return tuple(b for b in self.bodies if isinstance(b, FlexibleBeam))

    @property
    def fe_bodies(self) -> tuple[FEBody, ...]:
        """The FE bodies (imported FE structures), in model order."""
        return tuple(b for b in self.bodies if isinstance(b, FEBody))

    @property
    def elastic_bodies(self) -> tuple[FlexibleBeam | FEBody, ...]:
        """Every body with elastic coordinates: beams and FE bodies, in model order."""
        return tuple(b for b in self.bodies if isinstance(b, (FlexibleBeam, FEBody)))

    def parameter_values(self) -> dict[str, float]:
        """Named parameters as a dict."""
        return dict(self.parameters)

    def nonconservative_items(self) -> tuple[str, ...]:
        """The items whose forces do work that is neither in the energy :math:`T + V` nor the drivers'.

        Spring dampers (``damping != 0``), the modal damping of beams with
        elastic modes (``damping_ratio > 0``) and the applied forces (their
        potential, if any, is not in :math:`V`). The load inputs are added by
        the run that applies them (a zero input does no work). Empty: the energy changes
        only by the work of the driver reactions
        (:attr:`symflex.simulate.Trajectory.energy_drift_rel`).
        """
        items = [f"springs.{s.name}.damping" for s in self.springs if s.damping != 0]
        items += [f"bodies.{b.name}.modes.damping_ratio" for b in self.flexible_bodies
                  if b.modes.damping_ratio > 0 and any(b.modes.requests(k) for k, _ in b.modes.counts)]
        items += [f"forces.{f.name}" for f in self.forces]
        return tuple(items)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The entries of the input vector ``u``, input after input (:attr:`Input.entry_names`)."""
        return tuple(n for i in self.inputs for n in i.entry_names)

    def input_units(self) -> tuple[str, ...]:
        """The unit of every entry of ``u``: the input's ``unit``, or SI by kind and coordinate."""
        units = []
        for i in self.inputs:
            n = len(i.entry_names)
            if i.unit:
                units += [i.unit] * n
                continue
            if i.kind is InputKind.FORCE:
                units += ["N"] * 3
            elif i.kind is InputKind.TORQUE:
                units += ["N.m"] * 3
            else:
                angle = self.joint(i.joint).kind.coordinates[i.coordinate].motion is Motion.ROTATION
                if i.kind is InputKind.JOINT:
                    units.append("N.m" if angle else "N")
                else:
                    units += ["rad", "rad/s", "rad/s2"] if angle else ["m", "m/s", "m/s2"]
        return tuple(units)

    def joints_of(self, body: str) -> tuple[Joint, ...]:
        """Joints attached to ``body`` (as parent or child)."""
        return tuple(j for j in self.joints if body in (j.parent, j.child))

    # --------------------------------------------------------------- validation
    def _validate(self) -> None:
        grounds = [b for b in self.bodies if isinstance(b, Ground)]
        if not grounds:
            raise ModelError("the model has no ground body", item="bodies",
                             fix="add a body of type 'ground' (the inertial frame)")
        if len(grounds) > 1:
            raise ModelError(f"the model has {len(grounds)} ground bodies", item="bodies",
                             fix="keep exactly one ground; weld other fixed parts to it")
        _unique((b.name for b in self.bodies), "body")
        _unique((j.name for j in self.joints), "joint")
        _unique((d.name for d in self.drivers), "driver")
        _unique((s.name for s in self.springs), "spring")
        _unique((f.name for f in self.forces), "force")
        names = {b.name: b for b in self.bodies}
        for j in self.joints:
            for role, body, point in (("parent", j.parent, j.parent_point), ("child", j.child, j.child_point)):
                self._check_point(names, body, point, f"joints.{j.name}.{role}")
        connected = {n for j in self.joints for n in (j.parent, j.child)}
        for b in self.bodies:
            if not isinstance(b, Ground) and b.name not in connected:
                raise ModelError(f"body {b.name!r} is connected to nothing", item=f"bodies.{b.name}",
                                 fix="attach it with a joint (use a 'free' joint for a floating body)")
        self._check_reachable(names)
        for pname, _ in self.parameters:
            check_parameter_name(pname, f"parameters.{pname}")
        joints = {j.name: j for j in self.joints}
        driven: dict[tuple[str, int], str] = {}
        for d in self.drivers:
            item = f"drivers.{d.name}"
            if d.joint not in joints:
                raise ModelError(f"driver acts on unknown joint {d.joint!r}", item=item,
                                 fix=f"use one of: {', '.join(joints)}")
            if not 0 <= d.coordinate < joints[d.joint].kind.dof:
                raise ModelError(f"joint {d.joint!r} has no coordinate {d.coordinate}", item=item,
                                 fix=f"use 0..{joints[d.joint].kind.dof - 1}")
            other = driven.setdefault((d.joint, d.coordinate), d.name)
            if other != d.name:
                # Two prescribed motions of one coordinate: redundant (equal) or contradictory constraints.
                coordinate = joints[d.joint].coordinate_names[d.coordinate]
                raise ModelError(f"drivers {other!r} and {d.name!r} both prescribe coordinate {coordinate!r}",
                                 item=item, fix=f"keep one driver per coordinate: remove {d.name!r} or "
                                                f"give it another joint or coordinate")
            _check_expression(d.motion, self.parameters, f"{item}.motion")
        for s in self.springs:
            item = f"springs.{s.name}"
            if s.joint is not None:
                if s.joint not in joints:
                    raise ModelError(f"spring acts on unknown joint {s.joint!r}", item=item,
                                     fix=f"use one of: {', '.join(joints)}")
                if not 0 <= s.coordinate < joints[s.joint].kind.dof:
                    raise ModelError(f"joint {s.joint!r} has no coordinate {s.coordinate}", item=item,
                                     fix=f"use 0..{joints[s.joint].kind.dof - 1}")
            else:
                self._check_point(names, s.body_a, s.point_a, f"{item}.a")
                self._check_point(names, s.body_b, s.point_b, f"{item}.b")
        for f in self.forces:
            item = f"forces.{f.name}"
            if f.joint is not None:
                if f.joint not in joints:
                    raise ModelError(f"force acts on unknown joint {f.joint!r}", item=f"{item}.joint",
                                     fix=f"use one of: {', '.join(joints)}")
                if not 0 <= f.coordinate < joints[f.joint].kind.dof:
                    raise ModelError(f"joint {f.joint!r} has no coordinate {f.coordinate}", item=f"{item}.coordinate",
                                     fix=f"use 0..{joints[f.joint].kind.dof - 1}")
            else:
                self._check_point(names, f.body, f.point, item)
            for c in f.components:
                _check_expression(c, self.parameters, f"{item}.components")
        for name in self.output_points:
            self.point_of(name, item="outputs.points")
        self._validate_inputs(names, joints, driven)
        self._validate_outputs(joints)
        coordinate_names = {c for j in self.joints for c in j.coordinate_names}
        for key, _ in self.initial + self.initial_speeds:
            if key not in coordinate_names:
                raise ModelError(f"initial value for unknown coordinate {key!r}", item="initial",
                                 fix=f"use one of: {', '.join(sorted(coordinate_names)) or '(none)'}")

    def _validate_inputs(self, names, joints, driven) -> None:
        """Inputs: known joints and coordinates, known points, one driver or motion input per coordinate."""
        _unique((i.name for i in self.inputs), "input")
        entries = {n: i.name for i in self.inputs for n in i.entry_names}
        if len(entries) != len(self.input_names):
            raise ModelError("two inputs give an entry of u the same name", item="inputs",
                             fix="give the inputs names that differ by more than a '.x' suffix")
        for i in self.inputs:
            item = f"inputs.{i.name}"
            if i.kind in (InputKind.FORCE, InputKind.TORQUE):
                self._check_point(names, i.body, i.point, f"{item}.at")
                continue
            if i.joint not in joints:
                raise ModelError(f"input acts on unknown joint {i.joint!r}", item=f"{item}.joint",
                                 fix=f"use one of: {', '.join(joints)}")
            dof = joints[i.joint].kind.dof
            if not 0 <= i.coordinate < dof:
                have = f"use 0..{dof - 1}" if dof else "choose a joint with a degree of freedom"
                raise ModelError(f"joint {i.joint!r} ({joints[i.joint].kind.value}) has no coordinate "
                                 f"{i.coordinate}", item=f"{item}.coordinate", fix=have)
            if i.kind is InputKind.MOTION:
                other = driven.setdefault((i.joint, i.coordinate), i.name)
                if other != i.name:
                    coordinate = joints[i.joint].coordinate_names[i.coordinate]
                    raise ModelError(f"{other!r} and input {i.name!r} both prescribe coordinate {coordinate!r}",
                                     item=item, fix="keep one driver or motion input per coordinate")

    def _validate_outputs(self, joints) -> None:
        """Outputs: known coordinates (joint coordinates here; modal ones when the equations are built),
        elastic bodies, reaction items that are joints, drivers or motion inputs."""
        coordinates = {c for j in self.joints for c in j.coordinate_names}
        elastic = {b.name for b in self.elastic_bodies}
        for key in ("coordinates", "speeds"):
            chosen = getattr(self, f"output_{key}")
            for name in () if chosen is True else chosen:
                body, _, label = name.rpartition(".")
                modal = body in elastic and label.startswith("eta") and label[3:].isdigit()
                if name not in coordinates and not modal:
                    raise ModelError(f"no coordinate named {name!r}", item=f"outputs.{key}",
                                     fix=f"use joint coordinates ({', '.join(sorted(coordinates)) or 'none'}) or "
                                         "'<body>.eta<k>', or write true for all")
        for name in () if self.output_modal is True else self.output_modal:
            if name not in elastic:
                raise ModelError(f"{name!r} is not a body with modal coordinates", item="outputs.modal",
                                 fix=f"use one of: {', '.join(sorted(elastic)) or '(none: the model has no elastic body)'}")
        motions = {i.name for i in self.inputs if i.kind is InputKind.MOTION}
        drivers = {d.name for d in self.drivers}
        for name in self.output_reactions:
            if name not in joints and name not in drivers and name not in motions:
                raise ModelError(f"no joint, driver or motion input named {name!r}", item="outputs.reactions",
                                 fix=f"use one of: {', '.join(sorted(set(joints) | drivers | motions))}")

    def point_of(self, name: str, item: str = "outputs.points") -> tuple[str, str]:
        """``(body, point)`` of a point named ``"body.point"``, checked against the bodies.

        Raises
        ------
        ModelError
            For a malformed name or a body or point the model does not have.
        """
        if not isinstance(name, str) or name.count(".") != 1 or "" in name.split("."):
            raise ModelError(f"expected 'body.point', got {name!r}", source=self.source, item=item,
                             fix="name the body and its point, e.g. 'rod.M'")
        body, point = name.split(".")
        try:
            self._check_point({b.name: b for b in self.bodies}, body, point, item)
        except ModelError as err:
            raise err.with_source(self.source) from None
        return body, point

    def _check_point(self, names, body: str, point: str, item: str) -> None:
        if body not in names:
            raise ModelError(f"unknown body {body!r}", item=item,
                             fix=f"use one of: {', '.join(names)}")
        points = dict(names[body].points)
        if point not in points:
            raise ModelError(f"body {body!r} has no point {point!r}", item=item,
                             fix=f"use one of: {', '.join(points) or '(none: add points to the body)'}")

    def _check_reachable(self, names) -> None:
        adjacency: dict[str, set[str]] = {n: set() for n in names}
        for j in self.joints:
            adjacency[j.parent].add(j.child)
            adjacency[j.child].add(j.parent)
        seen, todo = {self.ground.name}, [self.ground.name]
        while todo:
            for nxt in adjacency[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        lost = [n for n in names if n not in seen]
        if lost:
            raise ModelError(f"bodies {', '.join(map(repr, lost))} are not connected to the ground",
                             item=f"bodies.{lost[0]}",
                             fix="connect them to the ground through joints (a 'free' joint for a floating body)")


def _unique(names: Iterable[str], what: str) -> None:
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ModelError(f"duplicate {what} name {n!r}", item=f"{what} {n!r}",
                             fix=f"give every {what} its own name")
        seen.add(n)


def _check_expression(text: str, parameters: tuple[tuple[str, float], ...], item: str) -> None:
    """Parse ``text`` once at validation, so a bad expression is reported with its item.

    Also with the parameters' values in: ``"F0/(T - 2)"`` with ``T = 2``
    divides by zero at every time, which would otherwise surface only as a
    NaN in the integrator.
    """
    symbols = {n: sympy.Symbol(n, real=True) for n, _ in parameters}
    expr = parse_expression(text, symbols, item=item)
    valued = expr.subs({symbols[n]: v for n, v in parameters})
    if valued.has(sympy.zoo, sympy.oo, -sympy.oo, sympy.nan):
        used = ", ".join(f"{n} = {v:g}" for n, v in parameters if symbols[n] in expr.free_symbols)
        raise ModelError(f"expression {text!r} is undefined or infinite with the parameter values ({used}): "
                         "a division by zero?", item=item, fix="check the denominators against [parameters]")


def expression(text: str, parameters: dict[str, sympy.Symbol], t: sympy.Symbol, item: str = "expression") -> sympy.Expr:
    """Parse a driver/force expression into sympy with the given symbols (whitelist parser, no eval)."""
    return parse_expression(text, parameters, item=item, t=t)


def _first_ritz_functions(beam: FlexibleBeam, n: int, source: str):
    """A ``ritz`` beam's modes with the first ``n`` functions of every kind (nested Ritz spaces); 0: no modes."""
    if n == 0:
        return dataclasses.replace(beam.modes, method=ModeMethod.EIGEN, functions=(),
                                   counts=tuple((k, 0) for k, _ in beam.modes.counts))
    short = [(k.value, len(f)) for k, f in beam.modes.functions if len(f) < n]
    if short:
        kind, have = short[0]
        raise ModelError(f"--modes {n}, but beam {beam.name!r} has only {have} {kind} Ritz functions",
                         source=source, item="--modes", fix=f"give at most {have}, or add functions")
    return dataclasses.replace(beam.modes, functions=tuple((k, f[:n]) for k, f in beam.modes.functions))


def with_modes(system: System, n: int | None) -> System:
    """``system`` with every requested deformation kind of every beam, and every FE body, set to ``n`` modes.

    ``None`` leaves the counts as they are.

    Raises
    ------
    ModelError
        For a negative or non-integer ``n``.
    """
    if n is None:
        return system
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise ModelError(f"modes={n!r}: the number of modes must be a whole number >= 0", source=system.source,
                         item="--modes", fix="give 0 or more")
    bodies = []
    for b in system.bodies:
        if isinstance(b, FlexibleBeam) and b.modes.method is ModeMethod.RITZ:
            b = dataclasses.replace(b, modes=_first_ritz_functions(b, int(n), system.source))
        elif isinstance(b, FlexibleBeam):
            counts = tuple((kind, int(n)) for kind, _ in b.modes.counts)
            # n = 0 is the rigid beam: with eigen+static a kind at count 0 would keep its static modes
            method = ModeMethod.EIGEN if n == 0 and b.modes.method is ModeMethod.EIGEN_STATIC else b.modes.method
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, counts=counts, method=method))
        elif isinstance(b, FEBody):
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, count=int(n)))
        bodies.append(b)
    return dataclasses.replace(system, bodies=tuple(bodies))
