"""Projection of output samples onto the position and velocity constraints.

IDAS returns the output samples by interpolation of its BDF polynomial, so
they are off the constraint manifold by the local error (~ ``reltol``) even
when the GGL drift does not grow. Each sample is moved back by the
minimum-norm correction in the mass-matrix metric (the kinetic-energy norm
:math:`\\|\\Delta y\\|_M^2 = \\Delta y^T M \\Delta y`, so the correction does
not depend on how the coordinates are scaled):

.. math::

    \\Delta y = -M^{-1} G^T \\left(G M^{-1} G^T\\right)^{-1} g(y, t),

iterated (Newton) to :math:`\\max|g| \\le 10^{-12}`, then

.. math::

    \\Delta \\dot y = -M^{-1} G^T \\left(G M^{-1} G^T\\right)^{-1} (G \\dot y + g_t),

which is exact in one step (the velocity constraint is linear in
:math:`\\dot y`). All samples are corrected together: one mapped CasADi call
per Newton iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi
import numpy as np

from symflex.simulate.constraints import projection_functions
from symflex.simulate.sampling import input_columns
from symflex.numeric.model import CasadiModel

__all__ = ["ProjectedSamples", "project_samples", "projection_functions"]


@dataclass(frozen=True)
class ProjectedSamples:
    """Samples on the constraints.

    Attributes
    ----------
    y, yd : numpy.ndarray
        Projected coordinates and speeds, shape ``(n, ny)``.
    iterations : int
        Newton iterations on the positions (for the worst sample).
    max_dy, max_dyd : float
        Largest correction :math:`\\max |\\Delta y|`, :math:`\\max |\\Delta \\dot y|`.
    converged : bool
        Every sample reached the tolerance.
    """

    y: np.ndarray
    yd: np.ndarray
    iterations: int
    max_dy: float
    max_dyd: float
    converged: bool


def _batched(f: casadi.Function, *args: np.ndarray) -> list[np.ndarray]:
    """Evaluate the mapped function ``f`` on columns of arguments at once."""
    out = f(*args)
    out = (out,) if f.n_out() == 1 else out  # casadi returns a bare matrix for one output
    return [np.asarray(o, dtype=float) for o in out]


def _correction(M: np.ndarray, G: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Batched :math:`M^{-1} G^T (G M^{-1} G^T)^{-1} r`; shapes (n,ny,ny), (n,ng,ny), (n,ng)."""
    MiGt = np.linalg.solve(M, np.transpose(G, (0, 2, 1)))            # (n, ny, ng)
    S = G @ MiGt                                                     # (n, ng, ng)
    w = np.linalg.solve(S, r[..., None])                             # (n, ng, 1)
    return (MiGt @ w)[..., 0]


def project_samples(model: CasadiModel, Y: np.ndarray, YD: np.ndarray, t: np.ndarray, p: np.ndarray, *,
                    U: np.ndarray | None = None, tol: float = 1e-12, max_iter: int = 10,
                    functions: tuple[casadi.Function, casadi.Function] | None = None) -> ProjectedSamples:
    """Project samples ``(Y, YD)`` at times ``t`` onto ``g = 0`` and ``G yd + g_t = 0``.

    Parameters
    ----------
    model : CasadiModel
        A validated model with ``ng > 0``.
    Y, YD : numpy.ndarray
        Samples, shape ``(n, ny)``.
    t : numpy.ndarray
        Times, shape ``(n,)``.
    p : numpy.ndarray
        Parameter values.
    U : numpy.ndarray, optional
        The inputs of every sample, shape ``(n, nu)`` (default: none).
    tol : float
        Newton tolerance on :math:`\\max|g|` per sample (absolute).
    max_iter : int
        Newton iterations; a sample still above ``tol`` after them (or at the
        rounding floor) is left where it is and ``converged`` is False.
    functions : (casadi.Function, casadi.Function), optional
        :func:`projection_functions` of ``model`` already mapped over
        ``t.size`` samples (reused between calls); default: built here.

    Returns
    -------
    ProjectedSamples
    """
    n, ny, ng = t.size, model.ny, model.ng
    if functions is None:
        functions = tuple(f.map(n) for f in projection_functions(model))
    pos, vel = functions
    T = t.reshape(1, -1)
    Uc = input_columns(U, n)
    P = np.tile(np.asarray(p, dtype=float).reshape(-1, 1), (1, n))

    def constraints(Yc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g, G, M = _batched(pos, Yc.T, T, Uc, P)
        # mapped outputs are concatenated horizontally, one block per sample
        return (g.reshape(ng, n).T, G.reshape(ng, n, ny).transpose(1, 0, 2),
                M.reshape(ny, n, ny).transpose(1, 0, 2))

    Y0 = np.array(Y, dtype=float)
    Yp = Y0.copy()
    g, G, M = constraints(Yp)
    active = np.max(np.abs(g), axis=1) > tol
    it = 0
    while np.any(active) and it < max_iter:
        it += 1
        trial = Yp.copy()
        trial[active] -= _correction(M[active], G[active], g[active])
        g_new, G_new, M_new = constraints(trial)
        # A sample whose residual no longer decreases is at its rounding floor.
        better = np.max(np.abs(g_new), axis=1) < np.max(np.abs(g), axis=1)
        take = active & better
        Yp[take], g[take], G[take], M[take] = trial[take], g_new[take], G_new[take], M_new[take]
        active = take & (np.max(np.abs(g), axis=1) > tol)
    converged = bool(np.all(np.max(np.abs(g), axis=1) <= tol))
    YDp = np.array(YD, dtype=float)
    gdot = _batched(vel, Yp.T, YDp.T, T, Uc, P)[0].reshape(ng, n).T
    dyd = _correction(M, G, gdot)
    YDp -= dyd
    return ProjectedSamples(y=Yp, yd=YDp, iterations=it, max_dy=float(np.max(np.abs(Yp - Y0))),
                            max_dyd=float(np.max(np.abs(dyd))), converged=converged)
