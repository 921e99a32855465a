"""The user's description of a multibody system (frozen, validated)."""

from symflex.model.elements import (BeamSection, Driver, FlexibleBeam, Force, Ground, Joint, ModeRequest,
                                    RigidBody, SpringDamper)
from symflex.model.kinds import DeformationKind, JointCoordinate, JointKind, Motion
from symflex.model.modelfile import load_model, system_from_dict
from symflex.model.system import PublishedTables, SimulationSettings, StudySettings, System

__all__ = ["BeamSection", "DeformationKind", "Driver", "FlexibleBeam", "Force", "Ground", "Joint",
           "JointCoordinate", "JointKind", "ModeRequest", "Motion", "PublishedTables", "RigidBody",
           "SimulationSettings", "SpringDamper", "StudySettings", "System", "load_model", "system_from_dict"]
