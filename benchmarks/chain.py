"""A chain of N flexible beams on revolute joints under gravity (the derivation-scale model)."""

from __future__ import annotations

from symflex.model import (BeamSection, DeformationKind, FlexibleBeam, Ground, Joint, JointKind,
                           ModeRequest, System)


def flexible_chain(n_bodies: int, n_modes: int, *, length: float = 1.0, stiffening: bool = False) -> System:
    r"""Ground plus ``n_bodies`` uniform beams, each pinned to the tip of the previous one.

    Every link gets ``n_modes`` bending modes in the x-y plane (the BC rule
    makes them pinned-free); gravity acts along ``-y``. With ``n_modes = 0``
    the beams are rigid bars (the rigid N-link pendulum of the peers).

    Parameters
    ----------
    n_bodies : int
        Number of links, ``N >= 1``.
    n_modes : int
        Elastic modes per link, ``n >= 0``.
    stiffening : bool
        Geometric stiffening of every link's modes.
    """
    section = BeamSection(rhoA=2.7, EIz=50.0, EA=7.0e7)
    bodies = [Ground(name="ground", points={"O": (0.0, 0.0, 0.0)})]
    joints = []
    parent, parent_point = "ground", "O"
    for i in range(1, n_bodies + 1):
        name = f"link{i}"
        bodies.append(FlexibleBeam(name=name, length=length, section=section,
                                   points={"A": 0.0, "B": length},
                                   modes=ModeRequest(counts=((DeformationKind.BENDING_Y, n_modes),),
                                                     stiffening=stiffening)))
        joints.append(Joint(name=f"j{i}", kind=JointKind.REVOLUTE, parent=parent, parent_point=parent_point,
                            child=name, child_point="A"))
        parent, parent_point = name, "B"
    return System(name=f"chain{n_bodies}x{n_modes}", bodies=tuple(bodies), joints=tuple(joints),
                  gravity=(0.0, -9.81, 0.0))
