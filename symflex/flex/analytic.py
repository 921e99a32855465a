"""Analytic modes of uniform beams, bars and shafts.

Bending (Euler-Bernoulli) starts from the general solution of
:math:`w'''' = \\beta^4 w` on the unit interval :math:`\\xi = x/L`,

.. math:: w(\\xi) = c_1\\cosh\\beta\\xi + c_2\\sinh\\beta\\xi
                    + c_3\\cos\\beta\\xi + c_4\\sin\\beta\\xi ,

axial and torsion vibration from :math:`u = c_1\\cos\\beta\\xi + c_2\\sin\\beta\\xi`.
The boundary matrix (two conditions per end) is built symbolically with sympy.
For large :math:`\\beta` the hyperbolic columns would grow like
:math:`e^{\\beta}` and ``cosh`` would cancel against itself; so the hyperbolic
pair is replaced, exactly and symbolically, by the bounded pair

.. math:: c_1 = a_1 + a_2 e^{-\\beta},\\quad c_2 = -a_1 + a_2 e^{-\\beta}
          \\;\\Rightarrow\\; c_1\\cosh\\beta\\xi + c_2\\sinh\\beta\\xi
          = a_1 e^{-\\beta\\xi} + a_2 e^{-\\beta(1-\\xi)} ,

a non-singular column transformation (determinant :math:`2e^{-\\beta}`), so the
characteristic equation :math:`\\det B(\\beta) = 0` keeps its roots and all
entries stay in :math:`[-1, 1]`. Rows of derivative order :math:`k` are divided
by :math:`\\beta^k`. Rigid (zero-frequency) modes are the cubic (bending) or
linear (bar) polynomials meeting the end conditions; they are reported apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp
from scipy.optimize import brentq

from symflex.errors import ModeError
from symflex.flex.enums import AxialBC, BendingBC, DeformationKind, bc_pair_name

#: Upper limit of analytic modes per request (beyond it the shapes would need
#: more quadrature points than is sensible for a multibody model).
MAX_ANALYTIC_MODES = 5000

_XI, _BETA = sp.symbols("xi beta", positive=True)


def _order(kind: DeformationKind) -> int:
    return 4 if kind.is_bending else 2


def general_solution(kind: DeformationKind) -> tuple[sp.Expr, tuple[sp.Symbol, ...]]:
    """General solution in the textbook (cosh/sinh/cos/sin) form.

    Returns
    -------
    expr, coefficients
        ``w(xi)`` and the symbols ``c1..c4`` (``c1, c2`` for bars).
    """
    if kind.is_bending:
        c = sp.symbols("c1:5")
        expr = (c[0] * sp.cosh(_BETA * _XI) + c[1] * sp.sinh(_BETA * _XI)
                + c[2] * sp.cos(_BETA * _XI) + c[3] * sp.sin(_BETA * _XI))
        return expr, c
    c = sp.symbols("c1:3")
    return c[0] * sp.cos(_BETA * _XI) + c[1] * sp.sin(_BETA * _XI), c


def boundary_matrix_symbolic(bc_pair, kind: DeformationKind = DeformationKind.BENDING_Y,
                             scaled: bool = True) -> sp.Matrix:
    """Symbolic boundary matrix ``B(beta)`` with ``B c = 0`` for the end conditions.

    Parameters
    ----------
    bc_pair : (left, right)
        :class:`BendingBC` or :class:`AxialBC` pair.
    kind : DeformationKind
    scaled : bool
        If true, use the bounded exponential columns and divide rows of order
        ``k`` by ``beta**k`` (see module docstring); otherwise return the plain
        cosh/sinh form.

    .. math:: B_{rj} = \\beta^{-k_r}\\,
              \\frac{d^{k_r} f_j}{d\\xi^{k_r}}\\Big|_{\\xi = \\xi_r}
    """
    expr, coeffs = general_solution(kind)
    if scaled and kind.is_bending:
        a1, a2 = sp.symbols("a1 a2")
        expr = expr.subs({coeffs[0]: a1 + a2 * sp.exp(-_BETA), coeffs[1]: -a1 + a2 * sp.exp(-_BETA)})
        # Only the hyperbolic functions go to exponentials (cos/sin stay real).
        expr = expr.replace(sp.cosh, lambda arg: (sp.exp(arg) + sp.exp(-arg)) / 2)
        expr = expr.replace(sp.sinh, lambda arg: (sp.exp(arg) - sp.exp(-arg)) / 2)
        expr = sp.expand(sp.powsimp(sp.expand(expr)))
        coeffs = (a1, a2) + tuple(coeffs[2:])
    rows = []
    for end, bc in zip((0, 1), bc_pair):
        for k in bc.zero_derivatives:
            d = sp.diff(expr, _XI, k).subs(_XI, end)
            if scaled:
                d = sp.expand(d / _BETA**k)
            rows.append([sp.powsimp(sp.expand(d.coeff(cj))) for cj in coeffs])
    return sp.Matrix(rows)


@lru_cache(maxsize=None)
def _numeric_family(kind_value: str, pair_names: tuple[str, str]):
    kind = DeformationKind(kind_value)
    enum_cls = BendingBC if kind.is_bending else AxialBC
    pair = tuple(enum_cls(v) for v in pair_names)
    B = boundary_matrix_symbolic(pair, kind, scaled=True)
    matrix_fn = sp.lambdify(_BETA, B, "numpy")
    # Scaled basis functions and derivatives beta^-k d^k/dxi^k, bounded on [0, 1].
    if kind.is_bending:
        basis = [sp.exp(-_BETA * _XI), sp.exp(_BETA * (_XI - 1)), sp.cos(_BETA * _XI), sp.sin(_BETA * _XI)]
    else:
        basis = [sp.cos(_BETA * _XI), sp.sin(_BETA * _XI)]
    basis_fns = [[sp.lambdify((_XI, _BETA), sp.simplify(sp.diff(f, _XI, k) / _BETA**k), "numpy")
                  for f in basis] for k in range(4)]
    return pair, matrix_fn, basis_fns


def characteristic_function(bc_pair, kind: DeformationKind = DeformationKind.BENDING_Y):
    """Return ``f(beta) = det B(beta)`` of the scaled boundary matrix (numeric)."""
    _, matrix_fn, _ = _numeric_family(kind.value, tuple(b.value for b in bc_pair))

    def f(beta: float) -> float:
        return float(np.linalg.det(np.asarray(matrix_fn(beta), dtype=float)))
    return f


def solve_beta(bc_pair, n: int, kind: DeformationKind = DeformationKind.BENDING_Y) -> np.ndarray:
    """First ``n`` positive roots ``beta = b L`` of the characteristic equation.

    Roots are bracketed by a sign scan of :math:`\\det B(\\beta)` (step 0.05,
    well below the asymptotic root spacing :math:`\\pi`) and refined by Brent's
    method to full double precision. The scan starts at 0.2: no uniform beam or
    bar with these end conditions has an elastic root below
    :math:`\\pi/2` (sliding-pinned bending, fixed-free bar), while
    :math:`\\beta \\to 0` is the degenerate limit of the basis, not a mode.

    Accuracy at high counts: the scaled boundary matrix keeps the roots at
    full relative precision (measured 3e-16 against the asymptotes
    :math:`(2k-1)\\pi/2`, :math:`k\\pi`, ... up to 500 modes), but a root is
    only known to :math:`4\\varepsilon\\beta` absolutely, so the phase
    :math:`\\beta\\xi` of the shapes and their end conditions and
    orthogonality lose :math:`\\log_{10}\\beta` digits: measured 5e-14 at 500
    (clamped-free) and 2e-13 at 2000 modes. The scan costs
    :math:`\\beta_n / 0.05` determinant evaluations (2000 modes: 17 s with
    the shapes).
    """
    if n < 0 or n > MAX_ANALYTIC_MODES:
        raise ModeError(f"{n} analytic modes requested", item="n",
                        fix=f"ask for 0 to {MAX_ANALYTIC_MODES} modes")
    f = characteristic_function(bc_pair, kind)
    roots: list[float] = []
    step = 0.05
    lo, flo = 0.2, f(0.2)
    while len(roots) < n:
        hi = lo + step
        fhi = f(hi)
        if flo == 0.0:
            roots.append(lo)
        elif flo * fhi < 0.0:
            roots.append(brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))
        lo, flo = hi, fhi
    return np.array(roots[:n])


def rigid_polynomials(bc_pair, kind: DeformationKind = DeformationKind.BENDING_Y) -> list[sp.Expr]:
    """Zero-frequency shapes: polynomials of degree < order meeting the end conditions.

    .. math:: w(\\xi) = \\sum_{k<p} d_k \\xi^k,\\qquad
              w^{(j)}(\\xi_e) = 0 \\text{ for every end condition } (j, \\xi_e)

    Returns an exact (rational) null-space basis in :math:`\\xi`.
    """
    p = _order(kind)
    d = sp.symbols(f"d0:{p}")
    poly = sum(d[k] * _XI**k for k in range(p))
    rows = []
    for end, bc in zip((0, 1), bc_pair):
        for k in bc.zero_derivatives:
            expr = sp.diff(poly, _XI, k).subs(_XI, end)
            rows.append([expr.coeff(dk) for dk in d])
    null = sp.Matrix(rows).nullspace()
    return [sp.expand(sum(v[k] * _XI**k for k in range(p))) for v in null]


def gauss_panels(length: float, panels: int, points: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre rule on ``[0, length]``: nodes and weights.

    .. math:: \\int_0^L f\\,dx \\approx \\sum_{p}\\sum_{g} w_g\\,\\frac{h}{2}\\,
              f\\Big(x_p + \\frac{h}{2}(1 + t_g)\\Big),\\quad h = L/\\text{panels}
    """
    t, w = np.polynomial.legendre.leggauss(points)
    h = length / panels
    starts = np.arange(panels) * h
    x = (starts[:, None] + 0.5 * h * (1.0 + t[None, :])).ravel()
    wx = np.tile(0.5 * h * w, panels)
    return x, wx


@dataclass(frozen=True)
class AnalyticModes:
    """Mass-normalised analytic modes of a uniform beam, bar or shaft.

    Attributes
    ----------
    kind, bc : DeformationKind, (left, right)
    length : float
    stiffness, inertia : float
        ``EI, rhoA`` (bending), ``EA, rhoA`` (axial) or ``GJ, rhoIp`` (torsion).
    beta_l : ndarray (n,)
        Roots ``b L`` of the characteristic equation.
    coeffs : ndarray (n, 4) or (n, 2)
        Coefficients of the scaled basis, already mass-normalised.
    rigid : tuple of sympy expressions in ``xi``
        Mass-orthonormal rigid shapes (polynomials).
    """

    kind: DeformationKind
    bc: tuple
    length: float
    stiffness: float
    inertia: float
    beta_l: np.ndarray
    coeffs: np.ndarray
    rigid: tuple

    @property
    def omega(self) -> np.ndarray:
        """Circular frequencies.

        .. math:: \\omega = \\frac{(\\beta L)^2}{L^2}\\sqrt{EI/\\rho A}\\ \\text{(bending)},\\qquad
                  \\omega = \\frac{\\beta L}{L}\\sqrt{EA/\\rho A}\\ \\text{(bar)}
        """
        power = 2 if self.kind.is_bending else 1
        return (self.beta_l / self.length) ** power * np.sqrt(self.stiffness / self.inertia)

    def shapes(self, x, deriv: int = 0) -> np.ndarray:
        """Elastic shapes (or their ``deriv``-th x-derivative) at ``x``: (n, len(x)).

        .. math:: \\phi_k^{(j)}(x) = (\\beta_k/L)^j \\sum_i a_{ki}\\,
                  \\beta_k^{-j} f_i^{(j)}(x/L)
        """
        if deriv > 3:
            raise ModeError(f"derivative order {deriv} not available", item="deriv", fix="use 0..3")
        _, _, basis_fns = _numeric_family(self.kind.value, tuple(b.value for b in self.bc))
        xi = np.atleast_1d(np.asarray(x, dtype=float)) / self.length
        out = np.zeros((len(self.beta_l), xi.size))
        for k, (beta, a) in enumerate(zip(self.beta_l, self.coeffs)):
            vals = sum(ai * np.broadcast_to(fn(xi, beta), xi.shape) for ai, fn in zip(a, basis_fns[deriv]))
            out[k] = (beta / self.length) ** deriv * vals
        return out

    def rigid_shapes(self, x, deriv: int = 0) -> np.ndarray:
        """Rigid shapes (mass-normalised polynomials) at ``x``: (r, len(x))."""
        xv = np.atleast_1d(np.asarray(x, dtype=float))
        out = np.zeros((len(self.rigid), xv.size))
        for k, poly in enumerate(self.rigid):
            d = sp.diff(poly, _XI, deriv) / sp.Float(self.length) ** deriv
            out[k] = np.broadcast_to(sp.lambdify(_XI, d, "numpy")(xv / self.length), xv.shape)
        return out


def _quadrature_for(beta_max: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    # About 16 Gauss points per half wave: the squared shape is integrated to
    # round-off for every mode of the set.
    panels = int(np.ceil(max(beta_max, 1.0) / np.pi)) + 4
    return gauss_panels(length, panels)


def analytic_modes(bc_pair, n: int, length: float, stiffness: float, inertia: float,
                   kind: DeformationKind = DeformationKind.BENDING_Y) -> AnalyticModes:
    """Compute ``n`` elastic modes and the rigid modes of a uniform member.

    Shapes are normalised to :math:`\\int_0^L \\mu\\,\\phi_k^2\\,dx = 1`
    (:math:`\\mu` = ``inertia``) with the sign chosen so that the first
    non-vanishing of :math:`\\phi, \\phi', \\phi'', \\phi'''` at :math:`x = L`
    is positive.
    """
    for name, value in (("length", length), ("stiffness", stiffness), ("inertia", inertia)):
        if not (np.isfinite(value) and value > 0):
            raise ModeError(f"{name} = {value} must be positive", item=name, fix=f"give a positive {name}")
    enum_cls = BendingBC if kind.is_bending else AxialBC
    if not all(isinstance(b, enum_cls) for b in bc_pair):
        raise ModeError(f"end conditions {bc_pair} do not fit {kind.value} modes", item="bc",
                        fix=f"use {enum_cls.__name__} values")
    beta = solve_beta(bc_pair, n, kind)
    _, matrix_fn, basis_fns = _numeric_family(kind.value, tuple(b.value for b in bc_pair))
    xq, wq = _quadrature_for(beta.max() if n else 1.0, 1.0)
    coeffs = np.zeros((n, 4 if kind.is_bending else 2))
    for k, b in enumerate(beta):
        _, _, vh = np.linalg.svd(np.asarray(matrix_fn(b), dtype=float))
        a = vh[-1]
        vals = sum(ai * np.broadcast_to(fn(xq, b), xq.shape) for ai, fn in zip(a, basis_fns[0]))
        a = a / np.sqrt(inertia * length * np.dot(wq, vals**2))
        end = [sum(ai * fn(1.0, b) for ai, fn in zip(a, basis_fns[j])) for j in range(4)]
        first = next(v for v in end if abs(v) > 1e-6 * max(abs(e) for e in end))
        coeffs[k] = np.sign(first) * a
    rigid = _orthonormal_rigid(rigid_polynomials(bc_pair, kind), length, inertia)
    return AnalyticModes(kind, tuple(bc_pair), float(length), float(stiffness), float(inertia),
                         beta, coeffs, rigid)


def _orthonormal_rigid(polys, length: float, inertia: float) -> tuple:
    """Gram-Schmidt in :math:`\\langle f, g\\rangle = \\mu L\\int_0^1 f g\\,d\\xi` (exact)."""
    out: list[sp.Expr] = []
    mu_l = sp.nsimplify(inertia) * sp.nsimplify(length)
    for p in polys:
        v = p
        for q in out:
            v = v - mu_l * sp.integrate(v * q, (_XI, 0, 1)) * q
        v = sp.expand(v / sp.sqrt(mu_l * sp.integrate(v * v, (_XI, 0, 1))))
        out.append(v)
    return tuple(out)


def describe(bc_pair) -> str:
    """Short text of a pair, e.g. ``'pinned-free'``."""
    return bc_pair_name(bc_pair)
