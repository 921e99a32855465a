"""Residuals, energies and outputs of a model at the output samples of a run.

One CasADi function per model evaluates everything a
:class:`~symflex.simulate.trajectory.Trajectory` reports at a sample,

.. math::

    (y, \\dot y, t, p) \\mapsto \\bigl(g,\\ \\dot g = G\\dot y + g_t,\\
    E = T + V,\\ T = \\tfrac12 \\dot y^T M \\dot y,\\ \\text{outputs}\\bigr),

mapped over the grid for IDAS's samples (CasADi's virtual machine) or
compiled into the dopri5 library and looped over in C
(:func:`split_flat` reads that layout back).
"""

from __future__ import annotations

import casadi
import numpy as np

from symflex.simulate.formulation import constraint_kinematics
from symflex.numeric.model import CasadiModel

__all__ = ["residual_function", "residuals", "post_function", "sample", "post_flat_function", "flat_sizes", "split_flat"]


def residual_function(model: CasadiModel) -> casadi.Function:
    """``residuals(y, yd, t, p) -> (g, gdot)``."""
    kin = constraint_kinematics(model)
    return casadi.Function("residuals", [model.y, model.yd, model.t, model.p], [kin.g, kin.gdot])


def residuals(f: casadi.Function, Y: np.ndarray, YD: np.ndarray, t: np.ndarray, p: np.ndarray) -> dict:
    """:math:`\\max_i|g_i|` and :math:`\\max_i|\\dot g_i|` at every output time (``f``: :func:`residual_function` mapped)."""
    n = t.size
    g, gdot = (np.asarray(o, dtype=float).reshape(-1, n)
               for o in f(Y.T, YD.T, t.reshape(1, -1), np.tile(p.reshape(-1, 1), (1, n))))
    return {"g": np.max(np.abs(g), axis=0), "gdot": np.max(np.abs(gdot), axis=0)}


def post_function(model: CasadiModel) -> casadi.Function:
    """``post(y, yd, t, p) -> (g, gdot, energy, kinetic, *outputs)`` in the order of ``model.outputs``."""
    kin = constraint_kinematics(model)
    kinetic = 0.5 * casadi.mtimes([model.yd.T, model.M, model.yd])
    exprs = [kin.g, kin.gdot, model.energy, kinetic, *(model.outputs[k] for k in model.outputs)]
    return casadi.Function("post", [model.y, model.yd, model.t, model.p], exprs)


def sample(model: CasadiModel, f: casadi.Function, Y: np.ndarray, YD: np.ndarray, t: np.ndarray,
            p: np.ndarray) -> dict:
    """Residuals, energies and outputs at every output time (``f``: :func:`post_function` mapped)."""
    names = list(model.outputs)
    n = t.size
    out = f(Y.T, YD.T, t.reshape(1, -1), np.tile(p.reshape(-1, 1), (1, n)))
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
    args = [model.y, model.yd, model.t, model.p]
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
