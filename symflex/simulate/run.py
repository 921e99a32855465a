"""The simulation entry point: consistent initial values, IDAS or the compiled dopri5 loop, sampling."""

from __future__ import annotations

import time
from typing import Any, Mapping, Sequence

import numpy as np

from symflex.errors import SimulationError
from symflex.model.system import INTEGRATORS
from symflex.simulate.cache import model_setup
from symflex.simulate.formulation import Formulation
from symflex.simulate.initial import Selection, Values, consistent_initial_values
from symflex.simulate.inputs import InputSchedule, InputsArg, held_values, input_schedule
from symflex.simulate.integrate import STAT_COUNTERS, integrate_dae
from symflex.numeric.model import CasadiModel
from symflex.simulate.limits import check_memory, doubles_per_sample, run_memory_bytes, sample_bytes
from symflex.simulate.constraints import projection_functions, residual_function
from symflex.simulate.projection import project_samples
from symflex.simulate.sampling import (constraint_power, constraint_power_function, is_rheonomic,
                                      multiplier_function, multipliers, post_function, residuals,
                                      sample)
from symflex.simulate.trajectory import Trajectory

__all__ = ["simulate", "summary", "DEFAULT_FORMULATION"]

# GGL solves the position constraints in every Newton iteration; on the
# Cartesian pendulum (10 s) its max |g| at the output times is 5-6x below
# Baumgarte's (1.6e-8 vs 8.1e-8 at reltol 1e-8; 2e-10 vs 1.3e-9 at 1e-10) and,
# unlike Baumgarte's, does not grow with time.
DEFAULT_FORMULATION = Formulation.GGL


def _grid(t_end: float | None, t0: float, n_out: int, t_grid: Sequence[float] | None) -> np.ndarray:
    """The output grid, checked: strictly increasing, at least two points."""
    if t_grid is not None:
        grid = np.asarray(t_grid, dtype=float).reshape(-1)
        if grid.size < 2 or not np.all(np.diff(grid) > 0) or not np.all(np.isfinite(grid)):
            raise SimulationError("must be finite, strictly increasing, with at least 2 times", item="t_grid",
                                  fix="give e.g. numpy.linspace(t0, t_end, n)")
        if t_end is not None and not np.isclose(grid[-1], t_end, rtol=1e-12, atol=0.0):
            raise SimulationError(f"ends at {grid[-1]:g}, not at t_end={t_end:g}", item="t_grid",
                                  fix="pass t_end=None or make t_grid end at t_end")
        return grid
    if t_end is None or not np.isfinite(t_end) or t_end <= t0:
        raise SimulationError(f"t_end={t_end!r} must be a finite time after t0={t0:g}", item="t_end",
                              fix="give a later end time")
    if int(n_out) < 2:
        raise SimulationError(f"n_out={n_out} must be at least 2", item="n_out", fix="ask for 2 or more output times")
    return np.linspace(t0, float(t_end), int(n_out))


#: A run is integrated on at least this many intervals (the model file's default n_out - 1):
#: longer output intervals are split evenly (:func:`integration_grid`), so the step limit
#: per interval gives a long run with a coarse output grid the budget of a fine one. Without
#: it, t_end = 100 s with n_out = 3 on the flexible double pendulum (3 modes) failed after
#: max_steps = 1e5 steps in the first 50 s interval (it takes 5.8e5 steps over the 100 s).
MIN_INTERVALS = 200


def integration_grid(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grid the integrator runs on: ``grid`` with its long intervals split evenly.

    An interval of length :math:`\\Delta_i` is split into
    :math:`\\lceil \\Delta_i N / (t_{end} - t_0) \\rceil` equal parts, :math:`N` =
    :data:`MIN_INTERVALS`; a grid whose intervals are all at most
    :math:`(t_{end} - t_0)/N` (e.g. ``n_out >= 201`` equally spaced) is returned unchanged.

    Returns
    -------
    fine : numpy.ndarray
        The integration grid (contains every time of ``grid`` exactly).
    rows : numpy.ndarray of int
        ``fine[rows] == grid``.
    """
    span = float(grid[-1] - grid[0])
    # The tolerance keeps n_out = 201 (200 intervals of span/200 up to round-off) unsplit.
    parts = np.maximum(1, np.ceil(np.diff(grid) * (MIN_INTERVALS / span) - 1e-9)).astype(int)
    rows = np.concatenate([[0], np.cumsum(parts)])
    if rows[-1] == grid.size - 1:
        return grid, rows
    pieces = [grid[:1]] + [np.linspace(a, b, k + 1)[1:] for a, b, k in zip(grid[:-1], grid[1:], parts)]
    return np.concatenate(pieces), rows


def simulate(
    model: CasadiModel,
    t_end: float | None,
    *,
    y0: Values = None,
    yd0: Values = None,
    fixed: Selection = None,
    fixed_speeds: Selection = None,
    t0: float = 0.0,
    n_out: int = 501,
    t_grid: Sequence[float] | None = None,
    reltol: float = 1e-8,
    abstol: float = 1e-10,
    max_num_steps: int = 100000,
    formulation: Formulation | str = DEFAULT_FORMULATION,
    baumgarte: tuple[float, float] = (10.0, 10.0),
    p_values: Sequence[float] | None = None,
    n_chunks: int = 1,
    integrator_options: Mapping[str, Any] | None = None,
    algebraic_abstol: float | None = None,
    compiled: bool = False,
    project: bool | None = None,
    angles: Selection = None,
    integrator: str = "idas",
    inputs: InputsArg = None,
    diagnostics: bool = True,
) -> Trajectory:
    """Simulate ``model`` from consistent initial values with IDAS or compiled Dormand-Prince.

    Solves

    .. math::

        M(y)\\,\\ddot y = h(y, \\dot y, t, u) + G^T \\lambda, \\qquad g(y, t, u) = 0

    with IDAS in the stabilised form chosen by ``formulation`` (see
    :func:`~symflex.simulate.formulation.build_dae`), or, with
    ``integrator="dopri5"``, as the index-1 ODE with Baumgarte terms and a
    projection of every step, integrated by Dormand-Prince 5(4) entirely in
    compiled C (see :mod:`symflex.simulate.explicit`).

    Parameters
    ----------
    model : CasadiModel
        The equations of motion.
    t_end : float or None
        End time (``None`` allowed when ``t_grid`` is given).
    y0, yd0 : array or mapping name -> value, optional
        Initial coordinates and speeds (see
        :func:`~symflex.simulate.initial.consistent_initial_values`).
    fixed, fixed_speeds : sequence of int or str, optional
        Independent coordinates / speeds held at the given values while the
        others are corrected onto the constraints.
    t0 : float
        Initial time (``t_grid[0]`` when ``t_grid`` is given).
    n_out : int
        Number of equally spaced output times including ``t0`` and ``t_end``.
    t_grid : sequence of float, optional
        Explicit output grid; overrides ``t0`` and ``n_out``.
    reltol, abstol : float
        Integrator tolerances.
    max_num_steps : int
        Step limit per output interval (the model file's ``[simulation]
        max_steps``). An output interval longer than :math:`(t_{end} - t_0)/200`
        counts as several (:func:`integration_grid`: IDAS integrates on the
        split grid), so a run has at least ``200 * max_num_steps`` steps;
        ``dopri5`` allows ``max_num_steps`` times the number of (split)
        intervals over the whole run.
    formulation : Formulation or str
        ``"ggl"`` (default, smallest drift) or ``"baumgarte"`` (IDAS only).
    baumgarte : (alpha, beta)
        Baumgarte rates in 1/s (the ``"baumgarte"`` formulation, and
        ``dopri5`` on closed loops).
    p_values : array, optional
        Parameter values (default ``model.p_values``).
    n_chunks : int
        Number of integrator chunks (see :func:`~symflex.simulate.integrate.integrate_dae`).
        Default 1: building an IDAS integrator costs about as much as a short
        run (measured: half the wall time of the double pendulum with 10
        chunks), and a failure is still located exactly by re-running the
        failed chunk step by step.
    integrator_options : mapping, optional
        Further IDAS options, passed through to ``casadi.integrator``; for
        ``dopri5``: ``h0`` (first step), ``hmax`` (largest step),
        ``proj_tol`` (default 1e-12), ``proj_maxit`` (default 8),
        ``stop_stiff`` (default True: stop with an error naming IDAS as soon
        as the stiffness test detects stiffness; False: run on and report it
        in ``stats["stiff"]``).
    compiled : bool
        Let IDAS call the DAE and its Jacobian as compiled C (gcc, built once
        per model and cached, see :mod:`symflex.simulate.compiled`) instead of
        CasADi's virtual machine; about twice as fast on the examples.
    algebraic_abstol : float, optional
        Absolute tolerance of ``(ydd, lam, mu)`` in IDAS's Newton test (see
        :func:`~symflex.simulate.integrate.integrate_dae`); smaller is cheaper
        on smooth rigid models but less robust at IDAS (re)starts.
    project : bool, optional
        Project every output sample onto the constraints (see
        :func:`~symflex.simulate.projection.project_samples`):

        .. math::

            \\Delta y = -M^{-1} G^T (G M^{-1} G^T)^{-1} g \\ \\text{(Newton, to } 10^{-12}),
            \\qquad \\Delta \\dot y = -M^{-1} G^T (G M^{-1} G^T)^{-1} (G \\dot y + g_t).

        Default: True when the model has constraints (no effect without).
        IDAS's output samples are interpolated and off the constraints by
        ~``reltol``; the projection does not change the integration (IDAS
        continues from its own state). Both residuals are kept in the
        trajectory.
    angles : sequence of int or str, optional
        Angles the initial assembly may move when restarting (see
        :func:`~symflex.simulate.initial.consistent_initial_values`).
    integrator : {"idas", "dopri5"}
        ``"idas"`` (default): variable-order BDF, for stiff and non-stiff
        models. ``"dopri5"``: explicit Dormand-Prince 5(4) with dense output,
        the whole loop in compiled C (always compiled; ``compiled`` and
        ``formulation`` do not apply). For non-stiff models: its step is
        bounded by the highest modal frequency (:math:`h \\lesssim 3.3/\\omega_{max}`);
        when its stiffness test detects stiffness (15 steps at the stability
        boundary) it stops with a :class:`SimulationError` naming IDAS
        (``integrator_options={"stop_stiff": False}`` runs on and sets
        ``stats["stiff"]``). With
        ``project`` (default on closed loops) every accepted step and every
        output sample is projected onto the constraints in C.
    inputs : None, sequence, mapping or callable
        The inputs ``u`` (:attr:`~symflex.numeric.model.CasadiModel.input_names`):
        ``None`` their ``start`` values, a sequence or a mapping name -> value
        held over the run, or a function ``u(t)`` sampled at the output times
        and held until the next one (a motion input moved by its speed and
        acceleration, :mod:`symflex.simulate.inputs`). Where a sample
        changes the hold, the integration restarts from the state reached
        (made consistent with the new inputs). The applied inputs are
        outputs ``"u.<name>"`` of the trajectory.
    diagnostics : bool
        IDAS only. ``False``: the trajectory's coordinates and speeds (projected
        as with ``True``, the same numbers) and IDAS's multipliers, without the
        evaluations at the samples that nothing of the integration reads (the
        residuals before and after the projection, the multipliers from the
        samples, energy, outputs, constraint power: NaN or empty). For callers
        that keep ``y`` only (the study runner: 2001 samples per run).

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        Inconsistent initial values, bad grid, or IDAS failure.
    ModelError
        Malformed model.
    """
    start = time.perf_counter()
    # Validation, the casadi Functions, their maps over the grid and the
    # integrators are built once per model object and settings (see
    # symflex.simulate.cache); a repeated call only evaluates them.
    setup = model_setup(model)
    model = setup.model   # the held form: its inputs are the held values w = (u_k, t_k)
    formulation = Formulation.from_word(formulation)
    if integrator not in INTEGRATORS:
        raise SimulationError(f"unknown integrator {integrator!r}", item="integrator",
                              fix=f"use one of: {', '.join(INTEGRATORS)}")
    # Before the grid is even allocated: n_out = 1e8 killed the machine at 23.5 GB.
    _check_run_memory(model, integrator, n_out if t_grid is None else np.size(t_grid))
    if t_grid is not None:
        t0 = float(np.asarray(t_grid, dtype=float).reshape(-1)[0])
    grid = _grid(t_end, float(t0), n_out, t_grid)
    if not (reltol > 0 and abstol > 0):
        raise SimulationError(f"reltol={reltol}, abstol={abstol} must be positive", item="tolerances",
                              fix="use e.g. reltol=1e-8, abstol=1e-10")
    p = model.p_values if p_values is None else np.asarray(p_values, dtype=float).reshape(-1)
    if p.size != model.np:
        raise SimulationError(f"has {p.size} entries for {model.np} parameters", item="p_values",
                              fix="give one value per parameter")

    schedule = input_schedule(setup.source, inputs, grid)
    # dopri5's library holds the constraint functions too: its assembly calls them without CasADi.
    solver = setup.explicit_solver() if integrator == "dopri5" else setup.solver
    iv = consistent_initial_values(model, y0, yd0, fixed=fixed, fixed_speeds=fixed_speeds, t0=grid[0],
                                   p_values=p, u=schedule.w[0], solver=solver, angles=angles,
                                   accelerations=integrator == "idas")
    # Projection only means something with constraints; default on when there are some.
    project = bool(model.ng) if project is None else bool(project) and bool(model.ng)
    if int(max_num_steps) < 1:
        raise SimulationError(f"max_steps={max_num_steps} must be at least 1", item="max_steps",
                              fix="give the step limit per output interval, e.g. 100000")
    fine, rows = integration_grid(grid)
    if integrator == "dopri5":
        return _simulate_dopri5(setup, iv, grid, p, schedule, start, reltol=reltol, abstol=abstol,
                                max_steps=int(max_num_steps) * (fine.size - 1), baumgarte=baumgarte,
                                options=integrator_options, project=project)
    dae_setup = setup.dae(formulation, baumgarte)
    dae = dae_setup.dae
    ny, n_mu = model.ny, dae.mu_slice.stop - dae.mu_slice.start

    def state(v) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([v.y, v.yd]), np.concatenate([v.ydd, v.lam, np.zeros(n_mu)])

    def restart_with(w: np.ndarray):
        def restart(t: float, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # All coordinates free: the minimum-norm projection moves the state
            # by no more than the integration error (or onto a new hold of the inputs).
            return state(solver.solve(x[:ny], x[ny:], t, p, u=w, tol=1e-13))
        return restart

    x0, z0 = state(iv)
    X = np.empty((fine.size, 2 * ny))
    Z = np.empty((fine.size, dae.z.numel()))
    stats: dict = {}
    for k, ((i0, i1), w) in enumerate(zip(schedule.segments, schedule.w)):
        f0, f1 = int(rows[i0]), int(rows[i1])
        restart = restart_with(w)
        if k:   # a new hold of the inputs: the state reached, made consistent with it
            x0, z0 = restart(float(fine[f0]), X[f0], Z[f0])
        res = integrate_dae(dae, x0, z0, fine[f0:f1 + 1], np.concatenate([w, p]), reltol=reltol, abstol=abstol,
                            max_num_steps=max_num_steps, n_chunks=n_chunks, options=integrator_options,
                            name=model.name, restart=restart if model.ng else None,
                            algebraic_abstol=algebraic_abstol, oracle=dae_setup.oracle() if compiled else None,
                            reuse=dae_setup.reuse[bool(compiled)])
        X[f0:f1 + 1], Z[f0:f1 + 1] = res.x, res.z
        stats = _add_stats(stats, res.stats)
    stats["input_holds"] = len(schedule.segments)

    X, Z = (X, Z) if fine is grid else (X[rows], Z[rows])
    Y, YD = X[:, :ny], X[:, ny:]
    lam = Z[:, dae.lam_slice]
    extra: dict = {}
    raw: dict = {}
    n = grid.size
    U = schedule.rows(n)
    if project:
        if diagnostics:
            raw = residuals(setup.mapped("residuals", n, lambda: residual_function(model)), Y, YD, grid, p, U)
        pos, vel = (setup.mapped(what, n, lambda i=i: projection_functions(model)[i])
                    for i, what in enumerate(("proj_pos", "proj_vel")))
        proj = project_samples(model, Y, YD, grid, p, U=U, functions=(pos, vel))
        Y, YD = proj.y, proj.yd
        extra = {"projection_iterations": proj.iterations, "projection_max_dy": proj.max_dy,
                 "projection_max_dyd": proj.max_dyd, "projection_converged": proj.converged}
    if not diagnostics:
        nan = np.full(n, np.nan)
        return Trajectory(name=model.name, coordinate_names=model.coordinate_names, t=grid, y=Y, yd=YD, lam=lam,
                          position_residual=nan, velocity_residual=nan, energy=nan, kinetic=nan.copy(),
                          stats={**stats, "newton_init": iv.newton_iterations, **extra},
                          wall_s=time.perf_counter() - start, formulation=formulation.value, projected=project,
                          nonconservative=_nonconservative(setup, schedule))
    if model.ng:
        # From the (projected) samples themselves: IDAS's interpolated multipliers can be far off.
        lam = multipliers(setup.mapped("kkt", n, lambda: multiplier_function(model)), Y, YD, grid, p, U)
    samples = sample(model, setup.mapped("post", n, lambda: post_function(model)), Y, YD, grid, p, U)
    return Trajectory(
        constraint_power=_power(setup, Y, grid, p, lam, U), nonconservative=_nonconservative(setup, schedule),
        name=model.name, coordinate_names=model.coordinate_names, t=grid, y=Y, yd=YD, lam=lam,
        position_residual=samples["g"], velocity_residual=samples["gdot"], energy=samples["energy"],
        kinetic=samples["kinetic"], outputs=_outputs(setup, samples["outputs"], lam, grid, schedule),
        stats={**stats, "newton_init": iv.newton_iterations, **extra},
        wall_s=time.perf_counter() - start, formulation=formulation.value, projected=project,
        **({"position_residual_raw": raw["g"], "velocity_residual_raw": raw["gdot"]} if project else {}),
    )


def _power(setup, Y: np.ndarray, grid: np.ndarray, p: np.ndarray, lam: np.ndarray,
           U: np.ndarray | None = None) -> np.ndarray:
    """The drivers' power at the samples (:func:`~symflex.simulate.sampling.constraint_power`); empty without drivers."""
    model = setup.model
    if not is_rheonomic(model):
        return np.empty(0)
    f = setup.mapped("power", grid.size, lambda: constraint_power_function(model))
    return constraint_power(f, Y, grid, p, lam, U)


def _add_stats(total: dict, stats: Mapping[str, Any]) -> dict:
    """Counters of several integrations (one per hold of the inputs) summed; the last one's step and order."""
    out = dict(stats)
    for key in (*STAT_COUNTERS, "chunks"):
        out[key] = int(total.get(key, 0)) + int(stats.get(key, 0))
    return out


def _nonconservative(setup, schedule: InputSchedule) -> tuple[str, ...]:
    """The model's nonconservative items, and ``"inputs"`` when a load input is non-zero at some hold
    (its work is in no energy; a motion input works through its multiplier, as a driver)."""
    source = setup.source
    items = tuple(setup.model.nonconservative)
    if source.nu:
        R = np.asarray(source.input_rates)
        loads = ~(np.any(R != 0, axis=0) | np.any(R != 0, axis=1))
        if np.any(schedule.w[:, :source.nu][:, loads] != 0):
            items += ("inputs",)
    return items


def _outputs(setup, outputs: Mapping[str, np.ndarray], lam: np.ndarray, grid: np.ndarray,
             schedule: InputSchedule) -> dict:
    """The sampled outputs, the reaction loads (columns of ``lam``, ``"<item>.reaction"``) and the applied
    inputs (``"u.<name>"``, the held values at every output time)."""
    out = dict(outputs)
    for item, rows in setup.model.reactions.items():
        out[f"{item}.reaction"] = lam[:, list(rows)].copy()
    source = setup.source
    if source.nu:
        W = schedule.rows(grid.size)
        applied = np.array([held_values(source, w, grid[j:j + 1])[0] for j, w in enumerate(W)])
        for k, name in enumerate(source.input_names):
            out[f"u.{name}"] = applied[:, k:k + 1]
    return out


def _check_run_memory(model: CasadiModel, integrator: str, n_samples) -> None:
    """Refuse a run whose samples would not fit in memory (see :mod:`symflex.simulate.limits`)."""
    try:
        n = int(n_samples)
    except (TypeError, ValueError, OverflowError):
        return  # _grid reports a malformed n_out
    if n < 2:
        return
    # The integration grid has at most MIN_INTERVALS more times than the output grid.
    check_memory(run_memory_bytes(model, n + MIN_INTERVALS, integrator=integrator), item="n_out",
                 per_sample=sample_bytes(model, integrator=integrator), n_samples=n,
                 what=f"{n} output times of {doubles_per_sample(model, integrator=integrator)} "
                      f"doubles each ({model.ny} coordinates, {model.ng} constraints, {model.np} parameters, "
                      f"{sum(int(v.numel()) for v in model.outputs.values())} sampled outputs) with {integrator}")


_DOPRI5_OPTIONS = ("h0", "hmax", "proj_tol", "proj_maxit", "stop_stiff")
_DOPRI5_TYPES = {"proj_maxit": int, "stop_stiff": bool}


def _simulate_dopri5(setup, iv, grid: np.ndarray, p: np.ndarray, schedule: InputSchedule, start: float, *,
                     reltol: float, abstol: float, max_steps: int, baumgarte: tuple[float, float],
                     options: Mapping[str, Any] | None, project: bool) -> Trajectory:
    """The ``integrator="dopri5"`` branch of :func:`simulate`: one call into the compiled library per hold of
    the inputs (one call without inputs, or with constant ones)."""
    model = setup.model
    options = dict(options or {})
    unknown = sorted(set(options) - set(_DOPRI5_OPTIONS))
    if unknown:
        raise SimulationError(f"unknown dopri5 option(s) {', '.join(map(repr, unknown))}", item="integrator_options",
                              fix=f"use only {', '.join(_DOPRI5_OPTIONS)}")
    lib = setup.explicit()
    ny, n = model.ny, grid.size
    X, LAM = np.empty((n, 2 * ny)), np.zeros((n, model.ng))
    RAW = np.full((n, 2), np.nan)
    totals: dict = {}
    x0 = np.concatenate([iv.y, iv.yd])
    span = float(grid[-1] - grid[0])
    for k, ((i0, i1), w) in enumerate(zip(schedule.segments, schedule.w)):
        if k:   # a new hold of the inputs: the state reached, made consistent with it
            v = setup.explicit_solver().solve(X[i0, :ny], X[i0, ny:], float(grid[i0]), p, u=w, tol=1e-13,
                                              accelerations=False)
            x0 = np.concatenate([v.y, v.yd])
        # the step budget of the run, shared by the holds in proportion to their time
        budget = max(1, int(np.ceil(max_steps * float(grid[i1] - grid[i0]) / span)))
        res = lib.run(x0, grid[i0:i1 + 1], p, u=w, rtol=reltol, atol=abstol, baumgarte=baumgarte,
                      max_steps=budget, project=project,
                      **{k: _DOPRI5_TYPES.get(k, float)(v) for k, v in options.items()})
        X[i0:i1 + 1], LAM[i0:i1 + 1] = res.x, res.lam
        if res.raw is not None:
            RAW[i0:i1 + 1] = res.raw
        for key, value in res.stats.items():
            totals[key] = totals.get(key, 0) + value if key.startswith("n_") else value
        x0 = res.x[-1]
    Y, YD = X[:, :ny], X[:, ny:]
    st = totals
    # The names summary() reads (IDAS's), then dopri5's own counters.
    stats = {"nsteps": st["n_accepted"], "nfevals": st["n_ode"], "nlinsetups": 0, "nniters": 0,
             "netfails": st["n_rejected"], "nncfails": 0, "chunks": len(schedule.segments),
             "newton_init": iv.newton_iterations, "input_holds": len(schedule.segments),
             **{f"dopri5_{k}": v for k, v in st.items() if k not in ("status", "t_fail")},
             "stiff": bool(st["stiff"]), "integrator": "dopri5"}
    U = schedule.rows(n)
    samples = lib.sample(X, grid, p, U)
    raw = project and lib.has_projection
    return Trajectory(
        constraint_power=_power(setup, Y, grid, p, LAM, U), nonconservative=_nonconservative(setup, schedule),
        name=model.name, coordinate_names=model.coordinate_names, t=grid, y=Y, yd=YD, lam=LAM,
        position_residual=samples["g"], velocity_residual=samples["gdot"], energy=samples["energy"],
        kinetic=samples["kinetic"], outputs=_outputs(setup, samples["outputs"], LAM, grid, schedule), stats=stats,
        wall_s=time.perf_counter() - start, formulation="index1", projected=project,
        **({"position_residual_raw": RAW[:, 0].copy(), "velocity_residual_raw": RAW[:, 1].copy()} if raw else {}),
    )


def summary(traj: Trajectory) -> dict:
    """A JSON-ready digest of a trajectory (for ``symflex simulate --json``).

    Returns
    -------
    dict
        ``name, formulation, t_end, n_out, steps, rhs_evals, jac_evals,
        newton_iters, error_test_fails, newton_conv_fails, chunks, wall_s,
        max_constraint_residual, max_velocity_residual,
        max_constraint_residual_raw, max_velocity_residual_raw, projected,
        energy_drift_rel, energy_drift_note, driver_work, driver_work_quadrature,
        final`` where the residuals are those of the (projected, when
        ``projected``) samples and the ``_raw`` ones those of IDAS's
        interpolated samples before the projection; ``energy_drift_rel`` is the
        relative drift of the energy balance :math:`E - E_0 - W` with
        :math:`W` the drivers' work (``driver_work`` at ``t_end``; ``None``
        with ``energy_drift_note`` saying why when dampers or applied forces
        act, see :attr:`Trajectory.energy_drift_rel`); ``final`` maps ``y``
        and ``yd`` to ``{name: value}``, ``lam`` to a list and ``points`` the
        named output points to their last positions.
    """
    s = traj.stats

    def count(key: str) -> int:
        return int(s.get(key, 0) or 0)

    return {
        "name": traj.name,
        "formulation": traj.formulation,
        "t_end": float(traj.t[-1]),
        "n_out": int(traj.t.size),
        "steps": count("nsteps"),
        "rhs_evals": count("nfevals"),
        "jac_evals": count("nlinsetups"),
        "newton_iters": count("nniters"),
        "error_test_fails": count("netfails"),
        "newton_conv_fails": count("nncfails"),
        "chunks": count("chunks"),
        "wall_s": float(traj.wall_s),
        "max_constraint_residual": traj.max_constraint_residual,
        "max_velocity_residual": traj.max_velocity_residual,
        "max_constraint_residual_raw": traj.max_constraint_residual_raw,
        "max_velocity_residual_raw": traj.max_velocity_residual_raw,
        "projected": bool(traj.projected),
        "energy_drift_rel": traj.energy_drift_rel,
        "energy_drift_note": traj.energy_drift_note,
        "driver_work": float(traj.constraint_work[-1]),
        "driver_work_quadrature": traj.constraint_work_quadrature,
        "final": {
            "y": {n: float(v) for n, v in zip(traj.coordinate_names, traj.y[-1])},
            "yd": {n: float(v) for n, v in zip(traj.coordinate_names, traj.yd[-1])},
            "lam": [float(v) for v in traj.lam[-1]],
            "points": {k[:-len(".position")]: [float(v) for v in np.asarray(traj.outputs[k])[-1]]
                       for k in traj.outputs if k.endswith(".position")},
        },
    }
