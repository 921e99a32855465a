r"""Inputs over a run: what the host supplies, and how it is held between the times it is set.

A model's inputs ``u`` (:attr:`~symflex.numeric.model.CasadiModel.u`) are set
by the host at discrete times (``symflex simulate``: once, their ``start``
values; the Python API: a function ``u(t)`` sampled at the output times; an
FMU: at every communication point). Between two settings at :math:`t_k` the
run holds them as the host's values *moved by their own rates*,
:math:`\dot u = R u`:

.. math::

    u(t) = \Bigl(I + \tau R + \tfrac12 \tau^2 R^2\Bigr) u_k, \qquad \tau = t - t_k,

which is exact because :math:`R^3 = 0` (only a motion input has rates: its
position moves with its speed, the speed with its acceleration). A load
input is thus held constant (zero-order hold), a motion input follows the
parabola of its position, speed and acceleration, so the position, velocity
and acceleration constraints of the motion stay consistent within the hold.

The integrators see the *held model* (:func:`held_model`): the same equations
with ``u`` replaced by the expression above in the held values
:math:`w = (u_k, t_k)`, which are constant over each call.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence, Union

import casadi
import numpy as np

from symflex.errors import SimulationError
from symflex.numeric.model import CasadiModel

__all__ = ["InputSchedule", "InputsArg", "held_model", "input_schedule", "held_values"]

#: What :func:`symflex.simulate.simulate` takes as ``inputs``.
InputsArg = Union[None, Sequence[float], Mapping[str, float], Callable[[float], Sequence[float]]]

#: A new setting within this relative distance of the held prediction continues the hold (no restart).
SAME_HOLD_RTOL = 1e-12


def held_model(model: CasadiModel) -> CasadiModel:
    r"""``model`` with its inputs held from :math:`w = (u_k, t_k)` (module docstring); ``model`` itself when ``nu = 0``.

    Its input vector is ``w`` (``nu + 1`` entries, the last named ``"t_hold"``),
    with zero rates: the time dependence of the held inputs is explicit in
    ``t``, so the constraints' derivatives by AD come out as the total ones.
    """
    nu = model.nu
    if nu == 0:
        return model
    w = casadi.SX.sym("w", nu + 1)
    uk, tk = w[:nu], w[nu]
    tau = model.t - tk
    R = casadi.DM(model.input_rates)
    Ru = casadi.mtimes(R, uk)
    u_t = uk + tau * Ru + 0.5 * tau**2 * casadi.mtimes(R, Ru)

    def sub(expr: casadi.SX) -> casadi.SX:
        return casadi.substitute(casadi.SX(expr), model.u, u_t)

    return dataclasses.replace(
        model, u=w, M=sub(model.M), h=sub(model.h), g=sub(model.g), energy=sub(model.energy),
        res=None if model.res is None else sub(model.res),
        fused_mh=None if model.fused_mh is None else (sub(model.fused_mh[0]), sub(model.fused_mh[1])),
        outputs={k: sub(v) for k, v in model.outputs.items()}, input_names=(*model.input_names, "t_hold"),
        input_rates=np.zeros((nu + 1, nu + 1)), input_start=np.append(model.input_start, 0.0),
        input_units=(*model.input_units, "s") if model.input_units else ())


def held_values(model: CasadiModel, w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The inputs the held values ``w = (u_k, t_k)`` give at the times ``t``: shape ``(len(t), nu)``."""
    nu = model.nu
    uk, tk = np.asarray(w[:nu], float), float(w[nu])
    R = np.asarray(model.input_rates, float)
    tau = np.asarray(t, float).reshape(-1, 1) - tk
    Ru = R @ uk
    return uk + tau * Ru + 0.5 * tau**2 * (R @ Ru)


@dataclass(frozen=True)
class InputSchedule:
    """The held values of a run over its output grid.

    Attributes
    ----------
    segments : tuple of (int, int)
        Ranges ``[i0, i1]`` of output-grid indices integrated with one hold
        (consecutive segments share their end point).
    w : numpy.ndarray
        The held values ``(u_k, t_k)`` of each segment, shape ``(n_segments, nu + 1)``.
    """

    segments: tuple[tuple[int, int], ...]
    w: np.ndarray

    def rows(self, n: int) -> np.ndarray:
        """The held values at every output time (a shared end point takes the later segment's): ``(n, nu + 1)``."""
        out = np.empty((n, self.w.shape[1]))
        for (i0, i1), w in zip(self.segments, self.w):
            out[i0:i1 + 1] = w
        return out


def _constant(model: CasadiModel, inputs) -> np.ndarray:
    """A constant setting as the ``nu`` values of ``u`` (a sequence in the order of ``input_names``, or a mapping)."""
    names = model.input_names
    if isinstance(inputs, Mapping):
        unknown = sorted(set(inputs) - set(names))
        if unknown:
            raise SimulationError(f"no input named {unknown[0]!r}", item="inputs",
                                  fix=f"use names of u: {', '.join(names) or '(the model has no inputs)'}")
        u = np.array(model.input_start, dtype=float)
        for k, v in inputs.items():
            u[names.index(k)] = float(v)
        return u
    u = np.asarray(inputs, dtype=float).reshape(-1)
    if u.size != model.nu:
        raise SimulationError(f"has {u.size} values for {model.nu} inputs ({', '.join(names) or 'none'})",
                              item="inputs", fix="give one value per input, in the order of input_names")
    return u


def input_schedule(model: CasadiModel, inputs: InputsArg, grid: np.ndarray) -> InputSchedule:
    """Sample the host's inputs at the output times and group the samples into holds.

    Parameters
    ----------
    model : CasadiModel
        The model (not the held one).
    inputs : None, sequence, mapping or callable
        ``None``: the inputs' ``start`` values; a sequence (order of
        ``input_names``) or a mapping name -> value: constant; a callable
        ``u(t)`` returning ``nu`` values: sampled at every output time but the
        last and held (module docstring) until the next one.
    grid : numpy.ndarray
        The output times.

    Returns
    -------
    InputSchedule
        A new segment starts only where a sample differs from what the hold
        predicts (relative :data:`SAME_HOLD_RTOL`): a step input restarts
        the integration once, a constant one never.
    """
    n = grid.size
    if model.nu == 0:
        return InputSchedule(((0, n - 1),), np.zeros((1, 0)))
    if not callable(inputs):
        u = np.array(model.input_start, float) if inputs is None else _constant(model, inputs)
        _check_finite(u, float(grid[0]))
        return InputSchedule(((0, n - 1),), np.append(u, grid[0]).reshape(1, -1))
    segments, ws = [], []
    start = 0
    for j in range(n - 1):
        u = _constant(model, inputs(float(grid[j])))
        _check_finite(u, float(grid[j]))
        if ws:
            predicted = held_values(model, ws[-1], grid[j:j + 1])[0]
            if np.allclose(u, predicted, rtol=SAME_HOLD_RTOL, atol=SAME_HOLD_RTOL * (1 + np.abs(u).max())):
                continue
            segments.append((start, j))
            start = j
        ws.append(np.append(u, grid[j]))
    segments.append((start, n - 1))
    return InputSchedule(tuple(segments), np.array(ws))


def _check_finite(u: np.ndarray, t: float) -> None:
    if not np.all(np.isfinite(u)):
        raise SimulationError(f"the inputs at t={t:g} are not finite: {u.tolist()}", item="inputs",
                              fix="give finite input values")
