"""The frozen, validated description of a multibody system."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import sympy

from symflex.errors import ModelError
from symflex.model.expressions import check_parameter_name, parse_expression
from symflex.model.elements import (Body, Driver, FEBody, FlexibleBeam, Force, Ground, Joint, SpringDamper,
                                    _vec3)


#: The integrators of :func:`symflex.simulate.simulate` (and the model file's ``[simulation] integrator``).
INTEGRATORS = ("idas", "dopri5")


@dataclass(frozen=True)
class SimulationSettings:
    """Integrator settings a model file may carry (all optional)."""

    t_end: float = 1.0
    n_out: int = 201
    reltol: float = 1e-8
    abstol: float = 1e-10
    integrator: str = "idas"   # one of INTEGRATORS (see symflex.simulate.simulate)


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
    output_points : sequence of str
        Points ``"body.point"`` whose absolute positions and velocities are
        recorded (the model file's ``[outputs] points``).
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
    output_points: tuple[str, ...] = ()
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
            self._check_point(names, f.body, f.point, item)
            for c in f.components:
                _check_expression(c, self.parameters, f"{item}.components")
        for name in self.output_points:
            self.point_of(name, item="outputs.points")
        coordinate_names = {c for j in self.joints for c in j.coordinate_names}
        for key, _ in self.initial + self.initial_speeds:
            if key not in coordinate_names:
                raise ModelError(f"initial value for unknown coordinate {key!r}", item="initial",
                                 fix=f"use one of: {', '.join(sorted(coordinate_names)) or '(none)'}")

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
