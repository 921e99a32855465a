"""symflex: symbolic-numeric equations of flexible multibody systems.

The pipeline (see ``docs/architecture.md``)::

    System -> Topology -> BoundaryChoice -> ModeSet -> BodyData
           -> EquationsOfMotion -> CasadiModel -> C code | Trajectory

Public entry points are imported lazily so ``import symflex`` stays cheap.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "load_model": "symflex.model",
    "System": "symflex.model",
    "analyse": "symflex.topology",
    "choose": "symflex.boundary",
    "derive": "symflex.eom",
    "DeriveOptions": "symflex.eom",
    "InertiaOrder": "symflex.eom",
    "casadi_model": "symflex.numeric.model",
    "simulate": "symflex.simulate",
    "SymflexError": "symflex.errors",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'symflex' has no attribute {name!r}")


__all__ = sorted(_LAZY)
