"""Symbolic equations of motion (floating frame of reference, Ritz approach)."""

from symflex.eom.bodyterms import InertiaOrder
from symflex.eom.derive import Assembly, DeriveOptions, EquationsOfMotion, derive
from symflex.eom.stiffening import Contractions

__all__ = ["Assembly", "Contractions", "DeriveOptions", "EquationsOfMotion", "InertiaOrder", "derive"]
