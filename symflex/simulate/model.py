"""The numeric model handed to the simulator: CasADi SX equations of motion.

The lead stage (``symflex.numeric``) builds a :class:`CasadiModel` from the
derived equations; this package only reads it. The equations are

.. math::

    M(y, t, p)\\,\\ddot y = h(y, \\dot y, t, p) + G(y, t, p)^T \\lambda,
    \\qquad g(y, t, p) = 0, \\qquad G = \\partial g / \\partial y .
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import casadi
import numpy

from symflex.errors import ModelError

__all__ = ["CasadiModel", "validate_model"]


@dataclass(frozen=True)
class CasadiModel:
    """Equations of motion of a multibody system as CasADi SX expressions.

    .. math::

        M(y, t, p)\\,\\ddot y = h(y, \\dot y, t, p) + G^T \\lambda, \\qquad
        g(y, t, p) = 0, \\qquad G = \\frac{\\partial g}{\\partial y}

    Parameters
    ----------
    name : str
        Model name; used to name the generated CasADi functions, so it should
        be a valid C identifier.
    y : casadi.SX
        ``(ny, 1)`` purely symbolic generalised coordinates, joint coordinates
        ``q`` first, then the modal coordinates ``eta``.
    yd : casadi.SX
        ``(ny, 1)`` purely symbolic generalised speeds.
    t : casadi.SX
        Scalar time symbol.
    p : casadi.SX
        ``(np, 1)`` purely symbolic parameters (may be empty).
    p_values : numpy.ndarray
        Default values of ``p``.
    M : casadi.SX
        ``(ny, ny)`` symmetric positive definite mass matrix of ``y, t, p``.
    h : casadi.SX
        ``(ny, 1)`` right-hand side of ``y, yd, t, p``.
    g : casadi.SX
        ``(ng, 1)`` constraints of ``y, t, p`` (cut joints, drivers); ``ng`` may
        be 0 (use ``casadi.SX(0, 1)``).
    energy : casadi.SX
        Scalar total mechanical energy (kinetic plus potential).
    coordinate_names : tuple of str
        One name per entry of ``y``.
    outputs : Mapping[str, casadi.SX]
        Extra post-processing expressions of ``y, yd, t, p`` (e.g. absolute
        positions of material points), each a column; sampled into the
        trajectory.
    constraint_names : tuple of str, optional
        One name per entry of ``g`` (e.g. ``"coupler_rocker.tx"``), used in
        error messages; empty when not known.
    nonconservative : tuple of str, optional
        The items whose forces in ``h`` do work that ``energy`` does not
        contain (dampers, applied forces; see
        :meth:`symflex.model.System.nonconservative_items`). Empty: ``energy``
        changes only by the work of the constraint reactions, and the
        trajectory's energy balance applies.
    """

    name: str
    y: casadi.SX
    yd: casadi.SX
    t: casadi.SX
    p: casadi.SX
    p_values: numpy.ndarray
    M: casadi.SX
    h: casadi.SX
    g: casadi.SX
    energy: casadi.SX
    coordinate_names: tuple[str, ...]
    outputs: Mapping[str, casadi.SX] = field(default_factory=dict)
    constraint_names: tuple[str, ...] = ()
    nonconservative: tuple[str, ...] = ()

    @property
    def ny(self) -> int:
        """Number of generalised coordinates."""
        return int(self.y.numel())

    @property
    def ng(self) -> int:
        """Number of constraints (0 for an ODE model)."""
        return int(self.g.numel())

    @property
    def np(self) -> int:
        """Number of parameters."""
        return int(self.p.numel())


def _column(expr: casadi.SX) -> casadi.SX:
    """``expr`` as a column; an empty matrix of any shape becomes ``(0, 1)``."""
    expr = casadi.SX(expr)
    if expr.numel() == 0:
        return casadi.SX(0, 1)
    return casadi.vec(expr)


def validate_model(model: CasadiModel) -> CasadiModel:
    """Check shapes, symbols and dependencies of ``model``.

    Parameters
    ----------
    model : CasadiModel
        The model to check.

    Returns
    -------
    CasadiModel
        ``model`` with ``p``, ``g`` and the outputs normalised to columns and
        ``p_values`` to a float vector (a new object; the input is untouched).

    Raises
    ------
    ModelError
        If a shape is wrong, a symbol is not purely symbolic, an expression uses
        a symbol outside ``y, yd, t, p``, or ``M`` or ``g`` depend on ``yd``.
    """
    where = f"CasadiModel '{model.name}'"

    def fail(item: str, message: str, fix: str) -> ModelError:
        return ModelError(message, item=f"{where}.{item}", fix=fix)

    y, yd, t = casadi.SX(model.y), casadi.SX(model.yd), casadi.SX(model.t)
    p = _column(model.p)
    ny = y.numel()
    if ny == 0 or y.shape != (ny, 1):
        raise fail("y", f"must be a non-empty column, got shape {y.shape}", "use casadi.SX.sym('y', ny)")
    if yd.shape != (ny, 1):
        raise fail("yd", f"must have shape ({ny}, 1), got {yd.shape}", "one speed per coordinate")
    if t.shape != (1, 1):
        raise fail("t", f"must be a scalar, got shape {t.shape}", "use casadi.SX.sym('t')")
    for item, sym in (("y", y), ("yd", yd), ("t", t), ("p", p)):
        if sym.numel() and not sym.is_valid_input():
            raise fail(item, "must be purely symbolic", "build it with casadi.SX.sym")
    p_values = numpy.asarray(model.p_values, dtype=float).reshape(-1)
    if p_values.size != p.numel():
        raise fail("p_values", f"has {p_values.size} entries for {p.numel()} parameters", "give one value per parameter")
    M = casadi.SX(model.M)
    if M.shape != (ny, ny):
        raise fail("M", f"must have shape ({ny}, {ny}), got {M.shape}", "one row and column per coordinate")
    h = casadi.SX(model.h)
    if h.shape != (ny, 1):
        raise fail("h", f"must have shape ({ny}, 1), got {h.shape}", "one entry per coordinate")
    g = _column(model.g)
    energy = casadi.SX(model.energy)
    if energy.shape != (1, 1):
        raise fail("energy", f"must be a scalar, got shape {energy.shape}", "sum kinetic and potential energy")
    names = tuple(model.coordinate_names)
    if len(names) != ny or len(set(names)) != ny:
        raise fail("coordinate_names", f"needs {ny} distinct names, got {names!r}", "one unique name per coordinate")
    outputs = {str(k): _column(v) for k, v in dict(model.outputs).items()}
    constraint_names = tuple(model.constraint_names)
    if constraint_names and len(constraint_names) != g.numel():
        raise fail("constraint_names", f"has {len(constraint_names)} names for {g.numel()} constraints",
                   "one name per constraint, or none")

    # Free symbols would make every casadi.Function construction fail later
    # with a message far from the cause; report them here by name.
    exprs = {"M": M, "h": h, "g": g, "energy": energy, **{f"outputs[{k!r}]": v for k, v in outputs.items()}}
    for item, expr in exprs.items():
        f = casadi.Function("check", [y, yd, t, p], [expr], {"allow_free": True})
        if f.has_free():
            free = ", ".join(str(s) for s in f.free_sx())
            raise fail(item, f"uses symbols outside y, yd, t, p: {free}", "add them to p (with values) or substitute them")
    if casadi.depends_on(M, yd):
        raise fail("M", "depends on the speeds yd", "the mass matrix may depend on y, t and p only")
    if g.numel() and casadi.depends_on(g, yd):
        raise fail("g", "depends on the speeds yd", "only holonomic constraints g(y, t, p) are supported")

    return CasadiModel(
        name=model.name, y=y, yd=yd, t=t, p=p, p_values=p_values, M=M, h=h, g=g,
        energy=energy, coordinate_names=names, outputs=outputs,
        constraint_names=constraint_names, nonconservative=tuple(str(k) for k in model.nonconservative),
    )
