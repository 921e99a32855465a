"""Flexible-body pre-processing: beam modes (analytic and FE), FE structures,
mode sets, reference frames and modal invariants.

Main entry points:

* :func:`modes_for_bc` - elastic modes of a beam for a pair of end conditions;
* :func:`invariants_from_beam`, :class:`BodyData` - what the EOM need;
* :func:`ritz_modeset`, :func:`craig_bampton_beam` - other mode sets;
* :func:`load_structure`, :func:`structure_modes` - FE structures from elsewhere;
* :func:`ritz_vectors` - eigen, Craig-Bampton and eigen+static sets of a held FE model;
* :func:`read_sid`, :func:`write_sid` - SID files (standard input data);
* :func:`change_frame` - a deformation field in another reference frame.
"""

from symflex.flex.enums import AxialBC, BendingBC, DeformationKind, ReferenceFrame, parse_bc_pair, parse_kind
from symflex.flex.frames import FrameCondition, change_frame, frame_residual
from symflex.flex.invariants import (BodyData, NodeShapes, invariants_from_beam, invariants_from_fe,
                                     modal_damping)
from symflex.flex.modes import ModeSet, modes_for_bc
from symflex.flex.reduction import craig_bampton_beam, ritz_modeset
from symflex.flex.ritz import ritz_vectors
from symflex.flex.section import Section
from symflex.flex.sid import body_data_from_sid, read_sid, sid_from_body_data, write_sid
from symflex.flex.structure import (FEStructure, Interface, invariants_from_structure, load_structure,
                                    save_structure, structure_modes)

__all__ = ["AxialBC", "BendingBC", "BodyData", "DeformationKind", "FEStructure", "FrameCondition",
           "Interface", "ModeSet", "NodeShapes", "ReferenceFrame", "Section", "change_frame",
           "craig_bampton_beam", "frame_residual", "invariants_from_beam", "invariants_from_fe",
           "invariants_from_structure", "load_structure", "modal_damping", "modes_for_bc", "parse_bc_pair",
           "parse_kind", "ritz_modeset", "ritz_vectors", "save_structure", "structure_modes", "body_data_from_sid",
           "read_sid", "sid_from_body_data", "write_sid"]
