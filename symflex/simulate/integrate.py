"""Integration of a :class:`~symflex.simulate.formulation.Dae` with IDAS.

The output grid is integrated chunk by chunk, one ``casadi.integrator``
(``'idas'``, casadi 3.6+ output-grid API) per chunk. Each chunk starts from
the consistent state the previous one ended in, with the state derivative

.. math::

    \\dot x_0 = f(x_0, z_0, t_0, p)

passed as ``init_xdot`` (IDAS's ``calc_ic`` cannot initialise the index-2
GGL form, and a zero ``xdot`` would fail the first error test). Chunking costs
one IDAS restart per chunk but gives the last good time when IDAS fails; the
failing chunk is then re-run output step by output step to name the interval
and capture IDAS's own message.
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Hashable, Mapping, MutableMapping

import casadi
import numpy as np

from symflex.errors import SimulationError
from symflex.simulate.formulation import Dae

__all__ = ["IntegrationResult", "integrate_dae", "STAT_COUNTERS"]

# IDAS counters that add up over chunks (the rest of F.stats() is per run).
STAT_COUNTERS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")

#: What the step limit is called where the user sets it.
MAX_STEPS_NAMES = "--max-steps ([simulation] max_steps; Python: max_num_steps)"

_HINTS = {
    "IDA_TOO_MUCH_WORK": f"raise {MAX_STEPS_NAMES} or ask for more output times (n_out); a fast or stiff "
                         "model needs many steps, and a state that grows without bound (finite-time blow-up) "
                         "as well - then check the model",
    "IDA_ERR_FAIL": "the error test failed repeatedly with the minimum step; the solution is probably singular "
                    "here (blow-up, impact, singular configuration) - check the model and initial values, "
                    "or try tighter tolerances",
    "IDA_CONV_FAIL": "the Newton iteration failed repeatedly; check that the initial values are consistent, M is "
                     "regular and the constraints are not redundant, or try tighter tolerances / a smaller "
                     "max_step_size",
    "IDA_TOO_MUCH_ACC": "the tolerances are too tight for machine precision; loosen reltol/abstol",
    "IDA_LSETUP_FAIL": "the iteration matrix could not be factorised (singular M or redundant constraints); "
                       "check the model near this time",
    "IDA_LSOLVE_FAIL": "the linear solve failed (singular M or redundant constraints); check the model near this time",
    "IDA_RES_FAIL": "the DAE residual could not be evaluated (NaN/inf); check the model expressions near this time",
    "IDA_REP_RES_ERR": "the DAE residual returned errors repeatedly (NaN/inf); check the model near this time",
    "RESTART": "the state could not be projected back onto the constraints; the mechanism may pass a "
               "singular configuration - try tighter tolerances or a smaller output step",
    "NONFINITE": "the state became NaN or infinite; check the model expressions and the initial values, "
                 "or try tighter tolerances",
}
_GENERIC_HINT = (f"try tighter tolerances, a smaller output step, a larger {MAX_STEPS_NAMES}, "
                 "and check the initial values")


@dataclass(frozen=True)
class IntegrationResult:
    """States on the output grid.

    Attributes
    ----------
    t : numpy.ndarray
        Output times, shape ``(n,)``, ``t[0] = t0``.
    x, z : numpy.ndarray
        Differential and algebraic states, shapes ``(n, nx)``, ``(n, nz)``.
    stats : dict
        IDAS counters summed over chunks (:data:`STAT_COUNTERS`: steps,
        residual evaluations, linear-solver setups = Jacobian evaluations,
        error-test failures, Newton iterations and convergence failures), plus
        ``chunks`` and the last step size ``hlast`` and order ``qlast``.
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    stats: Mapping[str, Any] = field(default_factory=dict)


def _kept(reuse: MutableMapping[Hashable, Any] | None, key: Hashable, build: Callable[[], Any]) -> Any:
    """``reuse[key]``, built by ``build()`` and stored when missing (no ``reuse``: always built)."""
    if reuse is None:
        return build()
    if key not in reuse:
        reuse[key] = build()
    return reuse[key]


def _split(n_intervals: int, n_chunks: int) -> list[tuple[int, int]]:
    """Split grid intervals ``0..n_intervals`` into ``n_chunks`` contiguous index ranges."""
    n_chunks = max(1, min(int(n_chunks), n_intervals))
    edges = np.linspace(0, n_intervals, n_chunks + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _flag(exc: Exception) -> str:
    """The IDAS return flag named in a casadi exception, or ``""``."""
    m = re.search(r"\b(IDA_[A-Z_]+)\b", str(exc))
    return m.group(1) if m else ""


def integrate_dae(
    dae: Dae,
    x0: np.ndarray,
    z0: np.ndarray,
    t_grid: np.ndarray,
    p: np.ndarray,
    *,
    reltol: float = 1e-8,
    abstol: float = 1e-10,
    max_num_steps: int = 100000,
    n_chunks: int = 10,
    options: Mapping[str, Any] | None = None,
    name: str = "symflex",
    restart: Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
    algebraic_abstol: float | None = None,
    oracle: casadi.Function | None = None,
    reuse: MutableMapping[Hashable, Any] | None = None,
) -> IntegrationResult:
    """Integrate ``dae`` from consistent ``(x0, z0)`` over ``t_grid``.

    Parameters
    ----------
    dae : Dae
        Semi-explicit DAE.
    x0, z0 : numpy.ndarray
        Consistent initial states at ``t_grid[0]``.
    t_grid : numpy.ndarray
        Strictly increasing output times, ``t_grid[0]`` the initial time.
    p : numpy.ndarray
        Values of the integrator's parameter vector ``dae.up``: the inputs
        (held over the call), then the parameters.
    reltol, abstol : float
        IDAS tolerances (``abstol`` on the differential states).
    max_num_steps : int
        IDAS step limit per interval of ``t_grid`` (IDAS's ``max_num_steps``);
        reaching it is reported as the step limit ``max_steps``, with the fix.
    n_chunks : int
        Number of integrator chunks (IDAS restarts); more chunks locate a
        failure sooner but cost restarts.
    options : mapping, optional
        Further ``casadi.integrator`` / IDAS options, passed through
        (e.g. ``max_step_size``, ``max_order``, ``nonlin_conv_coeff``).
    name : str
        Prefix of the integrator names.
    restart : callable ``(t, x, z) -> (x, z)``, optional
        Makes the state consistent before each IDAS restart. The output
        state is IDAS's interpolant, accurate to the tolerance but not on the
        constraint manifold, and the index-2 GGL form cannot start from it
        (the Newton iteration fails with vanishing step); see
        :class:`~symflex.simulate.initial.ConsistencySolver`.
    algebraic_abstol : float, optional
        Absolute tolerance of the algebraic states in IDAS's Newton test
        (they are outside the error test); default ``1e-3``, measured robust
        on the flexible slider crank example for IDAS first steps 1e-7..1e-4.
    oracle : casadi.Function, optional
        The DAE as a function ``(t, x, z, p, u) -> (ode, alg, quad, zero)``,
        e.g. compiled C from :func:`~symflex.simulate.compiled.compiled_dae_function`;
        default: IDAS evaluates ``dae``'s expressions in CasADi's virtual machine.
    reuse : mutable mapping, optional
        Where the ``ode`` function and the chunk integrators are kept for later
        calls with the same ``dae`` and ``oracle`` (the caller's promise: one
        mapping per pair). An integrator is reused only when everything it is
        built from is equal: times, tolerances, options and the initial state
        derivative (``init_xdot`` is an integrator option); IDAS starts
        afresh on every call, so a reused integrator gives bit-identical
        results. Default: build everything anew.

    Returns
    -------
    IntegrationResult

    Raises
    ------
    SimulationError
        When IDAS fails or the state becomes non-finite, naming the last good
        time, the failing interval, IDAS's message and what to try.
    """
    t_grid = np.asarray(t_grid, dtype=float).reshape(-1)
    p = np.asarray(p, dtype=float).reshape(-1)
    ode = _kept(reuse, ("ode",), lambda: casadi.Function("ode", [dae.x, dae.z, dae.t, dae.up], [dae.ode]))
    if algebraic_abstol is None:
        algebraic_abstol = 1e-3
    nx, nz = dae.x.numel(), dae.z.numel()
    opts = {
        "calc_ic": False,
        # Excludes ydd, lam (and mu) from the local error test: they are
        # index-1/-2 variables IDAS cannot control with the same norm.
        "suppress_algebraic": True,
        "reltol": float(reltol),
        # The algebraic weights still enter IDAS's Newton convergence test;
        # with abstol there, mu (zero on the exact solution, corrections
        # ~ residual/h) makes the test fail after a restart and IDAS shrinks h
        # until the iteration matrix is singular. A looser absolute
        # tolerance on z alone avoids that; x keeps the tight one.
        "abstolv": [float(abstol)] * nx + [float(algebraic_abstol)] * nz,
        "max_num_steps": int(max_num_steps),
    }
    opts.update(dict(options or {}))

    def make(t0: float, tout: np.ndarray, x: np.ndarray, z: np.ndarray, tag: str) -> casadi.Function:
        xdot = np.asarray(ode(x, z, t0, p), dtype=float).reshape(-1)
        # IDAS's own first-step guess scales with 1/|xdot| in the error
        # weights and can come out near 1e-9 s for a moving mechanism; there
        # the iteration matrix of the index-2 GGL form (condition ~ 1/h^2) is
        # numerically singular and Newton fails. A thousandth of the output
        # step is safely above that and IDAS shrinks it if needed.
        step0 = {"step0": 1e-3 * float(tout[0] - t0)} if "step0" not in opts else {}
        full = {**opts, **step0, "init_xdot": list(xdot)}

        def build() -> casadi.Function:
            return casadi.integrator(f"{name}_{tag}", "idas", oracle if oracle is not None else dae.as_dict(),
                                     float(t0), list(map(float, tout)), full)

        if not tag.startswith("chunk"):
            return build()  # the step-by-step re-runs of a failed chunk are not kept
        key = ("idas", name, tag, float(t0), np.asarray(tout, dtype=float).tobytes(),
               repr(sorted(full.items())))
        return _kept(reuse, key, build)

    n = t_grid.size
    X = np.empty((n, dae.x.numel()))
    Z = np.empty((n, dae.z.numel()))
    X[0], Z[0] = x0, z0
    totals = {k: 0 for k in STAT_COUNTERS}
    last: dict = {}
    chunks = _split(n - 1, n_chunks)
    for k, (i0, i1) in enumerate(chunks):
        if k and restart is not None:
            X[i0], Z[i0] = restart(float(t_grid[i0]), X[i0], Z[i0])
        tout = t_grid[i0 + 1:i1 + 1]
        F = make(t_grid[i0], tout, X[i0], Z[i0], f"chunk{k}")
        err = io.StringIO()
        try:
            # Held back so that a failure is reported once, by _stepwise,
            # with IDAS's message inside the error.
            with contextlib.redirect_stderr(err):
                out = F(x0=X[i0], z0=Z[i0], p=p)
            xf, zf = np.asarray(out["xf"]).T, np.asarray(out["zf"]).T
            ok = bool(np.all(np.isfinite(xf)) and np.all(np.isfinite(zf)))
        except RuntimeError:
            ok = False
        if ok and err.getvalue():
            sys.stderr.write(err.getvalue())  # warnings of a successful run stay visible
        if ok:
            runs = [dict(F.stats())]
        else:
            xf, zf, runs = _stepwise(make, t_grid, i0, i1, X[i0], Z[i0], p, restart, int(opts["max_num_steps"]))
        X[i0 + 1:i1 + 1], Z[i0 + 1:i1 + 1] = xf, zf
        for last in runs:
            for key in STAT_COUNTERS:
                totals[key] += int(last.get(key, 0))
    stats = {**totals, "chunks": len(chunks),
             "hlast": float(last.get("hlast", float("nan"))), "qlast": int(last.get("qlast", -1))}
    return IntegrationResult(t=t_grid.copy(), x=X, z=Z, stats=stats)


def _stepwise(make, t_grid: np.ndarray, i0: int, i1: int, x: np.ndarray, z: np.ndarray,
              p: np.ndarray, restart, max_steps: int) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Re-run a failed chunk one output interval at a time.

    Restarting IDAS at every output sometimes gets past a difficult spot; if
    so the results are returned. Otherwise the failing interval is known
    exactly and :class:`SimulationError` is raised with IDAS's message.

    Returns
    -------
    xf, zf : numpy.ndarray
        States at ``t_grid[i0 + 1 : i1 + 1]``.
    runs : list of dict
        ``F.stats()`` of every run.
    """
    xs, zs, runs = [], [], []
    for i in range(i0, i1):
        err = io.StringIO()
        try:
            if i > i0 and restart is not None:
                x, z = restart(float(t_grid[i]), x, z)
            F = make(t_grid[i], t_grid[i + 1:i + 2], x, z, f"step{i}")
            # IDAS reports through casadi's Python stderr: keep its text for
            # the error instead of letting it scroll by.
            with contextlib.redirect_stderr(err):
                out = F(x0=x, z0=z, p=p)
            xn, zn = np.asarray(out["xf"]).reshape(-1), np.asarray(out["zf"]).reshape(-1)
            flag = "" if np.all(np.isfinite(xn)) and np.all(np.isfinite(zn)) else "NONFINITE"
        except RuntimeError as exc:
            flag = _flag(exc) or "IDAS error"
        except SimulationError as exc:  # the restart projection failed
            flag, err = "RESTART", io.StringIO(exc.message)
        if flag:
            message = " ".join(err.getvalue().split())
            if flag == "IDA_TOO_MUCH_WORK":
                # Say which limit was hit, in the words the user sets it with, before IDAS's own text.
                message = (f"the step limit max_steps = {max_steps} per output interval was reached "
                           f"(mean step below {(t_grid[i + 1] - t_grid[i]) / max_steps:.3g} s)"
                           + (f"; IDAS: {message}" if message else ""))
            why = flag + (f": {message}" if message else "")
            raise SimulationError(
                f"IDAS failed between t={t_grid[i]:.9g} and t={t_grid[i + 1]:.9g} "
                f"(last good output t={t_grid[i]:.9g}); {why}",
                item="integration",
                fix=_HINTS.get(flag, _GENERIC_HINT),
            )
        x, z = xn, zn
        xs.append(x)
        zs.append(z)
        runs.append(dict(F.stats()))
    return np.array(xs), np.array(zs), runs
