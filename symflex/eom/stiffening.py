r"""Geometric stiffening of flexible beams from the foreshortening of bending.

A beam that bends shortens: to second order in the lateral displacement the
axial displacement of the section at :math:`x` is

.. math::

    w(x) = u_x^{fs}(x) = -\tfrac12\,\eta^T G(x)\,\eta, \qquad
    G(x) = \int_{x_0}^{x} \big(\phi_y'\phi_y'^T + \phi_z'\phi_z'^T\big)\,d\xi ,

with :math:`\phi_y' = \Psi_z` and :math:`\phi_z' = -\Psi_y` the bending slopes
of the modes and :math:`x_0` the anchor: the beam's point at its joint toward
the root of the spanning tree (the end whose kinematic condition holds the
axial field; :math:`x_0 = 0` when there is no such joint). Integrals run in
the signed sense, so points on both sides of an interior anchor move toward it.

The foreshortening enters the model in two places, both energy-consistent:

1. Joint nodes: the node translation of the kinematics is
   :math:`\Phi_p\eta + e_x w(x_p)` (exact in the node's motion), so a
   load a joint transmits (the tension of a pendulum's second link) does work
   through the foreshortening.
2. The body's own distributed mass, in one of two forms
   (:class:`StiffeningForm`).

**Exact form** (default). The material point is at
:math:`s = c + u + e\,w`, :math:`u = \Phi\eta`, :math:`e = e_x`, in body
components, with the velocity

.. math::

    v = \bar v + \bar\omega\times s + \hat\Phi\,\dot\eta, \qquad
    \hat\Phi_k = \phi_k + e\,w_k, \quad w_k = \partial w/\partial\eta_k = -(G\eta)_k ,

and :math:`T = \tfrac12\int |v|^2\,dm` is kept exactly: a quadratic form of the
speeds with the Gram matrix :math:`\int L^T L\,dm`, positive semi-definite by
construction. The equations are those of Jourdain's principle with the exact
partial velocities :math:`(I, -\tilde s, \hat\Phi)` and the acceleration
:math:`a = \bar a + \bar\alpha\times s + \bar\omega\times(\bar\omega\times s)
+ 2\bar\omega\times\dot s + \hat\Phi\ddot\eta + e\,\ddot w_b`,
:math:`\ddot w_b = -\dot\eta^T G\dot\eta`, i.e. Lagrange's equations of
:math:`T` (so they conserve energy). Beyond the linear field's invariants they
need

.. math::

    G_1 = \int\rho A\,G\,dx,\quad G_2 = \int\rho A\,x\,G\,dx,\quad
    G_3[\alpha,k,l,m] = \int\rho A\,\phi_{k\alpha}\,G_{lm}\,dx,\quad
    G_4[k,l,m,r] = \int\rho A\,G_{kl}\,G_{mr}\,dx .

With the contractions :math:`C(a,b)_{\alpha k} = G_3[\alpha,k,l,m] a_l b_m`
(:math:`= \int \phi_{k\alpha}\, a^TGb`),
:math:`D(a,b)_{\alpha k} = G_3[\alpha,m,k,l] a_m b_l`
(:math:`= \int (\Phi a)_\alpha (Gb)_k`),
:math:`F(a,b)_{kl} = G_4[k,m,l,r] a_m b_r` (:math:`= \int (Ga)_k (Gb)_l`) and
:math:`E(a,b)_{km} = G_4[k,m,l,r] a_l b_r`, the moments of the axial field are

.. math::

    \int w\,dm = -\tfrac12\eta^TG_1\eta,\quad \int x w\,dm = -\tfrac12\eta^TG_2\eta,\quad
    \int w\,\phi_k\,dm = -\tfrac12 C(\eta,\eta)_k,\quad
    \int w_k\,u\,dm = -D(\eta,\eta)_k,\quad
    \int w_k w_l\,dm = F(\eta,\eta)_{kl},

(all evaluated through the low-rank factors of :class:`GramFactors`,
:func:`_factored_contractions`, at :math:`O(R n^2)` cost instead of
:math:`O(n^4)`), and the additions to the linear field's body matrix (ordered
:math:`\bar a, \bar\alpha, \ddot\eta`; :math:`W_u = \int w u\,dm`,
:math:`W_2 = \int w^2 dm`, :math:`W_0 = \int w\,dm`, :math:`W_1 = \int xw\,dm`) are

.. math::

    M_{tr} = -W_0\tilde e,\quad M_{t\eta} = -e\,(G_1\eta)^T,\quad
    M_{rr} = (2W_1 + W_2)(I - ee^T) + 2W_{u,x} I - W_u e^T - e W_u^T,\\
    M_{r\eta,k} = e\times\big(D(\eta,\eta)_k - \tfrac12 C(\eta,\eta)_k\big),\quad
    M_{\eta\eta} = F(\eta,\eta) - P_x - P_x^T,\ (P_x)_{kl} = G_3[x,k,l,m]\eta_m ,

with the velocity terms (:math:`\Omega_2 = \bar\omega\times(\bar\omega\times e)`,
:math:`X = \int\dot s\,s^T dm` of the axial field)

.. math::

    f_t &= \Omega_2 W_0 + 2(\bar\omega\times e)\dot W_0 + e\,\ddot W_{0b},\\
    f_r &= \bar\omega\times M_{rr}\bar\omega + 2(\bar\omega\,\mathrm{tr}X - X\bar\omega)
          + e\times C(\dot\eta,\dot\eta)\eta,\\
    f_{\eta,k} &= \Omega_2\cdot\big(-e(G_2\eta)_k - D(\eta,\eta)_k + \tfrac12 e(F\eta)_k
          - \tfrac12 C(\eta,\eta)_k\big)
          + 2(\bar\omega\times e)\cdot\big(D(\dot\eta,\eta)_k - C(\dot\eta,\eta)_k\big)
          + (E(\dot\eta,\dot\eta)\eta)_k - C(\dot\eta,\dot\eta)_{xk}.

The term :math:`\Omega_2\cdot(-e)(G_2\eta)_k = (\bar\omega_y^2+\bar\omega_z^2)(G_2\eta)_k`
together with :math:`-\bar a_x (G_1\eta)_k` from :math:`M_{\eta t}` is the
motion-dependent geometric stiffness :math:`K_G(\bar a,\bar\omega)\eta`
(centrifugal tension, axial inertia load of the frame's acceleration).

**First-order form** (:attr:`StiffeningForm.FIRST_ORDER`, the older model):
with :math:`R_0 = r + A c` the rigid reference position and
:math:`U = A e\,w`, :math:`T = T_{lin} + \int \dot R_0\cdot\dot U\,dm`, i.e.
only the terms with :math:`G_1, G_2` above. This :math:`T` is not a sum of
squares: when the mass matrix is already nearly singular (clamped modes at a
revolute joint nearly repeat the joint rotation) its terms can make it
indefinite and the integration fail. Kept for comparison only.

Gravity adds, in both forms, the exact potential :math:`V_1 = -\int \bar g\cdot
e\,w\,dm = \tfrac12 \bar g_x\,\eta^T G_1\eta` with the force
:math:`(0,\; (e\times\bar g) W_0,\; -\bar g_x G_1\eta)`.

The exact form adds the quartic curvature energy of the inextensible beam,
:math:`V_4 = \tfrac12\sum_\rho\sigma_\rho(\eta^T C_\rho\eta)^2`
(:class:`symflex.flex.stiffening.CurvatureFactors`; in one plane
:math:`\tfrac12\int EI\,u''^2u'^2dx`), to the potential and its gradient
:math:`2\sum_\rho\sigma_\rho(\eta^TC_\rho\eta)C_\rho\eta` to the elastic forces.

**How the contractions are evaluated** (:class:`Contractions`). ``CALLED``
(default): the sympy equations hold one placeholder symbol per entry of the
contractions above and of :math:`G_1\eta, G_2\eta` (:class:`ContractionCall`),
and the numeric layer (:mod:`symflex.numeric.contractions`) evaluates them by
two CasADi functions per body of small dense matrix products (the factors
their constants), which the generated code calls: their size does not grow
with the mode count, and the derivatives of the calls are calls of their
derivatives. ``EXPANDED``: the contractions as
scalar sympy expressions (the reference; :math:`O(R n^2)` terms).
"""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass, field

import numpy as np
import sympy

from symflex.eom.frames import skew
from symflex.eom.parameters import ParameterTable
from symflex.flex.stiffening import GramFactors, StiffeningForm, StiffeningInvariants

Matrix = sympy.Matrix
_E = Matrix([1, 0, 0])


class Contractions(enum.Enum):
    """How the exact form's contractions of the factors are put into the equations (module docstring)."""

    CALLED = "called"
    EXPANDED = "expanded"


#: The contraction values of the factors that :func:`stiffening_terms` reads (``values``).
CONTRACTION_OUTPUTS = ("C_ee", "C_de", "C_dd", "D_ee", "D_de", "Px", "F", "Feta", "Eeta", "W2", "wdw", "V4", "dV4")
#: Values of G1, G2 that ``values`` may hold too (a :class:`ContractionCall` does); else they are built here.
MOMENT_OUTPUTS = ("G1eta", "G2eta", "W0", "W1", "W0d", "W1d", "G1dd")


# ------------------------------------------------------------------ symbols
@dataclass(frozen=True)
class StiffeningSymbols:
    r"""Symbolic foreshortening invariants of one body (parameters of ``p``).

    ``G3`` maps ``(alpha, k, l, m)`` (all index orders) to an expression and
    ``G4`` maps ``(k, l, m, r)``; ``B`` holds the factors :math:`B_\rho`
    (n x n) and ``H`` the matching :math:`H_{\cdot\cdot\rho}` (3 x n) of
    :class:`GramFactors`. With factors (the default) ``G3`` and ``G4`` are
    empty, without them ``B`` and ``H``; all are empty for the first-order form.
    """

    G1: Matrix
    G2: Matrix
    nodes: dict          # point -> n x n Matrix
    G3: dict
    G4: dict
    form: StiffeningForm = StiffeningForm.EXACT
    B: tuple = ()
    H: tuple = ()
    C: tuple = ()          # curvature factors C_rho (n x n), exact form only
    sign: tuple = ()       # their signs sigma_rho (numbers)
    numbers: "FactorNumbers | None" = None   # the factors as numbers (Contractions.CALLED)
    packed: tuple = ()     # the parameters of G1, G2, nodes' G in registration order (consecutive in p)

    @property
    def factored(self) -> bool:
        return bool(self.B)

    @classmethod
    def build(cls, name: str, data: StiffeningInvariants, table: ParameterTable,
              numeric_factors: bool = False) -> "StiffeningSymbols":
        """Register the invariants in ``table``.

        With ``numeric_factors`` (``Contractions.CALLED``) the Gram and
        curvature factors are not parameters but numbers (``numbers``), the
        constants of the generated contraction functions: they are derived
        data of the mode shapes, and as parameters every one of them would be
        a column of the Jacobians with respect to ``p`` the generated DAE
        code carries (n = 12: 2.5k parameters). ``G1``, ``G2`` and the nodes'
        ``G`` stay parameters (``packed``, the functions' input ``q``).
        """
        n = np.asarray(data.G1).shape[0]
        first = len(table.symbols)
        G1 = table.symmetric(f"{name}_G1", data.G1, n)
        G2 = table.symmetric(f"{name}_G2", data.G2, n)
        nodes = {p: table.symmetric(f"{name}_{p}_G", G, n) for p, G in sorted(data.nodes.items())}
        packed = tuple(table.symbols[first:])      # G1, G2, the nodes' G: consecutive in p
        form = data.form
        if numeric_factors and form is StiffeningForm.EXACT and data.factors is not None and data.factors.rank:
            return cls(G1, G2, nodes, {}, {}, form, numbers=FactorNumbers.of(data, table.zero_tol), packed=packed)
        if form is StiffeningForm.FIRST_ORDER:
            warnings.warn(f"{name}: first-order foreshortening kinetic energy; it is not positive "
                          "definite and can make the mass matrix indefinite (use StiffeningForm.EXACT)",
                          stacklevel=3)
            return cls(G1, G2, nodes, {}, {}, form)
        if data.factors is not None and data.factors.rank:
            B, H = _factor_symbols(table, name, data.factors, n)
            G3, G4 = {}, {}
        elif data.G3 is None or data.G4 is None:
            raise ValueError(f"{name}: exact stiffening needs the invariants G3 and G4 or their factors")
        else:
            B, H = (), ()
            G3, G4 = _g3_symbols(table, name, data.G3, n), _g4_symbols(table, name, data.G4, n)
        C, sign = (), ()
        if data.curvature is not None and data.curvature.rank:
            C = tuple(table.symmetric(f"{name}_C{r}", data.curvature.C[r], n) for r in range(data.curvature.rank))
            sign = tuple(int(v) for v in data.curvature.sign)
        return cls(G1, G2, nodes, G3, G4, form, B, H, C, sign)

    def node_shortening(self, point: str, eta: Matrix) -> sympy.Expr:
        r""":math:`u_x^{fs}(x_p) = -\tfrac12\eta^T G(x_p)\eta`."""
        return -(eta.T * self.nodes[point] * eta)[0] / 2


@dataclass(frozen=True)
class FactorNumbers:
    """The factors of :class:`GramFactors` and :class:`CurvatureFactors` as arrays (entries below
    ``zero_tol`` of each array's largest are exact zeros, as the parameter table makes them)."""

    B: np.ndarray       # (R, n, n)
    H: np.ndarray       # (3, n, R)
    C: np.ndarray       # (Rc, n, n)
    sign: np.ndarray    # (Rc,)

    @classmethod
    def of(cls, data: StiffeningInvariants, zero_tol: float) -> "FactorNumbers":
        def clean(a):
            a = np.array(a, dtype=float)
            a[np.abs(a) <= zero_tol * max(float(np.abs(a).max(initial=0.0)), 1e-300)] = 0.0
            return a

        B = clean(data.factors.B)
        B = 0.5 * (B + np.transpose(B, (0, 2, 1)))
        n = B.shape[1]
        cv = data.curvature
        C = np.zeros((0, n, n)) if cv is None else clean(0.5 * (cv.C + np.transpose(cv.C, (0, 2, 1))))
        sign = np.zeros(0) if cv is None else np.asarray(cv.sign, dtype=float)
        return cls(B, clean(data.factors.H), C, sign)


def _factor_symbols(table: ParameterTable, name: str, factors: GramFactors, n: int) -> tuple:
    """Parameters ``<name>_B<rho>_k_l`` (k <= l) and ``<name>_H<rho>_a_k``; structural zeros stay zeros."""
    B = tuple(table.symmetric(f"{name}_B{r}", factors.B[r], n) for r in range(factors.rank))
    Hv = np.asarray(factors.H, dtype=float)
    scale = max(float(np.abs(Hv).max(initial=0.0)), 1e-300)
    H = tuple(Matrix(table.array(f"{name}_H{r}", Hv[:, :, r], scale=scale)) for r in range(factors.rank))
    return B, H


def _g3_symbols(table: ParameterTable, name: str, values: np.ndarray, n: int) -> dict:
    """One parameter per ``(alpha, k, l <= m)``; nonzero entries only, both ``(l, m)`` orders as keys."""
    values = np.asarray(values, dtype=float)
    scale = max(float(np.abs(values).max(initial=0.0)), 1e-300)
    out = {}
    for a in range(3):
        for k in range(n):
            for l in range(n):
                for m in range(l, n):
                    e = table.entry(f"{name}_G3_{a}_{k}_{l}_{m}", 0.5 * (values[a, k, l, m] + values[a, k, m, l]), scale)
                    if e != 0:
                        out[(a, k, l, m)] = out[(a, k, m, l)] = e
    return out


def _g4_symbols(table: ParameterTable, name: str, values: np.ndarray, n: int) -> dict:
    """One parameter per class of ``(k, l, m, r)`` under ``k<->l``, ``m<->r``, ``(kl)<->(mr)``."""
    values = np.asarray(values, dtype=float)
    scale = max(float(np.abs(values).max(initial=0.0)), 1e-300)
    out = {}
    for idx in np.ndindex(values.shape):
        k, l, m, r = idx
        p, q = (min(k, l), max(k, l)), (min(m, r), max(m, r))
        key = p + q if p <= q else q + p
        if key not in out:
            k0, l0, m0, r0 = key
            orbit = {(k0, l0, m0, r0), (l0, k0, m0, r0), (k0, l0, r0, m0), (l0, k0, r0, m0),
                     (m0, r0, k0, l0), (r0, m0, k0, l0), (m0, r0, l0, k0), (r0, m0, l0, k0)}
            v = float(np.mean([values[o] for o in orbit]))
            out[key] = table.entry(f"{name}_G4_{k0}_{l0}_{m0}_{r0}", v, scale)
        out[idx] = out[key]
    return {k: v for k, v in out.items() if len(k) == 4 and v != 0}


# ------------------------------------------------------------------ equations
@dataclass(frozen=True)
class StiffeningTerms:
    """Additions to a body's floating-frame equations, ordered ``(a, alpha, eta_dd)``.

    ``M`` adds to the body's mass block, ``f`` to its inertia forces at zero
    generalised accelerations (moved to the right with a minus sign),
    ``f_gravity`` to the applied forces and ``potential`` to the potential energy.
    """

    M: Matrix
    f: Matrix
    f_gravity: Matrix
    potential: sympy.Expr


def stiffening_terms(sym: StiffeningSymbols, eta: Matrix, etad: Matrix, a_bar: Matrix,
                     alpha_bar: Matrix, omega: Matrix, g_bar: Matrix, values: dict | None = None) -> StiffeningTerms:
    """Evaluate the foreshortening terms of the module docstring in the body's form.

    Parameters
    ----------
    sym : StiffeningSymbols
    eta, etad : Matrix (n x 1)
    a_bar, alpha_bar : Matrix (3 x 1)
        Bias accelerations (at zero generalised accelerations), body components.
    omega, g_bar : Matrix (3 x 1)
        Angular velocity and gravity, body components.
    values : dict, optional
        The exact form's contraction values (:data:`CONTRACTION_OUTPUTS`,
        optionally :data:`MOMENT_OUTPUTS`): placeholders of a
        :class:`ContractionCall` or, by default, the sympy expressions of
        :func:`expanded_values`.
    """
    n = eta.shape[0]
    e = _E
    et = skew(e)
    if values is not None and "G1eta" in values:
        G1eta, G2eta = values["G1eta"], values["G2eta"]
        W0, W1, W0d, W1d, G1dd = (values[k][0] for k in ("W0", "W1", "W0d", "W1d", "G1dd"))
    else:
        G1eta, G2eta = sym.G1 * eta, sym.G2 * eta
        W0 = -(eta.T * G1eta)[0] / 2
        W1 = -(eta.T * G2eta)[0] / 2
        W0d = -(etad.T * G1eta)[0]
        W1d = -(etad.T * G2eta)[0]
        G1dd = (etad.T * sym.G1 * etad)[0]
    omega_x_e = omega.cross(e)
    Omega2 = omega.cross(omega_x_e)
    M = sympy.zeros(6 + n, 6 + n)
    M[0:3, 3:6] = -W0 * et                       # (alpha x e) W0
    M[3:6, 0:3] = W0 * et                        # e x a W0
    M[0:3, 6:] = -e * G1eta.T                    # e * (-eta^T G1 eta_dd)
    M[6:, 0:3] = -G1eta * e.T                    # -a_x G1 eta
    f_v = sympy.zeros(6 + n, 1)
    f_v[0:3, 0] = Omega2 * W0 + 2 * omega_x_e * W0d - e * G1dd
    potential = -g_bar[0] * W0
    if sym.form is StiffeningForm.FIRST_ORDER:
        M[3:6, 3:6] = 2 * W1 * (sympy.eye(3) - e * e.T)
        f_v[3:6, 0] = e.cross(2 * Omega2 * W1 + 2 * omega_x_e * W1d)
        f_v[6:, 0] = (omega[1] ** 2 + omega[2] ** 2) * G2eta
    else:
        c = expanded_values(sym, eta, etad) if values is None else values
        _exact_terms(c, eta, etad, omega, Omega2, omega_x_e, W1, W1d, G2eta, M, f_v)
        # quartic curvature energy: its gradient is an elastic force (on the left, as Ke eta)
        f_v[6:, 0] += c["dV4"]
        potential += c["V4"][0]
    bias = Matrix.vstack(a_bar, alpha_bar, sympy.zeros(n, 1))
    f = M * bias + f_v
    f_grav = Matrix.vstack(sympy.zeros(3, 1), e.cross(g_bar) * W0, -g_bar[0] * G1eta)
    return StiffeningTerms(M, f, f_grav, potential)


def expanded_values(sym: StiffeningSymbols, eta: Matrix, etad: Matrix) -> dict:
    r"""The contraction values of :data:`CONTRACTION_OUTPUTS` as sympy expressions (``Contractions.EXPANDED``).

    From the factors (:func:`_factored_contractions`) or the full tensors
    (:func:`_full_contractions`), with :math:`F\eta`, :math:`W_2 = \eta^TF\eta/4`,
    :math:`\dot\eta^TF\eta/2` and the curvature energy :math:`V_4` and its gradient.
    """
    c = _factored_contractions(sym, eta, etad) if sym.factored else _full_contractions(sym, eta, etad)
    out = dict(zip(("C_ee", "C_de", "C_dd", "D_ee", "D_de", "Px", "F", "Eeta"), c))
    Feta = out["F"] * eta
    out["Feta"] = Feta
    out["W2"] = Matrix([(eta.T * Feta)[0] / 4])
    out["wdw"] = Matrix([(etad.T * Feta)[0] / 2])
    t = [(eta.T * (C * eta))[0] for C in sym.C]
    out["V4"] = Matrix([sympy.Add(*[sg * ti ** 2 for sg, ti in zip(sym.sign, t)]) / 2])
    out["dV4"] = Matrix(eta.shape[0], 1, lambda k, _: sympy.Add(
        *[2 * sg * ti * (C[k, :] * eta)[0] for sg, ti, C in zip(sym.sign, t, sym.C)]))
    return out


@dataclass(frozen=True)
class ContractionCall:
    r"""One body's contraction values as placeholders of numeric function calls (``Contractions.CALLED``).

    The numeric layer (:mod:`symflex.numeric.contractions`) builds the
    functions of :math:`(\eta, q)` and :math:`(\eta, \dot\eta, q)` with the factors
    ``numbers`` as constants and :math:`q` the parameters of :math:`G_1, G_2`, and maps every placeholder to the matching output
    entry of their calls.

    Attributes
    ----------
    name : str
        The body's symbol name (prefix of the functions' names).
    eta, etad : Matrix (n x 1)
        Coordinates and speeds (symbols of ``y``, ``yd``).
    numbers : FactorNumbers
    G1, G2 : Matrix (n x n)
        Entries symbols of ``packed``, numbers when baked, or 0.
    nodes : tuple of str
        The body's points with :math:`G(x_p) \ne 0`; ``node_G`` their
        :math:`G(x_p)` (n x n Matrix, entries as ``G1``).
    packed : tuple of Symbol
        The parameters of ``G1``, ``G2`` and ``node_G``, consecutive in ``p``
        (the functions' input ``q``).
    values : dict
        Output name -> Matrix of placeholders (0 where structurally zero).
    """

    name: str
    eta: Matrix
    etad: Matrix
    numbers: FactorNumbers
    G1: Matrix
    G2: Matrix
    nodes: tuple
    node_G: tuple
    packed: tuple
    values: dict = field(repr=False)

    def node_values(self, point: str) -> tuple | None:
        r"""Placeholders :math:`(G(x_p)\eta,\ \eta^TG(x_p)\eta,\ \dot\eta^TG(x_p)\dot\eta)` of a joint node
        (``None`` where :math:`G(x_p) = 0`)."""
        if point not in self.nodes:
            return None
        i = self.nodes.index(point)
        return self.values[f"N{i}_eta"], self.values[f"N{i}_ee"][0], self.values[f"N{i}_dd"][0]

    @property
    def rows(self) -> list[int]:
        """Components alpha of the translational field (rows of H) that are not zero."""
        return [a for a in range(3) if np.any(self.numbers.H[a] != 0.0)]

    @property
    def placeholders(self) -> dict:
        """Placeholder symbol -> (output name, row, column)."""
        out = {}
        for key, mat in self.values.items():
            for i in range(mat.shape[0]):
                for j in range(mat.shape[1]):
                    if isinstance(mat[i, j], sympy.Symbol):
                        out.setdefault(mat[i, j], (key, i, j))
        return out


def contraction_call(sym: StiffeningSymbols, name: str, eta: Matrix, etad: Matrix) -> ContractionCall:
    """Placeholders for the contraction values of one body (entries that are structural zeros stay 0)."""
    n = eta.shape[0]
    num = sym.numbers
    rows = [a for a in range(3) if np.any(num.H[a] != 0.0)]
    curved = num.C.shape[0] > 0

    def ph(key, i, j=None):
        return sympy.Symbol(f"{name}__fs_{key}_{i}" + ("" if j is None else f"_{j}"), real=True)

    values = {}
    for key in ("C_ee", "C_de", "C_dd", "D_ee", "D_de"):
        values[key] = Matrix(3, n, lambda a, k: ph(key, a, k) if a in rows else sympy.Integer(0))
    values["Px"] = Matrix(n, n, lambda k, l: ph("Px", k, l) if 0 in rows else sympy.Integer(0))
    values["F"] = Matrix(n, n, lambda k, l: ph("F", min(k, l), max(k, l)))
    for key in ("Feta", "Eeta"):
        values[key] = Matrix(n, 1, lambda k, _: ph(key, k))
    for key in ("W2", "wdw"):
        values[key] = Matrix([ph(key, 0)])
    values["V4"] = Matrix([ph("V4", 0) if curved else sympy.Integer(0)])
    values["dV4"] = Matrix(n, 1, lambda k, _: ph("dV4", k) if curved else sympy.Integer(0))
    for key in ("G1eta", "G2eta"):
        values[key] = Matrix(n, 1, lambda k, _: ph(key, k))
    for key in ("W0", "W1", "W0d", "W1d", "G1dd"):
        values[key] = Matrix([ph(key, 0)])
    # nodes whose G(x_p) is not zero (the anchor's is: its foreshortening vanishes, and sympy drops it)
    nodes = tuple(p for p in sorted(sym.nodes) if any(v != 0 for v in sym.nodes[p]))
    for i, _ in enumerate(nodes):
        values[f"N{i}_eta"] = Matrix(n, 1, lambda k, _: ph(f"N{i}_eta", k))
        values[f"N{i}_ee"] = Matrix([ph(f"N{i}_ee", 0)])
        values[f"N{i}_dd"] = Matrix([ph(f"N{i}_dd", 0)])
    return ContractionCall(name, eta, etad, num, sym.G1, sym.G2, nodes, tuple(sym.nodes[p] for p in nodes),
                           sym.packed, values)


def _contract3(sym: StiffeningSymbols, n: int, a: Matrix) -> list:
    r""":math:`P[\alpha][k][l] = G_3[\alpha,k,l,m]\,a_m` as nested lists of expressions."""
    return [[[sympy.Add(*[sym.G3[(al, k, l, m)] * a[m] for m in range(n) if (al, k, l, m) in sym.G3])
              for l in range(n)] for k in range(n)] for al in range(3)]


def _contract4(sym: StiffeningSymbols, n: int, a: Matrix) -> list:
    r""":math:`R[k][l][m] = G_4[k,l,m,r]\,a_r` (index order of :math:`G_4`)."""
    return [[[sympy.Add(*[sym.G4[(k, l, m, r)] * a[r] for r in range(n) if (k, l, m, r) in sym.G4])
              for m in range(n)] for l in range(n)] for k in range(n)]


def _full_contractions(sym: StiffeningSymbols, eta: Matrix, etad: Matrix) -> tuple:
    r"""The contractions of :math:`G_3, G_4` the exact form needs, from the full tensors (:math:`O(n^4)`).

    Returns :math:`C(\eta,\eta), C(\dot\eta,\eta), C(\dot\eta,\dot\eta), D(\eta,\eta),
    D(\dot\eta,\eta)` (3 x n), :math:`P_x` (n x n), :math:`F(\eta,\eta)` (n x n) and
    :math:`E(\dot\eta,\dot\eta)\eta` (n x 1), in the notation of the module docstring.
    """
    n = eta.shape[0]
    P = _contract3(sym, n, eta)                   # G3[a,k,l,m] eta_m
    Pd = _contract3(sym, n, etad)                 # G3[a,k,l,m] etad_m
    R = _contract4(sym, n, eta)                   # G4[k,l,m,r] eta_r
    Rd = _contract4(sym, n, etad)
    # C(a,b)[:,k] = sum_l P(b)[:,k,l] a_l;  D(a,b)[:,k] = sum_m a_m P(b)[:,m,k]
    C_ee = Matrix(3, n, lambda al, k: sympy.Add(*[P[al][k][l] * eta[l] for l in range(n)]))
    C_de = Matrix(3, n, lambda al, k: sympy.Add(*[P[al][k][l] * etad[l] for l in range(n)]))
    C_dd = Matrix(3, n, lambda al, k: sympy.Add(*[Pd[al][k][l] * etad[l] for l in range(n)]))
    D_ee = Matrix(3, n, lambda al, k: sympy.Add(*[eta[m] * P[al][m][k] for m in range(n)]))
    D_de = Matrix(3, n, lambda al, k: sympy.Add(*[etad[m] * P[al][m][k] for m in range(n)]))
    Px = Matrix(n, n, lambda k, l: P[0][k][l])    # G3[x,k,l,m] eta_m (axial modes only)
    # F(eta,eta)[k,l] = G4[k,m,l,r] eta_m eta_r = int w_k w_l dm;  E(etad,etad)[k,m] = G4[k,m,l,r] etad_l etad_r
    F_ee = Matrix(n, n, lambda k, l: sympy.Add(*[R[k][m][l] * eta[m] for m in range(n)]))
    E_dd = Matrix(n, n, lambda k, m: sympy.Add(*[Rd[k][m][l] * etad[l] for l in range(n)]))
    return C_ee, C_de, C_dd, D_ee, D_de, Px, F_ee, E_dd * eta


def _factored_contractions(sym: StiffeningSymbols, eta: Matrix, etad: Matrix) -> tuple:
    r"""The contractions of :func:`_full_contractions` from the factors (:math:`O(R n^2)`).

    With :math:`b_\rho = B_\rho\eta`, :math:`s_\rho = \eta^T B_\rho\eta`,
    :math:`x_\rho = \dot\eta^T B_\rho\eta`, :math:`d_\rho = \dot\eta^T B_\rho\dot\eta`:

    .. math::

        C(\eta,\eta) = \sum_\rho s_\rho H_\rho,\quad
        C(\dot\eta,\eta) = \sum_\rho x_\rho H_\rho,\quad
        C(\dot\eta,\dot\eta) = \sum_\rho d_\rho H_\rho,\quad
        D(a,\eta) = \sum_\rho (H_\rho a)\,b_\rho^T,\\
        P_x = \sum_\rho H_{\rho,x\cdot}^T b_\rho^T,\quad
        F(\eta,\eta) = \sum_\rho b_\rho b_\rho^T,\quad
        E(\dot\eta,\dot\eta)\eta = \sum_\rho d_\rho b_\rho .
    """
    n = eta.shape[0]
    R = len(sym.B)
    b = [B * eta for B in sym.B]
    s_ = [(eta.T * bv)[0] for bv in b]
    x_ = [(etad.T * bv)[0] for bv in b]
    d_ = [(etad.T * (B * etad))[0] for B in sym.B]
    He = [H * eta for H in sym.H]
    Hd = [H * etad for H in sym.H]
    H = sym.H

    def total(term):
        # one flat Add per entry (repeated += would re-flatten R times)
        return sympy.Add(*[term(r) for r in range(R)])

    C_ee = Matrix(3, n, lambda a, k: total(lambda r: s_[r] * H[r][a, k]))
    C_de = Matrix(3, n, lambda a, k: total(lambda r: x_[r] * H[r][a, k]))
    C_dd = Matrix(3, n, lambda a, k: total(lambda r: d_[r] * H[r][a, k]))
    D_ee = Matrix(3, n, lambda a, k: total(lambda r: He[r][a] * b[r][k]))
    D_de = Matrix(3, n, lambda a, k: total(lambda r: Hd[r][a] * b[r][k]))
    Px = Matrix(n, n, lambda k, l: total(lambda r: H[r][0, k] * b[r][l]))
    F_ee = Matrix(n, n, lambda k, l: total(lambda r: b[r][k] * b[r][l]))
    Eeta = Matrix(n, 1, lambda k, _: total(lambda r: d_[r] * b[r][k]))
    return C_ee, C_de, C_dd, D_ee, D_de, Px, F_ee, Eeta


def _exact_terms(c: dict, eta, etad, omega, Omega2, omega_x_e, W1, W1d, G2eta, M, f_v) -> None:
    """Fill the rotational and modal blocks of the exact form into ``M`` and ``f_v`` (module docstring)."""
    n = eta.shape[0]
    e = _E
    I3 = sympy.eye(3)
    C_ee, C_de, C_dd, D_ee, D_de, Px, F_ee, Eeta = (c[k] for k in ("C_ee", "C_de", "C_dd", "D_ee", "D_de", "Px",
                                                                   "F", "Eeta"))
    Feta = c["Feta"]
    Wu = -C_ee * eta / 2                          # int w u dm
    W2 = c["W2"][0]                               # int w^2 dm
    # mass matrix
    Mrr = (2 * W1 + W2) * (I3 - e * e.T) + 2 * Wu[0] * I3 - Wu * e.T - e * Wu.T
    Mre = Matrix.hstack(*[e.cross(D_ee[:, k] - C_ee[:, k] / 2) for k in range(n)])
    M[3:6, 3:6] = Mrr
    M[3:6, 6:] = Mre
    M[6:, 3:6] = Mre.T
    M[6:, 6:] = F_ee - Px - Px.T
    # velocity terms; X = int s_dot s^T dm of the axial field
    udot_w = -C_ee * etad / 2                     # int u_dot w dm
    wdot_u = -C_de * eta                          # int w_dot u dm
    wdot_w = c["wdw"][0]                          # int w_dot w dm
    X = udot_w * e.T + e * (W1d * e + wdot_u).T + wdot_w * e * e.T
    f_v[3:6, 0] = omega.cross(Mrr * omega) + 2 * (omega * X.trace() - X * omega) + e.cross(C_dd * eta)
    for k in range(n):
        f_v[6 + k, 0] = ((Omega2.T * (-e * G2eta[k] - D_ee[:, k] + e * Feta[k] / 2 - C_ee[:, k] / 2))[0]
                         + 2 * (omega_x_e.T * (D_de[:, k] - C_de[:, k]))[0]
                         + Eeta[k] - C_dd[0, k])
