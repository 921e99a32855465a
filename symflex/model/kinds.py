"""Declarative vocabulary of the model: joint kinds, deformation kinds, end conditions.

A joint kind is nothing but its set of free translations and rotations in the
joint frame and the order of its coordinates; the boundary-condition rule
(:mod:`symflex.boundary`) and the kinematics (:mod:`symflex.eom`) read only
that. Adding a joint kind is one entry in :data:`_JOINT_TABLE`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from symflex.errors import ModelError


def parse_word(cls: type[enum.Enum], word, what: str, *, aliases: dict | None = None, dash: tuple = ("", ""),
               source: str = "api", item: str = ""):
    """The member of the enum ``cls`` a model-file word names: lower-cased, ``dash[0]`` written
    ``dash[1]``, aliases mapped; an unknown word is one :class:`ModelError` listing the words."""
    key = str(word).strip().lower()
    if dash[0]:
        key = key.replace(*dash)
    key = (aliases or {}).get(key, key)
    for member in cls:
        if member.value == key:
            return member
    raise ModelError(f"unknown {what} {word!r}", source=source, item=item,
                     fix="use one of: " + ", ".join(m.value for m in cls))


class Motion(enum.Enum):
    """Elementary motion of a joint coordinate: a translation or a rotation."""

    TRANSLATION = "t"
    ROTATION = "r"


@dataclass(frozen=True)
class JointCoordinate:
    """One coordinate of a joint: the motion and the joint-frame axis (0=x, 1=y, 2=z)."""

    motion: Motion
    axis: int

    @property
    def label(self) -> str:
        """Short name such as ``"rz"`` or ``"tx"``."""
        return self.motion.value + "xyz"[self.axis]


def _coords(spec: str) -> tuple[JointCoordinate, ...]:
    words = spec.split()
    return tuple(JointCoordinate(Motion(w[0]), "xyz".index(w[1])) for w in words)


class JointKind(enum.Enum):
    """Kinds of joints, each declared by the ordered coordinates it frees.

    The joint frame's z axis is the joint ``axis``; its x axis is ``axis2``.
    The coordinates are applied in the order listed (e.g. the spherical joint is
    a z-y-x Cardan sequence, singular at ``ry = +-pi/2``).
    """

    FIXED = "fixed"
    REVOLUTE = "revolute"
    PRISMATIC = "prismatic"
    CYLINDRICAL = "cylindrical"
    UNIVERSAL = "universal"
    SPHERICAL = "spherical"
    PLANAR = "planar"
    FREE = "free"

    @property
    def coordinates(self) -> tuple[JointCoordinate, ...]:
        """The joint's coordinates in the order they are applied."""
        return _JOINT_TABLE[self]

    @property
    def free_translations(self) -> frozenset[int]:
        """Joint-frame axes (0, 1, 2) along which the joint lets the bodies translate."""
        return frozenset(c.axis for c in self.coordinates if c.motion is Motion.TRANSLATION)

    @property
    def free_rotations(self) -> frozenset[int]:
        """Joint-frame axes about which the joint lets the bodies rotate."""
        return frozenset(c.axis for c in self.coordinates if c.motion is Motion.ROTATION)

    @property
    def dof(self) -> int:
        """Number of degrees of freedom of the joint."""
        return len(self.coordinates)

    @classmethod
    def parse(cls, word: str, *, source: str = "api", item: str = "") -> "JointKind":
        """Map a model-file word to a joint kind, with a clear error for an unknown one."""
        return parse_word(cls, word, "joint kind", aliases=_JOINT_ALIASES, source=source, item=item)


_JOINT_TABLE: dict[JointKind, tuple[JointCoordinate, ...]] = {
    JointKind.FIXED: (),
    JointKind.REVOLUTE: _coords("rz"),
    JointKind.PRISMATIC: _coords("tz"),
    JointKind.CYLINDRICAL: _coords("tz rz"),
    JointKind.UNIVERSAL: _coords("rz rx"),
    JointKind.SPHERICAL: _coords("rz ry rx"),
    JointKind.PLANAR: _coords("tx ty rz"),
    JointKind.FREE: _coords("tx ty tz rz ry rx"),
}

_JOINT_ALIASES = {"welded": "fixed", "weld": "fixed", "cardan": "universal", "hinge": "revolute",
                  "slider": "prismatic", "ball": "spherical"}


class DeformationKind(enum.Enum):
    """Deformation kinds of a beam whose axis is the body-frame x axis.

    ``BENDING_Y`` is bending in the x-y plane (displacement ``u_y``, section
    rotation ``theta_z = u_y'``); ``BENDING_Z`` is bending in the x-z plane
    (``u_z``, ``theta_y = -u_z'``).
    """

    AXIAL = "axial"
    BENDING_Y = "bending_y"
    BENDING_Z = "bending_z"
    TORSION = "torsion"

    @classmethod
    def parse(cls, word: str, *, source: str = "api", item: str = "") -> "DeformationKind":
        """Map a model-file word to a deformation kind."""
        return parse_word(cls, word, "deformation kind", dash=("-", "_"), source=source, item=item,
                          aliases={"bending": "bending_y", "bending_xy": "bending_y", "bending_xz": "bending_z"})

    @property
    def is_bending(self) -> bool:
        """True for bending in either plane."""
        return self in (DeformationKind.BENDING_Y, DeformationKind.BENDING_Z)

    @property
    def displacement_axis(self) -> int | None:
        """Body-frame axis of the displacement this kind produces (None for torsion)."""
        return {DeformationKind.AXIAL: 0, DeformationKind.BENDING_Y: 1,
                DeformationKind.BENDING_Z: 2, DeformationKind.TORSION: None}[self]

    @property
    def rotation_axis(self) -> int | None:
        """Body-frame axis of the section rotation this kind produces (None for axial)."""
        return {DeformationKind.AXIAL: None, DeformationKind.BENDING_Y: 2,
                DeformationKind.BENDING_Z: 1, DeformationKind.TORSION: 0}[self]


class ModeMethod(enum.Enum):
    """How a flexible body's Ritz functions are made.

    ``EIGEN``: eigenmodes of the body with the interface conditions the rule
    chooses. ``CRAIG_BAMPTON``: fixed-interface eigenmodes (every point with a
    joint held in all its directions) plus the static constraint modes of the
    interface directions the rule leaves free. ``EIGEN_STATIC``: the rule's
    eigenmodes plus static (attachment) modes, the deflection under unit loads
    at the named points. ``RITZ`` (beams): the user's own Ritz functions,
    expressions in ``x``, checked for admissibility (linear independence, the
    rule's kinematic conditions) and made mass-orthogonal to the rigid modes
    the conditions leave.
    """

    EIGEN = "eigen"
    CRAIG_BAMPTON = "craig-bampton"
    EIGEN_STATIC = "eigen+static"
    RITZ = "ritz"

    @classmethod
    def parse(cls, word: str, *, source: str = "api", item: str = "") -> "ModeMethod":
        """Map a model-file word to a method (``craig_bampton``, ``cb`` and ``eigen_static`` accepted too)."""
        return parse_word(cls, word, "mode method", dash=("_", "-"), source=source, item=item,
                          aliases={"cb": "craig-bampton", "eigen-static": "eigen+static",
                                   "eigen+attachment": "eigen+static"})
