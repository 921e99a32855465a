r"""The foreshortening contractions of a stiffened beam as one CasADi function of dense matrix products.

For ``Contractions.CALLED`` the sympy equations hold placeholders
(:class:`symflex.eom.stiffening.ContractionCall`); here they get their
values from one call per body of a function

.. math::

    (\eta, \dot\eta, q) \mapsto (C(\eta,\eta), C(\dot\eta,\eta), C(\dot\eta,\dot\eta), D(\eta,\eta),
    D(\dot\eta,\eta), P_x, F, F\eta, E\eta, W_2, \dot\eta^TF\eta/2, V_4, \partial V_4/\partial\eta)

(the notation of :mod:`symflex.eom.stiffening`), :math:`q` the factors'
parameters, a consecutive slice of ``p``. With the stacked factors
:math:`\mathcal B = [B_1; \dots; B_R]` ((R n) x n), :math:`H_\alpha`
(n x R, :math:`H_\alpha[k,\rho] = H[\alpha,k,\rho]`) and
:math:`\beta = [B_1\eta, \dots, B_R\eta]` (n x R):

.. math::

    s = \beta^T\eta,\quad x = \beta^T\dot\eta,\quad d_\rho = \dot\eta^T B_\rho\dot\eta,\quad
    C(\cdot)_{\alpha\cdot} = H_\alpha (s, x, d),\quad D(a,\eta)_{\alpha\cdot} = \beta H_\alpha^T a,\\
    P_x = H_x\beta^T,\quad F = \beta\beta^T,\quad F\eta = \beta s,\quad E\eta = \beta d,\quad
    W_2 = s^Ts/4,\quad \dot\eta^TF\eta/2 = x^Ts/2,

and with the curvature factors :math:`\gamma = [C_1\eta, \dots]`, :math:`t = \gamma^T\eta`:
:math:`V_4 = \tfrac12\sum\sigma_\rho t_\rho^2`, :math:`\partial V_4/\partial\eta = 2\gamma(\sigma\circ t)`.

The function is built in MX, so the generated C evaluates each product as a
loop over dense arrays (``casadi_mtimes``): its size does not depend on the
mode count, and its derivatives (for the Jacobians IDAS and the index
reduction need) are functions of the same kind. ``inline=True`` expands the
call into the caller's SX graph instead (scalar code, for comparison).
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np
import sympy as sp

from symflex.eom.stiffening import ContractionCall
from symflex.errors import ModelError

__all__ = ["POSITION_OUTPUTS", "VELOCITY_OUTPUTS", "contraction_functions", "define_calls"]


def _unpack(entries: list, index: Mapping[sp.Symbol, int], q: ca.MX, shape: tuple[int, int]) -> ca.MX:
    """Dense MX matrix (column-major ``entries``) from the packed parameters ``q`` and numbers.

    A constant sparse selection picks each symbol's entry of ``q`` (a loop over
    its nonzeros in C); baked numbers are added as a constant matrix.
    """
    rows, cols, const = [], [], np.zeros(len(entries))
    for i, e in enumerate(entries):
        if isinstance(e, sp.Symbol):
            if e not in index:
                raise ModelError(f"factor entry {e} is not among the packed parameters", item=str(e),
                                 fix="register the factors consecutively (StiffeningSymbols.build)")
            rows.append(i)
            cols.append(index[e])
        elif e.is_Number:
            const[i] = float(e)
        else:
            raise ModelError(f"factor entry {e} is neither a parameter nor a number", item=str(e),
                             fix="factor entries are parameters, numbers or 0")
    out = ca.MX(ca.DM(const))
    if rows:
        S = ca.DM(ca.Sparsity.triplet(len(entries), q.numel(), rows, cols), 1.0)
        out = out + ca.mtimes(S, q)
    return ca.reshape(out, *shape)


#: Outputs that depend on the coordinates only (the mass matrix and the potential use only these).
POSITION_OUTPUTS = ("C_ee", "D_ee", "Px", "F", "Feta", "W2", "V4", "dV4")
#: Outputs that depend on the speeds too.
VELOCITY_OUTPUTS = ("C_de", "C_dd", "D_de", "Eeta", "wdw")


def contraction_functions(call: ContractionCall) -> tuple[ca.Function, ca.Function]:
    """The MX functions ``<name>_fs_pos(eta, q)`` and ``<name>_fs_vel(eta, etad, q)`` of the module docstring.

    Two functions, so that the mass matrix and the potential (calls of the
    first) do not depend on the speeds, as CasADi sees it through a call.
    """
    n = call.eta.shape[0]
    R, Rc = len(call.B), len(call.C)
    eta, etad = ca.MX.sym("eta", n), ca.MX.sym("etad", n)
    q = ca.MX.sym("q", len(call.packed))
    index = {s: i for i, s in enumerate(call.packed)}
    # stacked factors, column-major: Bs[r n + k, l] = B_r[k, l]
    Bs = _unpack([call.B[r][k, l] for l in range(n) for r in range(R) for k in range(n)], index, q, (R * n, n))
    Hs = [_unpack([call.H[r][a, k] for r in range(R) for k in range(n)], index, q, (n, R)) for a in range(3)]
    beta = ca.reshape(ca.mtimes(Bs, eta), n, R)          # column r: B_r eta
    s = ca.mtimes(beta.T, eta)
    rows = [a for a in range(3) if any(v != 0 for v in call.values["C_ee"][a, :])]

    def by_rows(vectors):
        """3 x n matrix of rows a (``vectors[a]``: n-vectors), structural zeros elsewhere."""
        return ca.vertcat(*[vectors[a].T if a in rows else ca.MX(1, n) for a in range(3)])

    pos = {"C_ee": by_rows({a: ca.mtimes(Hs[a], s) for a in rows}),
           "D_ee": by_rows({a: ca.mtimes(beta, ca.mtimes(Hs[a].T, eta)) for a in rows}),
           "Px": ca.mtimes(Hs[0], beta.T) if 0 in rows else ca.MX(n, n),
           "F": ca.mtimes(beta, beta.T), "Feta": ca.mtimes(beta, s), "W2": ca.dot(s, s) / 4}
    if Rc:
        Cs = _unpack([call.C[r][k, l] for l in range(n) for r in range(Rc) for k in range(n)], index, q, (Rc * n, n))
        gamma = ca.reshape(ca.mtimes(Cs, eta), n, Rc)    # column r: C_r eta
        t = ca.mtimes(gamma.T, eta)
        st = ca.DM(np.asarray(call.sign, dtype=float)) * t
        pos["V4"], pos["dV4"] = ca.dot(st, t) / 2, 2 * ca.mtimes(gamma, st)
    else:
        pos["V4"], pos["dV4"] = ca.MX(1, 1), ca.MX(n, 1)
    x = ca.mtimes(beta.T, etad)
    d = ca.mtimes(ca.reshape(ca.mtimes(Bs, etad), n, R).T, etad)     # d_r = etad^T B_r etad
    vel = {"C_de": by_rows({a: ca.mtimes(Hs[a], x) for a in rows}),
           "C_dd": by_rows({a: ca.mtimes(Hs[a], d) for a in rows}),
           "D_de": by_rows({a: ca.mtimes(beta, ca.mtimes(Hs[a].T, etad)) for a in rows}),
           "Eeta": ca.mtimes(beta, d), "wdw": ca.dot(x, s) / 2}
    f_pos = ca.Function(f"{call.name}_fs_pos", [eta, q], [pos[k] for k in POSITION_OUTPUTS], ["eta", "q"],
                        list(POSITION_OUTPUTS))
    f_vel = ca.Function(f"{call.name}_fs_vel", [eta, etad, q], [vel[k] for k in VELOCITY_OUTPUTS],
                        ["eta", "etad", "q"], list(VELOCITY_OUTPUTS))
    return f_pos, f_vel


def define_calls(conv, calls, inline: bool = False) -> None:
    """Give the placeholders of ``calls`` their values in the converter ``conv``: one call per body.

    Parameters
    ----------
    conv : SympyToCasadi
        With the groups ``y``, ``yd`` and ``p`` that hold the calls' inputs.
    calls : sequence of ContractionCall
    inline : bool
        Expand the function into the SX graph (scalar code) instead of calling it.
    """
    for call in calls:
        f_pos, f_vel = contraction_functions(call)
        q = conv.convert(sp.Matrix(list(call.packed))) if call.packed else ca.SX(0, 1)
        eta, etad = conv.convert(call.eta), conv.convert(call.etad)
        results = dict(zip(POSITION_OUTPUTS, f_pos.call([eta, q], inline, not inline)))
        results.update(zip(VELOCITY_OUTPUTS, f_vel.call([eta, etad, q], inline, not inline)))
        conv.define({sym: results[key][i, j] for sym, (key, i, j) in call.placeholders.items()})
