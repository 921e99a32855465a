r"""The foreshortening contractions of a stiffened beam as CasADi functions of dense matrix products.

For ``Contractions.CALLED`` the sympy equations hold placeholders
(:class:`symflex.eom.stiffening.ContractionCall`); here they get their
values from calls of functions of the coordinates and of the speeds per body,

.. math::

    \eta \mapsto (C(\eta,\eta), D(\eta,\eta), P_x, F, F\eta, W_2, V_4, \partial V_4/\partial\eta,
    G_1\eta, G_2\eta, W_0, W_1),
    \qquad
    (\eta, \dot\eta) \mapsto (C(\dot\eta,\eta), C(\dot\eta,\dot\eta), D(\dot\eta,\eta), E\eta,
    \dot\eta^TF\eta/2, \dot W_0, \dot W_1, \dot\eta^TG_1\dot\eta)

(the notation of :mod:`symflex.eom.stiffening`; separate functions so that
``M``, the potential and the constraints do not depend on the speeds through a
call, which for CasADi depends on all its inputs; the list of functions below). With
the stacked factors :math:`\mathcal B = [B_1; \dots; B_R]` ((R n) x n),
:math:`H_\alpha` (n x R, :math:`H_\alpha[k,\rho] = H[\alpha,k,\rho]`) and
:math:`\beta = [B_1\eta, \dots, B_R\eta]` (n x R):

.. math::

    s = \beta^T\eta,\quad d_\rho = \dot\eta^T B_\rho\dot\eta,\quad
    P_\alpha = H_\alpha\beta^T = \textstyle\sum_m G_{3,\alpha\cdot\cdot m}\eta_m,\\
    C(\cdot)_{\alpha\cdot} = (P_\alpha\eta, P_\alpha\dot\eta, H_\alpha d),\quad
    D(a,\eta)_{\alpha\cdot} = \beta H_\alpha^T a = P_\alpha^T a,\quad P_x = P_0,\\
    F = \beta\beta^T,\quad F\eta = \beta s,\quad E\eta = \beta d,\quad
    W_2 = s^Ts/4,\quad \dot\eta^TF\eta/2 = \dot\eta^T(\beta s)/2

(:math:`G_3 = \sum_\rho H_\rho\otimes B_\rho`, a constant: every :math:`P_\alpha` from one product
:math:`G_3\eta`, :func:`_third_order_terms`), and with the curvature factors
:math:`\gamma = [C_1\eta, \dots]`, :math:`t = \gamma^T\eta`:
:math:`V_4 = \tfrac12\sum\sigma_\rho t_\rho^2`, :math:`\partial V_4/\partial\eta = 2\gamma(\sigma\circ t)`
(for few modes :math:`F`, :math:`V_4` and its gradient as quadratic forms on the pair products
:math:`\eta_k\eta_l`, :func:`_pair_form_matrices`)

The functions are built in MX with the factors as constants (:math:`G_1,
G_2` from :math:`q`, a consecutive slice of ``p``), so the
generated C evaluates each product as a loop over dense arrays
(``casadi_mtimes``) and holds the factors once as static data: the code's
size does not depend on the mode count, and the derivatives (the Jacobians
IDAS and the index reduction need) are functions of the same kind.

:math:`\beta` (the largest product, :math:`R n^2` multiply-adds) is computed
inside each function that needs it: ``<name>_fs_pos(eta, q)``,
``<name>_fs_vel(eta, etad, q)``, ``<name>_fs_F(eta)`` (the dense :math:`F =
\beta\beta^T`, only where ``M`` itself is formed: energy, initial values,
projections) and ``<name>_fs_node(eta, q)`` (the joint nodes' :math:`G(x_p)\eta` and
:math:`\eta^TG(x_p)\eta`: a closed loop's constraints read only those, and a
call computes all its outputs) give ``M``, ``h``, ``g`` and the energy
(:func:`define_calls`). Where ``M`` and ``h`` are formed at the same state (the dopri5
right-hand side) one call ``<name>_fs_mh(eta, etad, q)`` gives them all, ``F`` too, from one
:math:`\beta` and one :math:`\gamma` (:func:`define_fused_calls`; 5 + 2 static modes of the
stiffened double pendulum: the 1 s dopri5 run 0.105 -> 0.081 s).
The DAE residual :math:`M a - h` makes one call,
``<name>_fs_res(eta, etad, a, q)``: everything ``h`` needs and :math:`F a =
\beta(\beta^T a)` (:math:`2nR` instead of the :math:`R n^2` of :math:`F`),
:math:`\beta` computed once (:func:`define_residual_calls`,
:func:`low_rank_mass_product`). :math:`\beta` is never passed between calls:
in the SX graph its :math:`nR` entries and their derivatives would be scalar
code of the DAE's Jacobian.
Within a function, the products with one matrix are one product with the
vectors side by side (:math:`\beta\,[s, d, c]`, :math:`[\eta, a]^T\beta`), and
the products with one vector one product with the matrices stacked
(:math:`[H_x; H_y]\,d`, :math:`[G_1; G_2; G(x_p)]\,[\eta, \dot\eta]`): fewer,
larger calls of the product helper, :math:`\beta^T` never copied out; every
entry is summed in the order of its own matrix-vector product, so the values are
those of separate products bit for bit.
``inline=True`` expands the calls into the caller's SX graph instead
(scalar code, for comparison).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from symflex.eom.stiffening import ContractionCall
from symflex.errors import ModelError

__all__ = ["POSITION_OUTPUTS", "VELOCITY_OUTPUTS", "LowRankMass", "contraction_functions", "define_calls",
           "define_fused_calls", "define_residual_calls", "low_rank_mass_product", "output_names"]

#: Largest factor product (R n^2 multiply-adds) whose calls are inlined into the SX graph by default.
#: Measured on the stiffened double pendulum, 1 s, called / inlined (same run, load 12-15; CPU s):
#: n = 2 (R n^2 = 12): VM 0.045 / 0.020, compiled 0.018 / 0.014, C 134 / 108 kB;
#: n = 3 (54): VM 0.086 / 0.050, compiled 0.032 / 0.024, C 180 / 225 kB;
#: n = 4 (160): VM 0.143 / 0.126, compiled 0.057 / 0.042, C 250 / 526 kB, build + gcc 2.3 / 3.5 s;
#: n = 6 (324): VM 0.34 / 0.63, compiled 0.14 / 0.15, C 445 kB / 1.5 MB, build + gcc 4.6 / 17.6 s.
#: CasADi's virtual machine (IDAS without ``compiled``) pays a per-call overhead that dominates
#: tiny products; from 4 modes on the inlined code costs more than it saves. Up to 3 modes are inlined.
INLINE_UP_TO = 60

#: Outputs that depend on the coordinates only (the mass matrix and the potential use only these).
POSITION_OUTPUTS = ("C_ee", "D_ee", "Px", "F", "Feta", "W2", "V4", "dV4", "G1eta", "G2eta", "W0", "W1")
#: Outputs that depend on the speeds too.
VELOCITY_OUTPUTS = ("C_de", "C_dd", "D_de", "Eeta", "wdw", "W0d", "W1d", "G1dd")


def _unpack(entries: list, index: dict, q: ca.MX, shape: tuple[int, int]) -> ca.MX:
    """Dense MX matrix (column-major ``entries``) of the packed parameters ``q`` and numbers.

    A gather of ``q`` (:func:`_picks`: an MX index op, or in ``fs_mh`` a small SX function; a sparse
    selection matrix times ``q`` cost 8 % of a stiffened 12-mode run) picks each symbol's entry, and
    numbers (baked parameters) are constants of the gather.
    """
    picks, const = [], np.zeros(len(entries))
    for i, e in enumerate(entries):
        if isinstance(e, sp.Symbol):
            if e not in index:
                raise ModelError(f"entry {e} is not among the packed parameters", item=str(e),
                                 fix="register G1 and G2 consecutively (StiffeningSymbols.build)")
            picks.append(index[e])
        elif e.is_Number:
            const[i] = float(e)
            picks.append(q.numel())             # the appended 0
        else:
            raise ModelError(f"entry {e} is neither a parameter nor a number", item=str(e),
                             fix="G1, G2 entries are parameters, numbers or 0")
    if not q.numel():
        return ca.reshape(ca.MX(ca.DM(const)), *shape)
    # numbers (index -1) as constants of the picking function: no copy of q with an appended 0
    index = [j if j < q.numel() else -1 for j in picks]
    return ca.reshape(_picks(q, index, const=const), *shape)


#: Whether the gathers are calls of small SX functions (:func:`_scalar_glue`) or MX index ops.
_GLUE = {"scalar": False}


@contextmanager
def _scalar_glue():
    """Build the gathers of :func:`_picks`, :func:`_pair_picks`, :func:`_select` as calls of small SX
    functions within the block (for ``<name>_fs_mh``, the dopri5 right-hand side).

    Only there: the functions IDAS and the index reduction differentiate keep the MX gathers, whose
    derivatives are gathers too; the SX calls' derivatives are calls of derivative functions, which
    made the 12-mode stiffened IDAS run 1.86x -> 2.15x the linear one (same process, alternating).
    """
    before = _GLUE["scalar"]
    _GLUE["scalar"] = True
    try:
        yield
    finally:
        _GLUE["scalar"] = before


def _appended_zero(x: ca.MX, index) -> tuple[ca.MX, list]:
    """``x`` with a 0 appended where some index is -1 (those indices pointing at it), for an MX gather."""
    if min(index, default=0) >= 0:
        return x, list(index)
    return ca.vertcat(x, ca.MX.zeros(1)), [j if j >= 0 else x.shape[0] for j in index]


def _picks(x: ca.MX, index, weight=None, const=None) -> ca.MX:
    r"""The vector :math:`v_i = w_i\,x_{j_i} + c_i` (``index`` :math:`j`, ``weight`` :math:`w`, ``const``
    :math:`c`; :math:`j_i = -1`: :math:`v_i = c_i`) as a call of a small SX function: straight-line loads
    and stores in the generated C.

    An MX gather (``x[index]``) is a loop over a constant index list (~6 instructions per entry, and
    a copy of ``x`` with an appended 0 where some entry is a number); the SX function's code is one
    load and one store per entry (5 + 2 static modes: the gathers and output assembly of ``fs_mh``
    4.3k -> ~1.9k instructions per call). Outside :func:`_scalar_glue` the MX gather (an appended 0
    for the -1 entries). The values are the same bit for bit (a weight is 1 or 2, a constant is
    added only where no entry of ``x`` is).
    """
    if not _GLUE["scalar"]:
        xz, idx = _appended_zero(x, index)
        out = xz[idx]
        if weight is not None and np.any(np.asarray(weight) != 1):
            out = out * ca.DM(np.asarray(weight, float))
        if const is not None and np.any(np.asarray(const) != 0):
            out = out + ca.DM(np.asarray(const, float))
        return out
    xs = ca.SX.sym("x", x.shape[0])
    entries = []
    for i, j in enumerate(index):
        c = 0.0 if const is None else float(const[i])
        if j < 0:
            entries.append(ca.SX(c))
            continue
        e = xs[j] if weight is None or weight[i] == 1 else weight[i] * xs[j]
        entries.append(e + c if c else e)
    f = ca.Function("picks", [xs], [ca.densify(ca.vertcat(*entries))])
    return f(x)


def _pair_picks(vectors: list, pairs: list) -> list:
    r"""The products :math:`(v_k v_l)_{(k, l) \in P}` of every :math:`v` in ``vectors`` with its list of pairs
    :math:`P` in ``pairs``, from one call of a small SX function (straight-line code; the MX form was two
    gathers and a product per vector)."""
    if not _GLUE["scalar"]:
        return [v[[k for k, _ in P]] * v[[l for _, l in P]] for v, P in zip(vectors, pairs)]
    xs = [ca.SX.sym(f"v{i}", v.shape[0]) for i, v in enumerate(vectors)]
    f = ca.Function("pair_products", xs, [ca.vertcat(*[x[k] * x[l] for k, l in P]) for x, P in zip(xs, pairs)])
    return list(f.call(list(vectors)))


def _support(A: np.ndarray) -> tuple[list[int], list[int]]:
    """The rows and the columns of ``A`` with a nonzero entry.

    The factors' constant matrices hold whole zero rows and columns (a static axial mode enters no
    :math:`B_\rho`: 5 + 2 static modes, 12 of the 56 rows and 5 of the 28 columns of the pair forms);
    a product on the nonzero block sums the same nonzero terms in the same order (the dropped ones
    are exact zeros), so its values are those of the full product.
    """
    A = np.asarray(A)
    return np.flatnonzero(np.any(A != 0, axis=1)).tolist(), np.flatnonzero(np.any(A != 0, axis=0)).tolist()


def upper_triangle(n: int) -> tuple[list[int], list[int]]:
    """Row and column indices ``(k, l)``, ``k <= l``, column by column."""
    K = [k for l in range(n) for k in range(l + 1)]
    L = [l for l in range(n) for k in range(l + 1)]
    return K, L


def _stacked(factors: np.ndarray) -> ca.DM:
    r""":math:`[B_1; \dots; B_R]` ((R n) x n) of factors (R, n, n)."""
    R, n, _ = factors.shape
    return ca.DM(np.ascontiguousarray(factors).reshape(R * n, n))


def output_names(call: ContractionCall) -> tuple[list[str], list[str]]:
    """Outputs of the position and the speed function: the fixed ones and those of every joint node.

    ``F`` is among the position outputs by what it depends on, but ``<name>_fs_F`` computes it
    (:func:`contraction_functions`).
    """
    nodes = range(len(call.nodes))
    return ([*POSITION_OUTPUTS, *(f"N{i}_{k}" for i in nodes for k in ("eta", "ee"))],
            [*VELOCITY_OUTPUTS, *(f"N{i}_dd" for i in nodes)])


@dataclass(frozen=True)
class ContractionFunctions:
    """The MX functions of one body (module docstring); ``pos_names`` lacks ``F`` (``fs_F``'s) and the
    joint nodes' values (``fs_node``'s, ``node_names``)."""

    pos: ca.Function        # (eta, q) -> pos_names
    vel: ca.Function        # (eta, etad, q) -> vel_names
    F: ca.Function          # eta -> upper triangle of beta beta^T
    res: ca.Function        # (eta, etad, a, q) -> (*pos_names, *vel_names, *node_names, F a)
    node: ca.Function       # (eta, q) -> node_names: G(x_p) eta, eta^T G(x_p) eta
    mh: ca.Function         # (eta, etad, q) -> (*pos_names, *vel_names, *node_names, F)
    pos_names: tuple
    vel_names: tuple
    node_names: tuple


def _columns(matrix: ca.MX, count: int) -> list[ca.MX]:
    """The ``count`` columns of ``matrix`` (n x count) as vectors."""
    return [matrix[:, j] for j in range(count)]


def _times_vectors(matrix, vectors: list) -> list[ca.MX]:
    r""":math:`A v_1, \dots, A v_k` as the columns of one product :math:`A [v_1, \dots, v_k]`.

    One pass over :math:`A` (a factor or :math:`\beta`) instead of one per vector; each column of
    the product is summed in the order of its own matrix-vector product, so the values are the
    same bit for bit.
    """
    return _columns(ca.mtimes(matrix, ca.horzcat(*vectors)), len(vectors))


def _transposed_times_vectors(matrix: ca.MX, vectors: list) -> list[ca.MX]:
    r""":math:`A^T v_1, \dots, A^T v_k` as the rows of :math:`[v_1, \dots, v_k]^T A`.

    :math:`A^T` itself would be a transposed copy of all of :math:`A` (n R entries of
    :math:`\beta`) at every use, CasADi's MX sharing no equal transposes; the product with
    :math:`A` as stored sums each entry in the same order as :math:`A^T v` would.
    """
    rows = ca.mtimes(ca.horzcat(*vectors).T, matrix)
    return [rows[i, :].T for i in range(len(vectors))]


def _select(sources: list, picks: list) -> ca.MX:
    """The vector of the entries ``picks[i] = (s, j)``: entry ``j`` (column-major) of the dense matrix
    ``sources[s]`` (``None``: 0), as a call of a small SX function (straight-line loads and stores in C; as MX ops
    these were slices, a ``horzcat`` and a transpose per matrix)."""
    if not _GLUE["scalar"]:
        offsets = np.cumsum([0, *[src.numel() for src in sources]]).tolist()
        flat = [-1 if p is None else offsets[p[0]] + p[1] for p in picks]
        whole = sources[0] if len(sources) == 1 else ca.vertcat(*[ca.vec(src) for src in sources])
        xz, idx = _appended_zero(ca.vec(whole), flat)
        return xz[idx]
    xs = [ca.SX.sym(f"x{i}", *src.shape) for i, src in enumerate(sources)]
    f = ca.Function("select", xs, [ca.densify(ca.vertcat(*[ca.SX(0.0) if p is None else ca.vec(xs[p[0]])[p[1]]
                                                         for p in picks]))])
    return f.call(list(sources))[0]


def _rows_matrix(rows, n: int, sources: list, where) -> ca.MX:
    """3 x n matrix with the rows ``a`` in ``rows`` (ascending) and structural zeros elsewhere; entry
    ``(a, k)`` is entry ``where(i, k)`` of :func:`_select`'s ``sources`` (``a = rows[i]``).

    Built on its sparsity pattern from the nonzeros in column-major order, picked in that order
    out of the products as computed (no slices of them, no transposes).
    """
    if not rows:
        return ca.MX(3, n)
    pattern = ca.Sparsity.triplet(3, n, [a for _ in range(n) for a in rows], [k for k in range(n) for _ in rows])
    return ca.MX(pattern, _select(sources, [where(i, k) for k in range(n) for i in range(len(rows))]))


def _contraction_values(call: ContractionCall, eta: ca.MX, q: ca.MX, etad: ca.MX | None = None,
                        acc: ca.MX | None = None, mass: bool = False) -> dict:
    """Every contraction value of the module docstring that ``eta`` (and ``etad``, ``acc``) give.

    Keys: the names of :func:`output_names` (``F`` only with ``mass``) and ``Fa`` with ``acc``; the
    speed terms only with ``etad`` (:func:`_factor_terms`, :func:`_curvature_terms`,
    :func:`_parameter_terms`; the quadratic forms on the pair products in one product,
    :func:`_pair_forms`).
    """
    n = call.eta.shape[0]
    pair = _pair_forms(call.numbers, n, eta, mass)
    return {**_factor_terms(call.numbers, call.rows, n, eta, etad, acc, mass, pair.get("F")),
            **_curvature_terms(call.numbers, n, eta, pair), **_parameter_terms(call, q, eta, etad)}


def _factor_terms(num, rows, n: int, eta: ca.MX, etad: ca.MX | None, acc: ca.MX | None,
                  mass: bool = False, F: ca.MX | None = None) -> dict:
    r"""The terms of the factors :math:`B_\rho`, :math:`H_\alpha`:

    .. math::

        \beta = [B_1\eta, \dots, B_R\eta],\quad (s, c) = \beta^T(\eta, a),\quad
        d_\rho = \dot\eta^T B_\rho\dot\eta,\quad
        P_\alpha = H_\alpha\beta^T = \textstyle\sum_m G_{3,\alpha\cdot\cdot m}\,\eta_m,\\
        (C(\eta,\eta), C(\dot\eta,\eta))_{\alpha\cdot} = P_\alpha(\eta, \dot\eta),\quad
        (D(\eta,\eta), D(\dot\eta,\eta))_{\alpha\cdot} = P_\alpha^T(\eta, \dot\eta),\quad
        C(\dot\eta,\dot\eta)_{\alpha\cdot} = H_\alpha d,\\
        (F\eta, E\eta, F a) = \beta\,(s, d, c),\quad P_x = P_0,\quad
        \dot\eta^TF\eta/2 = \dot\eta^T(F\eta)/2,

    with :math:`G_3 = \sum_\rho H_\rho\otimes B_\rho` ((m n^2) x n for the m rows, a constant):
    all :math:`P_\alpha` are one product :math:`G_3\eta` of :math:`m n^3` multiply-adds, where
    :math:`H_x\beta^T` alone was :math:`R n^2` and every :math:`C`, :math:`D` a further
    product with :math:`H_\alpha` or :math:`\beta` (:math:`R \ge n`; 5 + 2 static modes,
    :math:`R = 20`: 7.6k -> 6.0k multiply-adds per ``fs_mh`` call).
    Products with the same matrix are one product with the vectors side by side
    (:func:`_times_vectors`, :func:`_transposed_times_vectors`), products with the same vector one
    product with the matrices stacked (:math:`[H_x; H_y]\,d`, :math:`[\eta, \dot\eta]^T[P_x, P_y]`):
    fewer, larger calls of the product helper (5 + 2 static modes: a 7 x 7 product costs ~30 ns,
    two thirds of it the call). :math:`\beta^T` is never formed; ``mass`` adds the upper triangle
    of :math:`F` (``F`` given: its pair-product form, :func:`_pair_forms`; else from :math:`\beta`).
    """
    R = num.B.shape[0]
    speeds, accel = etad is not None, acc is not None
    Ir, Ic = _support(np.asarray(num.B).transpose(1, 0, 2).reshape(n, -1))[0], \
        _support(np.asarray(num.B).reshape(-1, n))[1]
    # in fs_mh, beta on the modes that enter some B_r (rows Ir, columns Ic): beta's other rows vanish,
    # and the vectors it makes sit on the pattern of Ir (read entry by entry); elsewhere beta whole
    # (its own zero rows are a scatter: more than they save, docs/stiffening.md)
    compact = _GLUE["scalar"] and (len(Ir) < n or len(Ic) < n) and not (mass and F is None)
    if not compact:
        Ir = Ic = list(range(n))
    rows_B = [r * n + k for r in range(R) for k in Ir]
    stackedB = np.asarray(_stacked(num.B))
    if compact:
        beta = ca.reshape(ca.mtimes(ca.DM(stackedB[np.ix_(rows_B, Ic)]), _picks(eta, Ic)), len(Ir), R)
        eta_r = _picks(eta, Ir)
        acc_r = _picks(acc, Ir) if accel else None
    else:
        beta = ca.reshape(ca.mtimes(ca.DM(stackedB), eta), n, R)       # column r: B_r eta
        eta_r, acc_r = eta, acc
    s, *c = _transposed_times_vectors(beta, [eta_r, *([acc_r] if accel else [])])
    right = [s]
    if speeds:
        K, L = upper_triangle(n)
        # d_r = etad^T B_r etad = sum_{k<=l} c_kl B_r[k,l] etad_k etad_l (c = 1 on, 2 off the diagonal):
        # R n(n+1)/2 products instead of the R n^2 of B_r etad
        weight = np.where(np.asarray(K) == np.asarray(L), 1.0, 2.0)
        Bp = num.B[:, K, L] * weight[None, :]
        used = _support(Bp)[1]                         # pairs that enter some d_r
        d = ca.mtimes(ca.DM(Bp[:, used]), _pair_picks([etad], [[(K[i], L[i]) for i in used]])[0])
        right.append(d)
    if accel:
        right.append(c[0])
    bv = _times_vectors(beta, right)                   # F eta[, E eta][, F a]: one pass over beta
    if compact:                                        # n-vectors on the pattern of the rows Ir
        on_rows = ca.Sparsity(n, 1, [0, len(Ir)], Ir)
        bv_r, bv = bv, [ca.MX(on_rows, v) for v in bv]
    both = [eta, etad] if speeds else [eta]
    side = _third_order_terms(num, rows, n, eta)       # [P_0, P_1, ...] side by side (n x m n)
    P = {a: side[:, i * n:(i + 1) * n] for i, a in enumerate(rows)}
    nb, m = len(both), len(rows)
    # column j of Cp[i]: P_a v_j (a = rows[i]); Dt = [eta, etad]^T [P_0, P_1, ...] (nb x m n): entry
    # (j, i n + k) = (P_a^T v_j)_k. [eta, etad]^T picked entry by entry (a horzcat and a transpose in MX)
    Cp = [ca.mtimes(P[a], ca.horzcat(*both)) for a in rows]
    if rows:
        vt = ca.reshape(_select(both, [(j, k) for k in range(n) for j in range(nb)]), nb, n)
        Dt = ca.mtimes(vt, side)
    sources = [*Cp, Dt] if rows else []

    def C(j):                                     # the rows P_a v_j, a in rows
        return _rows_matrix(rows, n, sources, lambda i, k: (i, k + n * j))

    def D(j):                                     # the rows P_a^T v_j
        return _rows_matrix(rows, n, sources, lambda i, k: (m, j + nb * (i * n + k)))

    out = {"C_ee": C(0), "D_ee": D(0),
           "Px": P[0] if 0 in rows else ca.MX(n, n), "Feta": bv[0], "W2": ca.dot(s, s) / 4}
    if speeds:
        # [H_a; ...] d on its nonzero rows (a row H_a[k] vanishes where mode k takes no part in a)
        H = np.vstack([num.H[a] for a in rows]) if rows else np.zeros((0, d.shape[0]))
        hr, hc = _support(H)
        Hd = ca.mtimes(ca.DM(H[np.ix_(hr, hc)]), d[hc]) if len(hc) < H.shape[1] else ca.mtimes(ca.DM(H[hr]), d)
        at = {r: i for i, r in enumerate(hr)}
        out.update({"C_de": C(1),
                    "C_dd": _rows_matrix(rows, n, [Hd], lambda i, k: (0, at[i * n + k]) if i * n + k in at else None),
                    "D_de": D(1), "Eeta": bv[1],
                    # etad^T F eta / 2 with F eta = beta s at hand: no beta^T etad
                    "wdw": (ca.dot(_picks(etad, Ir), bv_r[0]) if compact else ca.dot(etad, bv[0])) / 2})
    if accel:
        out["Fa"] = bv[-1]
    if mass:
        out["F"] = F if F is not None else _gram_upper(num, n, eta, beta)
    return out


def _third_order_terms(num, rows, n: int, eta: ca.MX) -> ca.MX:
    r""":math:`[P_{\alpha_1}, P_{\alpha_2}, \dots]` (n x m n) for the rows :math:`\alpha` in ``rows``,
    :math:`P_\alpha = H_\alpha\beta^T`, :math:`P_\alpha[k,l] = \sum_m G_3[\alpha,k,l,m]\,\eta_m`: one product of
    the stacked :math:`G_3` ((m n^2) x n) with :math:`\eta`,
    :math:`G_3[\alpha,k,l,m] = \sum_\rho H[\alpha,k,\rho]\,B_\rho[l,m]`."""
    if not rows:
        return ca.MX(n, 0)
    G3 = np.einsum("akr,rlm->aklm", num.H[list(rows)], num.B)
    # column-major n x n blocks, one after the other: entry (k, l) of block i at i n^2 + k + n l
    stacked = np.ascontiguousarray(np.transpose(G3, (0, 2, 1, 3))).reshape(len(rows) * n * n, n)
    return ca.reshape(ca.mtimes(ca.DM(stacked), eta), n, len(rows) * n)


def _gram_upper(num, n: int, eta: ca.MX, beta: ca.MX | None = None) -> ca.MX:
    r"""The upper triangle of :math:`F = \beta\beta^T` (``F`` symmetric: the placeholders name :math:`k \le l`
    only), by the cheaper of two exact forms: the pair-product form of :func:`_pair_forms` or
    :math:`\beta\beta^T` (:math:`R n^2`; as a gather of the triangle the product ran 1.5x slower
    than the dense one)."""
    pair = _pair_forms(num, n, eta, True)
    if "F" in pair:
        return pair["F"]
    if beta is None:
        beta = ca.reshape(ca.mtimes(_stacked(num.B), eta), n, num.B.shape[0])
    return ca.triu(ca.mtimes(beta, beta.T))


def _pair_form_matrices(num, n: int, mass: bool) -> dict:
    r"""The constant matrices of the quadratic forms on :math:`q = (\eta_k\eta_l)_{k \le l}` that are cheaper
    than the products of :math:`\beta`, :math:`\gamma` (:math:`N = n(n+1)/2`, few modes):

    .. math::

        F_{kl} = \sum_{m \le m'} Q^F_{kl,mm'}\,q_{mm'},\quad
        Q^F_{kl,mm'} = A_{klmm'} + [m \ne m']\,A_{klm'm},\quad A_{klmm'} = \sum_\rho B_\rho[k,m]B_\rho[l,m']

    (``"F"``, with ``mass``, where :math:`N^2 < R n^2`; 5 + 2 static modes: 784 instead of 980
    multiply-adds and no copy of :math:`\beta^T`), and :math:`Q = \hat C^T\operatorname{diag}(\sigma)\hat C`
    of :func:`_curvature_terms` (``"V4"``, where :math:`N^2 + n^2 < R_c n(n+2)`).
    """
    K, L = upper_triangle(n)
    N, diagonal = len(K), np.asarray(K) == np.asarray(L)
    out = {}
    if mass and N * N < num.B.shape[0] * n * n:
        A = np.einsum("rkm,rln->klmn", num.B, num.B)[K, L]                  # (N, n, n): pairs k <= l
        out["F"] = A[:, K, L] + np.where(diagonal, 0.0, 1.0) * A[:, L, K]
    Rc = num.C.shape[0]
    if Rc and N * N + n * n < Rc * n * (n + 2):
        Chat = num.C[:, K, L] * np.where(diagonal, 1.0, 2.0)[None, :]
        out["V4"] = Chat.T @ (num.sign[:, None] * Chat)
    return out


def _pair_forms(num, n: int, eta: ca.MX, mass: bool) -> dict:
    r"""The quadratic forms of :func:`_pair_form_matrices` at :math:`\eta`, both in one product
    :math:`[Q^F; Q]\,q` on the nonzero rows and columns of :math:`[Q^F; Q]` (:func:`_support`):
    ``"F"`` (the upper triangle on the sparsity pattern of its nonzero entries) and ``"V4"``,
    ``"dV4"`` of :func:`_curvature_terms` (:math:`V_4 = \tfrac12 q^Tz` over the nonzero rows of
    :math:`z = Qq`, :math:`\partial V_4/\partial\eta = S\eta`), those chosen only."""
    Q = _pair_form_matrices(num, n, mass)
    if not Q:
        return {}
    N = n * (n + 1) // 2
    K, L = upper_triangle(n)
    A = np.vstack(list(Q.values()))
    rows, cols = _support(A)
    nF = sum(r < N for r in rows) if "F" in Q else 0          # rows of F among the nonzero ones
    base = N if "F" in Q else 0                               # first row of Q's block in A
    vrows = [r - base for r in rows[nF:]]                     # pairs of the nonzero rows of z = Q q
    q, qv = _pair_picks([eta, eta], [[(K[i], L[i]) for i in cols], [(K[i], L[i]) for i in vrows]])
    z = ca.mtimes(ca.DM(A[np.ix_(rows, cols)]), q)
    out = {}
    if "F" in Q:
        pattern = ca.Sparsity.triplet(n, n, [K[r] for r in rows[:nF]], [L[r] for r in rows[:nF]])
        out["F"] = ca.MX(pattern, z[:nF]) if nF else ca.MX(n, n)
    if "V4" in Q:
        zv = z[nF:]
        where = {p: i for i, p in enumerate(vrows)}
        pair = {(k, l): i for i, (k, l) in enumerate(zip(K, L))}
        # S column-major: entry (k, l) is z of the pair (min, max), doubled on the diagonal; 0 off the rows
        index = [where.get(pair[min(k, l), max(k, l)], -1) for l in range(n) for k in range(n)]
        twice = np.where(np.eye(n).ravel(order="F") > 0, 2.0, 1.0)
        S = ca.reshape(_picks(zv, index, weight=twice), n, n)
        out["V4"] = ca.dot(qv, zv) / 2 if vrows else ca.MX.zeros(1, 1)
        out["dV4"] = ca.mtimes(S, eta)
    return out


def _curvature_terms(num, n: int, eta: ca.MX, pair: dict | None = None) -> dict:
    r""":math:`V_4 = \tfrac12\sum_\rho\sigma_\rho t_\rho^2`, :math:`t_\rho = \eta^TC_\rho\eta`, and
    :math:`\partial V_4/\partial\eta` (zero without curvature factors), by the cheaper of two exact forms:

    .. math::

        \gamma = [C_1\eta, \dots],\ t = \gamma^T\eta,\ \partial V_4/\partial\eta = 2\gamma(\sigma\circ t)
        \quad (R_c n(n+2))

    or, on the pair products :math:`q = (\eta_k\eta_l)_{k \le l}` (:math:`N = n(n+1)/2`) with
    :math:`t = \hat C q` (:math:`\hat C_{\rho,kl} = C_\rho[k,l]` on, :math:`2C_\rho[k,l]` off the diagonal)
    and the constant :math:`Q = \hat C^T\operatorname{diag}(\sigma)\hat C`:

    .. math::

        z = Qq,\quad V_4 = \tfrac12 q^Tz,\quad \partial V_4/\partial\eta = S\eta,\quad
        S_{kl} = z_{\min(k,l)\max(k,l)}\,(1 + [k = l])

    (:math:`N^2 + n^2`; 5 + 2 static modes, :math:`R_c = 21`: 833 instead of 1323 multiply-adds;
    ``pair``: :func:`_pair_forms` at ``eta``, where it holds ``z``).
    """
    Rc = num.C.shape[0]
    if not Rc:
        return {"V4": ca.MX(1, 1), "dV4": ca.MX(n, 1)}
    pair = _pair_forms(num, n, eta, False) if pair is None else pair
    if "V4" in pair:
        return {"V4": pair["V4"], "dV4": pair["dV4"]}
    gamma = ca.reshape(ca.mtimes(_stacked(num.C), eta), n, Rc)    # column r: C_r eta
    t = _transposed_times_vectors(gamma, [eta])[0]
    st = ca.DM(num.sign) * t
    return {"V4": ca.dot(st, t) / 2, "dV4": 2 * ca.mtimes(gamma, st)}


def _parameter_terms(call: ContractionCall, q: ca.MX, eta: ca.MX, etad: ca.MX | None,
                     nodes_only: bool = False) -> dict:
    r"""The terms of the parameters :math:`G_1, G_2` and of the joint nodes' :math:`G(x_p)`:
    :math:`G_1\eta, G_2\eta, W_0 = -\eta^TG_1\eta/2, W_1 = -\eta^TG_2\eta/2`, :math:`G(x_p)\eta,
    \eta^TG(x_p)\eta`, and with ``etad`` :math:`\dot W_0, \dot W_1, \dot\eta^TG_1\dot\eta,
    \dot\eta^TG(x_p)\dot\eta` (``nodes_only``: the nodes' terms alone).

    The matrices are one gather of ``q`` (:func:`_unpack`), stacked, :math:`[G_1; G_2; G(x_{p_1}); \dots]`, and their
    products one product with :math:`[\eta, \dot\eta]` (a call of the product helper and a gather
    instead of one per matrix; :math:`G_2\dot\eta` is computed and not used).
    """
    n = call.eta.shape[0]
    speeds = etad is not None
    both = [eta, etad] if speeds else [eta]
    mats = list(call.node_G) if nodes_only else [call.G1, call.G2, *call.node_G]
    if not mats:
        return {}
    index = {s: i for i, s in enumerate(call.packed)}
    stacked = _unpack([G[k, l] for l in range(n) for G in mats for k in range(n)], index, q, (len(mats) * n, n))
    products = _times_vectors(stacked, both)            # column j: [G_1; G_2; ...] v_j
    Gv = [[v[i * n:(i + 1) * n] for v in products] for i in range(len(mats))]
    out = {}
    if not nodes_only:
        (G1eta, *G1etad), (G2eta, *_), *Gv = Gv
        out.update({"G1eta": G1eta, "G2eta": G2eta, "W0": -ca.dot(eta, G1eta) / 2, "W1": -ca.dot(eta, G2eta) / 2})
        if speeds:
            out.update({"W0d": -ca.dot(etad, G1eta), "W1d": -ca.dot(etad, G2eta), "G1dd": ca.dot(etad, G1etad[0])})
    for i, Gpv in enumerate(Gv):             # joint nodes: G(x_p) eta, eta^T G eta[, etad^T G etad]
        out[f"N{i}_eta"], out[f"N{i}_ee"] = Gpv[0], ca.dot(eta, Gpv[0])
        if speeds:
            out[f"N{i}_dd"] = ca.dot(etad, Gpv[1])
    return out


def contraction_functions(call: ContractionCall) -> ContractionFunctions:
    """The MX functions ``<name>_fs_pos``, ``_fs_vel``, ``_fs_F``, ``_fs_node`` and ``_fs_res`` of the module docstring.

    Each is built from its own inputs by :func:`_contraction_values` (a function computes only what
    its outputs need; CasADi drops the rest).
    """
    n = call.eta.shape[0]
    eta, etad, acc = ca.MX.sym("eta", n), ca.MX.sym("etad", n), ca.MX.sym("a", n)
    q = ca.MX.sym("q", len(call.packed))
    pos_names, vel_names = output_names(call)
    node_names = [k for k in pos_names if k.startswith("N")]
    pos_names = [k for k in pos_names if k != "F" and k not in node_names]
    pos = _contraction_values(call, eta, q)
    f_pos = ca.Function(f"{call.name}_fs_pos", [eta, q], [pos[k] for k in pos_names], ["eta", "q"], pos_names)
    # the nodes on their own: constraints of closed loops (g, G, the projections) read only them, and a
    # call computes all its outputs (with the position function's, every g would cost B eta and C eta)
    node = _parameter_terms(call, q, eta, None, nodes_only=True)
    f_node = ca.Function(f"{call.name}_fs_node", [eta, q], [node[k] for k in node_names], ["eta", "q"], node_names)
    vel = _contraction_values(call, eta, q, etad)
    f_vel = ca.Function(f"{call.name}_fs_vel", [eta, etad, q], [vel[k] for k in vel_names],
                        ["eta", "etad", "q"], vel_names)
    f_F = ca.Function(f"{call.name}_fs_F", [eta], [_gram_upper(call.numbers, n, eta)], ["eta"], ["F"])
    # the DAE residual's one call: everything h needs and F a = beta (beta^T a), beta computed once.
    # beta is no input or output of any call: passed between calls in the SX graph, its n R entries
    # and their derivatives were scalar code in the DAE's Jacobian (12 modes: C 1.05 -> 1.58 MB)
    res = _contraction_values(call, eta, q, etad, acc)
    res_names = [*pos_names, *vel_names, *node_names]
    f_res = ca.Function(f"{call.name}_fs_res", [eta, etad, acc, q], [res[k] for k in (*res_names, "Fa")],
                        ["eta", "etad", "a", "q"], [*res_names, "Fa"])
    # M and h at one state (the dopri5 right-hand side): every output but F a, beta computed once
    with _scalar_glue():
        mh = _contraction_values(call, eta, q, etad, mass=True)
    f_mh = ca.Function(f"{call.name}_fs_mh", [eta, etad, q], [mh[k] for k in (*res_names, "F")],
                       ["eta", "etad", "q"], [*res_names, "F"])
    return ContractionFunctions(f_pos, f_vel, f_F, f_res, f_node, f_mh, tuple(pos_names), tuple(vel_names),
                                tuple(node_names))


@dataclass(frozen=True)
class LowRankMass:
    r"""What :func:`low_rank_mass_product` needs of one called body: where its ``F`` sits and how to apply it.

    Attributes
    ----------
    F : dict
        Placeholder symbol of ``F`` -> its entry ``(k, l)``, ``k <= l``.
    symbols : casadi.SX
        The plain SX symbols the placeholders of ``F`` are converted to (in the order of ``F``);
        the residual must not depend on them.
    eta : tuple of sympy.Symbol
        The body's coordinates :math:`\eta`.
    Fa : casadi.SX
        :math:`F a_\eta` (the output of the call of ``<name>_fs_res``).
    """

    F: dict
    symbols: ca.SX
    eta: tuple
    Fa: ca.SX


def _built(calls, functions) -> list:
    """``functions`` (one :class:`ContractionFunctions` per call, in order), or those of ``calls`` built now."""
    return [contraction_functions(call) for call in calls] if functions is None else list(functions)


def define_calls(conv, calls, inline: bool = False, functions=None) -> None:
    """Give the placeholders of ``calls`` their values in the converter ``conv``: one call per function.

    Parameters
    ----------
    conv : SympyToCasadi
        With the groups ``y`` and ``yd`` that hold the calls' inputs.
    calls : sequence of ContractionCall
    inline : bool
        Expand the functions into the SX graph (scalar code) instead of calling them; small
        products (:data:`INLINE_UP_TO`) are always inlined.
    functions : sequence of ContractionFunctions, optional
        :func:`contraction_functions` of each call, built once for every conversion of a model
        (default: built here).
    """
    for call, fns in zip(calls, _built(calls, functions)):
        opts = _options(call, inline)
        eta, etad, q = _inputs(conv, call)
        results = dict(zip(fns.pos_names, fns.pos.call([eta, q], *opts)))
        results.update(zip(fns.vel_names, fns.vel.call([eta, etad, q], *opts)))
        if fns.node_names:
            results.update(zip(fns.node_names, fns.node.call([eta, q], *opts)))
        results["F"] = fns.F.call([eta], *opts)[0]
        conv.define({sym: results[key][i, j] for sym, (key, i, j) in call.placeholders.items()})


def define_fused_calls(conv, calls, inline: bool = False, functions=None) -> None:
    r"""As :func:`define_calls`, with one call of ``<name>_fs_mh(eta, etad, q)`` per body.

    Every placeholder, those of ``F`` included, gets its value from that call, so ``M`` and ``h``
    converted in ``conv`` share one :math:`\beta = [B_1\eta, \dots, B_R\eta]` (and one
    :math:`\gamma`) instead of one per function. The values are those of :func:`define_calls`
    (bit for bit: every product is summed in the same order), but ``M`` then holds a call that
    takes the speeds, so no function of ``y`` alone can be built of it: for where ``M`` and ``h``
    are formed at the same state (the dopri5 right-hand side,
    :attr:`symflex.numeric.model.CasadiModel.fused_mh`), never for ``M`` alone.
    """
    for call, fns in zip(calls, _built(calls, functions)):
        eta, etad, q = _inputs(conv, call)
        values = fns.mh.call([eta, etad, q], *_options(call, inline))
        results = dict(zip([*fns.pos_names, *fns.vel_names, *fns.node_names, "F"], values))
        conv.define({sym: results[key][i, j] for sym, (key, i, j) in call.placeholders.items()})


def define_residual_calls(conv, calls, a: ca.SX, y, inline: bool = False, functions=None) -> list[LowRankMass]:
    r"""As :func:`define_calls`, for the DAE residual: one call of ``<name>_fs_res`` per body.

    Every placeholder but those of ``F`` gets its value from that call (``beta`` computed once);
    those of ``F`` become plain SX symbols, and the call's ``F a`` is returned for
    :func:`low_rank_mass_product`. ``a`` is the accelerations (``ny``), ``y`` the coordinates
    (sympy symbols, to find each body's :math:`\eta`).
    """
    where = {s: i for i, s in enumerate(y)}
    out = []
    for call, fns in zip(calls, _built(calls, functions)):
        opts = _options(call, inline)
        eta, etad, q = _inputs(conv, call)
        idx = [where[e] for e in call.eta]
        *values, Fa = fns.res.call([eta, etad, a[idx], q], *opts)
        results = dict(zip([*fns.pos_names, *fns.vel_names, *fns.node_names], values))
        placeholders = call.placeholders
        conv.define({sym: results[key][i, j] for sym, (key, i, j) in placeholders.items() if key != "F"})
        F = {sym: (i, j) for sym, (key, i, j) in placeholders.items() if key == "F"}
        symbols = ca.SX.sym(f"{call.name}_F", len(F))
        conv.define({sym: symbols[m] for m, sym in enumerate(F)})
        out.append(LowRankMass(F, symbols, tuple(call.eta), Fa))
    return out


def _options(call: ContractionCall, inline: bool) -> tuple[bool, bool]:
    """``(always_inline, never_inline)`` of the calls of ``call``'s functions (:data:`INLINE_UP_TO`)."""
    n, R, Rc = call.eta.shape[0], call.numbers.B.shape[0], call.numbers.C.shape[0]
    inline_this = inline or max(R, Rc) * n * n <= INLINE_UP_TO
    return inline_this, not inline_this


def _inputs(conv, call: ContractionCall):
    """``eta``, ``etad`` and ``q`` of ``call`` in ``conv``'s SX (``q`` a consecutive slice of ``p``: the
    generated C passes a pointer into ``p``, it copies nothing)."""
    q = conv.convert(sp.Matrix(list(call.packed))) if call.packed else ca.SX(0, 1)
    return conv.convert(call.eta), conv.convert(call.etad), q


def low_rank_mass_product(conv, M: sp.Matrix, y, a: ca.SX, masses: list[LowRankMass]) -> ca.SX | None:
    r""":math:`M a` with the stiffened blocks applied in low-rank form, :math:`F a_\eta = \beta(\beta^T a_\eta)`.

    Each body's :math:`F` adds to the sympy ``M`` in the :math:`(\eta, \eta)` block of the body,
    :math:`M = M_0 + \sum_b E_b F_b E_b^T` (checked: the entry of :math:`F_{kl}` is
    :math:`F_{kl}` plus a rest, and no rest depends on any :math:`F`), so

    .. math:: M a = M_0\,a + \sum_b E_b\,\beta_b(\beta_b^T E_b^T a)

    with the :math:`R n^2` of forming :math:`F` replaced by :math:`2 n R` (``conv`` from
    :func:`define_residual_calls`).

    Returns
    -------
    casadi.SX or None
        ``None`` (use ``M a``) when ``M`` is not of that form.
    """
    where = {s: i for i, s in enumerate(y)}
    owner = {}                                   # placeholder -> the entries of M it must sit at
    for m in masses:
        if any(e not in where for e in m.eta):
            return None
        for sym, (k, l) in m.F.items():
            owner[sym] = {(where[m.eta[k]], where[m.eta[l]]), (where[m.eta[l]], where[m.eta[k]])}
    rest = sp.Matrix(M)
    for sym, entries in owner.items():
        for i, j in entries:
            e = M[i, j]
            if not (e.is_Add and sym in e.args):
                return None
            rest[i, j] = sp.Add(*[t for t in e.args if t != sym])
    M0 = conv.convert(rest)
    if ca.depends_on(M0, ca.vertcat(*[m.symbols for m in masses])):
        return None
    Ma = ca.mtimes(M0, a)
    for m in masses:
        idx = [where[e] for e in m.eta]
        Ma[idx] = Ma[idx] + m.Fa
    return Ma
