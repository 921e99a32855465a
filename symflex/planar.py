r"""Is the model planar? The check behind the model file's ``planar`` key.

A model is *planar* when every body moves in the world x-y plane: each body
frame turns only about the world z axis and its origin keeps its z. The
spanning tree decides the motion, so the check walks the tree joints with the
bodies at their zero configuration (where every joint frame has its given
orientation) and asks of each joint:

- at most one free rotation, about an axis parallel to the world z axis;
- free translations only along axes perpendicular to it;

and of each flexible beam that its frame's x-y plane is the world x-y plane
(its z axis along the world z axis) and that it deforms only in that plane
(axial modes and ``bending_y``; ``bending_z`` and torsion leave the plane).
Loads out of the plane do no work in a planar model, so a declared-planar
model must not have them: gravity and force components along z are
conflicts too.

With ``planar = true`` in the model file each conflict is an error naming its
item; ``planar = false`` or no key: the model is taken as spatial, as always,
and :func:`is_planar` only reports what it finds (``symflex derive --json``
prints it). Cut joints do not move anything and are not checked: in a planar
model their out-of-plane conditions are met identically and are dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import sympy

from symflex.errors import ModelError
from symflex.flex.sid import load_sid, sid_is_planar
from symflex.flex.structure import read_structure
from symflex.model import FEBody, FlexibleBeam, Ground
from symflex.model.expressions import parse_expression
from symflex.model.kinds import DeformationKind
from symflex.model.system import System
from symflex.topology import Topology

_Z = np.array([0.0, 0.0, 1.0])
_TOL = 1e-12


def planar_conflicts(system: System, topology: Topology) -> list[tuple[str, str]]:
    r"""Everything that takes the model out of the world x-y plane.

    Parameters
    ----------
    system : System
    topology : Topology

    Returns
    -------
    list of (item, reason)
        Empty for a planar model. Body orientations at the zero configuration
        follow :math:`R_c = R_p F_p F_c^T` along each tree joint (``F`` the
        joint frame in the parent and child body frames).
    """
    out: list[tuple[str, str]] = []
    R = {system.ground.name: np.eye(3)}
    for tj in topology.tree:
        joint = system.joint(tj.joint)
        outer_side = joint.frame(on_child=not tj.reversed)   # the joint frame in the tree parent's axes
        inner_side = joint.frame(on_child=tj.reversed)
        joint_axes = R[tj.parent] @ outer_side                # columns: the joint frame's axes in the world
        item = f"joints.{joint.name}"
        rotations, translations = sorted(joint.kind.free_rotations), sorted(joint.kind.free_translations)
        if len(rotations) > 1:
            out.append((item, f"a {joint.kind.value} joint turns about {len(rotations)} axes"))
        for a in rotations:
            if not _parallel(joint_axes[:, a], _Z):
                out.append((item, f"its rotation axis {_fmt(joint_axes[:, a])} is not along the world z axis"))
        for a in translations:
            if abs(joint_axes[:, a] @ _Z) > _TOL:
                out.append((item, f"it slides along {_fmt(joint_axes[:, a])}, out of the x-y plane"))
        R[tj.child] = joint_axes @ inner_side.T
    for body in system.bodies:
        if isinstance(body, Ground):
            continue
        item = f"bodies.{body.name}"
        if body.name in R and not _parallel(R[body.name] @ _Z, _Z) and isinstance(body, FlexibleBeam):
            out.append((item, "the beam's x-y plane is not the world x-y plane"))
        if isinstance(body, FlexibleBeam):
            for kind in (DeformationKind.BENDING_Z, DeformationKind.TORSION):
                if body.modes.requests(kind):
                    out.append((f"{item}.modes.{kind.value}", f"{kind.value} modes deform the beam out of its plane"))
        if isinstance(body, FEBody):
            if body.name in R and not _parallel(R[body.name] @ _Z, _Z):
                out.append((item, "the structure's x-y plane is not the world x-y plane"))
            if Path(body.structure).suffix.lower() == ".sid":
                if not sid_is_planar(load_sid(body.structure)):
                    out.append((f"{item}.structure", "the SID file's modes move out of the x-y plane"))
                continue
            st = read_structure(body.structure)
            if not st.planar and body.modes.total:
                extra = sorted(set(st.components) - {0, 1, 5})
                out.append((f"{item}.structure", "the FE structure has out-of-plane DOF ("
                            + ", ".join(("ux", "uy", "uz", "rx", "ry", "rz")[c] for c in extra) + ")"))
    if abs(system.gravity[2]) > 0:
        out.append(("gravity", f"gravity has a z component ({system.gravity[2]:g})"))
    names = {n: sympy.Symbol(n, real=True) for n, _ in system.parameters}
    for f in system.forces:
        if f.joint is not None:
            continue   # a generalised force on an in-plane coordinate
        z = parse_expression(f.components[2], names, item=f"forces.{f.name}.components")
        if z != 0:
            out.append((f"forces.{f.name}.components", f"the force has a z component ({f.components[2]})"))
    return out


def is_planar(system: System, topology: Topology) -> bool:
    """True when :func:`planar_conflicts` finds nothing."""
    return not planar_conflicts(system, topology)


def check_declared_planar(system: System, topology: Topology) -> None:
    """Raise for the first conflict when the model file says ``planar = true``.

    Raises
    ------
    ModelError
        Naming the item that leaves the plane.
    """
    if system.planar is not True:
        return
    conflicts = planar_conflicts(system, topology)
    if conflicts:
        item, why = conflicts[0]
        more = f" (and {len(conflicts) - 1} more)" if len(conflicts) > 1 else ""
        raise ModelError(f"the model says planar = true, but {why}{more}", source=system.source, item=item,
                         fix="make it move in the x-y plane, or set planar = false for a spatial model")


def _parallel(a: np.ndarray, b: np.ndarray) -> bool:
    return np.linalg.norm(np.cross(a, b)) <= _TOL * np.linalg.norm(a) * np.linalg.norm(b)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.3g}" + "" for x in np.where(np.abs(v) < _TOL, 0.0, v)) + "]"
