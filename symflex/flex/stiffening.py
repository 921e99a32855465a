r"""Foreshortening (geometric stiffening) data of a beam: the numbers, by quadrature.

The bending slopes of the modes shorten a beam to second order; the
invariants of that axial field (:math:`G(x)`, :math:`G_1 \dots G_4` and
their low-rank Gram factors) are computed here from the mode fields, before
any symbol exists. :mod:`symflex.eom.stiffening` states the model and turns
these numbers into the terms of the equations.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np

from symflex.flex.analytic import gauss_panels

__all__ = ["StiffeningForm", "StiffeningInvariants", "GramFactors", "gram_factors", "CurvatureFactors",
           "curvature_factors", "with_form", "foreshortening_G", "stiffening_invariants"]


class StiffeningForm(enum.Enum):
    """How the kinetic energy of the foreshortened field is kept (see the module docstring)."""

    EXACT = "exact"
    FIRST_ORDER = "first-order"


@dataclass(frozen=True)
class StiffeningInvariants:
    r"""Foreshortening invariants of one beam.

    Attributes
    ----------
    anchor : float
        :math:`x_0`, where :math:`w = 0`.
    G1, G2 : ndarray (n, n)
        :math:`\int \rho A\,G\,dx` and :math:`\int \rho A\,x\,G\,dx`.
    nodes : dict
        Point name -> :math:`G(x_p)` (n, n).
    G3 : ndarray (3, n, n, n)
        :math:`\int \rho A\,\phi_{k\alpha} G_{lm}\,dx`.
    G4 : ndarray (n, n, n, n)
        :math:`\int \rho A\,G_{kl} G_{mr}\,dx`.
    form : StiffeningForm
        Exact (default) or first-order kinetic energy of the axial field.
    factors : GramFactors or None
        Low-rank factors of :math:`G_4` and :math:`G_3` (:func:`gram_factors`).
        The exact form's equations use them when present (cost
        :math:`O(R n^2)`), else the full tensors (:math:`O(n^4)`, kept as
        the reference).
    curvature : CurvatureFactors or None
        Factors of the quartic curvature energy :math:`V_4`
        (:func:`curvature_factors`); the exact form adds :math:`V_4` to the
        potential when present.
    """

    anchor: float
    G1: np.ndarray
    G2: np.ndarray
    nodes: dict
    G3: np.ndarray | None = None
    G4: np.ndarray | None = None
    form: StiffeningForm = StiffeningForm.EXACT
    factors: "GramFactors | None" = None
    curvature: "CurvatureFactors | None" = None


@dataclass(frozen=True)
class GramFactors:
    r"""Low-rank form of the quadratic and quartic invariants of :math:`G(x)`.

    With the quadrature :math:`(x_q, w_q)` of :math:`G_3, G_4` and
    :math:`g_q = \mathrm{vec}\,G(x_q)`, the PSD matrix
    :math:`A = \sum_q w_q \rho A\, g_q g_q^T = V\Lambda V^T` (the Gram matrix
    of the field :math:`G(x)`) gives, keeping the :math:`R` eigenpairs above
    ``rel_tol`` of the largest,

    .. math::

        G_4[k,l,m,r] = \sum_\rho B_{\rho,kl} B_{\rho,mr},\qquad
        G_3[\alpha,k,l,m] = \sum_\rho H_{\alpha k\rho} B_{\rho,lm},\qquad
        B_\rho = \sqrt{\lambda_\rho}\,\mathrm{mat}(v_\rho),\quad
        H_{\alpha k\rho} = \sum_q \sqrt{w_q\rho A}\,\phi_{k\alpha}(x_q)\,U_{q\rho},

    :math:`U` the left singular vectors of the weighted samples (the
    projection of :math:`G(x_q)` on the kept span). The spectrum has a gap
    down to round-off: for :math:`n` pinned-free bending modes :math:`G(x)`
    spans :math:`R = \min(n(n+1)/2,\ 2n+3)` dimensions (measured for
    n = 4..16: 10, 19, 27, 35 kept of 10, 36, 78, 136).

    Attributes
    ----------
    B : ndarray (R, n, n)
        Symmetric, scaled by :math:`\sqrt{\lambda_\rho}`.
    H : ndarray (3, n, R)
    dropped : float
        Dropped spectral mass :math:`\sum_{dropped}\lambda / \sum\lambda`.
    """

    B: np.ndarray
    H: np.ndarray
    dropped: float

    @property
    def rank(self) -> int:
        return int(self.B.shape[0])


def gram_factors(Gq: np.ndarray, weights: np.ndarray, Phi: np.ndarray, rel_tol: float = 1e-13) -> GramFactors:
    r"""Factors of :class:`GramFactors` from :math:`G(x_q)` (m, n, n), weights :math:`w_q\rho A` and
    :math:`\Phi(x_q)` (3, n, m), by the SVD of :math:`\mathrm{diag}(\sqrt{w})\,[g_q^T]`.

    Eigenvalues :math:`\lambda_\rho = \sigma_\rho^2` with
    :math:`\lambda_\rho > \text{rel\_tol}\,\lambda_0` are kept.
    """
    m, n = Gq.shape[0], Gq.shape[1]
    Gs = 0.5 * (Gq + np.transpose(Gq, (0, 2, 1)))
    sw = np.sqrt(np.asarray(weights, dtype=float))
    U, sig, Vt = np.linalg.svd(sw[:, None] * Gs.reshape(m, n * n), full_matrices=False)
    lam = sig ** 2
    total = float(lam.sum())
    if total <= 0.0:
        return GramFactors(np.zeros((0, n, n)), np.zeros((3, n, 0)), 0.0)
    keep = lam > rel_tol * lam[0]
    U, sig, Vt = U[:, keep], sig[keep], Vt[keep]
    # a sign convention (largest entry of each v positive) so the parameters are reproducible
    flip = np.sign(Vt[np.arange(Vt.shape[0]), np.argmax(np.abs(Vt), axis=1)])
    U, Vt = U * flip, Vt * flip[:, None]
    B = (sig[:, None] * Vt).reshape(-1, n, n)
    B = 0.5 * (B + np.transpose(B, (0, 2, 1)))
    H = np.einsum("akq,q,qr->akr", Phi, sw, U)
    return GramFactors(B, H, float(lam[~keep].sum() / total) if (~keep).any() else 0.0)


@dataclass(frozen=True)
class CurvatureFactors:
    r"""Low-rank form of the quartic curvature energy of an inextensible beam.

    To fourth order in the slopes the bending energy of a beam whose centre
    line keeps its length, with the section frame turned without a second-order
    twist, is :math:`V_2 + V_4`,

    .. math::

        V_4 = \tfrac12\int p^T W p\,dx,\qquad
        p = \begin{pmatrix} u_y'' u_y' \\ u_z'' u_z' \end{pmatrix}
          = \begin{pmatrix} \eta^T K_y(x)\eta \\ \eta^T K_z(x)\eta \end{pmatrix},\qquad
        W = \begin{pmatrix} EI_z & \tfrac12(EI_z + EI_y) \\ \tfrac12(EI_z + EI_y) & EI_y \end{pmatrix},

    with :math:`K_y = \mathrm{sym}(\kappa_y s_y^T)` from the slopes
    :math:`s_y = u_y'` and curvatures :math:`\kappa_y = u_y''` of the modes
    (likewise z): the curvature :math:`|r''|` of the centre line projected on
    the section axes, :math:`u_y''(1 + u_y'^2/2) + u_y' u_z' u_z''/2`. In one
    plane it is :math:`\tfrac12\int EI\,u''^2 u'^2 dx`. With the quadrature
    of :math:`G_3, G_4` the n^2 x n^2 matrix
    :math:`A = \sum_q w_q \sum_{ij} W_{ij}\,\mathrm{vec}K_i(x_q)\,\mathrm{vec}K_j(x_q)^T
    = V\Lambda V^T` (indefinite when :math:`EI_y \ne EI_z` and both planes
    bend) gives, keeping the eigenpairs with :math:`|\lambda| >` ``rel_tol``
    of the largest,

    .. math::

        V_4 = \tfrac12\sum_\rho \sigma_\rho (\eta^T C_\rho\eta)^2,\qquad
        C_\rho = \sqrt{|\lambda_\rho|}\,\mathrm{mat}(v_\rho),\quad \sigma_\rho = \mathrm{sign}\,\lambda_\rho,

        \partial V_4/\partial\eta = 2\sum_\rho \sigma_\rho (\eta^T C_\rho\eta)\,C_\rho\eta .

    Attributes
    ----------
    C : ndarray (R, n, n)
        Symmetric factors.
    sign : ndarray (R,)
        :math:`\sigma_\rho = \pm 1`.
    dropped : float
        Dropped spectral mass :math:`\sum_{dropped}|\lambda| / \sum|\lambda|`.
    """

    C: np.ndarray
    sign: np.ndarray
    dropped: float

    @property
    def rank(self) -> int:
        return int(self.C.shape[0])

    def energy(self, eta: np.ndarray) -> float:
        r""":math:`V_4(\eta)` (numbers; the equations build the same sum)."""
        t = np.einsum("rkl,k,l->r", self.C, eta, eta)
        return 0.5 * float(np.dot(self.sign, t * t))


def curvature_factors(slopes: np.ndarray, curvatures: np.ndarray, weights: np.ndarray, EIz: float, EIy: float,
                      rel_tol: float = 1e-13) -> CurvatureFactors:
    r"""Factors of :class:`CurvatureFactors` from the modes' slopes and curvatures at quadrature points.

    Parameters
    ----------
    slopes, curvatures : ndarray (2, n, m)
        :math:`(u_y', u_z')` and :math:`(u_y'', u_z'')` of every mode at the points.
    weights : ndarray (m,)
        Quadrature weights :math:`w_q`.
    EIz, EIy : float
        Bending stiffness in the x-y and x-z planes.
    """
    n, m = slopes.shape[1], slopes.shape[2]
    # vec K_i(x_q) = vec sym(kappa_i s_i^T): (2, m, n*n)
    K = 0.5 * (np.einsum("ikq,ilq->iqkl", curvatures, slopes) + np.einsum("ilq,ikq->iqkl", curvatures, slopes))
    K = K.reshape(2, m, n * n)
    W = np.array([[EIz, 0.5 * (EIz + EIy)], [0.5 * (EIz + EIy), EIy]])
    Kw = K * np.asarray(weights, dtype=float)[None, :, None]
    # sum_ij W_ij K_i^T diag(w) K_j as matrix products (a 4-operand einsum loops over all of it: seconds)
    A = sum(W[i, j] * (Kw[i].T @ K[j]) for i in range(2) for j in range(2) if W[i, j] != 0.0)
    A = 0.5 * (A + A.T)
    lam, V = np.linalg.eigh(A)
    total = float(np.abs(lam).sum())
    if total <= 0.0:
        return CurvatureFactors(np.zeros((0, n, n)), np.zeros(0), 0.0)
    order = np.argsort(-np.abs(lam))
    lam, V = lam[order], V[:, order]
    keep = np.abs(lam) > rel_tol * np.abs(lam[0])
    # a sign convention (largest entry of each v positive) so the parameters are reproducible
    Vk = V[:, keep].T
    flip = np.sign(Vk[np.arange(Vk.shape[0]), np.argmax(np.abs(Vk), axis=1)])
    C = (np.sqrt(np.abs(lam[keep]))[:, None] * Vk * flip[:, None]).reshape(-1, n, n)
    C = 0.5 * (C + np.transpose(C, (0, 2, 1)))
    dropped = float(np.abs(lam[~keep]).sum() / total) if (~keep).any() else 0.0
    return CurvatureFactors(C, np.sign(lam[keep]), dropped)


def with_form(invariants: dict, form: StiffeningForm) -> dict:
    """``invariants`` (body -> BodyData) with every stiffened beam switched to ``form``.

    Pass the result to :func:`symflex.eom.derive`. ``FIRST_ORDER`` warns when
    the equations are derived (it can lose positive definiteness).
    """
    out = {}
    for name, inv in invariants.items():
        st = getattr(inv, "stiffening", None)
        out[name] = inv if st is None else replace(inv, stiffening=replace(st, form=form))
    return out


def _slopes(fields, x) -> np.ndarray:
    """Bending slopes of all modes at ``x``: array (2, n, m) of (u_y', u_z') up to sign."""
    _, Psi = fields(x)                    # (3, n, m)
    return Psi[1:3]


def _interval(a: float, b: float, panels: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss points and weights on [a, b] (empty if a == b)."""
    if b <= a:
        return np.zeros(0), np.zeros(0)
    x, w = gauss_panels(b - a, panels, 16)
    return a + x, w


def foreshortening_G(fields, x0: float, x: float, panels: int = 16) -> np.ndarray:
    r""":math:`G(x) = \int_{x_0}^{x} (\phi_y'\phi_y'^T + \phi_z'\phi_z'^T) d\xi` (signed)."""
    lo, hi = min(x0, x), max(x0, x)
    xi, w = _interval(lo, hi, panels)
    s = _slopes(fields, xi) if xi.size else None
    if s is None:
        n = fields(np.array([x0]))[1].shape[1]
        return np.zeros((n, n))
    G = np.einsum("knm,klm,m->nl", s, s, w)
    return G if x >= x0 else -G


def foreshortening_G_many(fields, x0: float, xs, panels: int = 16) -> np.ndarray:
    r""":func:`foreshortening_G` at every point of ``xs`` (N,) in one evaluation of the fields: (N, n, n).

    The same rule per point (``panels`` Gauss panels of 16 points on the
    interval between :math:`x_0` and :math:`x`), so the same :math:`G(x)`
    to round-off; one call of ``fields`` at all the points instead of one per point.
    """
    xs = np.asarray(xs, dtype=float).reshape(-1)
    t, wt = np.polynomial.legendre.leggauss(16)
    lo, hi = np.minimum(x0, xs), np.maximum(x0, xs)
    h = (hi - lo) / panels                                               # (N,)
    starts = lo[:, None] + np.arange(panels)[None, :] * h[:, None]       # (N, P)
    xi = (starts[:, :, None] + 0.5 * h[:, None, None] * (1.0 + t[None, None, :])).reshape(xs.size, -1)
    w = np.tile(0.5 * wt, panels)[None, :] * h[:, None]                  # (N, 16 P)
    s = _slopes(fields, xi.ravel()).reshape(2, -1, *xi.shape)            # (2, n, N, 16 P)
    G = np.einsum("anxm,alxm,xm->xnl", s, s, w)
    return np.where((xs >= x0)[:, None, None], G, -G)


def _G_on_panels(fields, length: float, anchor: float, panels: int):
    r"""Outer Gauss points ``x``, weights ``w`` on [0, L] and :math:`G(x)` there (m, n, n).

    Breakpoints on both sides of the anchor; :math:`G` at a breakpoint is the
    signed running sum of panel integrals from the anchor, and at a Gauss
    point inside a panel it adds a 16-point rule on the partial panel.
    """
    edges = []
    if anchor > 0.0:
        edges.append(np.linspace(0.0, anchor, panels + 1))
    if anchor < length:
        edges.append(np.linspace(anchor, length, panels + 1))
    b = np.unique(np.concatenate(edges))
    t, wt = np.polynomial.legendre.leggauss(16)
    h = np.diff(b)
    xq = b[:-1, None] + 0.5 * h[:, None] * (1.0 + t[None, :])         # (P, 16) outer points
    wq = 0.5 * h[:, None] * wt[None, :]
    # full-panel integrals of s s^T and the running sum from the anchor
    s_full = _slopes(fields, xq.ravel()).reshape(2, -1, *xq.shape)      # (2, n, P, 16)
    panel = np.einsum("anpg,alpg,pg->pnl", s_full, s_full, wq)
    ia = int(np.argmin(np.abs(b - anchor)))
    Gb = np.zeros((b.size,) + panel.shape[1:])
    for i in range(ia + 1, b.size):
        Gb[i] = Gb[i - 1] + panel[i - 1]
    for i in range(ia - 1, -1, -1):
        Gb[i] = Gb[i + 1] - panel[i]
    # partial panels [b_p, x_q]
    lq = xq - b[:-1, None]                                              # (P, 16)
    xi = b[:-1, None, None] + 0.5 * lq[:, :, None] * (1.0 + t[None, None, :])
    wi = 0.5 * lq[:, :, None] * wt[None, None, :]
    s_part = _slopes(fields, xi.ravel()).reshape(2, -1, *xi.shape)      # (2, n, P, 16, 16)
    part = np.einsum("anpqg,alpqg,pqg->pqnl", s_part, s_part, wi)
    G = Gb[:-1, None] + part
    n = panel.shape[1]
    return xq.ravel(), wq.ravel(), G.reshape(-1, n, n)


def stiffening_invariants(fields, length: float, rhoA: float, anchor: float, points,
                          panels: int = 32, bending=None, EI: tuple[float, float] | None = None) -> StiffeningInvariants:
    r"""The invariants of :class:`StiffeningInvariants` by Gauss quadrature.

    For :math:`G_1, G_2` the double integrals are turned into single ones by
    exchanging the order:

    .. math::

        \int_0^L w(x) \int_{x_0}^{x} g(\xi)\,d\xi\,dx = \int_0^L g(\xi)\,k(\xi)\,d\xi,\qquad
        k(\xi) = \begin{cases} \int_\xi^L w\,dx & \xi > x_0 \\ -\int_0^\xi w\,dx & \xi < x_0 \end{cases}

    with :math:`w = \rho A` for :math:`G_1` and :math:`w = \rho A\,x` for
    :math:`G_2`. :math:`G_3, G_4` use :math:`G(x)` at the Gauss points of
    the same panels (:func:`_G_on_panels`).

    Parameters
    ----------
    fields : callable
        ``x -> (Phi, Psi)`` arrays (3, n, m) of the beam's modes.
    length, rhoA : float
    anchor : float
        :math:`x_0` in [0, L].
    points : iterable of (name, x)
    bending : callable, optional
        ``x -> (slopes, curvatures)`` arrays (2, n, m) of :math:`(u_y', u_z')`
        and :math:`(u_y'', u_z'')`; with ``EI = (EIz, EIy)`` the factors of the
        quartic curvature energy (:func:`curvature_factors`) at the same
        quadrature points as :math:`G_3, G_4`.
    """
    xa, wa = _interval(0.0, anchor, panels)
    xb, wb = _interval(anchor, length, panels)
    x = np.concatenate([xa, xb])
    w = np.concatenate([wa, wb])
    k1 = np.concatenate([-rhoA * xa, rhoA * (length - xb)])
    k2 = np.concatenate([-rhoA * xa ** 2 / 2, rhoA * (length ** 2 - xb ** 2) / 2])
    s = _slopes(fields, x)
    G1 = np.einsum("knm,klm,m->nl", s, s, w * k1)
    G2 = np.einsum("knm,klm,m->nl", s, s, w * k2)
    nodes = {name: foreshortening_G(fields, anchor, float(xp), panels) for name, xp in points}
    xq, wq, Gq = _G_on_panels(fields, length, anchor, panels)
    Phi = fields(xq)[0]                                                 # (3, n, m)
    G3 = np.einsum("akq,qlm,q->aklm", Phi, Gq, rhoA * wq)
    G4 = np.einsum("qkl,qmr,q->klmr", Gq, Gq, rhoA * wq)
    factors = gram_factors(Gq, rhoA * wq, Phi)
    curvature = None
    if bending is not None and EI is not None:
        slopes, curvatures = bending(xq)
        curvature = curvature_factors(slopes, curvatures, wq, float(EI[0]), float(EI[1]))
    return StiffeningInvariants(float(anchor), G1, G2, nodes, G3, G4, factors=factors, curvature=curvature)
