"""DAE formulations of the constrained equations of motion (index reduction).

The equations of a closed-loop multibody system,

.. math::

    \\dot y = v, \\qquad M(y)\\,\\dot v = h(y, v, t) + G^T \\lambda, \\qquad g(y, t) = 0,

are an index-3 DAE: IDAS cannot integrate them directly. This module writes
them in the semi-explicit form IDAS takes from CasADi,

.. math::

    \\dot x = f(x, z, t, p), \\qquad 0 = a(x, z, t, p),

with differential states :math:`x = (y, v)` and the accelerations among the
algebraic states :math:`z` (so that :math:`M` is never inverted symbolically).
The constraint derivatives come from CasADi AD:

.. math::

    G = \\frac{\\partial g}{\\partial y}, \\qquad
    \\dot g = G v + g_t, \\qquad
    \\ddot g = G \\dot v + \\gamma, \\qquad
    \\gamma = \\frac{\\partial \\dot g}{\\partial y} v + \\frac{\\partial \\dot g}{\\partial t} .
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import casadi

from symflex.errors import SimulationError
from symflex.numeric.model import CasadiModel, kinetic_energy, validate_model
from symflex.simulate.constraints import constraint_kinematics

__all__ = ["Formulation", "Dae", "build_dae", "dae_functions"]


class Formulation(enum.Enum):
    """How the index-3 equations are reduced for IDAS.

    ``GGL``
        Gear-Gupta-Leimkuhler stabilised index-2 form. Position and velocity
        constraints are both solved in every Newton iteration, so the position
        drift stays at the Newton tolerance. The multipliers ``lam`` and ``mu``
        are index-2 variables and are kept out of the error test
        (``suppress_algebraic``). Default.
    ``BAUMGARTE``
        Index-1 form with Baumgarte stabilisation of the acceleration
        constraint; drift is damped but stays at the level of the local
        integration error, so it is larger than with ``GGL``.

    With no constraints both give the same plain ODE in DAE form.
    """

    GGL = "ggl"
    BAUMGARTE = "baumgarte"

    @classmethod
    def from_word(cls, word: "str | Formulation") -> "Formulation":
        """Map a user word (``"ggl"``, ``"baumgarte"``) to the enum."""
        if isinstance(word, cls):
            return word
        try:
            return cls(str(word).strip().lower())
        except ValueError:
            words = ", ".join(f.value for f in cls)
            raise SimulationError(
                f"unknown formulation {word!r}", item="formulation", fix=f"use one of: {words}"
            ) from None


@dataclass(frozen=True)
class Dae:
    """A semi-explicit DAE ``xdot = ode(x, z, t, u, p)``, ``0 = alg(x, z, t, u, p)``.

    Attributes
    ----------
    formulation : Formulation
        The formulation that produced it.
    x, z, t, u, p : casadi.SX
        Differential states ``(y, yd)``, algebraic states, time, inputs, parameters.
        IDAS sees the inputs and the parameters as one parameter vector
        :attr:`up` ``= (u, p)``: the inputs are held over each call (see
        :func:`symflex.simulate.run.simulate`).
    ode, alg : casadi.SX
        Right-hand sides.
    ny, ng : int
        Sizes; ``z`` is laid out as ``(ydd, lam[, mu])``.
    """

    formulation: Formulation
    x: casadi.SX
    z: casadi.SX
    t: casadi.SX
    p: casadi.SX
    ode: casadi.SX
    alg: casadi.SX
    ny: int
    ng: int
    u: casadi.SX = casadi.SX(0, 1)

    @property
    def up(self) -> casadi.SX:
        """The parameter vector of the integrator: the inputs, then the parameters."""
        return casadi.vertcat(self.u, self.p)

    @property
    def lam_slice(self) -> slice:
        """Where ``lam`` sits in ``z``."""
        return slice(self.ny, self.ny + self.ng)

    @property
    def mu_slice(self) -> slice:
        """Where the GGL multiplier ``mu`` sits in ``z`` (empty otherwise)."""
        if self.formulation is Formulation.GGL and self.ng:
            return slice(self.ny + self.ng, self.ny + 2 * self.ng)
        return slice(0, 0)

    def as_dict(self) -> dict:
        """The DAE as the dict ``casadi.integrator`` expects."""
        return {"x": self.x, "z": self.z, "t": self.t, "p": self.up, "ode": self.ode, "alg": self.alg}


def build_dae(model: CasadiModel, formulation: Formulation = Formulation.GGL,
              baumgarte: tuple[float, float] = (10.0, 10.0)) -> Dae:
    """Write the equations of motion of ``model`` as a semi-explicit DAE.

    Parameters
    ----------
    model : CasadiModel
        Validated model.
    formulation : Formulation
        ``GGL`` (default) or ``BAUMGARTE``; ignored when ``ng = 0``.
    baumgarte : (alpha, beta)
        Baumgarte rates in 1/s, used by ``BAUMGARTE`` only.

    Returns
    -------
    Dae
        With ``x = (y, v)`` and, by formulation:

        ODE (``ng = 0``), ``z = a``:

        .. math::

            \\dot y = v, \\quad \\dot v = a, \\quad 0 = M a - h

        GGL, ``z = (a, \\lambda, \\mu)``:

        .. math::

            \\dot y = v + G^T \\mu, \\quad \\dot v = a, \\quad
            0 = M a - h - G^T \\lambda, \\quad 0 = g, \\quad 0 = G v + g_t

        Baumgarte, ``z = (a, \\lambda)``:

        .. math::

            \\dot y = v, \\quad \\dot v = a, \\quad 0 = M a - h - G^T \\lambda, \\quad
            0 = G a + \\gamma + 2 \\alpha \\dot g + \\beta^2 g

        On the exact solution :math:`\\mu = 0`; it only absorbs the
        inconsistency that discretisation would otherwise put into the
        position constraint.
    """
    formulation = Formulation.from_word(formulation)
    y, v, t, u, p = model.y, model.yd, model.t, model.u, model.p
    ny, ng = model.ny, model.ng
    x = casadi.vertcat(y, v)
    if model.res is not None:
        # M a - h in the model's cheaper form (stiffened beams: one call, low-rank block applied to a)
        a, dynamics = model.a, model.res
    else:
        a = casadi.SX.sym("ydd", ny)
        dynamics = casadi.mtimes(model.M, a) - model.h
    if ng == 0:
        return Dae(formulation, x, a, t, p, casadi.vertcat(v, a), dynamics, ny, 0, u)

    kin = constraint_kinematics(model)
    lam = casadi.SX.sym("lam", ng)
    dynamics = dynamics - casadi.mtimes(kin.G.T, lam)
    if formulation is Formulation.GGL:
        mu = casadi.SX.sym("mu", ng)
        z = casadi.vertcat(a, lam, mu)
        ode = casadi.vertcat(v + casadi.mtimes(kin.G.T, mu), a)
        alg = casadi.vertcat(dynamics, kin.g, kin.gdot)
    else:
        alpha, beta = (float(c) for c in baumgarte)
        z = casadi.vertcat(a, lam)
        ode = casadi.vertcat(v, a)
        accel = casadi.mtimes(kin.G, a) + kin.gamma + 2.0 * alpha * kin.gdot + beta**2 * kin.g
        alg = casadi.vertcat(dynamics, accel)
    return Dae(formulation, x, z, t, p, ode, alg, ny, ng, u)


def dae_functions(model: CasadiModel, formulation: Formulation = Formulation.GGL,
                  baumgarte: tuple[float, float] = (10.0, 10.0)) -> list[casadi.Function]:
    """Named CasADi functions of the DAE, for code generation and fixed-step use.

    Parameters
    ----------
    model : CasadiModel
        The model (validated here).
    formulation : Formulation
        See :func:`build_dae`.
    baumgarte : (alpha, beta)
        See :func:`build_dae`.

    Returns
    -------
    list of casadi.Function
        With ``n = model.name``:

        ``{n}_residual(x, z, xdot, t, u, p) -> res``
            Fully implicit residual :math:`F = (\\dot x - f(x, z, t, u, p),\\; a(x, z, t, u, p))`.
        ``{n}_residual_jac(x, z, xdot, t, u, p, cj) -> jac``
            Iteration matrix :math:`\\partial F/\\partial (x, z) + c_j\\, \\partial F/\\partial (\\dot x, 0)`;
            a fixed-step BDF with :math:`\\dot x \\approx c_j x + \\ldots` solves
            :math:`F = 0` by Newton with this matrix.
        ``{n}_ode(x, z, t, u, p) -> xdot`` and ``{n}_alg(x, z, t, u, p) -> alg``
            The semi-explicit parts.
        ``{n}_constraints(y, yd, t, u, p) -> (g, gdot)``
            Position and velocity constraint residuals.
        ``{n}_energy(y, yd, t, u, p) -> (energy, kinetic)``
            Total and kinetic energy :math:`T = \\tfrac12 \\dot y^T M \\dot y`.
        ``{n}_outputs(y, yd, t, u, p) -> (one output per model output)``
            Only when the model has outputs.
    """
    model = validate_model(model)
    dae = build_dae(model, formulation, baumgarte)
    n = model.name
    xdot = casadi.SX.sym("xdot", dae.x.numel())
    cj = casadi.SX.sym("cj")
    res = casadi.vertcat(xdot - dae.ode, dae.alg)
    w = casadi.vertcat(dae.x, dae.z)
    jac = casadi.jacobian(res, w) + cj * casadi.horzcat(
        casadi.jacobian(res, xdot), casadi.SX(res.numel(), dae.z.numel())
    )
    kin = constraint_kinematics(model)
    y, yd, t, u, p = model.y, model.yd, model.t, model.u, model.p
    kinetic = kinetic_energy(model)
    funcs = [
        casadi.Function(f"{n}_residual", [dae.x, dae.z, xdot, dae.t, u, dae.p], [res],
                        ["x", "z", "xdot", "t", "u", "p"], ["res"]),
        casadi.Function(f"{n}_residual_jac", [dae.x, dae.z, xdot, dae.t, u, dae.p, cj], [jac],
                        ["x", "z", "xdot", "t", "u", "p", "cj"], ["jac"]),
        casadi.Function(f"{n}_ode", [dae.x, dae.z, dae.t, u, dae.p], [dae.ode], ["x", "z", "t", "u", "p"], ["xdot"]),
        casadi.Function(f"{n}_alg", [dae.x, dae.z, dae.t, u, dae.p], [dae.alg], ["x", "z", "t", "u", "p"], ["alg"]),
        casadi.Function(f"{n}_constraints", [y, yd, t, u, p], [kin.g, kin.gdot],
                        ["y", "yd", "t", "u", "p"], ["g", "gdot"]),
        casadi.Function(f"{n}_energy", [y, yd, t, u, p], [model.energy, kinetic],
                        ["y", "yd", "t", "u", "p"], ["energy", "kinetic"]),
    ]
    if model.outputs:
        names = list(model.outputs)
        funcs.append(casadi.Function(f"{n}_outputs", [y, yd, t, u, p], [model.outputs[k] for k in names],
                                     ["y", "yd", "t", "u", "p"], names))
    return funcs
