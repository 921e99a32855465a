r"""The foreshortening contractions of a stiffened beam as CasADi functions of dense matrix products.

For ``Contractions.CALLED`` the sympy equations hold placeholders
(:class:`symflex.eom.stiffening.ContractionCall`); here they get their
values from calls of two functions per body,

.. math::

    \eta \mapsto (C(\eta,\eta), D(\eta,\eta), P_x, F, F\eta, W_2, V_4, \partial V_4/\partial\eta,
    G_1\eta, G_2\eta, W_0, W_1),
    \qquad
    (\eta, \dot\eta) \mapsto (C(\dot\eta,\eta), C(\dot\eta,\dot\eta), D(\dot\eta,\eta), E\eta,
    \dot\eta^TF\eta/2, \dot W_0, \dot W_1, \dot\eta^TG_1\dot\eta)

(the notation of :mod:`symflex.eom.stiffening`; two functions so that
``M`` and the potential do not depend on the speeds through a call). With
the stacked factors :math:`\mathcal B = [B_1; \dots; B_R]` ((R n) x n),
:math:`H_\alpha` (n x R, :math:`H_\alpha[k,\rho] = H[\alpha,k,\rho]`) and
:math:`\beta = [B_1\eta, \dots, B_R\eta]` (n x R):

.. math::

    s = \beta^T\eta,\quad x = \beta^T\dot\eta,\quad d_\rho = \dot\eta^T B_\rho\dot\eta,\quad
    C(\cdot)_{\alpha\cdot} = H_\alpha (s, x, d),\quad D(a,\eta)_{\alpha\cdot} = \beta H_\alpha^T a,\\
    P_x = H_x\beta^T,\quad F = \beta\beta^T,\quad F\eta = \beta s,\quad E\eta = \beta d,\quad
    W_2 = s^Ts/4,\quad \dot\eta^TF\eta/2 = x^Ts/2,

and with the curvature factors :math:`\gamma = [C_1\eta, \dots]`, :math:`t = \gamma^T\eta`:
:math:`V_4 = \tfrac12\sum\sigma_\rho t_\rho^2`, :math:`\partial V_4/\partial\eta = 2\gamma(\sigma\circ t)`.

The functions are built in MX with the factors as constants (:math:`G_1,
G_2` from :math:`q`, a consecutive slice of ``p``), so the
generated C evaluates each product as a loop over dense arrays
(``casadi_mtimes``) and holds the factors once as static data: the code's
size does not depend on the mode count, and the derivatives (the Jacobians
IDAS and the index reduction need) are functions of the same kind.
``inline=True`` expands the calls into the caller's SX graph instead
(scalar code, for comparison).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import sympy as sp

from symflex.eom.stiffening import ContractionCall
from symflex.errors import ModelError

__all__ = ["POSITION_OUTPUTS", "VELOCITY_OUTPUTS", "contraction_functions", "define_calls", "output_names"]

#: Largest factor product (R n^2 multiply-adds) whose calls are inlined into the SX graph by default:
#: there the scalar code is small anyway, and CasADi's virtual machine (IDAS without ``compiled``)
#: pays a per-call overhead that dominates small products (spin-up beam, 2 modes, 20 s simulated:
#: 31 s with the calls, 3.0 s inlined). n <= 6 pinned-free modes (R = 2n + 3) are inlined.
INLINE_UP_TO = 600

#: Outputs that depend on the coordinates only (the mass matrix and the potential use only these).
POSITION_OUTPUTS = ("C_ee", "D_ee", "Px", "F", "Feta", "W2", "V4", "dV4", "G1eta", "G2eta", "W0", "W1")
#: Outputs that depend on the speeds too.
VELOCITY_OUTPUTS = ("C_de", "C_dd", "D_de", "Eeta", "wdw", "W0d", "W1d", "G1dd")


def _unpack(entries: list, index: dict, q: ca.MX, shape: tuple[int, int]) -> ca.MX:
    """Dense MX matrix (column-major ``entries``) of the packed parameters ``q`` and numbers.

    A constant sparse selection picks each symbol's entry of ``q`` (a loop over
    its nonzeros in C); numbers (baked parameters) are added as a constant.
    """
    rows, cols, const = [], [], np.zeros(len(entries))
    for i, e in enumerate(entries):
        if isinstance(e, sp.Symbol):
            if e not in index:
                raise ModelError(f"entry {e} is not among the packed parameters", item=str(e),
                                 fix="register G1 and G2 consecutively (StiffeningSymbols.build)")
            rows.append(i)
            cols.append(index[e])
        elif e.is_Number:
            const[i] = float(e)
        else:
            raise ModelError(f"entry {e} is neither a parameter nor a number", item=str(e),
                             fix="G1, G2 entries are parameters, numbers or 0")
    out = ca.MX(ca.DM(const))
    if rows:
        out = out + ca.mtimes(ca.DM(ca.Sparsity.triplet(len(entries), q.numel(), rows, cols), 1.0), q)
    return ca.reshape(out, *shape)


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
    """Outputs of the position and the speed function: the fixed ones and those of every joint node."""
    nodes = range(len(call.nodes))
    return ([*POSITION_OUTPUTS, *(f"N{i}_{k}" for i in nodes for k in ("eta", "ee"))],
            [*VELOCITY_OUTPUTS, *(f"N{i}_dd" for i in nodes)])


def contraction_functions(call: ContractionCall) -> tuple[ca.Function, ca.Function]:
    """The MX functions ``<name>_fs_pos(eta, q)`` and ``<name>_fs_vel(eta, etad, q)`` of the module docstring."""
    num = call.numbers
    n = call.eta.shape[0]
    R, Rc = num.B.shape[0], num.C.shape[0]
    eta, etad = ca.MX.sym("eta", n), ca.MX.sym("etad", n)
    q = ca.MX.sym("q", len(call.packed))
    index = {s: i for i, s in enumerate(call.packed)}
    G1, G2 = (_unpack([G[k, l] for l in range(n) for k in range(n)], index, q, (n, n)) for G in (call.G1, call.G2))
    Bs = _stacked(num.B)
    Hs = [ca.DM(num.H[a]) for a in range(3)]                # n x R
    rows = call.rows
    beta = ca.reshape(ca.mtimes(Bs, eta), n, R)          # column r: B_r eta
    s = ca.mtimes(beta.T, eta)
    K, L = upper_triangle(n)

    def by_rows(vectors):
        """3 x n matrix of rows a (``vectors[a]``: n-vectors), structural zeros elsewhere."""
        return ca.vertcat(*[vectors[a].T if a in rows else ca.MX(1, n) for a in range(3)])

    pos = {"C_ee": by_rows({a: ca.mtimes(Hs[a], s) for a in rows}),
           "D_ee": by_rows({a: ca.mtimes(beta, ca.mtimes(Hs[a].T, eta)) for a in rows}),
           "Px": ca.mtimes(Hs[0], beta.T) if 0 in rows else ca.MX(n, n),
           # F symmetric: its upper triangle (the placeholders name k <= l) is all the call returns
           "F": ca.triu(ca.mtimes(beta, beta.T)), "Feta": ca.mtimes(beta, s), "W2": ca.dot(s, s) / 4}
    if Rc:
        gamma = ca.reshape(ca.mtimes(_stacked(num.C), eta), n, Rc)    # column r: C_r eta
        t = ca.mtimes(gamma.T, eta)
        st = ca.DM(num.sign) * t
        pos["V4"], pos["dV4"] = ca.dot(st, t) / 2, 2 * ca.mtimes(gamma, st)
    else:
        pos["V4"], pos["dV4"] = ca.MX(1, 1), ca.MX(n, 1)
    G1eta, G2eta = ca.mtimes(G1, eta), ca.mtimes(G2, eta)
    pos.update({"G1eta": G1eta, "G2eta": G2eta, "W0": -ca.dot(eta, G1eta) / 2, "W1": -ca.dot(eta, G2eta) / 2})
    x = ca.mtimes(beta.T, etad)
    # d_r = etad^T B_r etad = sum_{k<=l} c_kl B_r[k,l] etad_k etad_l (c = 1 on, 2 off the diagonal):
    # R n(n+1)/2 products instead of the R n^2 of B_r etad
    # (F = beta beta^T stays a dense product: as a gather of the triangle it ran 1.5x slower)
    weight = np.where(np.asarray(K) == np.asarray(L), 1.0, 2.0)
    Bu = ca.DM(num.B[:, K, L] * weight[None, :])         # R x n(n+1)/2
    d = ca.mtimes(Bu, etad[K] * etad[L])
    vel = {"C_de": by_rows({a: ca.mtimes(Hs[a], x) for a in rows}),
           "C_dd": by_rows({a: ca.mtimes(Hs[a], d) for a in rows}),
           "D_de": by_rows({a: ca.mtimes(beta, ca.mtimes(Hs[a].T, etad)) for a in rows}),
           "Eeta": ca.mtimes(beta, d), "wdw": ca.dot(x, s) / 2, "W0d": -ca.dot(etad, G1eta),
           "W1d": -ca.dot(etad, G2eta), "G1dd": ca.dot(etad, ca.mtimes(G1, etad))}
    for i, G in enumerate(call.node_G):           # joint nodes: G(x_p) eta, eta^T G eta, etad^T G etad
        Gp = _unpack([G[k, l] for l in range(n) for k in range(n)], index, q, (n, n))
        pos[f"N{i}_eta"] = ca.mtimes(Gp, eta)
        pos[f"N{i}_ee"] = ca.dot(eta, pos[f"N{i}_eta"])
        vel[f"N{i}_dd"] = ca.dot(etad, ca.mtimes(Gp, etad))
    pos_names, vel_names = output_names(call)
    f_pos = ca.Function(f"{call.name}_fs_pos", [eta, q], [pos[k] for k in pos_names], ["eta", "q"], pos_names)
    f_vel = ca.Function(f"{call.name}_fs_vel", [eta, etad, q], [vel[k] for k in vel_names],
                        ["eta", "etad", "q"], vel_names)
    return f_pos, f_vel


def define_calls(conv, calls, inline: bool = False) -> None:
    """Give the placeholders of ``calls`` their values in the converter ``conv``: one call per function.

    Parameters
    ----------
    conv : SympyToCasadi
        With the groups ``y`` and ``yd`` that hold the calls' inputs.
    calls : sequence of ContractionCall
    inline : bool
        Expand the functions into the SX graph (scalar code) instead of calling them; small
        products (:data:`INLINE_UP_TO`) are always inlined.
    """
    for call in calls:
        f_pos, f_vel = contraction_functions(call)
        n, R, Rc = call.eta.shape[0], call.numbers.B.shape[0], call.numbers.C.shape[0]
        inline_this = inline or max(R, Rc) * n * n <= INLINE_UP_TO
        eta, etad = conv.convert(call.eta), conv.convert(call.etad)
        # a consecutive slice of p: the generated C passes a pointer into p, it copies nothing
        q = conv.convert(sp.Matrix(list(call.packed))) if call.packed else ca.SX(0, 1)
        pos_names, vel_names = output_names(call)
        results = dict(zip(pos_names, f_pos.call([eta, q], inline_this, not inline_this)))
        results.update(zip(vel_names, f_vel.call([eta, etad, q], inline_this, not inline_this)))
        conv.define({sym: results[key][i, j] for sym, (key, i, j) in call.placeholders.items()})
