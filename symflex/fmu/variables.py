r"""The FMU's variables: what the model's ``y``, ``yd``, ``p`` and outputs are called and how they behave.

Every variable is a Real, listed in the order of its value reference (so its
1-based index in ``modelDescription.xml`` is ``vr + 1``):

=====================  =========================  =============  ==========================
value references       variables                  causality      variability
=====================  =========================  =============  ==========================
``[0, ny)``            ``y``: coordinate names    output         continuous (states)
``[ny, 2 ny)``         ``yd``: ``der(<name>)``    output         continuous (states, der(y))
``[2 ny, 3 ny)``       ``ydd``: ``der(<name>,2)`` local          continuous (der(yd))
``[3 ny, +n_out)``     energy, residuals, points, output         continuous
                       reactions
then ``np``            ``p`` by name              parameter      tunable, or fixed when ``g`` reads it
then ``nu``            ``u`` (model inputs)       input          continuous
=====================  =========================  =============  ==========================

The continuous states are :math:`x = (y, \dot y)` of the first-order form
:math:`\dot x = (\dot y, \ddot y)`; ``yd`` is at once a state and the
derivative of ``y`` (FMI 2.0's rule for second-order systems, section 2.2.8).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi
import numpy as np

from symflex.model import System
from symflex.model.kinds import Motion
from symflex.numeric.model import CasadiModel

__all__ = ["Variable", "UNITS", "fmu_variables", "output_expressions"]

#: Units the variables use, as SI base-unit exponents (``<UnitDefinitions>``).
UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2}, "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
}

#: The unit of a coordinate, its speed and its acceleration, by the joint coordinate's motion.
_MOTION_UNITS = {Motion.ROTATION: ("rad", "rad/s", "rad/s2"), Motion.TRANSLATION: ("m", "m/s", "m/s2")}


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable of ``modelDescription.xml``.

    Attributes
    ----------
    name : str
        Its name (FMI's "structured" naming convention).
    vr : int
        Value reference; the variable's index in the file is ``vr + 1``.
    causality, variability : str
        FMI 2.0 attributes.
    initial : str or None
        ``"exact"``, ``"approx"``, ``"calculated"``, or None (inputs).
    start : float or None
        Start value (required with ``exact`` and ``approx`` and for inputs).
    unit : str or None
        A key of :data:`UNITS`, or None (modal coordinates, invariants).
    description : str
    derivative : int or None
        The value reference of the state this variable is the derivative of.
    """

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    unit: str | None
    description: str
    derivative: int | None = None


def _coordinate_units(system: System, model: CasadiModel) -> list[tuple[str | None, str | None, str | None]]:
    """``(unit of y_i, of yd_i, of ydd_i)`` for every coordinate; modal coordinates have none.

    Modal coordinates scale mass-normalised shapes (:math:`\\int \\mu \\phi^2 dx = 1`): their unit,
    :math:`m\\,kg^{1/2}`, has no integer SI exponents, so it is left out.
    """
    motion = {name: c.motion for j in system.joints for c, name in zip(j.kind.coordinates, j.coordinate_names)}
    return [_MOTION_UNITS.get(motion.get(name), (None, None, None)) for name in model.coordinate_names]


def _parameter_unit(name: str, system: System) -> str | None:
    """The unit of a parameter of ``p`` when its name says it: gravity and body masses."""
    if name.startswith("gravity_"):
        return "m/s2"
    if any(name == f"{b.name}_m" for b in system.bodies):
        return "kg"
    return None


def _residual_unit(constraint: str, system: System) -> str | None:
    """The unit of a constraint residual: a cut joint's direction ``<joint>.t*`` (m) or ``.r*`` (rad),
    a driver's (``driver.<name>``) that of the coordinate it drives."""
    owner, _, direction = constraint.rpartition(".")
    if owner == "driver":
        driver = next((d for d in system.drivers if d.name == direction), None)
        joint = next((j for j in system.joints if driver is not None and j.name == driver.joint), None)
        if joint is None:
            return None
        return _MOTION_UNITS.get(joint.kind.coordinates[driver.coordinate].motion, (None,))[0]
    return {"t": "m", "r": "rad"}.get(direction[:1])


def output_expressions(model: CasadiModel, system: System) -> list[tuple[str, str | None, str, casadi.SX]]:
    """The calculated outputs besides the states: ``(name, unit, description, SX scalar)``, in order.

    The energy :math:`E = T + V`; each constraint's residual :math:`g_i(y, t)`
    (``residual.<constraint>``); for each point of ``[outputs] points`` its
    world position and velocity (``<body>.<point>.position[k]``, ``.velocity[k]``, k = 1..3).
    """
    out = [("energy", "J", "total mechanical energy T + V", model.energy)]
    names = model.constraint_names or tuple(f"g{i + 1}" for i in range(model.ng))
    for i, cname in enumerate(names):
        out.append((f"residual.{cname}", _residual_unit(cname, system), f"constraint residual g of {cname}",
                    model.g[i]))
    for key in system.output_points:
        for what, unit in (("position", "m"), ("velocity", "m/s")):
            expr = model.outputs[f"{key}.{what}"]
            for k in range(3):
                out.append((f"{key}.{what}[{k + 1}]", unit, f"{what} of point {key}, world component {'xyz'[k]}",
                            expr[k]))
    return out


def reaction_outputs(model: CasadiModel, system: System) -> list[tuple[str, str | None, str, int]]:
    """The reaction loads of ``[outputs] reactions``: ``(name, unit, description, row of lam)``, in order.

    ``<item>.reaction[k]`` is the multiplier of the item's k-th constraint row
    (:attr:`~symflex.numeric.model.CasadiModel.reactions`): a force (N) for a
    translational condition, a torque (N.m) for a rotational one, a driver's
    or motion input's generalised force in the unit of its coordinate's load.
    """
    names = model.constraint_names or tuple(f"g{i + 1}" for i in range(model.ng))
    load = {"m": "N", "rad": "N.m"}
    out = []
    for item, rows in dict(getattr(model, "reactions", {}) or {}).items():
        for k, r in enumerate(rows):
            unit = load.get(_residual_unit(names[r], system))
            out.append((f"{item}.reaction[{k + 1}]", unit, f"reaction load of {item}: multiplier of {names[r]}",
                        int(r)))
    return out


def fmu_variables(model: CasadiModel, system: System, x0: np.ndarray, p_names: list[str]) -> list[Variable]:
    """All variables, in value-reference order (see the module docstring).

    Parameters
    ----------
    model : CasadiModel
    system : System
    x0 : numpy.ndarray
        The start state :math:`(y_0, \\dot y_0)`, consistent with the constraints at ``t = 0``.
    p_names : list of str
        The names of ``p`` (the derivation's parameter symbols).
    """
    ny = model.ny
    closed = model.ng > 0
    # On a closed loop fmi2ExitInitializationMode projects the start values onto g = 0:
    # they are iteration start values ("approx"); on a tree they are used as given.
    state_initial = "approx" if closed else "exact"
    units = _coordinate_units(system, model)
    names = list(model.coordinate_names)
    variables: list[Variable] = []
    for i, n in enumerate(names):
        variables.append(Variable(n, i, "output", "continuous", state_initial, float(x0[i]), units[i][0],
                                  f"coordinate {n}"))
    for i, n in enumerate(names):
        variables.append(Variable(f"der({n})", ny + i, "output", "continuous", state_initial, float(x0[ny + i]),
                                  units[i][1], f"speed of {n}", derivative=i))
    for i, n in enumerate(names):
        variables.append(Variable(f"der({n},2)", 2 * ny + i, "local", "continuous", "calculated", None,
                                  units[i][2], f"acceleration of {n}", derivative=ny + i))
    vr = 3 * ny
    for name, unit, description, _ in [*output_expressions(model, system), *reaction_outputs(model, system)]:
        variables.append(Variable(name, vr, "output", "continuous", "calculated", None, unit, description))
        vr += 1
    in_g = [bool(model.ng) and casadi.depends_on(model.g, model.p[k]) for k in range(model.np)]
    for k, name in enumerate(p_names):
        # A parameter the constraints read would move g = 0 under a running simulation.
        variability = "fixed" if in_g[k] else "tunable"
        variables.append(Variable(name, vr, "parameter", variability, "exact", float(model.p_values[k]),
                                  _parameter_unit(name, system), "parameter of p"
                                  + (" (read by the constraints: fixed)" if in_g[k] else "")))
        vr += 1
    units = tuple(model.input_units) or ("",) * model.nu
    for k, name in enumerate(model.input_names):
        # Held by the FMU between the host's settings (docs/fmu.md); starts at the model file's start value.
        variables.append(Variable(str(name), vr, "input", "continuous", None, float(model.input_start[k]),
                                  units[k] or None, f"model input u[{k}] ([[inputs]])"))
        vr += 1
    return variables
