r"""The one constraint layer of a model: ``g``, ``G``, ``gdot``, ``gamma`` and the functions over them.

Every user of the constraints (IDAS's DAE in :mod:`~symflex.simulate.formulation`,
the consistent initial values of :mod:`~symflex.simulate.initial`, the
projection of the output samples, the residuals of :mod:`~symflex.simulate.sampling`
and the dopri5 library of :mod:`~symflex.simulate.explicit`) reads them here:
the automatic differentiation runs once per model object, and each numeric
function over them is defined once.

.. math::

    G = \partial g/\partial y, \quad \dot g = G\dot y + g_t, \quad
    \ddot g = G\ddot y + \gamma

The time derivatives are total ones: the inputs move, :math:`\dot u = R u`
(:attr:`~symflex.numeric.model.CasadiModel.input_rates`), so a motion input
:math:`g = q - u_{pos}` has :math:`g_t = -u_{speed}` and contributes
:math:`-u_{acc}` to :math:`\gamma`.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import casadi
import numpy as np

from symflex.numeric.model import CasadiModel

__all__ = ["ConstraintKinematics", "constraint_kinematics", "position_velocity_functions", "projection_functions",
           "residual_function", "dynamics_function"]

# id(model) -> (weak reference to the model, its kinematics); the entry dies with the model
# (CasadiModel hashes its fields and cannot be a WeakKeyDictionary key, see simulate/cache.py).
_KINEMATICS: dict[int, tuple[weakref.ref, "ConstraintKinematics"]] = {}


@dataclass(frozen=True)
class ConstraintKinematics:
    """Constraint terms obtained by AD from ``g(y, t, u, p)``.

    .. math::

        G = \\partial g / \\partial y, \\quad
        g_t = \\frac{\\partial g}{\\partial t} + \\frac{\\partial g}{\\partial u} R u, \\quad
        \\dot g = G \\dot y + g_t, \\quad
        \\gamma = \\frac{\\partial \\dot g}{\\partial y} \\dot y + \\frac{\\partial \\dot g}{\\partial t}
        + \\frac{\\partial \\dot g}{\\partial u} R u

    so that :math:`\\ddot g = G \\ddot y + \\gamma`.
    """

    g: casadi.SX
    G: casadi.SX
    g_t: casadi.SX
    gdot: casadi.SX
    gamma: casadi.SX


def constraint_kinematics(model: CasadiModel) -> ConstraintKinematics:
    """Differentiate the constraints of ``model`` (see :class:`ConstraintKinematics`), once per model object.

    IDAS's DAE, the consistent initial values, the sample projection, the
    residuals and the dopri5 library all read these expressions; the AD runs
    on the first request and later ones get the same object.
    """
    key = id(model)
    hit = _KINEMATICS.get(key)
    if hit is not None and hit[0]() is model:
        return hit[1]
    kin = _differentiate(model)
    _KINEMATICS[key] = (weakref.ref(model, lambda _, key=key: _KINEMATICS.pop(key, None)), kin)
    return kin


def _time_derivative(expr: casadi.SX, model: CasadiModel) -> casadi.SX:
    """The explicit time derivative of ``expr`` with the inputs moving: :math:`\\partial_t e + \\partial_u e\\,R u`."""
    d = casadi.jacobian(expr, model.t)
    if model.nu and np.any(model.input_rates):
        d = d + casadi.jtimes(expr, model.u, casadi.mtimes(casadi.DM(model.input_rates), model.u))
    return d


def _differentiate(model: CasadiModel) -> ConstraintKinematics:
    g = model.g
    G = casadi.jacobian(g, model.y)
    g_t = _time_derivative(g, model)
    gdot = casadi.mtimes(G, model.yd) + g_t
    # jtimes gives the directional derivative d(gdot)/dy * yd without forming
    # the full (ng x ny) Jacobian of gdot.
    gamma = casadi.jtimes(gdot, model.y, model.yd) + _time_derivative(gdot, model)
    return ConstraintKinematics(g=g, G=G, g_t=g_t, gdot=gdot, gamma=gamma)


def _args(model: CasadiModel) -> list:
    return [model.y, model.yd, model.t, model.u, model.p]


def position_velocity_functions(model: CasadiModel, prefix: str = "") -> tuple[casadi.Function, casadi.Function]:
    """``<prefix>pos(y, yd, t, u, p) -> (g, G)`` and ``<prefix>vel(y, yd, t, u, p) -> (gdot, G)``.

    What the assembly and the velocity correction evaluate. The outputs are
    dense, so that the same functions compiled to C (the dopri5 library) fill
    plain arrays.
    """
    kin = constraint_kinematics(model)
    g, gdot, G = (casadi.densify(e) for e in (kin.g, kin.gdot, kin.G))
    return (casadi.Function(f"{prefix}pos", _args(model), [g, G]),
            casadi.Function(f"{prefix}vel", _args(model), [gdot, G]))


def projection_functions(model: CasadiModel) -> tuple[casadi.Function, casadi.Function]:
    """``proj_pos(y, t, u, p) -> (g, G, M)`` and ``proj_vel(y, yd, t, u, p) -> gdot`` (one sample each)."""
    kin = constraint_kinematics(model)
    pos = casadi.Function("proj_pos", [model.y, model.t, model.u, model.p], [kin.g, kin.G, model.M])
    vel = casadi.Function("proj_vel", _args(model), [kin.gdot])
    return pos, vel


def residual_function(model: CasadiModel) -> casadi.Function:
    """``residuals(y, yd, t, u, p) -> (g, gdot)``."""
    kin = constraint_kinematics(model)
    return casadi.Function("residuals", _args(model), [kin.g, kin.gdot])


def dynamics_function(model: CasadiModel) -> casadi.Function:
    r"""``dyn(y, yd, t, u, p) -> (M, h, G, gamma)``: the index-1 system :math:`M\ddot y - G^T\lambda = h`,
    :math:`G\ddot y = -\gamma`."""
    kin = constraint_kinematics(model)
    return casadi.Function("dyn", _args(model), [*model.mass_and_forces(), kin.G, kin.gamma])
