"""The elements a user describes: bodies, joints, drivers, springs, forces.

All are frozen dataclasses holding plain numbers and tuples, so a model file
and the equivalent Python code build equal objects. Validation of each item
happens in its constructor; validation across items in
:class:`symflex.model.system.System`.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
import sympy

from symflex.errors import ModelError
from symflex.model.expressions import parse_expression
from symflex.model.kinds import DeformationKind, JointKind, ModeMethod, parse_word

Vec3 = tuple[float, float, float]


def _vec3(value, item: str) -> Vec3:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelError(f"expected a 3-vector, got {value!r}", item=item,
                         fix="write three numbers, e.g. [0, 0, 1]") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ModelError(f"expected a finite 3-vector, got {value!r}", item=item,
                         fix="write three numbers, e.g. [0, 0, 1]")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _positive(value, item: str, *, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"expected a number, got {value!r}", item=item,
                         fix="write a positive number") from None
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise ModelError(f"must be {'non-negative' if allow_zero else 'positive'}, got {value!r}",
                         item=item, fix="write a positive number")
    return x


def _frozen_points(points: Mapping[str, object], convert, item: str) -> tuple[tuple[str, object], ...]:
    out = []
    for name, value in dict(points).items():
        if not isinstance(name, str) or not name:
            raise ModelError(f"point names must be non-empty strings, got {name!r}", item=item,
                             fix="name every point")
        out.append((name, convert(value, f"{item}.{name}")))
    return tuple(sorted(out))


@dataclass(frozen=True)
class Ground:
    """The inertial body. Its frame is the world frame.

    Parameters
    ----------
    name : str
        Name used by joints, default ``"ground"``.
    points : mapping of str to 3-vector
        Named points in the world frame.
    """

    name: str = "ground"
    points: tuple[tuple[str, Vec3], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "points", _frozen_points(dict(self.points), _vec3,
                                                          f"bodies.{self.name}.points"))

    def point(self, name: str) -> Vec3:
        """Position of a named point in the body frame."""
        return dict(self.points)[name]


@dataclass(frozen=True)
class RigidBody:
    r"""A rigid body.

    Parameters
    ----------
    name : str
    mass : float
        Mass, > 0.
    com : 3-vector
        Centre of mass in the body frame.
    inertia : 3-vector or 3x3
        Inertia tensor about the centre of mass in body axes (a 3-vector is its
        diagonal).
    points : mapping of str to 3-vector
        Named points in the body frame, where joints, springs and forces attach.
    """

    name: str
    mass: float
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: tuple[Vec3, Vec3, Vec3] = ((0.0, 0.0, 0.0),) * 3
    points: tuple[tuple[str, Vec3], ...] = ()

    def __post_init__(self):
        item = f"bodies.{self.name}"
        object.__setattr__(self, "mass", _positive(self.mass, f"{item}.mass"))
        object.__setattr__(self, "com", _vec3(self.com, f"{item}.com"))
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T):
            raise ModelError(f"inertia must be a 3-vector or a symmetric 3x3, got {self.inertia!r}",
                             item=f"{item}.inertia", fix="give [Ixx, Iyy, Izz] or a symmetric 3x3 matrix")
        if np.linalg.eigvalsh(inertia).min() < -1e-12 * max(1.0, abs(inertia).max()):
            raise ModelError("inertia tensor is not positive semi-definite", item=f"{item}.inertia",
                             fix="check the signs of the products of inertia")
        object.__setattr__(self, "inertia", tuple(tuple(float(v) for v in row) for row in inertia))
        object.__setattr__(self, "points", _frozen_points(dict(self.points), _vec3, f"{item}.points"))

    def point(self, name: str) -> Vec3:
        """Position of a named point in the body frame."""
        return dict(self.points)[name]


@dataclass(frozen=True)
class BeamSection:
    r"""Section data of a uniform beam.

    Parameters
    ----------
    rhoA : float
        Mass per unit length.
    EIz : float
        Bending stiffness for bending in the x-y plane (about z).
    EIy : float
        Bending stiffness for bending in the x-z plane (about y); defaults to EIz.
    EA : float, optional
        Axial stiffness (needed when axial modes are used).
    GJ : float, optional
        Torsional stiffness (needed when torsion modes are used).
    rhoIp : float, optional
        Polar mass moment of inertia per unit length (torsion).
    """

    rhoA: float | str
    EIz: float | str
    EIy: float | str | None = None
    EA: float | str | None = None
    GJ: float | str | None = None
    rhoIp: float | str | None = None

    def __post_init__(self):
        item = "section"
        for name in SECTION_FIELDS:
            value = getattr(self, name)
            if name == "EIy" and value is None:
                object.__setattr__(self, "EIy", self.EIz)
            elif isinstance(value, str):
                _section_function(value, f"{item}.{name}")          # parsed now: a bad expression is named here
            elif value is not None or name in ("rhoA", "EIz"):
                object.__setattr__(self, name, _positive(value, f"{item}.{name}"))

    @property
    def uniform(self) -> bool:
        """No property varies along the beam (no expression in ``x``)."""
        return not any(isinstance(getattr(self, n), str) for n in SECTION_FIELDS)

    def at(self, x, length: float) -> dict:
        """The section properties at axis positions ``x`` (arrays; ``None`` for an absent one)."""
        x = np.asarray(x, dtype=float)
        out = {}
        for name in SECTION_FIELDS:
            value = getattr(self, name)
            if value is None:
                out[name] = None
            elif isinstance(value, str):
                out[name] = np.broadcast_to(np.asarray(_section_function(value, name)(x, float(length)),
                                                       dtype=float), x.shape).copy()
            else:
                out[name] = np.full(x.shape, float(value))
        return out


#: The properties of a beam section, in the order of :class:`BeamSection`.
SECTION_FIELDS = ("rhoA", "EIz", "EIy", "EA", "GJ", "rhoIp")
_X, _L = sympy.Symbol("x", real=True), sympy.Symbol("L", positive=True)


@functools.lru_cache(maxsize=256)
def _section_function(text: str, item: str):
    """A section property given as an expression in ``x`` (the axis position) and ``L`` (the beam length):
    parsed by the whitelist parser (never evaluated as code), then made a numpy function of (x, L)."""
    try:
        expr = parse_expression(text, {"x": _X, "L": _L}, item=item)
    except ModelError as err:  # the parser's fix speaks of t and [parameters]; a section uses x and L
        raise ModelError(err.message, item=err.item, fix="write a formula in x (the axis position) and L (the beam "
                         "length) with + - * / ** and sin, cos, exp, sqrt, ..., where(x < a, b, c)") from None
    if expr.free_symbols - {_X, _L}:
        raise ModelError(f"a section property may use x and L only, got {text!r}", item=item,
                         fix="write it in x (the axis position) and L (the beam length)")
    return sympy.lambdify((_X, _L), expr, "numpy")


@functools.lru_cache(maxsize=256)
def ritz_function(text: str, item: str) -> sympy.Expr:
    """A user Ritz function: an expression in ``x`` (the axis position) and ``L`` (the beam length),
    parsed by the whitelist parser (never evaluated as code).

    Returns the sympy expression in the symbols :data:`RITZ_X` and :data:`RITZ_L`.
    """
    try:
        expr = parse_expression(text, {"x": _X, "L": _L}, item=item)
    except ModelError as err:  # the parser's fix speaks of t and [parameters]; a Ritz function uses x and L
        raise ModelError(err.message, item=err.item, fix="write a formula in x (the axis position) and L (the beam "
                         "length) with + - * / ** and sin, cos, exp, sqrt, ...") from None
    if expr.free_symbols - {_X, _L}:
        raise ModelError(f"a Ritz function may use x and L only, got {text!r}", item=item,
                         fix="write it in x (the axis position) and L (the beam length)")
    return expr


#: The symbols of :func:`ritz_function`'s expressions.
RITZ_X, RITZ_L = _X, _L


@dataclass(frozen=True)
class PiecewiseSection:
    """A beam's section in pieces: ``pieces = ((x0, BeamSection), (x1, BeamSection), ...)``, each
    piece from its ``x_i`` to the next one's (the first from 0)."""

    pieces: tuple[tuple[float, BeamSection], ...]

    def __post_init__(self):
        pieces = tuple(sorted(((float(x0), sec) for x0, sec in self.pieces), key=lambda p: p[0]))
        if not pieces or abs(pieces[0][0]) > 0:
            raise ModelError("the first piece of a piecewise section must start at x = 0", item="sections",
                             fix="write sections = [{ from = 0.0, ... }, { from = ..., ... }]")
        if len({x0 for x0, _ in pieces}) != len(pieces):
            raise ModelError("two pieces of the section start at the same x", item="sections",
                             fix="give each piece its own start 'from'")
        for _, sec in pieces:
            if not isinstance(sec, BeamSection):
                raise ModelError("every piece is a BeamSection", item="sections", fix="give rhoA, EI, ... per piece")
        names = [{n for n in SECTION_FIELDS if getattr(sec, n) is not None} for _, sec in pieces]
        if any(n != names[0] for n in names):
            raise ModelError("the pieces give different section properties (e.g. EA in one only)", item="sections",
                             fix="give the same properties in every piece")
        object.__setattr__(self, "pieces", pieces)

    @property
    def uniform(self) -> bool:
        return False

    @property
    def breaks(self) -> tuple[float, ...]:
        """Where one piece ends and the next begins."""
        return tuple(x0 for x0, _ in self.pieces[1:])

    def __getattr__(self, name):
        # the properties the pieces give (None when absent), e.g. ``section.EA is None``
        if name in SECTION_FIELDS:
            return getattr(self.pieces[0][1], name)
        raise AttributeError(name)

    def at(self, x, length: float) -> dict:
        x = np.asarray(x, dtype=float)
        starts = np.array([x0 for x0, _ in self.pieces])
        which = np.clip(np.searchsorted(starts, x, side="right") - 1, 0, len(starts) - 1)
        out = {name: None if getattr(self.pieces[0][1], name) is None else np.zeros(x.shape)
               for name in SECTION_FIELDS}
        for k, (_, sec) in enumerate(self.pieces):
            sel = which == k
            if not np.any(sel):
                continue
            vals = sec.at(x[sel], length)
            for name, v in vals.items():
                if v is not None:
                    out[name][sel] = v
        return out


@dataclass(frozen=True)
class ModeRequest:
    """What mode shapes a flexible body should use.

    Parameters
    ----------
    counts : mapping of DeformationKind to int
        Number of elastic modes per deformation kind (kinds absent get none).
    overrides : mapping of (point, DeformationKind) to str
        Boundary condition words that replace the rule's choice at a point.
    fem_elements : int or None
        ``None`` for analytic modes, else the number of FE beam elements.
    damping_ratio : float
        Modal damping ratio applied to every elastic mode.
    stiffening : bool
        Include the geometric-stiffening (foreshortening) terms.
    method : ModeMethod
        ``eigen`` (default), ``craig-bampton`` or ``eigen+static`` (see
        :class:`ModeMethod`; the last two are built on FE beam elements,
        ``fem_elements`` of them, default 24).
    static_points : tuple of str or None
        ``eigen+static``: the points of the unit loads (default: every point
        whose joint the conditions leave free, and every point a force or a
        spring acts at).
    functions : mapping of DeformationKind to tuple of str
        ``ritz``: the Ritz functions of each kind, expressions in ``x`` (the
        axis position) and ``L`` (the length), parsed by the whitelist parser
        (:func:`ritz_function`); the counts are then their numbers.
    """

    counts: tuple[tuple[DeformationKind, int], ...] = ((DeformationKind.BENDING_Y, 1),)
    overrides: tuple[tuple[str, DeformationKind, str], ...] = ()
    fem_elements: int | None = None
    damping_ratio: float = 0.0
    stiffening: bool = False
    method: ModeMethod = ModeMethod.EIGEN
    static_points: tuple[str, ...] | None = None
    functions: tuple[tuple[DeformationKind, tuple[str, ...]], ...] = ()

    def __post_init__(self):
        if not isinstance(self.method, ModeMethod):
            object.__setattr__(self, "method", ModeMethod.parse(self.method, item="modes.method"))
        if self.static_points is not None:
            object.__setattr__(self, "static_points", tuple(str(p) for p in self.static_points))
        self._check_functions()
        counts = dict(self.counts)
        for kind, n in counts.items():
            if not isinstance(kind, DeformationKind):
                raise ModelError(f"not a deformation kind: {kind!r}", item="modes",
                                 fix="use symflex.DeformationKind")
            if int(n) != n or n < 0:
                raise ModelError(f"number of {kind.value} modes must be a whole number >= 0, got {n!r}",
                                 item="modes", fix="write e.g. bending_y = 3")
        object.__setattr__(self, "counts", tuple(sorted(((k, int(n)) for k, n in counts.items()),
                                                        key=lambda kv: kv[0].value)))
        object.__setattr__(self, "overrides", tuple(sorted(self.overrides, key=lambda o: (o[0], o[1].value))))
        if self.fem_elements is not None and (int(self.fem_elements) != self.fem_elements or self.fem_elements < 1):
            raise ModelError(f"fem_elements must be a whole number >= 1, got {self.fem_elements!r}",
                             item="modes.fem_elements", fix="write e.g. fem_elements = 20, or leave it out")
        object.__setattr__(self, "damping_ratio", _positive(self.damping_ratio, "modes.damping_ratio",
                                                            allow_zero=True))

    def _check_functions(self) -> None:
        """``ritz``: every kind's functions parse (whitelist, ``x`` and ``L`` only); the counts become their numbers."""
        funcs = dict(self.functions)
        if self.method is not ModeMethod.RITZ:
            if funcs:
                raise ModelError(f"Ritz functions are given but the method is {self.method.value!r}",
                                 item="modes.functions", fix='write method = "ritz", or leave functions out')
            return
        if not any(funcs.values()):
            raise ModelError('method = "ritz" needs Ritz functions', item="modes.functions",
                             fix='write functions = ["x**2", "x**3"] (bending_y) or functions = { axial = ["x"] }')
        clean = []
        for kind, texts in funcs.items():
            if not isinstance(kind, DeformationKind):
                raise ModelError(f"not a deformation kind: {kind!r}", item="modes.functions",
                                 fix="use symflex.DeformationKind")
            if isinstance(texts, str) or not all(isinstance(t, str) for t in texts):
                raise ModelError(f"expected a list of expressions in x, got {texts!r}",
                                 item=f"modes.functions.{kind.value}", fix='write ["x**2", "x**3"]')
            for i, text in enumerate(texts):
                ritz_function(text, f"modes.functions.{kind.value}[{i}]")
            clean.append((kind, tuple(texts)))
        clean.sort(key=lambda kv: kv[0].value)
        object.__setattr__(self, "functions", tuple(clean))
        object.__setattr__(self, "counts", tuple((k, len(t)) for k, t in clean))

    def functions_of(self, kind: DeformationKind) -> tuple[str, ...]:
        """The ``ritz`` functions of ``kind`` (texts; empty for other methods)."""
        return dict(self.functions).get(kind, ())

    def count(self, kind: DeformationKind) -> int:
        """Number of elastic modes requested for ``kind``."""
        return dict(self.counts).get(kind, 0)

    def requests(self, kind: DeformationKind) -> bool:
        """Whether ``kind`` gets a mode set: a count above zero, or with ``eigen+static`` a count
        of zero given for it (its static modes only, no eigenmodes)."""
        n = dict(self.counts).get(kind)
        return bool(n) or (n == 0 and self.method is ModeMethod.EIGEN_STATIC)

    @property
    def total(self) -> int:
        """Total number of elastic modes."""
        return sum(n for _, n in self.counts)


@dataclass(frozen=True)
class FlexibleBeam:
    """A flexible, initially straight beam along its body-frame x axis (uniform, or its section varying).

    Parameters
    ----------
    name : str
    length : float
    section : BeamSection or PiecewiseSection
        Uniform numbers, expressions in ``x`` and ``L`` (a section that
        varies; modes by FE), or pieces.
    points : mapping of str to float
        Named points along the axis, ``0 <= x <= length``.
    modes : ModeRequest
    """

    name: str
    length: float
    section: BeamSection | PiecewiseSection
    points: tuple[tuple[str, float], ...] = ()
    modes: ModeRequest = field(default_factory=ModeRequest)

    def __post_init__(self):
        item = f"bodies.{self.name}"
        object.__setattr__(self, "length", _positive(self.length, f"{item}.length"))
        if not isinstance(self.section, (BeamSection, PiecewiseSection)):
            raise ModelError("section must be a BeamSection or a PiecewiseSection", item=f"{item}.section",
                             fix="give rhoA and EI (and EA, GJ where used)")
        if not self.section.uniform:
            self._check_varying(item)
            if self.modes.stiffening:
                raise ModelError("geometric stiffening is not available for a beam whose section varies",
                                 item=f"{item}.modes.stiffening", fix="set stiffening = false")

        def along_axis(value, it):
            try:
                x = float(value) if isinstance(value, (int, float)) else float(np.asarray(value, dtype=float).reshape(-1)[0])
            except (TypeError, ValueError, IndexError):
                raise ModelError(f"expected the position along the beam axis, got {value!r}", item=it,
                                 fix="write a number, 0 <= x <= length, e.g. B = 1.0") from None
            if not (-1e-12 <= x <= self.length * (1 + 1e-12)):
                raise ModelError(f"point lies off the beam: x = {x} not in [0, {self.length}]", item=it,
                                 fix="give the point's position along the beam axis, 0 <= x <= length")
            return x

        object.__setattr__(self, "points", _frozen_points(dict(self.points), along_axis, f"{item}.points"))
        for p in self.modes.static_points or ():
            if p not in dict(self.points):
                raise ModelError(f"static point {p!r} is not a point of the beam", item=f"{item}.modes.static_points",
                                 fix=f"use some of: {', '.join(dict(self.points)) or '(none: add points)'}")

    def point(self, name: str) -> Vec3:
        """Undeformed position of a named point in the body frame."""
        return (dict(self.points)[name], 0.0, 0.0)

    @property
    def mass(self) -> float:
        """Total mass :math:`\\int_0^L \\rho A\\,dx` (``rhoA * length`` for a uniform beam)."""
        if self.section.uniform:
            return self.section.rhoA * self.length
        x, w = self.axis_rule()
        return float(w @ self.section.at(x, self.length)["rhoA"])

    @property
    def breaks(self) -> tuple[float, ...]:
        """Axis positions where a piecewise section changes (FE nodes are put there)."""
        return getattr(self.section, "breaks", ())

    def axis_rule(self, panels: int = 64) -> tuple[np.ndarray, np.ndarray]:
        """Composite Gauss rule on [0, L] (16 points per panel; panel ends at the section's breaks)."""
        t, w = np.polynomial.legendre.leggauss(16)
        edges = np.unique(np.concatenate([np.linspace(0.0, self.length, panels + 1), self.breaks]))
        a, b = edges[:-1, None], edges[1:, None]
        return (0.5 * (a + b) + 0.5 * (b - a) * t).ravel(), (0.5 * (b - a) * w).ravel()

    def _check_varying(self, item: str) -> None:
        """Every property of a varying section is finite and positive on the beam."""
        x = np.linspace(0.0, self.length, 401)
        x = np.unique(np.concatenate([x, self.axis_rule(8)[0], self.breaks]))
        for name, values in self.section.at(x, self.length).items():
            if values is None:
                continue
            bad = np.nonzero(~np.isfinite(values) | (values <= 0))[0]
            if bad.size:
                raise ModelError(f"{name} is {values[bad[0]]:g} at x = {x[bad[0]]:g}: it must be positive along "
                                 f"the beam", item=f"{item}.{name}",
                                 fix="give a property that stays positive on 0 <= x <= length")


#: Master-point directions of an FE body in body axes: translations, then small rotations.
FE_COMPONENTS = ("ux", "uy", "uz", "rx", "ry", "rz")
#: Words for the directions an override holds at an FE body's point.
FE_CONDITION_WORDS = {"free": (), "pinned": ("ux", "uy", "uz"), "supported": ("ux", "uy", "uz"),
                      "clamped": FE_COMPONENTS, "fixed": FE_COMPONENTS}
#: Elastic modes of an FE structure without a ``count``.
DEFAULT_FE_MODES = 4
#: Files an FE body's structure may come from (a ``.json`` manifest, an ``.npz``, a SID file).
FE_STRUCTURE_SUFFIXES = (".json", ".npz", ".sid")


def fe_condition(value, item: str) -> tuple[str, ...]:
    """The held master directions of an override: a word (``free``, ``pinned``, ``clamped``) or a
    list of components (``["ux", "uy", "rz"]``, body axes), as a tuple in :data:`FE_COMPONENTS` order."""
    if isinstance(value, str):
        key = value.strip().lower()
        if key not in FE_CONDITION_WORDS:
            raise ModelError(f"unknown interface condition {value!r}", item=item,
                             fix="use free, pinned, clamped, or a list of held components such as "
                                 '["ux", "uy", "rz"]')
        return FE_CONDITION_WORDS[key]
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        words = [v.strip().lower() for v in value]
        bad = [v for v in words if v not in FE_COMPONENTS]
        if bad:
            raise ModelError(f"unknown component {bad[0]!r} in the interface condition", item=item,
                             fix=f"use some of: {', '.join(FE_COMPONENTS)} (body axes)")
        return tuple(c for c in FE_COMPONENTS if c in words)
    raise ModelError(f"expected a condition word or a list of components, got {value!r}", item=item,
                     fix='write B = "free", or B = ["ux", "uy"]')


@dataclass(frozen=True)
class FEModes:
    """What Ritz functions an FE body uses.

    Parameters
    ----------
    count : int or None
        Number of elastic modes (for ``eigen+static`` the eigenmodes, for
        ``craig-bampton`` the fixed-interface modes; the static modes come on
        top, see :class:`ModeMethod`). ``None``: :data:`DEFAULT_FE_MODES` for a
        structure, all the modes of a SID file.
    method : ModeMethod
    damping_ratio : float
        Modal damping ratio of every elastic mode.
    overrides : mapping of point to held components
        Replaces the rule at a point: the master directions (body axes) the
        modes hold there, as a word (``free``, ``pinned``, ``clamped``) or a
        tuple of :data:`FE_COMPONENTS`.
    static_points : tuple of str
        ``eigen+static``: the points loaded by unit forces (default: every
        point without a joint the rule counts).
    """

    count: int | None = None
    method: ModeMethod = ModeMethod.EIGEN
    damping_ratio: float = 0.0
    overrides: tuple[tuple[str, tuple[str, ...]], ...] = ()
    static_points: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.count is not None:
            if isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer)) or self.count < 0:
                raise ModelError(f"count must be a whole number >= 0, got {self.count!r}", item="modes.count",
                                 fix="write e.g. count = 4")
            object.__setattr__(self, "count", int(self.count))
        if not isinstance(self.method, ModeMethod):
            object.__setattr__(self, "method", ModeMethod.parse(self.method, item="modes.method"))
        if self.method is ModeMethod.RITZ:
            raise ModelError("user Ritz functions are for beams: an FE body's modes come from its K and M",
                             item="modes.method", fix="use eigen, craig-bampton or eigen+static")
        object.__setattr__(self, "damping_ratio", _positive(self.damping_ratio, "modes.damping_ratio",
                                                            allow_zero=True))
        over = dict(self.overrides)
        object.__setattr__(self, "overrides", tuple(sorted(
            (str(p), fe_condition(v, f"modes.override.{p}")) for p, v in over.items())))
        if self.static_points is not None:
            object.__setattr__(self, "static_points", tuple(str(p) for p in self.static_points))

    @property
    def total(self) -> int:
        """Number of elastic modes asked for of a structure (before static modes)."""
        return DEFAULT_FE_MODES if self.count is None else self.count


@dataclass(frozen=True)
class FEBody:
    """A flexible body given as an FE structure (mass and stiffness matrices, nodes, DOF map).

    The body frame is the structure's coordinate frame. Each point is a node
    set of the structure, tied rigidly (RBE2-like) to a master point at the
    set's centroid, or a single node.

    Parameters
    ----------
    name : str
    structure : str
        The structure file: a ``.json`` manifest (Matrix Market ``K``, ``M``),
        an ``.npz`` or a ``.sid`` file (see :mod:`symflex.flex.structure`).
        A model file's path is relative to the model file.
    points : mapping of str to str or int
        Point name -> node set name, or node id (``{ node = 13 }`` in a model file).
    modes : FEModes
    """

    name: str
    structure: str
    points: tuple[tuple[str, str | int], ...] = ()
    modes: FEModes = field(default_factory=FEModes)

    def __post_init__(self):
        item = f"bodies.{self.name}"
        path = Path(str(self.structure)) if isinstance(self.structure, (str, Path)) else None
        if path is None or not str(self.structure):
            raise ModelError(f"structure must be a file name, got {self.structure!r}", item=f"{item}.structure",
                             fix='write structure = "part/structure.json"')
        if path.is_dir():
            raise ModelError(f"{path} is a directory, not a structure file", item=f"{item}.structure",
                             fix=f"name the file inside it, e.g. {path / 'structure.json'}")
        if path.suffix.lower() not in FE_STRUCTURE_SUFFIXES:
            raise ModelError(f"unknown structure file type {path.suffix or '(none)'!r} ({path})",
                             item=f"{item}.structure",
                             fix=f"give a {', '.join(FE_STRUCTURE_SUFFIXES)} file")
        if not path.is_file():
            raise ModelError(f"structure file {path} does not exist" if not path.exists() else
                             f"{path} is not a regular file", item=f"{item}.structure",
                             fix="check the path (a model file's paths are relative to the model file)")
        object.__setattr__(self, "structure", str(path))
        if not isinstance(self.modes, FEModes):
            raise ModelError("modes must be FEModes", item=f"{item}.modes", fix="give count, method, damping_ratio")

        def node_spec(value, it):
            if isinstance(value, Mapping):
                if set(value) != {"node"}:
                    raise ModelError(f"expected {{ node = <id> }}, got {dict(value)!r}", item=it,
                                     fix="write M = { node = 13 }, or the name of a node set")
                value = value["node"]
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ModelError(f"a node id is a whole number, got {value!r}", item=it,
                                     fix="write M = { node = 13 }")
                return int(value)
            if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
                return int(value)
            if isinstance(value, str) and value:
                return value
            raise ModelError(f"expected a node set name or {{ node = <id> }}, got {value!r}", item=it,
                             fix='write A = "A" (a node set of the structure) or A = { node = 1 }')

        object.__setattr__(self, "points", _frozen_points(dict(self.points), node_spec, f"{item}.points"))
        _check_mode_points(self.modes, dict(self.points), item)


def _check_mode_points(modes, points: dict, item: str) -> None:
    """Overrides and static points name points of the body."""
    for p, *_ in modes.overrides:
        if p not in points:
            raise ModelError(f"override at unknown point {p!r}", item=f"{item}.modes.override.{p}",
                             fix=f"use one of: {', '.join(points) or '(none: add points)'}")
    for p in modes.static_points or ():
        if p not in points:
            raise ModelError(f"static point {p!r} is not a point of the body", item=f"{item}.modes.static_points",
                             fix=f"use some of: {', '.join(points) or '(none: add points)'}")


Body = Ground | RigidBody | FlexibleBeam | FEBody


@dataclass(frozen=True)
class Joint:
    """A joint between a parent and a child body at named points.

    The joint frame has its z axis along ``axis`` and its x axis along
    ``axis2`` (orthogonalised), both in the parent body frame; ``child_axis``
    and ``child_axis2`` give the same joint frame in the child body frame
    (defaults: the same vectors). At zero joint coordinates the two joint
    frames coincide.
    """

    name: str
    kind: JointKind
    parent: str
    parent_point: str
    child: str
    child_point: str
    axis: Vec3 = (0.0, 0.0, 1.0)
    axis2: Vec3 = (1.0, 0.0, 0.0)
    child_axis: Vec3 | None = None
    child_axis2: Vec3 | None = None

    def __post_init__(self):
        item = f"joints.{self.name}"
        if not isinstance(self.kind, JointKind):
            object.__setattr__(self, "kind", JointKind.parse(self.kind, item=f"{item}.kind"))
        for name in ("axis", "axis2"):
            object.__setattr__(self, name, _vec3(getattr(self, name), f"{item}.{name}"))
        object.__setattr__(self, "child_axis", self.axis if self.child_axis is None
                           else _vec3(self.child_axis, f"{item}.child_axis"))
        object.__setattr__(self, "child_axis2", self.axis2 if self.child_axis2 is None
                           else _vec3(self.child_axis2, f"{item}.child_axis2"))
        for a, b in (("axis", "axis2"), ("child_axis", "child_axis2")):
            za, xa = np.array(getattr(self, a)), np.array(getattr(self, b))
            if np.linalg.norm(za) < 1e-12:
                raise ModelError("joint axis has zero length", item=f"{item}.{a}", fix="give a non-zero axis")
            if np.linalg.norm(np.cross(za, xa)) < 1e-9 * np.linalg.norm(za) * max(np.linalg.norm(xa), 1e-300):
                raise ModelError(f"{b} is parallel to {a}", item=f"{item}.{b}",
                                 fix=f"give a second axis {b} not parallel to {a}")
        if self.parent == self.child:
            raise ModelError(f"joint connects body {self.parent!r} to itself", item=item,
                             fix="connect two different bodies")

    def frame(self, on_child: bool = False) -> np.ndarray:
        """Rotation matrix whose columns are the joint frame's x, y, z axes in a body frame."""
        z = np.array(self.child_axis if on_child else self.axis)
        x = np.array(self.child_axis2 if on_child else self.axis2)
        z = z / np.linalg.norm(z)
        x = x - z * (x @ z)
        x = x / np.linalg.norm(x)
        return np.column_stack([x, np.cross(z, x), z])

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of the joint's coordinates, e.g. ``("j1.rz",)``."""
        return tuple(f"{self.name}.{c.label}" for c in self.kind.coordinates)


@dataclass(frozen=True)
class Driver:
    """Prescribed motion of one joint coordinate, ``q(t) = motion(t)``.

    ``motion`` is a sympy-parsable expression in ``t`` and the model's named
    parameters. The driver is a constraint ``q - motion(t) = 0``.
    """

    name: str
    joint: str
    coordinate: int
    motion: str


@dataclass(frozen=True)
class SpringDamper:
    """A linear spring-damper.

    Either on a joint coordinate (``joint`` set): generalised force
    ``-k (q - q0) - d q_dot``; or between two body points (``joint`` None):
    force ``-(k (l - l0) + d l_dot)`` along the line of the points.
    """

    name: str
    stiffness: float
    damping: float = 0.0
    rest: float = 0.0
    joint: str | None = None
    coordinate: int = 0
    body_a: str | None = None
    point_a: str | None = None
    body_b: str | None = None
    point_b: str | None = None

    def __post_init__(self):
        item = f"springs.{self.name}"
        object.__setattr__(self, "stiffness", _positive(self.stiffness, f"{item}.stiffness", allow_zero=True))
        object.__setattr__(self, "damping", _positive(self.damping, f"{item}.damping", allow_zero=True))
        on_joint = self.joint is not None
        on_points = None not in (self.body_a, self.point_a, self.body_b, self.point_b)
        if on_joint == on_points:
            raise ModelError("a spring acts either on a joint or between two body points", item=item,
                             fix="give 'joint', or 'body_a', 'point_a', 'body_b', 'point_b'")


@dataclass(frozen=True)
class Force:
    """An applied force at a body point, components in the world frame; or a generalised force on a joint
    coordinate (``joint`` set, ``body`` and ``point`` None, one component: a force along a slide, a torque
    about a hinge).

    Each component is a sympy-parsable expression in ``t`` and the model's
    parameters (a number is fine).
    """

    name: str
    body: str | None
    point: str | None
    components: tuple[str, ...] = ("0", "0", "0")
    joint: str | None = None
    coordinate: int = 0

    def __post_init__(self):
        item = f"forces.{self.name}"
        on_joint = self.joint is not None
        if on_joint != (self.body is None and self.point is None):
            raise ModelError("a force acts either at a body point or on a joint coordinate", item=item,
                             fix="give 'at', or 'joint' (and 'coordinate') with 'value'")
        if len(self.components) != (1 if on_joint else 3):
            raise ModelError(f"a force {'on a joint' if on_joint else 'at a point'} needs "
                             f"{'one value' if on_joint else 'three components'}", item=item,
                             fix="write value = F" if on_joint else "write components = [Fx, Fy, Fz]")


class InputKind(enum.Enum):
    """What an input of the model acts on (``[[inputs]] kind``).

    ``JOINT``: a generalised force on one joint coordinate (a force along a
    prismatic axis, a torque about a revolute one), one entry of ``u``.
    ``FORCE`` / ``TORQUE``: a force or torque vector at a body point, world
    components, three entries. ``MOTION``: the prescribed motion of one joint
    coordinate, three entries (position, speed, acceleration) given by the host.
    """

    JOINT = "joint"
    FORCE = "force"
    TORQUE = "torque"
    MOTION = "motion"

    @classmethod
    def parse(cls, word, item: str) -> "InputKind":
        """Map a model-file word to the enum (one line naming the words for an unknown one)."""
        return parse_word(cls, word, "input kind", item=item)


#: Entries of ``u`` an input of each kind adds, by their suffix (``"<input>.<suffix>"``; a joint input is ``u`` itself).
INPUT_COMPONENTS = {InputKind.JOINT: ("",), InputKind.FORCE: ("x", "y", "z"), InputKind.TORQUE: ("x", "y", "z"),
                    InputKind.MOTION: ("position", "speed", "acceleration")}


@dataclass(frozen=True)
class Input:
    """An input of the model: a load or a motion whose value the host supplies at run time.

    Parameters
    ----------
    name : str
    kind : InputKind
    joint, coordinate : str, int
        The joint coordinate (``JOINT`` and ``MOTION``).
    body, point : str
        The body point (``FORCE`` and ``TORQUE``).
    start : tuple of float
        The value used when no host sets it (one per entry: 1 for ``JOINT``,
        3 otherwise); ``symflex simulate`` holds it.
    unit : str
        The unit of the entries (annotation only; SI, not converted). Default
        by kind: ``N`` or ``N m`` (by the coordinate's motion, set when the
        system is checked), ``N``, ``N m``; a motion input's three entries
        have the units of the coordinate and its rates.
    """

    name: str
    kind: InputKind
    joint: str | None = None
    coordinate: int = 0
    body: str | None = None
    point: str | None = None
    start: tuple[float, ...] = ()
    unit: str = ""

    def __post_init__(self):
        item = f"inputs.{self.name}"
        if not isinstance(self.kind, InputKind):
            object.__setattr__(self, "kind", InputKind.parse(self.kind, f"{item}.kind"))
        on_joint = self.kind in (InputKind.JOINT, InputKind.MOTION)
        if on_joint and (self.joint is None or self.body is not None):
            raise ModelError(f"a {self.kind.value} input acts on a joint coordinate", item=item,
                             fix="give 'joint' (and 'coordinate'), not 'at'")
        if not on_joint and (self.body is None or self.point is None or self.joint is not None):
            raise ModelError(f"a {self.kind.value} input acts at a body point", item=item,
                             fix='give at = "body.point", not \'joint\'')
        if isinstance(self.coordinate, bool) or not isinstance(self.coordinate, int):
            raise ModelError(f"expected a whole number, got {self.coordinate!r}", item=f"{item}.coordinate",
                             fix="write the index of the joint's coordinate, e.g. 0")
        n = len(INPUT_COMPONENTS[self.kind])
        start = (0.0,) * n if self.start in ((), None) else self.start
        start = (start,) if isinstance(start, (int, float)) else start
        try:
            values = tuple(float(v) for v in start)
        except (TypeError, ValueError):
            values = ()
        if len(values) != n or not all(math.isfinite(v) for v in values) or any(isinstance(v, bool) for v in start):
            raise ModelError(f"expected {n} finite number{'s' if n > 1 else ''}, got {self.start!r}",
                             item=f"{item}.start", fix="write " + ("start = 0.0" if n == 1 else
                                                                  f"start = [{', '.join(['0.0'] * n)}]"))
        object.__setattr__(self, "start", values)
        if not isinstance(self.unit, str):
            raise ModelError(f"expected a string, got {self.unit!r}", item=f"{item}.unit", fix='write unit = "N m"')

    @property
    def entry_names(self) -> tuple[str, ...]:
        """Names of this input's entries of ``u``: ``"<name>"``, ``"<name>.x"`` ... or ``"<name>.position"`` ..."""
        return tuple(f"{self.name}.{s}" if s else self.name for s in INPUT_COMPONENTS[self.kind])
