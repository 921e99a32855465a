r"""The whole integration in compiled C: Dormand-Prince 5(4) over the generated model.

``simulate(..., integrator="dopri5")`` writes the equations of motion as the
first-order system :math:`x = (y, \dot y)`,

.. math::

    \dot x = \begin{bmatrix} \dot y \\ \ddot y \end{bmatrix}, \qquad
    \begin{bmatrix} M & G^T \\ G & 0 \end{bmatrix}
    \begin{bmatrix} \ddot y \\ -\lambda \end{bmatrix} =
    \begin{bmatrix} h \\ -\gamma - 2\alpha\,\dot g - \beta^2 g \end{bmatrix}

(:math:`M \ddot y = h` on a tree; :math:`\gamma`, :math:`\dot g` as in
:class:`~symflex.simulate.constraints.ConstraintKinematics`), generates it
and, on closed loops, one Newton step of the minimum-norm projection in the
kinetic-energy metric and the velocity projection,

.. math::

    \Delta y = -M^{-1}G^T (G M^{-1} G^T)^{-1} g, \qquad
    \Delta \dot y = -M^{-1}G^T (G M^{-1} G^T)^{-1} (G \dot y + g_t),

to C with CasADi (the linear solves are expanded symbolically through
:func:`ldl`, so each function is straight-line code) and compiles it together with the
model-independent integrator ``c/sfx_dopri5.c`` into one shared library. One
``ctypes`` call then runs the whole simulation: the steps, the error control,
the projection of every accepted step and the dense output at the requested
times never leave C.

Why: on models of 5-20 coordinates IDAS's own work and CasADi's callback
layer cost 3-5 us per step against 0.1-0.4 us for the evaluations the step
needs (benchmarks/README.md, part 3). An explicit method needs no Jacobian
and no factorisation. It suits the *non-stiff* models that the mode-count
studies start from (a few modes per body); its step is bounded by the
highest modal frequency, :math:`h \lesssim 3.3/\omega_\text{max}`, so stiff
models (many modes, stiff joints) belong to IDAS. The integrator reports when
its stiffness test fires (``stats["stiff"]``).

The library is cached as the DAE library of :mod:`symflex.simulate.compiled`
(under :func:`~symflex.simulate.compiled.cache_directory`, by the SHA-256 of
the source, checked against its own SHA-256 before it is loaded:
:func:`~symflex.simulate.compiled.cached_library`), and kept loaded per process.
"""

from __future__ import annotations

import ctypes
import hashlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi
import numpy as np

from symflex.atomic import write_files_atomically
from symflex.errors import SimulationError
from symflex.numeric.codegen import compile_shared, fast_helpers, optimisation_flags, render_c
from symflex.simulate.compiled import cache_directory, cached_library
from symflex.simulate.constraints import constraint_kinematics, position_velocity_functions
from symflex.numeric.model import CasadiModel
from symflex.simulate.sampling import flat_sizes, post_flat_function, split_flat

__all__ = ["Dopri5Result", "ExplicitLibrary", "bound_name", "explicit_functions", "explicit_library",
           "integrator_source", "ldl",
           "ldl_solve", "library_functions", "render_export", "render_library"]

#: C symbol prefix of the model functions inside the library.
PREFIX = "sfx_"
#: Work array of the integrator: 14 state vectors (7 stages, state, new state, stage argument, 4 dense-output terms, scratch).
WORK_VECTORS = 14

#: How to name IDAS in a fix: the command-line flag, the model-file key and the Python argument.
USE_IDAS = "--integrator idas ([simulation] integrator = \"idas\"; Python: integrator='idas')"
#: How to name the step limit in a fix.
RAISE_MAX_STEPS = "raise --max-steps ([simulation] max_steps; Python: max_num_steps)"

STATUS_TEXT = {
    1: ("the step limit max_steps was reached", f"{RAISE_MAX_STEPS}, or use {USE_IDAS} if the model is stiff"),
    2: ("step size fell below round-off", "the model is stiff or singular here: use integrator='idas'"),
    3: ("the state became inf or nan", "check the model and the initial values; try integrator='idas'"),
    4: ("the projection onto the constraints did not converge",
        "the mechanism may be near a singular position; try integrator='idas'"),
    5: ("a model function failed", "regenerate the model; report this if it persists"),
    6: ("bad grid or tolerances", "give an increasing grid and positive tolerances"),
    7: ("the model is stiff for an explicit method", f"use {USE_IDAS}"),
}


class _Options(ctypes.Structure):
    _fields_ = [("rtol", ctypes.c_double), ("atol", ctypes.c_double), ("h0", ctypes.c_double),
                ("hmax", ctypes.c_double), ("max_steps", ctypes.c_long), ("project_steps", ctypes.c_int),
                ("project_samples", ctypes.c_int), ("proj_tol", ctypes.c_double), ("proj_maxit", ctypes.c_int),
                ("stop_stiff", ctypes.c_int)]


class _Stats(ctypes.Structure):
    _fields_ = [("n_steps", ctypes.c_long), ("n_accepted", ctypes.c_long), ("n_rejected", ctypes.c_long),
                ("n_ode", ctypes.c_long), ("n_ode_samples", ctypes.c_long), ("n_proj_pos", ctypes.c_long),
                ("n_proj_vel", ctypes.c_long), ("proj_max_iter", ctypes.c_int), ("proj_max_g", ctypes.c_double),
                ("n_stiff", ctypes.c_long), ("stiff", ctypes.c_int), ("stiff_step", ctypes.c_long),
                ("stiff_detected_step", ctypes.c_long), ("t_stiff", ctypes.c_double), ("status", ctypes.c_int),
                ("t_fail", ctypes.c_double), ("h_last", ctypes.c_double)]


def integrator_source() -> dict[str, bytes]:
    """The model-independent integrator: ``{"sfx_dopri5.h": ..., "sfx_dopri5.c": ...}``."""
    folder = resources.files("symflex.simulate") / "c"
    return {name: (folder / name).read_bytes() for name in ("sfx_dopri5.h", "sfx_dopri5.c")}


def ldl(A: casadi.SX) -> tuple[list[list], list]:
    """Symbolic :math:`A = L D L^T` of a symmetric positive definite SX matrix (no pivoting).

    .. math::

        D_j = A_{jj} - \\sum_{k<j} L_{jk}^2 D_k, \\qquad
        L_{ij} = \\Bigl(A_{ij} - \\sum_{k<j} L_{ik} L_{jk} D_k\\Bigr) / D_j \\quad (i > j).

    About :math:`n^3/6` multiplications, against :math:`\\sim 4n^3/3` for the
    QR factorisation that ``casadi.solve`` expands symbolically; structural
    zeros of :math:`A` stay zeros (CasADi folds products with a zero).

    Returns
    -------
    L : list of list of SX
        Unit lower triangle (``L[i][k]`` for ``k < i``).
    dinv : list of SX
        :math:`1 / D_j`.
    """
    n = A.shape[0]
    L = [[casadi.SX(0) for _ in range(n)] for _ in range(n)]
    LD = [[casadi.SX(0) for _ in range(n)] for _ in range(n)]  # L_ik D_k
    dinv = []
    for j in range(n):
        d = A[j, j] - sum((LD[j][k] * L[j][k] for k in range(j)), casadi.SX(0))
        dinv.append(1.0 / d)
        for i in range(j + 1, n):
            a = A[i, j] - sum((L[i][k] * LD[j][k] for k in range(j)), casadi.SX(0))
            LD[i][j] = a
            L[i][j] = a * dinv[j]
    return L, dinv


def ldl_solve(factor: tuple[list[list], list], B: casadi.SX) -> casadi.SX:
    """:math:`A^{-1} B` from :func:`ldl`: forward substitution, scaling by :math:`D^{-1}`, back substitution."""
    L, dinv = factor
    n = len(dinv)
    cols = []
    for c in range(B.shape[1]):
        z = [B[i, c] for i in range(n)]
        for i in range(n):
            z[i] = z[i] - sum((L[i][k] * z[k] for k in range(i)), casadi.SX(0))
        z = [z[i] * dinv[i] for i in range(n)]
        for i in reversed(range(n)):
            z[i] = z[i] - sum((L[k][i] * z[k] for k in range(i + 1, n)), casadi.SX(0))
        cols.append(casadi.vertcat(*z))
    return casadi.horzcat(*cols) if cols else casadi.SX(n, 0)


def explicit_functions(model: CasadiModel, prefix: str = PREFIX) -> list[casadi.Function]:
    """The functions the C integrator calls, as CasADi SX functions.

    The accelerations come from the Schur complement of the KKT system, with
    the symbolic :func:`ldl` of :math:`M` (positive definite) and of
    :math:`S = G M^{-1} G^T` (positive definite while :math:`G` has full row rank):

    .. math::

        a_0 = M^{-1} h, \\quad X = M^{-1} G^T, \\quad
        \\lambda = -S^{-1}(\\gamma + 2\\alpha\\dot g + \\beta^2 g + G a_0), \\quad
        \\ddot y = a_0 + X \\lambda.

    Parameters
    ----------
    model : CasadiModel
        Validated model.
    prefix : str
        Prefix of the function names.

    Returns
    -------
    list of casadi.Function
        ``<prefix>ode(x, t, u, p, ab) -> (xdot, lam)`` with ``ab = (alpha, beta)``
        the Baumgarte rates (unused on a tree, ``lam`` then empty), and on a
        closed loop ``<prefix>proj_pos(y, t, u, p) -> (y_new, max|g(y)|)`` (one
        Newton step) and ``<prefix>proj_vel(y, yd, t, u, p) -> (yd_new, max|gdot|)``; see the
        module docstring for the equations.
    """
    y, yd, t, u, p = model.y, model.yd, model.t, model.u, model.p
    ng = model.ng
    dense = casadi.densify   # the C integrator reads every output as a dense vector (C writes only nonzeros)
    if model.functions and ng == 0:
        return [_called_ode(model, prefix)]
    x = casadi.vertcat(y, yd)
    ab = casadi.SX.sym("ab", 2)
    # M and h at the one state of the right-hand side: from one call of the contractions per
    # stiffened body where the model has them (CasadiModel.fused_mh), the same values
    M_ode, h_ode = model.mass_and_forces()
    mass = ldl(M_ode)
    a0 = ldl_solve(mass, h_ode)
    if ng == 0:
        ode = casadi.Function(f"{prefix}ode", [x, t, u, p, ab], [dense(casadi.vertcat(yd, a0)), casadi.SX(0, 1)],
                              ["x", "t", "u", "p", "ab"], ["xdot", "lam"])
        return [ode]
    kin = constraint_kinematics(model)
    X = ldl_solve(mass, kin.G.T)                       # M^{-1} G^T
    schur = ldl(casadi.mtimes(kin.G, X))               # G M^{-1} G^T
    stab = kin.gamma + 2.0 * ab[0] * kin.gdot + ab[1] ** 2 * kin.g
    lam = -ldl_solve(schur, stab + casadi.mtimes(kin.G, a0))
    ydd = a0 + casadi.mtimes(X, lam)
    ode = casadi.Function(f"{prefix}ode", [x, t, u, p, ab], [dense(casadi.vertcat(yd, ydd)), dense(lam)],
                          ["x", "t", "u", "p", "ab"], ["xdot", "lam"])
    if model.fused_mh is not None:
        # the projections read M at y alone: the model's M, free of the speeds
        X = ldl_solve(ldl(model.M), kin.G.T)
        schur = ldl(casadi.mtimes(kin.G, X))
    # X S^{-1} r: the minimum-norm correction in the kinetic-energy metric.
    pos = casadi.Function(f"{prefix}proj_pos", [y, t, u, p],
                          [dense(y - casadi.mtimes(X, ldl_solve(schur, kin.g))), dense(casadi.norm_inf(kin.g))],
                          ["y", "t", "u", "p"], ["y_new", "g_max"])
    vel = casadi.Function(f"{prefix}proj_vel", [y, yd, t, u, p],
                          [dense(yd - casadi.mtimes(X, ldl_solve(schur, kin.gdot))), dense(casadi.norm_inf(kin.gdot))],
                          ["y", "yd", "t", "u", "p"], ["yd_new", "gdot_max"])
    return [ode, pos, vel]


def _called_ode(model: CasadiModel, prefix: str) -> casadi.Function:
    r"""``<prefix>ode`` of a tree whose ``M``, ``h`` are functions (the recursive assembly): :math:`\ddot y = M^{-1}h`.

    An MX function calling ``<name>_M`` and ``<name>_h`` and solving with CasADi's sparse
    :math:`LDL^T` (``ldl``, generated C): the symbolic :func:`ldl` of a large dense ``M`` would be
    :math:`n_y^3/6` scalar operations of straight-line code (2.6 million at :math:`n_y = 250`).
    """
    ny, n_p = model.ny, model.np
    x, t = casadi.MX.sym("x", 2 * ny), casadi.MX.sym("t")
    u = casadi.MX.sym("u", model.nu)
    p, ab = casadi.MX.sym("p", n_p), casadi.MX.sym("ab", 2)
    y, yd = x[:ny], x[ny:]
    M = model.functions["M"].call([y, t, u, p], False, True)[0]
    h = model.functions["h"].call([y, yd, t, u, p], False, True)[0]
    ydd = casadi.solve(M, h, "ldl")
    return casadi.Function(f"{prefix}ode", [x, t, u, p, ab],
                           [casadi.densify(casadi.vertcat(yd, ydd)), casadi.MX(0, 1)],
                           ["x", "t", "u", "p", "ab"], ["xdot", "lam"])


GLUE_C = """\
/* symflex: Dormand-Prince 5(4) bound to the model '{name}'; generated by symflex, do not edit.
 *
 * {prefix}simulate integrates x = (y, yd), ny = {ny}, from x0 at grid[0] over
 * grid[0 .. n_grid-1] with the inputs u ({nu} values) held; X: n_grid x {nx} (row-major),
 * LAM: n_grid x {nlam}, RAW: n_grid x 2 or NULL;
 * work: {n_work} doubles, w: {sz_w} doubles, iw: {sz_iw} integers (or more).
 * See sfx_dopri5.h for opt and stats. */
#include "sfx_dopri5.h"
#include "{header}"
{wrappers}
int {prefix}simulate(const double* x0, const double* u, const double* p, const double* ab, const double* grid,
                  long n_grid, const sfx_options* opt, double* X, double* LAM, double* RAW, double* work, double* w,
                  sfx_int* iw, sfx_stats* stats) {{
  sfx_model m = {{{ny}, {np}, {nlam}, {ode}, {proj_pos}, {proj_vel}, w, iw, {nu}, u}};
  return sfx_dopri5(&m, x0, u, p, ab, grid, n_grid, opt, X, LAM, RAW, work, stats);
}}
"""

SAMPLE_C = """
/* Residuals, energies and outputs at every sample: OUT row j = {prefix}post(X row j, U row j). */
int {prefix}sample(const double* X, const double* grid, long n_grid, const double* U, const double* p, double* OUT,
                   double* w, sfx_int* iw) {{
  for (long j = 0; j < n_grid; ++j) {{
    const double* arg[{post_arg}] = {{X + j * {nx}, X + j * {nx} + {ny}, grid + j, U + j * {nu}, p}};
    double* res[{post_res}] = {{OUT + j * {nout}}};
    if ({prefix}post(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""

HEADER_C = """\
/* symflex: Dormand-Prince 5(4) bound to the model '{name}'; generated by symflex, do not edit. */
#ifndef {guard}
#define {guard}
#include "sfx_dopri5.h"

#define {up}_SIM_NY {ny}
#define {up}_SIM_NLAM {nlam}
#define {up}_SIM_NP {np}
#define {up}_SIM_NU {nu}
#define {up}_SIM_WORK {n_work}  /* doubles of the integrator's work array */
#define {up}_SIM_SZ_W {sz_w}    /* doubles of the model functions' work array w */
#define {up}_SIM_SZ_IW {sz_iw}   /* integers of iw */

/* Integrate x = (y, yd) from x0 at grid[0] over grid[0 .. n_grid-1], the inputs u held
 * (see {name}_simulate.c). */
int {prefix}simulate(const double* x0, const double* u, const double* p, const double* ab, const double* grid,
                  long n_grid, const sfx_options* opt, double* X, double* LAM, double* RAW, double* work, double* w,
                  sfx_int* iw, sfx_stats* stats);

#endif
"""


WRAPPER_C = """
/* {fn} calls other functions and uses arg[{n_in}..{sz_arg}), res[{n_out}..{sz_res}) as scratch:
 * the integrator passes arrays of {n_in} / {n_out} entries. */
static int {fn}_sfx(const double** arg, double** res, sfx_int* iw, double* w, int mem) {{
  const double* a[{sz_arg}] = {{0}};
  double* r[{sz_res}] = {{0}};
  for (int i = 0; i < {n_in}; ++i) a[i] = arg[i];
  for (int i = 0; i < {n_out}; ++i) r[i] = res[i];
  return {fn}(a, r, iw, w, mem);
}}
"""


def bound_name(f: casadi.Function, wrappers: list[str]) -> str:
    """The C name the integrator calls for ``f``: ``f`` itself, or a wrapper with larger argument arrays.

    A function without calls of other functions (plain SX) reads ``arg``/``res``
    within its inputs and outputs; one with calls (the stiffening
    contractions, :mod:`symflex.numeric.contractions`) needs ``sz_arg`` /
    ``sz_res`` entries.
    """
    if f.sz_arg() <= f.n_in() and f.sz_res() <= f.n_out():
        return f.name()
    wrappers.append(WRAPPER_C.format(fn=f.name(), n_in=f.n_in(), n_out=f.n_out(), sz_arg=f.sz_arg(),
                                     sz_res=f.sz_res()))
    return f"{f.name()}_sfx"


def _glue_fields(model: CasadiModel, prefix: str, functions: list[casadi.Function]) -> dict:
    closed = model.ng > 0
    by_name = {f.name(): f for f in functions}
    wrappers: list[str] = []
    bound = {k: bound_name(by_name[f"{prefix}{k}"], wrappers) if f"{prefix}{k}" in by_name else "NULL"
             for k in ("ode", "proj_pos", "proj_vel")}
    post = by_name.get(f"{prefix}post")
    return dict(name=model.name, prefix=prefix, ny=model.ny, nx=2 * model.ny, np=model.np, nu=model.nu,
                nlam=model.ng,
                n_work=WORK_VECTORS * 2 * model.ny, sz_w=max(f.sz_w() for f in functions),
                sz_iw=max(f.sz_iw() for f in functions), ode=bound["ode"],
                proj_pos=bound["proj_pos"] if closed else "NULL",
                proj_vel=bound["proj_vel"] if closed else "NULL", wrappers="".join(wrappers),
                post_arg=max(5, post.sz_arg()) if post is not None else 5,
                post_res=max(1, post.sz_res()) if post is not None else 1)


def constraint_functions(model: CasadiModel, prefix: str = PREFIX) -> list[casadi.Function]:
    """:func:`~symflex.simulate.constraints.position_velocity_functions` named for the library (none for a tree).

    Compiled into the library so that the assembly of a closed loop at ``t0``
    calls them through ``ctypes``.
    """
    return list(position_velocity_functions(model, prefix)) if model.ng else []


def library_functions(model: CasadiModel, prefix: str = PREFIX) -> list[casadi.Function]:
    """The functions of the in-process library: :func:`explicit_functions`, the flattened output function
    ``<prefix>post`` and :func:`constraint_functions`."""
    return [*explicit_functions(model, prefix), post_flat_function(model, f"{prefix}post"),
            *constraint_functions(model, prefix)]


def render_library(model: CasadiModel, fns: list[casadi.Function], prefix: str = PREFIX) -> dict[str, bytes]:
    """The C files of the in-process library of ``fns`` (:func:`library_functions`).

    ``sfx_funcs.c/.h`` (the model functions and the flattened output function
    ``sfx_post``), the integrator, the glue ``sfx_simulate.c`` (with
    ``sfx_sample``, the output loop) and ``sfx_unity.c``, the one translation
    unit that is compiled.
    """
    stem = f"{prefix}funcs"
    files = {k: v for k, v in render_c(fns, name=stem).items() if k.endswith((".c", ".h"))}
    files.update(integrator_source())
    fields = _glue_fields(model, prefix, fns)
    post = next(f for f in fns if f.name() == f"{prefix}post")
    glue = GLUE_C.format(header=f"{stem}.h", **fields) + SAMPLE_C.format(nout=post.nnz_out(0), **fields)
    files[f"{prefix}simulate.c"] = glue.encode()
    files[f"{prefix}unity.c"] = "".join(f'#include "{f}"\n' for f in (f"{stem}.c", "sfx_dopri5.c",
                                                                     f"{prefix}simulate.c")).encode()
    return files


def render_export(model: CasadiModel) -> dict[str, bytes]:
    """The integrator files ``symflex generate`` writes next to the model's C code.

    ``<name>_sim.c/.h`` (``<name>_ode`` and, on closed loops,
    ``<name>_proj_pos``, ``<name>_proj_vel``), ``<name>_simulate.c/.h`` (the
    bound integrator ``<name>_simulate`` and its sizes) and the
    model-independent ``sfx_dopri5.c/.h``. Build:
    ``gcc -O2 main.c <name>_simulate.c <name>_sim.c sfx_dopri5.c -lm``.
    """
    name = model.name
    prefix = f"{name}_"
    fns = explicit_functions(model, prefix)
    files = render_c(fns, name=f"{name}_sim")
    files.update(integrator_source())
    fields = _glue_fields(model, prefix, fns)
    files[f"{name}_simulate.c"] = GLUE_C.format(header=f"{name}_sim.h", **fields).encode()
    files[f"{name}_simulate.h"] = HEADER_C.format(guard=f"{name.upper()}_SIMULATE_H", up=name.upper(),
                                                  **fields).encode()
    return files


@dataclass(frozen=True)
class Dopri5Result:
    """The raw output of one C run.

    Attributes
    ----------
    x : numpy.ndarray
        States at the grid times, shape ``(n, 2 ny)``.
    lam : numpy.ndarray
        Multipliers at the grid times, shape ``(n, ng)``.
    stats : dict
        The integrator's counters (see ``sfx_stats`` in ``sfx_dopri5.h``).
    raw : numpy.ndarray or None
        With sample projection, shape ``(n, 2)``: :math:`\\max|g|` of every
        sample before its projection and :math:`\\max|G\\dot y + g_t|` before
        its velocity step.
    """

    x: np.ndarray
    lam: np.ndarray
    stats: dict
    raw: np.ndarray | None = None


class ExplicitLibrary:
    """A loaded integrator library of one model."""

    def __init__(self, so_path: Path, model: CasadiModel, functions: list[casadi.Function]):
        self.so_path = so_path
        self.ny, self.np, self.ng = model.ny, model.np, model.ng
        self.has_projection = model.ng > 0
        self._model = model
        self._functions = {f.name(): f for f in functions}
        self._sizes = flat_sizes(model)
        self._lib = ctypes.CDLL(str(so_path))
        self._run = getattr(self._lib, f"{PREFIX}simulate")
        # Declared signatures: arrays go in as plain addresses (``ndarray.ctypes.data``), which costs
        # ~1 us per argument less than ``data_as`` casts (a tenth of a short run's Python side).
        vp, lg, ref = ctypes.c_void_p, ctypes.c_long, ctypes.POINTER
        self._run.restype = ctypes.c_int
        self._run.argtypes = [vp, vp, vp, vp, vp, lg, ref(_Options), vp, vp, vp, vp, vp, vp, ref(_Stats)]
        self._sample = getattr(self._lib, f"{PREFIX}sample")
        self._sample.restype = ctypes.c_int
        self._sample.argtypes = [vp, vp, lg, vp, vp, vp, vp, vp]
        self.nu = model.nu
        self._u_start = np.asarray(model.input_start, dtype=float)
        # Work arrays sized for the largest of the model's functions; reused across calls
        # (this object is not for concurrent use from several threads).
        self._w = np.zeros(max(f.sz_w() for f in functions) + 16)
        self._iw = np.zeros(max(f.sz_iw() for f in functions) + 16, dtype=np.int64)
        self._work = np.zeros(WORK_VECTORS * 2 * self.ny)

    def constraint_evaluators(self):
        """``(pos, vel)``: the compiled ``(g, G)`` and ``(gdot, G)`` as callables ``(y, yd, t, u, p) -> [a, b]``.

        For :meth:`symflex.simulate.initial.ConsistencySolver.with_evaluators`;
        ``None`` for a tree. ``G`` comes back as an ``(ng, ny)`` array, ``g``
        and ``gdot`` as ``(ng, 1)``, as from the CasADi functions.
        """
        if not self.has_projection:
            return None
        return tuple(self._caller(f"{PREFIX}{name}", ((self.ng, 1), (self.ng, self.ny))) for name in ("pos", "vel"))

    def _caller(self, name: str, shapes: tuple[tuple[int, int], ...]):
        """A Python callable of the generated function ``name`` with inputs ``(y, yd, t, u, p)``."""
        fn = getattr(self._lib, name)
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        f = self._functions[name]
        # sz_arg / sz_res entries: a function with calls uses the ones past its inputs as scratch
        arg, res = (ctypes.c_void_p * max(5, f.sz_arg()))(), (ctypes.c_void_p * max(len(shapes), f.sz_res()))()
        t_buf = np.zeros(1)
        # Column-major buffers: CasADi writes dense outputs column by column.
        outs = [np.zeros(shape, order="F") for shape in shapes]
        for i, o in enumerate(outs):
            res[i] = o.ctypes.data

        def call(y, yd, t, u, p):
            y, yd, u, p = (np.ascontiguousarray(v, dtype=float).reshape(-1) for v in (y, yd, u, p))
            t_buf[0] = float(t)
            arg[0], arg[1], arg[2] = y.ctypes.data, yd.ctypes.data, t_buf.ctypes.data
            arg[3], arg[4] = u.ctypes.data, p.ctypes.data
            if fn(arg, res, self._iw.ctypes.data, self._w.ctypes.data, 0):
                raise SimulationError(f"the compiled {name} failed", item="integrator",
                                      fix="regenerate the model; report this if it persists")
            return [o.copy(order="F") for o in outs]

        return call

    def run(self, x0: np.ndarray, grid: np.ndarray, p: np.ndarray, *, u: np.ndarray | None = None, rtol: float,
            atol: float,
            baumgarte: tuple[float, float] = (10.0, 10.0), max_steps: int = 10**7, h0: float = 0.0,
            hmax: float = 0.0, project: bool = True, proj_tol: float = 1e-12, proj_maxit: int = 8,
            stop_stiff: bool = True) -> Dopri5Result:
        r"""Integrate from ``x0`` at ``grid[0]`` over ``grid``, the inputs ``u`` held (default ``input_start``).

        ``stop_stiff``: stop as soon as the stiffness test detects stiffness
        (Hairer's DOPRI5 does the same): on a stiff model the step stays at the
        stability boundary :math:`h|\lambda| \approx 3.3` whatever the
        tolerance, and the run would only end at ``max_steps`` (measured on a
        two-mass chain with a 1e8 N/m spring over 100 s: 1.39e6 steps where IDAS
        takes 385; stopped, dopri5 ends at step 51, 47 after the first firing).

        Raises
        ------
        SimulationError
            On any failure of the integrator, with its time and the fix.
        """
        c = np.ascontiguousarray
        x0 = c(np.asarray(x0, dtype=float).reshape(-1))
        grid = c(np.asarray(grid, dtype=float).reshape(-1))
        p = c(np.asarray(p, dtype=float).reshape(-1))
        u = c(np.asarray(self._u_start if u is None else u, dtype=float).reshape(-1))
        u_buf = u if u.size else np.zeros(1)   # a valid address also for nu = 0
        ab = c(np.asarray(baumgarte, dtype=float).reshape(2))
        X = np.empty((grid.size, 2 * self.ny))
        LAM = np.zeros((grid.size, self.ng))
        RAW = np.full((grid.size, 2), np.nan)
        opt = _Options(float(rtol), float(atol), float(h0), float(hmax), int(max_steps), int(project),
                       int(project), float(proj_tol), int(proj_maxit), int(bool(stop_stiff)))
        st = _Stats()
        status = self._run(x0.ctypes.data, u_buf.ctypes.data, p.ctypes.data, ab.ctypes.data, grid.ctypes.data,
                           grid.size,
                           ctypes.byref(opt), X.ctypes.data, LAM.ctypes.data, RAW.ctypes.data, self._work.ctypes.data,
                           self._w.ctypes.data, self._iw.ctypes.data, ctypes.byref(st))
        stats = {name: getattr(st, name) for name, _ in _Stats._fields_}
        if status == 3 and st.n_steps == 0:
            raise SimulationError(f"the accelerations at t0={grid[0]:g} are not finite: M or G M^-1 G^T is "
                                  "singular there", item="integrator",
                                  fix="remove redundant constraints, check that M is positive definite, "
                                      "or start away from a singular configuration")
        if status == 7:
            raise SimulationError(
                f"dopri5 stopped at t={st.t_fail:.9g}: the model is stiff for an explicit method (its stiffness "
                f"test h|lambda| > 3.25 fired on 15 steps from step {st.stiff_step}; stopped at step "
                f"{st.n_steps}, step size {st.h_last:.3g} s, bounded by stability, not accuracy)",
                item="integrator", fix=STATUS_TEXT[7][1])
        if status:
            what, fix = STATUS_TEXT.get(status, (f"status {status}", "report this"))
            if status == 1:
                what += f" (max_steps = {int(max_steps)} over the run)"
            stiff = "; its stiffness test had fired: the model is stiff for an explicit method" if st.stiff else ""
            raise SimulationError(f"dopri5 stopped at t={st.t_fail:.9g}: {what} "
                                  f"({st.n_steps} steps, last step {st.h_last:.3g} s{stiff})", item="integrator",
                                  fix=fix)
        return Dopri5Result(X, LAM, stats, RAW if project and self.has_projection else None)

    def sample(self, X: np.ndarray, grid: np.ndarray, p: np.ndarray, U: np.ndarray | None = None) -> dict:
        """Residuals, energies and outputs at the rows of ``X`` (as :func:`symflex.simulate.sampling.sample`),
        ``U`` the inputs of every row (default ``input_start`` at all)."""
        X = np.ascontiguousarray(X, dtype=float)
        grid = np.ascontiguousarray(grid, dtype=float).reshape(-1)
        p = np.ascontiguousarray(p, dtype=float).reshape(-1)
        U = np.tile(self._u_start, (grid.size, 1)) if U is None else np.asarray(U, dtype=float)
        U = np.ascontiguousarray(U.reshape(grid.size, self.nu)) if self.nu else np.zeros(1)
        out = np.empty((grid.size, sum(self._sizes)))
        if self._sample(X.ctypes.data, grid.ctypes.data, grid.size, U.ctypes.data, p.ctypes.data, out.ctypes.data,
                        self._w.ctypes.data, self._iw.ctypes.data):
            raise SimulationError("the compiled output function failed", item="integrator",
                                  fix="regenerate the model; report this if it persists")
        return split_flat(self._model, out, self._sizes)


# Loaded libraries of this process, keyed by the serialized model functions.
_LOADED: dict[str, ExplicitLibrary] = {}


def explicit_library(model: CasadiModel, cache: Path | None = None,
                     flags: tuple[str, ...] | None = None) -> ExplicitLibrary:
    """The compiled integrator library of ``model`` (built once per machine, loaded once per process).

    Parameters
    ----------
    model : CasadiModel
        Validated model.
    cache : Path, optional
        Directory of the libraries (default :func:`~symflex.simulate.compiled.cache_directory`).
    flags : tuple of str, optional
        gcc flags; default ``optimisation_flags(model functions' C) + ("-fPIC", "-shared")``, the
        level chosen from the longest generated function as for every compiled source
        (:func:`symflex.numeric.codegen.optimisation_flags`).
    """
    fns = library_functions(model)
    folder_root = cache or cache_directory()
    # The default flags are a function of the source, hence of the functions: "auto" is a complete key.
    key = hashlib.sha256("\0".join([f.serialize() for f in fns] + ["auto" if flags is None else " ".join(flags),
                                                                    str(folder_root)]).encode()).hexdigest()
    if key in _LOADED:
        return _LOADED[key]
    files = render_library(model, fns)
    if flags is None:
        flags = (*optimisation_flags(files[f"{PREFIX}funcs.c"]), "-fPIC", "-shared")
    files[f"{PREFIX}funcs.c"] = fast_helpers(files[f"{PREFIX}funcs.c"])
    digest = hashlib.sha256(b"\0".join(files[k] for k in sorted(files)) + " ".join(flags).encode()).hexdigest()[:20]
    folder = folder_root / f"dopri5-{digest}"
    so_path = folder / f"{PREFIX}simulate.so"

    def build() -> None:
        write_files_atomically({folder / k: v for k, v in files.items()})
        compile_shared(folder / f"{PREFIX}unity.c", so_path, flags)

    # checksummed: a truncated library would be mapped past its end and end the process (SIGBUS)
    _LOADED[key] = cached_library(so_path, build, lambda path: ExplicitLibrary(path, model, fns))
    return _LOADED[key]
