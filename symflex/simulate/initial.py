"""Consistent initial values from the independent coordinates and speeds.

The user gives some coordinates and speeds (the independent ones, held
fixed); the others are corrected so that the constraints hold at ``t0``:

1. positions, by a damped (Levenberg-Marquardt) Newton iteration on the
   dependent coordinates :math:`y_d`, with deterministic restarts of the
   free angles when the guess does not assemble
   (:mod:`symflex.simulate.assembly`),

   .. math::

       g(y_f, y_d, t_0) = 0, \\qquad
       \\Delta y_d = -G_d^T (G_d G_d^T + \\mu I)^{-1} g \\to -G_d^{+}\\, g, \\qquad
       G_d = \\partial g / \\partial y_d ;

2. speeds, from the velocity constraints (minimum-norm solution),

   .. math::

       G_d \\dot y_d = -g_t - G_f \\dot y_f ;

3. accelerations and multipliers from the index-1 system

   .. math::

       \\begin{bmatrix} M & -G^T \\\\ G & 0 \\end{bmatrix}
       \\begin{bmatrix} \\ddot y \\\\ \\lambda \\end{bmatrix}
       = \\begin{bmatrix} h \\\\ -\\gamma \\end{bmatrix} .
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from typing import Mapping, Sequence, Union

import casadi
import numpy as np

from symflex.errors import SimulationError
from symflex.simulate.assembly import assemble, dependent_rows
from symflex.simulate.constraints import dynamics_function, position_velocity_functions
from symflex.numeric.model import CasadiModel, validate_model

__all__ = ["InitialValues", "ConsistencySolver", "consistent_initial_values",
           "resolve_indices", "angle_indices", "elastic_indices"]

Values = Union[None, Sequence[float], np.ndarray, Mapping[str, float]]
Selection = Union[None, Sequence[Union[int, str]]]


@dataclass(frozen=True)
class InitialValues:
    """A consistent state at ``t0``.

    Attributes
    ----------
    t0 : float
    y, yd, ydd : numpy.ndarray
        Coordinates, speeds, accelerations, shape ``(ny,)``.
    lam : numpy.ndarray
        Multipliers, shape ``(ng,)``.
    position_residual, velocity_residual : float
        :math:`\\max|g|` and :math:`\\max|G \\dot y + g_t|` after correction.
    newton_iterations : int
        Newton iterations used on the positions.
    """

    t0: float
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    lam: np.ndarray
    position_residual: float
    velocity_residual: float
    newton_iterations: int


def resolve_indices(model: CasadiModel, selection: Selection, what: str) -> tuple[int, ...]:
    """Map coordinate names or indices to sorted unique indices.

    Raises
    ------
    SimulationError
        For an unknown name or an index out of range.
    """
    if selection is None:
        return ()
    if isinstance(selection, (str, int)):
        selection = [selection]
    names = model.coordinate_names
    out = set()
    for item in selection:
        if isinstance(item, (int, np.integer)) and not isinstance(item, bool):
            if not 0 <= int(item) < model.ny:
                raise SimulationError(f"index {item} out of range 0..{model.ny - 1}", item=what,
                                      fix=f"use indices or names of {', '.join(names)}")
            out.add(int(item))
        elif isinstance(item, str) and item in names:
            out.add(names.index(item))
        else:
            raise SimulationError(f"unknown coordinate {item!r}", item=what,
                                  fix=f"use one of: {', '.join(names)}")
    return tuple(sorted(out))


def _vector(model: CasadiModel, values: Values, what: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """A full vector from ``values`` (zeros where not given) and the given indices."""
    vec = np.zeros(model.ny)
    if values is None:
        return vec, ()
    if isinstance(values, Mapping):
        idx = resolve_indices(model, list(values), what)
        for name, value in values.items():
            i = name if isinstance(name, (int, np.integer)) else model.coordinate_names.index(name)
            vec[int(i)] = float(value)
        return vec, idx
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size != model.ny:
        raise SimulationError(f"has {arr.size} entries for {model.ny} coordinates", item=what,
                              fix=f"give {model.ny} values ({', '.join(model.coordinate_names)}) or a name->value mapping")
    return arr.copy(), ()


def _largest(values: np.ndarray, names: Sequence[str] = (), k: int = 3) -> str:
    """The ``k`` largest residuals as ``g[i]=v`` text (``g[i] name=v`` when named)."""
    order = np.argsort(-np.abs(values))[:k]
    return ", ".join(f"g[{i}]{' ' + names[i] if i < len(names) else ''}={values[i]:.3g}" for i in order)


def _owner(constraint: str) -> str:
    """The model item a constraint comes from: ``"j3.tz"`` -> ``"joints.j3"``, ``"driver.m"`` -> ``"drivers.m"``."""
    if constraint.startswith("driver."):
        return "drivers." + constraint.removeprefix("driver.")
    joint = constraint.rpartition(".")[0]
    return f"joints.{joint}" if joint else constraint


# Rotation coordinates of symflex.model joints are named "<joint>.rx|ry|rz"
# (symflex.model.kinds.JointCoordinate.label); a CasadiModel built elsewhere
# passes its angles explicitly.
_ROTATION_LABELS = ("rx", "ry", "rz")


def angle_indices(model: CasadiModel, angles: Selection = None) -> tuple[int, ...]:
    """The coordinates the assembly restarts may move as angles.

    ``angles`` given: those (names or indices). Otherwise the coordinates
    named like the rotations of :mod:`symflex.model` joints (``"j.rz"``).
    """
    if angles is not None:
        return resolve_indices(model, angles, "angles")
    return tuple(i for i, n in enumerate(model.coordinate_names) if n.rpartition(".")[2] in _ROTATION_LABELS)


def elastic_indices(model: CasadiModel, elastic: Selection = None) -> tuple[int, ...]:
    """The modal coordinates: ``elastic`` given, or those named ``"<body>.eta<k>"`` (symflex.eom)."""
    if elastic is not None:
        return resolve_indices(model, elastic, "elastic")
    return tuple(i for i, n in enumerate(model.coordinate_names)
                 if re.fullmatch(r"eta\d+", n.rpartition(".")[2]))


def consistent_initial_values(
    model: CasadiModel,
    y0: Values = None,
    yd0: Values = None,
    *,
    fixed: Selection = None,
    fixed_speeds: Selection = None,
    t0: float = 0.0,
    p_values: Sequence[float] | None = None,
    u: Sequence[float] | None = None,
    tol: float = 1e-12,
    max_iter: int = 100,
    solver: "ConsistencySolver | None" = None,
    angles: Selection = None,
    elastic: Selection = None,
    accelerations: bool = True,
) -> InitialValues:
    """Correct ``y0``, ``yd0`` onto the constraints and compute ``ydd``, ``lam``.

    Parameters
    ----------
    model : CasadiModel
        The model.
    y0, yd0 : array of length ny, or mapping name -> value, optional
        Initial coordinates and speeds; entries not given start from 0.
        Values not held fixed are only a starting guess.
    fixed : sequence of int or str, optional
        Coordinates held at their ``y0`` values. Default: the names given in
        ``y0`` when it is a mapping, otherwise none (all coordinates move by
        the minimum-norm correction).
    fixed_speeds : sequence of int or str, optional
        Speeds held at their ``yd0`` values. Default: the fixed coordinates
        plus the names given in ``yd0`` when it is a mapping.
    t0 : float
        Initial time.
    p_values : array, optional
        Parameter values (default ``model.p_values``).
    u : array, optional
        The inputs at ``t0`` (default ``model.input_start``).
    tol : float
        Newton tolerance on :math:`\\max|g|`, relative to :math:`1 + \\max|y|`.
    max_iter : int
        Maximum damped Newton iterations per starting guess.
    solver : ConsistencySolver, optional
        Reuse the compiled functions of an existing solver for ``model``.
    angles : sequence of int or str, optional
        Angles the restarts may move when the guess does not assemble
        (default: :func:`angle_indices`).
    elastic : sequence of int or str, optional
        Modal coordinates, held at their guesses in a first, rigid assembly
        (default: :func:`elastic_indices`).
    accelerations : bool
        Also solve the index-1 system for ``ydd`` and ``lam`` (and check that
        it is regular). ``False`` leaves them NaN: for an integrator that
        computes them itself (dopri5 does, in C, and reports a singular
        system at ``t0`` as a non-finite state).

    Returns
    -------
    InitialValues

    Raises
    ------
    SimulationError
        If Newton does not converge (no assembly for the fixed coordinates),
        the velocity constraints cannot be met, or the index-1 system is
        singular (redundant constraints).

    Notes
    -----
    The positions are solved by :func:`symflex.simulate.assembly.assemble`:
    Levenberg-Marquardt from the guess; if that stalls, restarts with the free
    angles flipped and offset, keeping the converged assembly closest to the
    guess.
    """
    # A solver built for this very (validated) model: validating again would
    # only rebuild the check functions.
    model = model if solver is not None and solver.model is model else validate_model(model)
    p = model.p_values if p_values is None else np.asarray(p_values, dtype=float).reshape(-1)
    y, given_y = _vector(model, y0, "y0")
    yd, given_yd = _vector(model, yd0, "yd0")
    fixed_idx = resolve_indices(model, fixed, "fixed") if fixed is not None else given_y
    if fixed_speeds is not None:
        fixed_v = resolve_indices(model, fixed_speeds, "fixed_speeds")
    else:
        fixed_v = tuple(sorted(set(fixed_idx) | set(given_yd)))
    solver = solver if solver is not None else ConsistencySolver(model)
    return solver.solve(y, yd, float(t0), p, u=u, fixed=fixed_idx, fixed_speeds=fixed_v,
                        tol=tol, max_iter=max_iter, angles=angle_indices(model, angles),
                        elastic=elastic_indices(model, elastic), accelerations=accelerations)


class ConsistencySolver:
    """Numeric functions of one model for making states consistent.

    Built once per simulation: it is also used at every IDAS restart (chunk
    boundary), where the interpolated output state is projected back onto
    the constraints before IDAS starts again.

    Parameters
    ----------
    model : CasadiModel
        A validated model.
    """

    def __init__(self, model: CasadiModel):
        self.model = model
        self._u = np.asarray(model.input_start, dtype=float)
        self._pos, self._vel = position_velocity_functions(model)
        self._dyn = dynamics_function(model)

    def with_evaluators(self, pos, vel) -> "ConsistencySolver":
        """A copy that evaluates ``(g, G)`` and ``(gdot, G)`` with the given callables.

        ``pos(y, yd, t, u, p)`` and ``vel(y, yd, t, u, p)`` return the same values as
        this solver's CasADi functions (e.g. from a compiled library, see
        :meth:`symflex.simulate.explicit.ExplicitLibrary.constraint_evaluators`,
        which skips CasADi's per-call cost in the assembly's iterations).
        """
        other = copy.copy(self)
        other._pos, other._vel = pos, vel
        return other

    def _eval(self, f: casadi.Function, y, yd, t, p) -> list[np.ndarray]:
        return [np.asarray(v, dtype=float) for v in f(y, yd, t, self._u, p)]

    def solve(self, y: np.ndarray, yd: np.ndarray, t0: float, p: np.ndarray, *,
              u: Sequence[float] | None = None, fixed: Sequence[int] = (), fixed_speeds: Sequence[int] = (),
              tol: float = 1e-12, max_iter: int = 100, angles: Sequence[int] = (),
              elastic: Sequence[int] = (), accelerations: bool = True) -> InitialValues:
        """Correct ``y``, ``yd`` (except the fixed entries) and compute ``ydd``, ``lam``.

        ``angles`` are the coordinates the assembly restarts may move (none:
        no restarts, as at IDAS restarts, where the state is already close);
        ``elastic`` the modal coordinates, held at their guesses in a first,
        rigid assembly.
        See :func:`consistent_initial_values` for the equations and errors.
        """
        model = self.model
        self._u = np.asarray(model.input_start if u is None else u, dtype=float).reshape(-1)
        y, yd = np.array(y, dtype=float), np.array(yd, dtype=float)
        ny, ng = model.ny, model.ng
        names = model.coordinate_names
        dep = [i for i in range(ny) if i not in fixed]
        dep_v = [i for i in range(ny) if i not in fixed_speeds]
        iterations = 0
        pres = vres = 0.0
        if ng:
            residual = lambda v: self._residual(v, yd, t0, p)  # noqa: E731
            free_angles = [i for i in angles if i in dep]
            rigid = [i for i in dep if i not in elastic]
            result = None
            if elastic and rigid and len(rigid) < len(dep):
                # Assemble rigidly first: modal coordinates would otherwise take
                # up the loop closure (their columns of G are large: a unit of
                # eta is a large deflection) and start the run deformed.
                result = assemble(residual, y, rigid, free_angles, tol=tol, max_iter=max_iter)
            if result is None or not result.converged:
                result = assemble(residual, y, dep, free_angles, tol=tol, max_iter=max_iter)
            y, iterations, gval = result.y, result.iterations, result.g
            pres = float(np.max(np.abs(gval)))
            if not result.converged:
                raise self._no_assembly(result, fixed, dep, angles, t0)
            gdot, G = self._eval(self._vel, y, yd, t0, p)
            redundant = dependent_rows(G)
            if redundant:
                raise self._redundant(redundant, t0)
            if dep_v:
                yd[dep_v] += np.linalg.lstsq(G[:, dep_v], -gdot.reshape(-1), rcond=None)[0]
            gdot = self._eval(self._vel, y, yd, t0, p)[0].reshape(-1)
            vres = float(np.max(np.abs(gdot)))
            if not np.isfinite(vres) or vres > 1e3 * tol * (1.0 + float(np.max(np.abs(yd)))):
                fixed_names = ", ".join(names[i] for i in fixed_speeds) or "none"
                raise SimulationError(
                    f"initial speeds: the velocity constraints G yd + g_t = 0 cannot be met, max residual {vres:.3g}",
                    item=f"model '{model.name}' at t0={t0:g}",
                    fix=f"hold fewer speeds fixed (now: {fixed_names}) or give speeds compatible with the constraints",
                )

        if not accelerations:
            return InitialValues(t0=float(t0), y=y, yd=yd, ydd=np.full(ny, np.nan), lam=np.full(ng, np.nan),
                                 position_residual=pres, velocity_residual=vres, newton_iterations=iterations)
        M, h, G, gamma = self._eval(self._dyn, y, yd, t0, p)
        kkt = np.block([[M, -G.T], [G, np.zeros((ng, ng))]])
        rhs = np.concatenate([h.reshape(-1), -gamma.reshape(-1)])
        cond = np.linalg.cond(kkt)
        if not np.isfinite(cond) or cond > 1e14:
            raise SimulationError(
                f"the index-1 system [[M, -G^T], [G, 0]] is singular at t={t0:g} (condition {cond:.3g})",
                item=f"model '{model.name}'",
                fix="remove redundant constraints, check that M is positive definite, "
                    "or start away from a singular configuration",
            )
        sol = np.linalg.solve(kkt, rhs)
        return InitialValues(t0=float(t0), y=y, yd=yd, ydd=sol[:ny], lam=sol[ny:], position_residual=pres,
                             velocity_residual=vres, newton_iterations=iterations)

    def _residual(self, y, yd, t0, p) -> tuple[np.ndarray, np.ndarray]:
        gval, G = self._eval(self._pos, y, yd, t0, p)
        return gval.reshape(-1), G.reshape(self.model.ng, self.model.ny)

    def _redundant(self, rows: Sequence[int], t0: float) -> SimulationError:
        """The error for constraints that depend on the others (:func:`~symflex.simulate.assembly.dependent_rows`)."""
        model = self.model
        ng, ny = model.ng, model.ny
        names = model.constraint_names or tuple(f"g[{i}]" for i in range(ng))
        owners = sorted({_owner(names[i]) for i in rows})
        counted = f"; {ng} constraints on {ny} coordinates" if ng > ny else ""
        return SimulationError(
            f"redundant constraints at t={t0:g}: {', '.join(names[i] for i in rows)} depend on the other "
            f"constraints (G = dg/dy has rank {ng - len(rows)} for {ng} constraints{counted}), so the loop leaves "
            "them no motion to remove and the multipliers are not determined",
            item=owners[0] if len(owners) == 1 else f"model '{model.name}'",
            fix="loosen the joint that closes the loop (e.g. spherical or universal instead of revolute), "
                "remove a joint or a driver, or start away from a singular configuration",
        )

    def _no_assembly(self, result, fixed, dep, angles, t0) -> SimulationError:
        """The error when no starting guess assembles the constraints."""
        model = self.model
        names = model.coordinate_names
        pres = float(np.max(np.abs(result.g)))
        fixed_names = ", ".join(names[i] for i in fixed) or "none"
        free_angles = [names[i] for i in angles if i in dep]
        guess_names = ", ".join(free_angles or [names[i] for i in dep]) or "none"
        starts = f"{result.starts} starting guesses" if result.starts > 1 else "the starting guess"
        return SimulationError(
            f"initial positions: no assembly found, the damped Newton iteration on g(y, t0) = 0 did not "
            f"converge from {starts} ({result.total_iterations} iterations); best max|g| = {pres:.3g} "
            f"({_largest(result.g, model.constraint_names)})",
            item=f"model '{model.name}' at t0={t0:g}",
            fix=f"give initial guesses ([initial] table or y0) for {guess_names} near an assembled "
                f"configuration, check that the held coordinates ({fixed_names}) admit an assembly with "
                f"these parameters, or hold fewer coordinates",
        )
