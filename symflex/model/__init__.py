"""The user's description of a multibody system (frozen, validated)."""

from symflex.model.elements import (BeamSection, Driver, FEBody, FEModes, FlexibleBeam, Force, Ground, Input,
                                    InputKind, Joint, ModeRequest, PiecewiseSection, RigidBody, SpringDamper)
from symflex.model.kinds import DeformationKind, JointCoordinate, JointKind, ModeMethod, Motion
from symflex.model.modelfile import load_model, system_from_dict
from symflex.model.system import PublishedTables, SimulationSettings, StudySettings, System

__all__ = ["BeamSection", "DeformationKind", "Driver", "FEBody", "FEModes", "FlexibleBeam", "Force", "Ground", "Input",
           "InputKind", "Joint", "JointCoordinate", "JointKind", "ModeMethod", "ModeRequest", "Motion", "PiecewiseSection", "PublishedTables",
           "RigidBody", "SimulationSettings", "SpringDamper", "StudySettings", "System", "load_model",
           "system_from_dict"]
