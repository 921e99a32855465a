r"""From the derived sympy equations to the numeric CasADi model.

One memoised converter turns ``M``, ``h``, ``g`` and the energy into CasADi SX
expressions sharing their common subexpressions; the named
``casadi.Function`` objects of :func:`model_functions` are what the C export
writes and what users call:

==================  =========================  ==============
function            inputs                     outputs
==================  =========================  ==============
``<name>_M``        ``y, t, p``                ``M``
``<name>_h``        ``y, yd, t, p``            ``h``
``<name>_g``        ``y, t, p``                ``g``
``<name>_G``        ``y, t, p``                ``G`` (= dg/dy)
``<name>_energy``   ``y, yd, t, p``            ``E``
``<name>_points``   ``y, yd, t, p``            ``r`` (material points)
==================  =========================  ==============
"""

from __future__ import annotations

from typing import Mapping

import casadi
import numpy as np
import sympy

from symflex.eom.derive import EquationsOfMotion
from symflex.numeric.sympy_to_casadi import SympyToCasadi, make_function
from symflex.simulate.model import CasadiModel


def _deformation(sample: tuple, eta: sympy.Matrix) -> list:
    """Deformation vectors at the sampled points: :math:`\\Phi\\eta` plus the foreshortening.

    ``sample`` is ``(x, Phi)`` or, for a stiffened beam, ``(x, Phi, G)``; the
    foreshortening adds :math:`-\\tfrac12\\eta^T G\\eta` along the axis.
    """
    x, Phi = sample[0], np.asarray(sample[1], float)
    G = np.asarray(sample[2], float) if len(sample) > 2 else None
    out = []
    for i in range(len(np.atleast_1d(x))):
        u = sympy.Matrix(Phi[i].tolist()) * eta if eta.shape[0] else sympy.zeros(3, 1)
        if G is not None and eta.shape[0]:
            u[0] += -(eta.T * sympy.Matrix(G[i].tolist()) * eta)[0] / 2
        out.append(u)
    return out


def material_points(eom: EquationsOfMotion, samples: Mapping[str, tuple]) -> dict:
    r"""Absolute positions of sampled material points of flexible bodies (sympy).

    .. math:: r(x) = r_R + A\,(c(x) + u(x)), \qquad u = \Phi(x)\,\eta\ (+\ \text{foreshortening})

    Parameters
    ----------
    samples : mapping body -> (x (N,), Phi (N, 3, n)[, G (N, n, n)])
        Undeformed positions along the beam axis, the shape matrices there
        and, for stiffened beams, the foreshortening matrices.

    Returns
    -------
    dict body -> Matrix (3N x 1), stacked point by point.
    """
    out = {}
    for body, sample in samples.items():
        A, r = eom.frames[body]
        eta = eom.y[eom.eta_slices[body], :]
        rows = [r + A * (sympy.Matrix([float(xi), 0, 0]) + u)
                for xi, u in zip(np.atleast_1d(sample[0]), _deformation(sample, eta))]
        out[body] = sympy.Matrix.vstack(*rows)
    return out


def casadi_model(eom: EquationsOfMotion, name: str | None = None,
                 samples: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> CasadiModel:
    """Convert the equations to a :class:`~symflex.simulate.model.CasadiModel`.

    Parameters
    ----------
    eom : EquationsOfMotion
    name : str, optional
        A C identifier; default the system's name.
    samples : mapping, optional
        Material points to sample (see :func:`material_points`); each body's
        absolute point positions become output ``"<body>.r"`` and the
        deformation in its floating frame output ``"<body>.u"``.
    """
    conv = SympyToCasadi({"y": list(eom.y), "yd": list(eom.yd), "t": [eom.t], "p": list(eom.p)})
    outputs = {}
    if samples:
        for body, expr in material_points(eom, samples).items():
            outputs[f"{body}.r"] = conv.convert(expr)
        for body, sample in samples.items():
            eta = eom.y[eom.eta_slices[body], :]
            outputs[f"{body}.u"] = conv.convert(sympy.Matrix.vstack(*_deformation(sample, eta)))
    M = conv.convert(eom.M)
    yd = conv.sx["yd"]
    # T = 1/2 yd^T M yd on the converted M (shared nodes), not the sympy kinetic
    # energy: that is one long sum with almost nothing shared, and compiling it
    # cost gcc more than M itself (10-link chain: 30 s of 41 s).
    energy = 0.5 * casadi.dot(yd, casadi.mtimes(M, yd)) + conv.convert(eom.potential)
    return CasadiModel(
        name=name or eom.system.name,
        y=conv.sx["y"], yd=yd, t=conv.sx["t"], p=conv.sx["p"],
        p_values=np.asarray(eom.p_values, float),
        M=M, h=conv.convert(eom.h),
        g=conv.convert(eom.g) if eom.g.shape[0] else casadi.SX(0, 1),
        energy=energy,
        coordinate_names=eom.coordinate_names,
        outputs=outputs,
        nonconservative=eom.system.nonconservative_items(),
    )


def _energy_function(model: CasadiModel, M_fn: casadi.Function) -> casadi.Function:
    r"""``E = 1/2 yd^T M(y) yd + V(y)`` calling the mass-matrix function.

    Written in MX around a call of ``M_fn``, so the generated C evaluates the
    mass matrix through the ``<name>_M`` function instead of a second inlined
    copy of its expression graph (which doubled gcc's work on large models).
    :math:`V` is the energy at zero speeds.
    """
    V = casadi.substitute(model.energy, model.yd, casadi.SX.zeros(model.yd.shape))
    V_fn = casadi.Function(f"{model.name}_potential", [model.y, model.t, model.p], [V], ["y", "t", "p"], ["V"])
    y, yd = casadi.MX.sym("y", model.y.shape), casadi.MX.sym("yd", model.yd.shape)
    t, p = casadi.MX.sym("t", model.t.shape), casadi.MX.sym("p", model.p.shape)
    E = 0.5 * casadi.dot(yd, casadi.mtimes(M_fn(y, t, p), yd)) + V_fn(y, t, p)
    return casadi.Function(f"{model.name}_energy", [y, yd, t, p], [E], ["y", "yd", "t", "p"], ["E"])


def model_functions(model: CasadiModel) -> list[casadi.Function]:
    """The named functions of the table in the module docstring."""
    y, yd, t, p = model.y, model.yd, model.t, model.p
    name = model.name
    M_fn = make_function(f"{name}_M", [("y", y), ("t", t), ("p", p)], [("M", model.M)])
    fns = [
        M_fn,
        make_function(f"{name}_h", [("y", y), ("yd", yd), ("t", t), ("p", p)], [("h", model.h)]),
        _energy_function(model, M_fn),
    ]
    if model.g.numel():
        fns.append(make_function(f"{name}_g", [("y", y), ("t", t), ("p", p)], [("g", model.g)]))
        fns.append(make_function(f"{name}_G", [("y", y), ("t", t), ("p", p)],
                                 [("G", casadi.jacobian(model.g, y))]))
    if model.outputs:
        stacked = casadi.vertcat(*[model.outputs[k] for k in sorted(model.outputs) if k.endswith(".r")])
        if stacked.numel():
            fns.append(make_function(f"{name}_points", [("y", y), ("yd", yd), ("t", t), ("p", p)],
                                     [("r", stacked)]))
    return fns
