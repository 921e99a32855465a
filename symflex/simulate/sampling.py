"""Residuals, energies and outputs of a model at the output samples of a run.

One CasADi function per model evaluates everything a
:class:`~symflex.simulate.trajectory.Trajectory` reports at a sample,

.. math::

    (y, \\dot y, t, u, p) \\mapsto \\bigl(g,\\ \\dot g = G\\dot y + g_t,\\
    E = T + V,\\ T = \\tfrac12 \\dot y^T M \\dot y,\\ \\text{outputs}\\bigr),

mapped over the grid for IDAS's samples (CasADi's virtual machine) or
compiled into the dopri5 library and looped over in C
(:func:`split_flat` reads that layout back).
"""

from __future__ import annotations

import casadi
import numpy as np

from symflex.simulate.constraints import constraint_kinematics
from symflex.numeric.model import CasadiModel, kinetic_energy

__all__ = ["input_columns", "residuals", "post_function", "sample", "post_flat_function", "flat_sizes", "split_flat",
           "is_rheonomic", "constraint_power_function", "constraint_power", "multiplier_function", "multipliers"]


def input_columns(U: np.ndarray | None, n: int) -> np.ndarray:
    """The inputs of ``n`` samples as the columns a mapped function takes: ``U`` is ``(n, nu)``, or ``None``
    (no inputs, ``(0, n)``)."""
    U = np.zeros((n, 0)) if U is None else np.asarray(U, dtype=float)
    if U.size == 0:
        return np.zeros((0, n))
    return U.reshape(n, -1).T


def residuals(f: casadi.Function, Y: np.ndarray, YD: np.ndarray, t: np.ndarray, p: np.ndarray,
              U: np.ndarray | None = None) -> dict:
    """:math:`\\max_i|g_i|` and :math:`\\max_i|\\dot g_i|` at every output time (``f``: :func:`symflex.simulate.constraints.residual_function` mapped;
    ``U``: the inputs of each sample, rows)."""
    n = t.size
    g, gdot = (np.asarray(o, dtype=float).reshape(-1, n)
               for o in f(Y.T, YD.T, t.reshape(1, -1), input_columns(U, n), np.tile(p.reshape(-1, 1), (1, n))))
    return {"g": np.max(np.abs(g), axis=0), "gdot": np.max(np.abs(gdot), axis=0)}


def post_function(model: CasadiModel) -> casadi.Function:
    """``post(y, yd, t, u, p) -> (g, gdot, energy, kinetic, *outputs)`` in the order of ``model.outputs``."""
    kin = constraint_kinematics(model)
    kinetic = kinetic_energy(model)
    exprs = [kin.g, kin.gdot, model.energy, kinetic, *(model.outputs[k] for k in model.outputs)]
    return casadi.Function("post", [model.y, model.yd, model.t, model.u, model.p], exprs)


def sample(model: CasadiModel, f: casadi.Function, Y: np.ndarray, YD: np.ndarray, t: np.ndarray,
            p: np.ndarray, U: np.ndarray | None = None) -> dict:
    """Residuals, energies and outputs at every output time (``f``: :func:`post_function` mapped)."""
    names = list(model.outputs)
    n = t.size
    out = f(Y.T, YD.T, t.reshape(1, -1), input_columns(U, n), np.tile(p.reshape(-1, 1), (1, n)))
    out = [np.asarray(o, dtype=float).reshape(-1, n) for o in out]
    level = (lambda a: np.max(np.abs(a), axis=0)) if model.ng else (lambda a: np.zeros(n))
    return {
        "g": level(out[0]), "gdot": level(out[1]), "energy": out[2][0], "kinetic": out[3][0],
        "outputs": {k: out[4 + i].T.copy() for i, k in enumerate(names)},
    }


def post_flat_function(model: CasadiModel, name: str = "post") -> casadi.Function:
    """:func:`post_function` with every output made dense and flattened (``casadi.vec``) into one column.

    Dense, because generated C writes only the structural nonzeros of an
    output: a structurally zero entry (e.g. the z of a planar point) would
    otherwise be missing from the column, and every later entry shifted.
    """
    f = post_function(model)
    args = [model.y, model.yd, model.t, model.u, model.p]
    return casadi.Function(name, args, [casadi.vertcat(*(casadi.vec(casadi.densify(o)) for o in f(*args)))])


def flat_sizes(model: CasadiModel) -> list[int]:
    """Entries of each output of :func:`post_function`, in the order of :func:`post_flat_function`'s column."""
    f = post_function(model)
    return [f.numel_out(i) for i in range(f.n_out())]


def split_flat(model: CasadiModel, flat: np.ndarray, sizes: list[int]) -> dict:
    """:func:`sample`'s dictionary from the rows of :func:`post_flat_function` (shape ``(n, sum(sizes))``)."""
    cols, at = [], 0
    for size in sizes:
        cols.append(flat[:, at:at + size])
        at += size
    n = flat.shape[0]
    level = (lambda a: np.max(np.abs(a), axis=1)) if model.ng else (lambda a: np.zeros(n))
    return {
        "g": level(cols[0]), "gdot": level(cols[1]), "energy": cols[2][:, 0].copy(), "kinetic": cols[3][:, 0].copy(),
        "outputs": {k: cols[4 + i].copy() for i, k in enumerate(model.outputs)},
    }


def is_rheonomic(model: CasadiModel) -> bool:
    """Whether some constraint depends on time explicitly (a driver): only those reactions do work."""
    return bool(model.ng) and bool(casadi.depends_on(model.g, model.t))


def constraint_power_function(model: CasadiModel) -> casadi.Function:
    r"""``constraint_power(y, t, u, p, lam) -> P``, the power of the constraint reactions :math:`G^T\lambda`.

    .. math::

        P = \dot y^T G^T \lambda = \lambda^T G \dot y = -\lambda^T g_t
        \qquad (G \dot y + g_t = 0)

    Zero for time-independent (ideal, scleronomic) constraints; for a driver
    :math:`g = q_d - f(t)` it is :math:`\lambda_d f'(t)`, the power the driver
    puts into the mechanism. Written with :math:`g_t` so that it holds on the
    velocity constraint whatever the speeds of the sample.
    """
    kin = constraint_kinematics(model)
    lam = casadi.SX.sym("lam", model.ng)
    return casadi.Function("constraint_power", [model.y, model.t, model.u, model.p, lam], [-casadi.dot(lam, kin.g_t)])


def constraint_power(f: casadi.Function, Y: np.ndarray, t: np.ndarray, p: np.ndarray, lam: np.ndarray,
                     U: np.ndarray | None = None) -> np.ndarray:
    """:func:`constraint_power_function` at every output time (``f`` mapped over them), shape ``(n,)``."""
    n = t.size
    return np.asarray(f(Y.T, t.reshape(1, -1), input_columns(U, n), np.tile(p.reshape(-1, 1), (1, n)), lam.T),
                      dtype=float).reshape(-1)


def multiplier_function(model: CasadiModel) -> casadi.Function:
    """``kkt(y, yd, t, u, p) -> (M, h, G, gamma)``: what :func:`multipliers` solves at a sample."""
    kin = constraint_kinematics(model)
    return casadi.Function("kkt", [model.y, model.yd, model.t, model.u, model.p],
                           [*model.mass_and_forces(), kin.G, kin.gamma])


def multipliers(f: casadi.Function, Y: np.ndarray, YD: np.ndarray, t: np.ndarray, p: np.ndarray,
                U: np.ndarray | None = None) -> np.ndarray:
    r"""The multipliers of consistent samples from the index-1 equations, shape ``(n, ng)``.

    .. math::

        M \ddot y = h + G^T \lambda, \quad G \ddot y + \gamma = 0
        \;\Rightarrow\;
        \lambda = -(G M^{-1} G^T)^{-1} (\gamma + G M^{-1} h)

    (``f``: :func:`multiplier_function` mapped over the samples). IDAS's own
    multipliers at the output times are interpolated from its step history,
    and as algebraic states outside its error test they can be far off
    between steps: on a fully driven arm (``lam`` = drive torque) they were
    off by up to 1.5x of the torque, where these are exact to round-off.
    """
    n, ny = t.size, Y.shape[1]
    M, h, G, gamma = (np.asarray(o, dtype=float) for o in f(Y.T, YD.T, t.reshape(1, -1), input_columns(U, n),
                                                            np.tile(p.reshape(-1, 1), (1, n))))
    ng = gamma.shape[0]
    # Mapped outputs come side by side: (rows, n * cols), column-major per sample.
    M = M.reshape(ny, n, ny).transpose(1, 0, 2)
    G = G.reshape(ng, n, ny).transpose(1, 0, 2)
    rhs = np.concatenate([h.T[:, :, None], np.transpose(G, (0, 2, 1))], axis=2)   # (n, ny, 1 + ng)
    sol = np.linalg.solve(M, rhs)                                                 # M^-1 [h, G^T]
    a0, X = sol[:, :, :1], sol[:, :, 1:]
    S = G @ X                                                                     # G M^-1 G^T
    return -np.linalg.solve(S, gamma.T[:, :, None] + G @ a0)[:, :, 0]
