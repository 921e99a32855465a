"""Assembly of a closed loop: the position constraints solved from a rough guess.

The dependent coordinates :math:`y_d` (all but the ones the user holds) are
found by a Levenberg-Marquardt (trust-region Gauss-Newton) iteration on

.. math::

    \\min_{y_d}\\ \\tfrac12 \\|g(y_f, y_d, t_0)\\|^2, \\qquad
    \\Delta y_d = -G_d^T \\left(G_d G_d^T + \\mu I\\right)^{-1} g ,

which for :math:`\\mu \\to 0` is Newton's minimum-norm step
:math:`-G_d^{+} g` (quadratic convergence near an assembly) and for large
:math:`\\mu` a short steepest-descent step (no jump to a far assembly branch,
no divergence from a poor guess). :math:`\\mu` follows the gain ratio of the
actual to the predicted decrease (Nielsen's update).

A loop may not assemble from the guess at all (the iteration stalls in a
local minimum of :math:`\\|g\\|` with :math:`g \\ne 0`, typically a folded,
singular configuration). Then deterministic restarts move the free angles:
their signs flipped, then offsets of :math:`\\pm\\pi/2`, :math:`\\pi`,
:math:`\\pm\\pi/4`, :math:`\\pm 3\\pi/4` in a fixed pattern of signs. Of the
restarts that converge, the assembly closest to the guess is taken (angles
first brought within :math:`\\pi` of their guesses when the constraints allow).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["AssemblyResult", "levenberg_marquardt", "assemble", "restart_guesses", "dependent_rows"]

# (y) -> (g, G): constraint residual (ng,) and Jacobian (ng, ny) at fixed t0, p.
Residual = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class AssemblyResult:
    """Outcome of an assembly.

    Attributes
    ----------
    y : numpy.ndarray
        Coordinates (the best found when not converged).
    g : numpy.ndarray
        Constraint residual at ``y``.
    converged : bool
        ``max|g| <= tol (1 + max|y|)``.
    iterations : int
        Iterations of the run that gave ``y`` (all runs: ``total_iterations``).
    starts : int
        Starting guesses tried.
    total_iterations : int
    """

    y: np.ndarray
    g: np.ndarray
    converged: bool
    iterations: int
    starts: int
    total_iterations: int


def _converged(g: np.ndarray, y: np.ndarray, tol: float) -> bool:
    return bool(np.all(np.isfinite(g))) and float(np.max(np.abs(g), initial=0.0)) <= tol * (
        1.0 + float(np.max(np.abs(y), initial=0.0)))


def levenberg_marquardt(residual: Residual, y: np.ndarray, dep: Sequence[int], *, tol: float = 1e-12,
                        max_iter: int = 100) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve ``g(y) = 0`` for ``y[dep]`` by Levenberg-Marquardt.

    .. math::

        \\left(G_d G_d^T + \\mu I\\right) w = -g, \\qquad \\Delta y_d = G_d^T w, \\qquad
        \\rho = \\frac{\\|g\\|^2 - \\|g(y + \\Delta y)\\|^2}{\\|g\\|^2 - \\|g + G_d \\Delta y_d\\|^2}

    A step is taken when :math:`\\rho > 0`; then
    :math:`\\mu \\leftarrow \\mu \\max(1/3, 1 - (2\\rho - 1)^3)`, otherwise
    :math:`\\mu` grows by a doubling factor.

    Parameters
    ----------
    residual : callable ``y -> (g, G)``
    y : numpy.ndarray
        Starting point (entries outside ``dep`` are held).
    dep : sequence of int
        Indices solved for.
    tol : float
        Convergence on :math:`\\max|g| \\le tol\\,(1 + \\max|y|)`.
    max_iter : int
        Maximum accepted plus rejected steps.

    Returns
    -------
    y, g, iterations
    """
    dep = list(dep)
    y = np.array(y, dtype=float)
    g, G = residual(y)
    if not dep or _converged(g, y, tol) or not np.all(np.isfinite(g)):
        return y, g, 0
    cost = float(g @ g)
    Gd = G[:, dep]
    # Start near Gauss-Newton: a state already close to the constraints (an
    # IDAS restart) converges in Newton's few iterations.
    mu = 1e-8 * max(float(np.max(np.sum(Gd * Gd, axis=1), initial=0.0)), 1e-300)
    nu = 2.0
    it = 0
    while it < max_iter:
        it += 1
        w = np.linalg.solve(Gd @ Gd.T + mu * np.eye(g.size), -g)
        step = Gd.T @ w
        if float(np.linalg.norm(step)) <= 1e-15 * (1.0 + float(np.linalg.norm(y[dep]))):
            break  # stalled: a local minimum of |g| with g != 0
        predicted = cost - float(np.sum((g + Gd @ step) ** 2))
        trial = y.copy()
        trial[dep] += step
        g_new, G_new = residual(trial)
        actual = cost - float(g_new @ g_new) if np.all(np.isfinite(g_new)) else -np.inf
        rho = actual / predicted if predicted > 0 else -np.inf
        if rho > 0:
            y, g, G, cost = trial, g_new, G_new, float(g_new @ g_new)
            Gd = G[:, dep]
            if _converged(g, y, tol):
                break
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
        else:
            mu *= nu
            nu *= 2.0
            if mu > 1e20:
                break
    return y, g, it


def restart_guesses(y: np.ndarray, angles: Sequence[int]) -> list[np.ndarray]:
    """Deterministic alternative starting points: the free angles moved.

    The first is the guess with the angles' signs flipped (when any is
    non-zero), then the guess plus :math:`m\\, s_k` for the magnitudes
    :math:`m = \\pi/2, \\pi, \\pi/4, 3\\pi/4` and eight sign patterns
    :math:`s_k` (bits of :math:`k` over the angles, cyclically).
    """
    angles = list(angles)
    if not angles:
        return []
    out = []
    if np.any(y[angles] != 0.0):
        flipped = y.copy()
        flipped[angles] = -flipped[angles]
        out.append(flipped)
    n_patterns = min(8, 2 ** len(angles))
    for magnitude in (np.pi / 2, np.pi, np.pi / 4, 3 * np.pi / 4):
        for k in range(n_patterns):
            signs = np.array([-1.0 if (k >> (i % 3)) & 1 else 1.0 for i in range(len(angles))])
            trial = y.copy()
            trial[angles] += magnitude * signs
            out.append(trial)
    return out


def _closest_branch(residual: Residual, y: np.ndarray, guess: np.ndarray, angles: Sequence[int],
                    tol: float) -> np.ndarray:
    """``y`` with its angles shifted by multiples of 2 pi towards the guess, when ``g`` stays zero.

    A driver constraint ``q - f(t)`` is not periodic in ``q``: then ``y`` is kept.
    """
    angles = list(angles)
    if not angles:
        return y
    wrapped = y.copy()
    wrapped[angles] = guess[angles] + (y[angles] - guess[angles] + np.pi) % (2 * np.pi) - np.pi
    return wrapped if _converged(residual(wrapped)[0], wrapped, tol) else y


def assemble(residual: Residual, guess: np.ndarray, dep: Sequence[int], angles: Sequence[int] = (), *,
             tol: float = 1e-12, max_iter: int = 100) -> AssemblyResult:
    """Solve ``g(y) = 0`` for ``y[dep]`` from ``guess``, with restarts when that fails.

    Parameters
    ----------
    residual : callable ``y -> (g, G)``
    guess : numpy.ndarray
        Starting guess; the entries outside ``dep`` are held.
    dep : sequence of int
        Indices solved for.
    angles : sequence of int
        Indices (within ``dep``) of angles that the restarts may move.
    tol, max_iter : see :func:`levenberg_marquardt`.

    Returns
    -------
    AssemblyResult
        The first run's result when it converges; otherwise the converged
        restart closest to ``guess`` (Euclidean in ``y[dep]``), or, when none
        converges, the run with the smallest ``max|g|``.
    """
    guess = np.array(guess, dtype=float)
    dep = list(dep)
    angles = [i for i in angles if i in dep]
    y, g, it = levenberg_marquardt(residual, guess, dep, tol=tol, max_iter=max_iter)
    total = it
    if _converged(g, y, tol):
        y = _closest_branch(residual, y, guess, angles, tol)
        return AssemblyResult(y, residual(y)[0], True, it, 1, total)
    best = (y, g, it)
    found = []
    starts = restart_guesses(guess, angles)
    for start in starts:
        ys, gs, its = levenberg_marquardt(residual, start, dep, tol=tol, max_iter=max_iter)
        total += its
        if _converged(gs, ys, tol):
            ys = _closest_branch(residual, ys, guess, angles, tol)
            found.append((float(np.linalg.norm(ys[dep] - guess[dep])), ys, residual(ys)[0], its))
        elif np.all(np.isfinite(gs)) and np.max(np.abs(gs)) < np.max(np.abs(best[1])):
            best = (ys, gs, its)
    if found:
        _, ys, gs, its = min(found, key=lambda item: item[0])
        return AssemblyResult(ys, gs, True, its, 1 + len(starts), total)
    return AssemblyResult(best[0], best[1], False, best[2], 1 + len(starts), total)


def dependent_rows(G: np.ndarray, rtol: float = 1e-10) -> tuple[int, ...]:
    """The constraints whose Jacobian rows are combinations of earlier rows (redundant constraints).

    Rows are taken in order and orthogonalised against the independent rows
    kept so far (Gram-Schmidt, twice for round-off); row :math:`i` is
    dependent when what is left of it,

    .. math:: \\|G_i - Q^T Q\\, G_i\\| \\le \\mathrm{rtol}\\, \\|G\\|_2 ,

    is round-off. With dependent rows the constraints do not determine the
    multipliers and :math:`[[M, -G^T], [G, 0]]` is singular: a closed loop that
    leaves some constraint direction no motion (a locked spatial loop, more
    constraints than coordinates), or a singular configuration.

    Parameters
    ----------
    G : numpy.ndarray, shape (ng, ny)
        Constraint Jacobian at one configuration.
    rtol : float
        Relative tolerance; the default 1e-10 flags only what the index-1
        system could not be solved with anyway (its condition grows like
        :math:`(\\|G\\|/\\sigma_{min})^2`).

    Returns
    -------
    tuple of int
        Indices of the dependent rows (empty: full row rank).
    """
    G = np.asarray(G, dtype=float)
    if G.size == 0 or not np.all(np.isfinite(G)):
        return ()  # nothing to compare, or not a Jacobian at all: left to the callers' finiteness checks
    scale = float(np.linalg.norm(G, 2))
    basis: list[np.ndarray] = []
    dependent = []
    for i, row in enumerate(G):
        rest = row.copy()
        for _ in range(2):
            for q in basis:
                rest -= (q @ rest) * q
        norm = float(np.linalg.norm(rest))
        if norm <= rtol * scale or scale == 0.0:
            dependent.append(i)
        else:
            basis.append(rest / norm)
    return tuple(dependent)
