r"""A LaTeX document of the equations of motion that a person can read.

The expanded entries of :math:`M(y)` and :math:`h(y, \dot y, t)` of a flexible
multibody system run to hundreds of thousands of characters; nobody reads
them. This module writes the equations in the block form of the floating
frame of reference literature instead (the seed talk's Buckens-frame
equations, exact :math:`\eta`-dependent invariants):

.. math::

    \begin{pmatrix} m I_3 & m\tilde d_C^T & C_t^T \\ m\tilde d_C & J & C_r^T \\
                    C_t & C_r & M_e \end{pmatrix}
    \begin{pmatrix} \bar a_b \\ \bar\alpha_b \\ \ddot\eta_b \end{pmatrix}
    = h_{\omega,b} + h_{g,b} - \begin{pmatrix} 0 \\ 0 \\ K_e\eta_b + D_e\dot\eta_b \end{pmatrix},

    M = \sum_b L_b^T M_b L_b, \qquad
    h = \sum_b L_b^T (h_{\omega,b} + h_{g,b} + h_{e,b} - M_b\beta_b) + Q_s + Q_a,
    \qquad M\ddot y = h + G^T\lambda,\quad g = 0,

per body its kinematics (rotation, origin, velocity Jacobian) in terms of the
model's named coordinates, the springs, loads and named constraints, and a
table of each body's invariants (6 significant digits, small matrices only).

An explicit expression (an entry of ``M``, ``h`` or ``g``, a body rotation,
an :math:`\eta`-polynomial of :math:`J(\eta)`) is shown only when it is short:
at most :data:`RAW_NODES` expression-tree nodes before and :data:`SHOWN_CHARS`
LaTeX characters after a light simplification (:func:`explicit`); everything
else is shown by its block form only.

The document is a complete LaTeX file (``article``, ``amsmath``,
``amssymb``, ``geometry``, ``booktabs``) that compiles with ``pdflatex``.
"""

from __future__ import annotations

import math
import re

import numpy as np
import sympy
from sympy.printing.latex import LatexPrinter
from sympy.simplify.fu import TR10i

from symflex.eom.bodyterms import BodySymbols, InertiaOrder, body_terms, vex
from symflex.model import FlexibleBeam, Ground, Motion, RigidBody

#: Expressions with more tree nodes than this are not simplified for display.
RAW_NODES = 1500
#: Expressions whose expansion has more terms than this are not simplified for display.
EXPANDED_TERMS = 400
#: Explicit forms longer than this (LaTeX characters) are shown by their block form only.
SHOWN_CHARS = 400
#: Matrices with more rows or columns than this are not listed in the tables.
MATRIX_MAX = 8
#: Significant digits of the numbers shown.
DIGITS = 6
#: Target width of a displayed line, in rendered characters (see :func:`_width`).
LINE_WIDTH = 78

_AXES = "xyz"


# ---------------------------------------------------------------- text helpers
def escape(text: str) -> str:
    r"""``text`` with LaTeX's special characters escaped (``_`` -> ``\_``), for text and ``\mathrm``."""
    out = []
    for ch in str(text):
        out.append({"\\": r"\textbackslash{}", "_": r"\_", "&": r"\&", "%": r"\%", "#": r"\#",
                    "$": r"\$", "{": r"\{", "}": r"\}", "^": r"\^{}", "~": r"\~{}"}.get(ch, ch))
    return "".join(out)


def _rm(name: str) -> str:
    return r"\mathrm{" + escape(name) + "}"


def _tt(name: str) -> str:
    return r"\texttt{" + escape(name) + "}"


def number(value: float) -> str:
    r"""A number with :data:`DIGITS` significant digits, ``1.2 \cdot 10^{-5}`` for small/large ones."""
    value = float(value)
    if value == 0.0:
        return "0"
    if not math.isfinite(value):
        return r"\mathrm{" + str(value) + "}"
    text = f"{value:.{DIGITS}g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        return rf"{mantissa} \cdot 10^{{{int(exponent)}}}"
    return text


def coordinate_symbol(name: str, flexible: set[str]) -> str:
    r"""LaTeX symbol of a coordinate named as the model names it.

    ``"shoulder.rz"`` -> :math:`q_{\mathrm{shoulder},\mathrm{rz}}`,
    ``"link1.eta1"`` -> :math:`\eta_{\mathrm{link1},1}`.
    """
    owner, _, label = name.rpartition(".")
    if owner in flexible and label.startswith("eta") and label[3:].isdigit():
        return r"\eta_{" + _rm(owner) + "," + label[3:] + "}"
    return "q_{" + _rm(owner) + "," + _rm(label) + "}"


def _dot(symbol: str) -> str:
    """The time derivative of a symbol ``x_{...}`` written ``\\dot{x}_{...}``."""
    head, sep, tail = symbol.partition("_")
    return r"\dot{" + head + "}" + sep + tail


class _Printer(LatexPrinter):
    """sympy's LaTeX printer with numbers to :data:`DIGITS` significant digits."""

    def _print_Float(self, expr):
        return number(float(expr))


def _width(tex: str) -> int:
    """Rough rendered width of a LaTeX math string (subscripts count less)."""
    s = re.sub(r"\\(left|right|mathrm|operatorname|dot|ddot|bar|tilde)\b", "", tex)
    s = re.sub(r"\\_", "_", s)
    s = re.sub(r"\\[A-Za-z]+", "x", s)
    s = re.sub(r"[{}\s]", "", s)
    s = s.replace("_", "").replace("^", "")
    return int(0.8 * len(s)) + 1


def _pmatrix(rows: list[list[str]]) -> str:
    return r"\begin{pmatrix}" + r" \\ ".join(" & ".join(r) for r in rows) + r"\end{pmatrix}"


def _vector(entries: list[str]) -> str:
    return r"\begin{pmatrix}" + " & ".join(entries) + r"\end{pmatrix}^{T}"


def numeric_matrix(values: np.ndarray) -> str:
    """A small numeric matrix (``diag(...)`` when diagonal, ``0`` when zero); ``None`` if too large."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    r, c = values.shape
    if r == 0 or c == 0:
        return r"\text{(none)}"
    if not values.any():
        return "0" if r * c == 1 else rf"0_{{{r}\times {c}}}"
    if r == c and r > 1 and not (values - np.diag(np.diag(values))).any():
        return r"\mathrm{diag}(" + ", ".join(number(v) for v in np.diag(values)) + ")"
    if r > MATRIX_MAX or c > MATRIX_MAX:
        return None
    if c == 1:
        return _vector([number(v) for v in values[:, 0]])
    return _pmatrix([[number(v) for v in row] for row in values])


# ------------------------------------------------------------- simplification
def _nodes(expr: sympy.Basic, limit: int) -> int:
    """Number of tree nodes of ``expr``, counting stops past ``limit``."""
    n = 0
    for _ in sympy.preorder_traversal(expr):
        n += 1
        if n > limit:
            break
    return n


def expanded_terms(expr: sympy.Basic, cap: int = 10**6) -> int:
    """Number of terms ``sympy.expand(expr)`` gives at most, without expanding (capped at ``cap``).

    A sum has the terms of its parts, a product the product of its factors'
    counts, an integer power of a sum the multinomial count; a function is one
    term (its argument expands inside it).
    """
    memo: dict = {}

    def count(e) -> int:
        if e in memo:
            return memo[e]
        if e.is_Add:
            n = sum(count(a) for a in e.args)
        elif e.is_Mul:
            n = 1
            for a in e.args:
                n = min(n * count(a), cap)
        elif e.is_Pow and e.exp.is_Integer and e.exp > 0:
            t, k = count(e.base), int(e.exp)
            n = math.comb(t + k - 1, k) if t < cap else cap
        else:
            n = 1
        memo[e] = n = min(n, cap)
        return n

    return count(sympy.sympify(expr))


def _integral_floats(expr: sympy.Expr) -> sympy.Expr:
    """Floats with integral values as Integers (``1.0*x`` -> ``x``)."""
    reps = {f: sympy.Integer(int(f)) for f in expr.atoms(sympy.Float) if float(f).is_integer()}
    return expr.xreplace(reps) if reps else expr


def _sin_squares(expr: sympy.Expr) -> sympy.Expr:
    r""":math:`\sin^{2k+r} a \to \sin^r a\,(1 - \cos^2 a)^k`, so that :math:`\sin^2 + \cos^2` cancels on expansion."""
    def reduce(power):
        k = int(power.exp)
        arg = power.base.args[0]
        return sympy.sin(arg) ** (k % 2) * (1 - sympy.cos(arg) ** 2) ** (k // 2)
    return expr.replace(lambda x: x.is_Pow and isinstance(x.base, sympy.sin) and x.exp.is_Integer
                        and x.exp >= 2, reduce)


def _drop_roundoff(expr: sympy.Expr, rel: float = 1e-12) -> sympy.Expr:
    """Drop the terms of a sum whose numeric coefficient is round-off of cancelling terms.

    A coefficient below ``rel`` times the largest one in the sum is what is
    left of two equal and opposite numbers (e.g. ``0.304 - 0.304``).
    """
    if not expr.is_Add:
        return expr
    coeffs = [abs(float(c)) for c, _ in (t.as_coeff_Mul() for t in expr.args) if c.is_Number]
    if not coeffs:
        return expr
    big = max(coeffs)
    keep = [t for t in expr.args
            if not (t.as_coeff_Mul()[0].is_Float and abs(float(t.as_coeff_Mul()[0])) <= rel * big)]
    return sympy.Add(*keep)


def explicit(expr: sympy.Expr, values: dict) -> sympy.Expr | None:
    r"""A short equivalent form of ``expr`` for display, or ``None`` when it is too large.

    The invariant parameters are replaced by their numbers (``values``), the
    expression expanded, :math:`\sin^2 = 1 - \cos^2` applied, products of sines
    and cosines combined into sines and cosines of sums (sympy's ``TR10i``) and
    terms collected over the trigonometric factors. Every step keeps the value
    (``_drop_roundoff`` removes only coefficients of relative size 1e-12, the
    remains of cancelling numbers).

    Parameters
    ----------
    expr : sympy.Expr
    values : dict
        Parameter symbol -> number (the model parameters a reader knows by name are left out).

    Returns
    -------
    sympy.Expr or None
        ``None`` if ``expr`` has more than :data:`RAW_NODES` nodes, expands to more than
        :data:`EXPANDED_TERMS` terms (:func:`expanded_terms`), or is still a sum of more than 60 terms or :math:`4\times` :data:`SHOWN_CHARS`
        characters after the reduction of the squared sines.
    """
    expr = sympy.sympify(expr)
    if _nodes(expr, RAW_NODES) > RAW_NODES or expanded_terms(expr, EXPANDED_TERMS + 1) > EXPANDED_TERMS:
        return None
    e = sympy.expand(_integral_floats(expr.xreplace(values)))
    e = sympy.expand(_sin_squares(e))
    # Combining products of sines and cosines at most halves a sum (a third with
    # the collection below), and costs quadratically in its terms: a longer sum
    # cannot end up short.
    if len(sympy.Add.make_args(e)) > 60 or len(str(e)) > 4 * SHOWN_CHARS:
        return None
    e = TR10i(e)
    e = _integral_floats(_drop_roundoff(e))
    trig = sorted(e.atoms(sympy.sin, sympy.cos), key=sympy.default_sort_key)
    if trig and e.is_Add:
        e = sympy.collect(e, trig)
    return e


def _rounded(expr: sympy.Expr) -> sympy.Expr:
    """Floats rounded to :data:`DIGITS` significant digits (integral ones as Integers), for printing."""
    reps = {}
    for f in expr.atoms(sympy.Float):
        r = float(f"{float(f):.{DIGITS}g}")
        reps[f] = sympy.Integer(int(r)) if r.is_integer() else sympy.Float(r)
    return expr.xreplace(reps) if reps else expr


# ------------------------------------------------------------------ document
class _Context:
    """What every section needs: names, printer, parameter values."""

    def __init__(self, eom):
        self.eom = eom
        self.system = eom.system
        self.flexible = set(eom.eta_slices)
        self.coord = {name: coordinate_symbol(name, self.flexible) for name in eom.coordinate_names}
        names = {}
        for i, name in enumerate(eom.coordinate_names):
            names[eom.y[i]] = self.coord[name]
            names[eom.yd[i]] = _dot(self.coord[name])
        self.printer = _Printer({"symbol_names": names})
        # model parameters keep their names (the reader knows them); invariants become numbers
        user = {re.sub(r"[^0-9A-Za-z_]", "_", k) for k, _ in self.system.parameters}
        self.values = {s: sympy.Float(float(v)) for s, v in zip(eom.p, eom.p_values) if str(s) not in user}
        self.all_values = {s: float(v) for s, v in zip(eom.p, eom.p_values)}

    def tex(self, expr) -> str:
        return self.printer.doprint(_rounded(sympy.sympify(expr)))

    def num(self, expr) -> float:
        return float(sympy.sympify(expr).xreplace(self.all_values))

    def array(self, matrix) -> np.ndarray:
        m = sympy.Matrix(matrix)
        return np.array([[self.num(m[i, j]) for j in range(m.shape[1])] for i in range(m.shape[0])],
                        dtype=float).reshape(m.shape)

    def short(self, expr) -> sympy.Expr | None:
        """The explicit form of ``expr`` if it is short enough to show."""
        e = explicit(expr, self.values)
        if e is None or len(self.tex(e)) > SHOWN_CHARS:
            return None
        return e

    def equation(self, lhs: str, expr) -> str:
        """A displayed equation ``lhs = expr``, broken over lines at the terms of the sum."""
        expr = _rounded(sympy.sympify(expr))
        terms = expr.as_ordered_terms() if expr.is_Add else [expr]
        parts = []
        for k, term in enumerate(terms):
            t = self.printer.doprint(term)
            if k and t.startswith("-"):
                parts.append("- " + t[1:].lstrip())
            elif k:
                parts.append("+ " + t)
            else:
                parts.append(t)
        return display(lhs, parts)


def display(lhs: str, parts: list[str]) -> str:
    """``lhs = parts...`` as one display, or an ``align*`` broken into lines of :data:`LINE_WIDTH`."""
    if _width(lhs + " ".join(parts)) <= LINE_WIDTH:
        return r"\[ " + lhs + " = " + " ".join(parts) + r" \]"
    lines, current = [], ""
    for part in parts:
        if current and _width(current + part) > LINE_WIDTH - (0 if not lines else 6):
            lines.append(current)
            current = ""
        current = (current + " " + part).strip()
    lines.append(current)
    body = [lhs + " &= " + lines[0]] + [r"&\quad " + line for line in lines[1:]]
    return "\\begin{align*}\n" + " \\\\\n".join(body) + "\n\\end{align*}"


def document(eom) -> str:
    """The complete LaTeX document of ``eom`` (an :class:`~symflex.eom.derive.EquationsOfMotion`)."""
    ctx = _Context(eom)
    parts = [_preamble(ctx), _coordinates(ctx), _body_equations(ctx)]
    parts += [_body(ctx, name) for name in eom.bodies]
    parts += [_loads(ctx), _assembly(ctx), _constraints(ctx), _final(ctx), r"\end{document}"]
    return "\n\n".join(p for p in parts if p) + "\n"


# ------------------------------------------------------------------ sections
_PREAMBLE = r"""\documentclass[10pt,a4paper]{article}
\usepackage[margin=2cm]{geometry}
\usepackage{amsmath,amssymb}
\usepackage{booktabs}
\allowdisplaybreaks
\setlength{\parindent}{0pt}
\setlength{\parskip}{0.5ex}
\newcommand{\T}{^{\mathsf{T}}}
\begin{document}"""


def _preamble(ctx: _Context) -> str:
    eom = ctx.eom
    order = {InertiaOrder.EXACT: r"exact in $\eta$ (the kinetic energy of the Ritz field is kept whole)",
             InertiaOrder.FIRST_ORDER: r"$J(\eta)$ to first order in $\eta$",
             InertiaOrder.ZERO_ORDER: r"zero order: $J = J_0$, $C_r = C_{r,0}$, $m d_C = m d_{C,0}$ in the "
                                      r"inertia terms, the terms in $\dot z$ dropped"}[eom.options.inertia]
    lines = [_PREAMBLE,
             r"\section*{Equations of motion: " + escape(ctx.system.name) + "}",
             rf"Model file {_tt(ctx.system.source)}; "
             rf"$n_y = {eom.ny}$ coordinates, $n_g = {eom.g.shape[0]}$ constraints, "
             rf"$n_p = {len(eom.p)}$ parameters. Inertia invariants: {order}."
             + (" Numbers are baked into the expressions." if eom.options.bake else ""),
             r"Floating frame of reference, Ritz approach: body $b$ has a frame with rotation $A_b$ and "
             r"origin $r_b$; its material point at $c$ is at $r_b + A_b\,(c + \Phi(c)\,\eta_b)$. A bar marks "
             r"body components ($\bar\omega_b = A_b\T\omega_b$), a tilde the cross-product matrix "
             r"($\tilde a\,b = a \times b$). Numbers are shown to 6 significant digits; expressions longer than "
             rf"{SHOWN_CHARS} characters are shown by their block form only."]
    return "\n\n".join(lines)


def _coordinates(ctx: _Context) -> str:
    eom, system = ctx.eom, ctx.system
    owner = {}
    for tj in eom.topology.tree:
        joint = system.joint(tj.joint)
        for c, name in zip(joint.kind.coordinates, joint.coordinate_names):
            what = "rotation about" if c.motion is Motion.ROTATION else "translation along"
            owner[name] = (rf"{what} ${_AXES[c.axis]}$ of {joint.kind.value} joint {_tt(joint.name)} "
                           rf"({_tt(joint.parent + '.' + joint.parent_point)} $\to$ "
                           rf"{_tt(joint.child + '.' + joint.child_point)})")
    for body, sl in eom.eta_slices.items():
        for k in range(sl.stop - sl.start):
            owner[f"{body}.eta{k + 1}"] = f"elastic coordinate {k + 1} of {_tt(body)}"
    rows = [rf"{i + 1} & {_tt(name)} & ${ctx.coord[name]}$ & {owner.get(name, '')} \\"
            for i, name in enumerate(eom.coordinate_names)]
    out = [r"\subsection*{1\quad Coordinates}",
           r"$y = (q, \eta)$: the joint coordinates of the spanning-tree joints, then the elastic "
           r"coordinates of the flexible bodies.",
           r"\begin{center}\begin{tabular}{rlll}\toprule",
           r"$i$ & name & symbol & meaning \\ \midrule", *rows, r"\bottomrule\end{tabular}\end{center}"]
    params = [rf"${ctx.tex(sympy.Symbol(re.sub(r'[^0-9A-Za-z_]', '_', k)))} = {number(v)}$"
              for k, v in system.parameters]
    out.append(r"Gravity $g = " + _vector([number(v) for v in system.gravity]) + "$."
               + (" Model parameters: " + ", ".join(params) + "." if params else ""))
    return "\n".join(out)


def _body_equations(ctx: _Context) -> str:
    eom = ctx.eom
    zero = eom.options.inertia is InertiaOrder.ZERO_ORDER
    out = [r"\subsection*{2\quad Body equations (floating frame of reference)}",
           r"Every body $b$ (a rigid body has no $\eta_b$ and only the upper left $2\times 2$ blocks) obeys, "
           r"in body components,",
           r"""\[
\underbrace{\begin{pmatrix} m I_3 & m\tilde d_C\T & C_t\T \\ m\tilde d_C & J & C_r\T \\ C_t & C_r & M_e \end{pmatrix}}_{M_b(\eta_b)}
\begin{pmatrix} \bar a_b \\ \bar\alpha_b \\ \ddot\eta_b \end{pmatrix}
= h_{\omega,b} + h_{g,b} + h_{e,b} + f_{a,b},
\qquad h_{e,b} = -\begin{pmatrix} 0 \\ 0 \\ K_e\,\eta_b + D_e\,\dot\eta_b \end{pmatrix},
\]""",
           r"with $\bar a_b$, $\bar\alpha_b$ the acceleration of the frame origin and the angular "
           r"acceleration, $f_{a,b}$ the applied loads (section 4). The invariants follow from the mass "
           r"moments of the Ritz field $s = S(c)\,z$, $S = [c, \Phi(c)]$, $z = (1, \eta)$:",
           r"""\begin{gather*}
F = \int S\,dm, \qquad P_{\alpha\beta} = \int S e_\alpha\,(S e_\beta)\T dm, \qquad
Q(a, b) = \sum_{\alpha\beta} a_\alpha b_\beta P_{\alpha\beta}, \qquad
\hat J(a, b) = \operatorname{tr} Q(a, b)\, I_3 - Q(a, b), \\
m\,d_C(\eta) = F z = m\,d_{C,0} + C_t\T\eta, \qquad C_t = \Big(\int \Phi\,dm\Big)\T, \qquad
J(\eta) = \hat J(z, z), \\
C_r(\eta) = \big[\operatorname{vex} Q(z, e_k)\big]_k\T = \Big[\int s \times \phi_k\,dm\Big]_k\T, \qquad
(M_e)_{kl} = \operatorname{tr} P_{kl}, \qquad
\operatorname{vex} X = (X_{yz} - X_{zy},\ X_{zx} - X_{xz},\ X_{xy} - X_{yx})\T,
\end{gather*}""",
           r"$J_0 = J(0)$, $C_{r,0} = C_r(0)$; $K_e$, $D_e$ the modal stiffness and damping. "
           r"The quadratic velocity and gravity terms are",
           r"""\[
h_{\omega,b} = -\begin{pmatrix}
\tilde{\bar\omega}\tilde{\bar\omega}\, m d_C + 2\,\tilde{\bar\omega}\, C_t\T\dot\eta \\
\tilde{\bar\omega} J \bar\omega + 2\,\hat J(\dot z, z)\,\bar\omega \\
\big[-\bar\omega\T \hat J(e_k, z)\,\bar\omega + 2\,\bar\omega\T \operatorname{vex} Q(\dot z, e_k)\big]_k
\end{pmatrix},
\qquad
h_{g,b} = \begin{pmatrix} m\,\bar g \\ m\tilde d_C\,\bar g \\ C_t\,\bar g \end{pmatrix},
\quad \bar g = A_b\T g .
\]"""]
    if zero:
        out.append(r"(Zero-order invariants: $m d_C$, $J$, $C_r$ at $\eta = 0$ in $M_b$ and "
                   r"$h_{\omega,b}$, and $\dot z$ replaced by $0$ in $\hat J(\dot z, z)$ and "
                   r"$Q(\dot z, e_k)$.)")
    if any(b.J_rot is not None for b in eom.bodies.values()):
        out.append(r"Bodies with section rotary inertia $J^{rot}$ ($(3+n)\times(3+n)$, section 3) add it to "
                   r"the $(\bar\alpha_b, \ddot\eta_b)$ rows and columns of $M_b$, and "
                   r"$-\tilde{\bar\omega}(J^{rot}_{\omega\omega}\bar\omega + J^{rot}_{\omega\eta}\dot\eta)$ "
                   r"to the rotational row of $h_{\omega,b}$.")
    if eom.stiffening:
        out.append(r"Beams with geometric stiffening (foreshortening $u_x^{fs}(x) = -\tfrac12 \eta\T G(x)\eta$, "
                   r"\texttt{docs/stiffening.md}) add the terms of the foreshortened field to $M_b$, "
                   r"$h_{\omega,b}$ and $h_{g,b}$, and move their joint nodes by $e_x u_x^{fs}$.")
    out += [r"\textbf{Kinematics.} A body's frame follows from its tree parent's through the parent's "
            r"joint node (moving with the deformation, $c + \Phi\eta$, small rotation "
            r"$\psi = \Psi\eta$ applied as $R_z(\psi_z)R_y(\psi_y)R_x(\psi_x)$), the joint's constant frame "
            r"$C$, the joint motion (translations along, then rotations about, the joint axes) and the "
            r"inverse of the child's own joint node. With the velocity Jacobians "
            r"$v_b = J_{v,b}\dot y$, $\omega_b = J_{\omega,b}\dot y$ (world components),",
            r"""\[
\begin{pmatrix} \bar a_b \\ \bar\alpha_b \\ \ddot\eta_b \end{pmatrix} = L_b\,\ddot y + \beta_b, \qquad
L_b = \frac{\partial(\bar v_b, \bar\omega_b, \dot\eta_b)}{\partial\dot y}
    = \begin{pmatrix} A_b\T J_{v,b} \\ A_b\T J_{\omega,b} \\ E_b \end{pmatrix}, \qquad
\beta_b = \begin{pmatrix} A_b\T a^*_b \\ A_b\T \alpha^*_b \\ 0 \end{pmatrix},
\]""",
            r"$E_b$ the selector of $\dot\eta_b$ in $\dot y$, $a^*_b$, $\alpha^*_b$ the accelerations at "
            r"$\ddot y = 0$. Both follow step by step: a rotation about the current axis $e$ by "
            r"$k\T y$ adds $(A e) k\T$ to $J_\omega$ and $\omega \times (A e)\,k\T\dot y$ to $\alpha^*$; a "
            r"translation by $d = c + D y$, $\rho = A d$, adds $\rho$ to $r$, $-\tilde\rho J_\omega + A D$ to "
            r"$J_v$ and $\alpha^* \times \rho + \omega\times(\omega\times\rho) + 2\,\omega\times(A D\dot y)$ "
            r"to $a^*$."]
    return "\n\n".join(out)


# ---------------------------------------------------------------- one body
def _tree_joint(eom, body: str):
    return next(tj for tj in eom.topology.tree if tj.child == body)


def _node_parts(ctx: _Context, body: str, point: str) -> tuple[str | None, list[str]]:
    r"""Named position ``d`` of a joint node and its small-rotation factors ``R_z(\psi_z)...``.

    ``d`` is ``None`` when the node is at the body origin and does not move.
    """
    b = _rm(body)
    sys_body = ctx.system.body(body)
    if isinstance(sys_body, Ground):
        c = np.asarray(sys_body.point(point), dtype=float)
        return (_vector([number(v) for v in c]) if c.any() else None), []
    c, Phi, Psi = ctx.eom.bodies[body].nodes[point]
    terms = []
    if any(v != 0 for v in c):
        terms.append(rf"c_{{{b},{escape(point)}}}")
    if any(v != 0 for v in Phi):
        terms.append(rf"\Phi_{{{b},{escape(point)}}}\,\eta_{{{b}}}")
    if body in ctx.eom.stiffening:
        terms.append(rf"e_x u^{{fs}}_{{{b}}}(x_{{{escape(point)}}})")
    d = None
    if terms:
        d = terms[0] if len(terms) == 1 else "(" + " + ".join(terms) + ")"
    rotations = [rf"R_{_AXES[a]}(\psi^{_AXES[a]}_{{{b},{escape(point)}}})"
                 for a in (2, 1, 0) if Psi.shape[1] and any(v != 0 for v in Psi[a, :])]
    return d, rotations


def _transposed(rotations: list[str]) -> list[str]:
    r""":math:`(R_1 R_2)^T = R_2(-\cdot) R_1(-\cdot)` for elementary rotations written ``R_a(x)``."""
    return [re.sub(r"^(R_[xyz])\((.*)\)$", r"\1(-\2)", r) for r in reversed(rotations)]


def _joint_frame(joint, on_child: bool) -> str | None:
    frame = joint.frame(on_child=on_child)
    if np.allclose(frame, np.eye(3), rtol=0, atol=1e-15):
        return None
    return ("C'_{" if on_child else "C_{") + _rm(joint.name) + "}"


def _kinematics(ctx: _Context, body: str) -> list[str]:
    """Named recursive rotation and origin of a body's frame, from its tree joint."""
    eom, system = ctx.eom, ctx.system
    tj = _tree_joint(eom, body)
    joint = system.joint(tj.joint)
    parent = tj.parent
    parent_point = joint.child_point if tj.reversed else joint.parent_point
    child_point = joint.parent_point if tj.reversed else joint.child_point
    d_p, rot_p = _node_parts(ctx, parent, parent_point)
    d_c, rot_c = _node_parts(ctx, body, child_point)
    frame_p = _joint_frame(joint, on_child=tj.reversed)
    frame_c = _joint_frame(joint, on_child=not tj.reversed)
    motion_r, motion_t = [], []
    for coord, name in zip(joint.kind.coordinates, joint.coordinate_names):
        if coord.motion is Motion.ROTATION:
            motion_r.append(rf"R_{_AXES[coord.axis]}({ctx.coord[name]})")
        else:
            motion_t.append(rf"e_{_AXES[coord.axis]}\,{ctx.coord[name]}")
    if tj.reversed:
        motion_r = _transposed(motion_r)
    ground = isinstance(system.body(parent), Ground)
    A_p = [] if ground else [rf"A_{{{_rm(parent)}}}"]
    frame_p_list = [frame_p] if frame_p else []
    A_joint = A_p + rot_p + frame_p_list
    factors = A_joint + motion_r + ([frame_c + r"\T"] if frame_c else []) + _transposed(rot_c)
    A_b = rf"A_{{{_rm(body)}}}"
    lines = [rf"Tree joint {_tt(joint.name)} ({joint.kind.value}, "
             + (r"traversed from its child side, " if tj.reversed else "")
             + rf"parent {_tt(parent)}):"]
    rhs_A = " ".join(factors) if factors else "I_3"
    r_terms = [] if ground else [rf"r_{{{_rm(parent)}}}"]
    if d_p:
        r_terms.append(" ".join(A_p + [d_p]))
    if motion_t:
        t = " + ".join(motion_t)
        t = t if len(motion_t) == 1 else "(" + t + ")"
        lead = " ".join(A_joint + (motion_r if tj.reversed else []))
        r_terms.append(("- " if tj.reversed else "") + (lead + " " if lead else "") + t)
    if d_c:
        r_terms.append(rf"- {A_b}\, {d_c}")
    rhs_r = " + ".join(r_terms).replace("+ -", "-") if r_terms else "0"
    out = [" ".join(lines), r"\[ " + A_b + " = " + rhs_A + r", \qquad r_{" + _rm(body) + "} = " + rhs_r
           + r" \]"]
    defs = []
    for owner, point, rot in ((parent, parent_point, rot_p), (body, child_point, rot_c)):
        if rot:
            b = _rm(owner)
            defs.append(rf"$\psi_{{{b},{escape(point)}}} = \Psi_{{{b},{escape(point)}}}\,\eta_{{{b}}}$")
    for name, frame in ((frame_p, joint.frame(on_child=tj.reversed)),
                        (frame_c, joint.frame(on_child=not tj.reversed))):
        if name:
            defs.append("$" + name + " = " + numeric_matrix(frame) + "$")
    if defs:
        out.append("with " + ", ".join(defs) + ".")
    return out


def _z_angle(ctx: _Context, A: sympy.Matrix, Jw: sympy.Matrix) -> sympy.Expr | None:
    r"""The angle :math:`\varphi` with :math:`A = R_z(\varphi)` for a frame turning about the world z axis only.

    In a planar chain :math:`\omega_z = J_{\omega,z}\dot y` with a constant row
    :math:`J_{\omega,z}`, so :math:`\varphi = J_{\omega,z} y + \varphi_0`. The
    candidate is accepted only if it reproduces ``A`` at three points.
    """
    y = list(ctx.eom.y)
    if not all((A[i, 2]).is_zero and (A[2, i]).is_zero for i in (0, 1)) or not (A[2, 2] - 1).is_zero:
        return None
    row = [e.xreplace(ctx.all_values) for e in Jw[2, :]]
    if any(e.free_symbols for e in row):
        return None
    Anum = A.xreplace(ctx.all_values)
    if Anum.free_symbols - set(y):
        return None
    f = sympy.lambdify(y, Anum, "numpy")
    zero = np.asarray(f(*np.zeros(len(y))), dtype=float)
    phi0 = math.atan2(zero[1, 0], zero[0, 0])
    rng = np.random.default_rng(7)
    for _ in range(3):
        point = rng.uniform(-1.0, 1.0, len(y))
        phi = phi0 + float(sum(float(c) * v for c, v in zip(row, point)))
        R = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        if not np.allclose(np.asarray(f(*point), dtype=float)[:2, :2], R, rtol=0, atol=1e-12):
            return None
    phi = sympy.Add(*[sympy.Float(float(c)) * v for c, v in zip(row, y) if c != 0])
    if abs(phi0) > 1e-14:
        phi += sympy.Float(phi0)
    return _integral_floats(phi)


def _vector_equation(ctx: _Context, lhs: str, vector) -> str | None:
    """``lhs = (a, b, c)^T`` with explicit entries, or ``None`` if an entry is long."""
    entries = [ctx.short(e) for e in vector]
    if any(e is None for e in entries):
        return None
    texs = [ctx.tex(e) for e in entries]
    if _width(" ".join(texs)) <= LINE_WIDTH:
        return r"\[ " + lhs + " = " + _vector(texs) + r" \]"
    return ("\\begin{align*}\n" + " \\\\\n".join(rf"({lhs})_{_AXES[i]} &= {t}" for i, t in enumerate(texs))
            + "\n\\end{align*}")


def _explicit_kinematics(ctx: _Context, body: str) -> list[str]:
    eom = ctx.eom
    A, r = eom.frames[body]
    Jv, Jw = eom.jacobians[body]
    b = _rm(body)
    out = []
    phi = _z_angle(ctx, A, Jw)
    planar = phi is not None
    if planar:
        out.append(r"Explicitly, $A_{" + b + r"} = R_z(\varphi_{" + b + r"})$ with")
        out.append(ctx.equation(r"\varphi_{" + b + "}", phi))
    else:
        entries = [[ctx.short(A[i, j]) for j in range(3)] for i in range(3)]
        if all(e is not None for row in entries for e in row):
            texs = [[ctx.tex(e) for e in row] for row in entries]
            if _width(" ".join(" ".join(row) for row in texs)) <= 2 * LINE_WIDTH:
                out.append(r"Explicitly, \[ A_{" + b + "} = " + _pmatrix(texs) + r" \]")
    rt = _vector_equation(ctx, "r_{" + b + "}", r)
    if rt:
        out.append(("and" if out else "Explicitly,") + rt)
    columns = [j for j in range(eom.ny) if any(Jv[i, j] != 0 or Jw[i, j] != 0 for i in range(3))]
    own = eom.eta_slices.get(body)
    if own is not None:
        columns = sorted(set(columns) | set(range(own.start, own.stop)))
    names = [f"${ctx.coord[eom.coordinate_names[j]]}$" for j in columns]
    out.append(rf"$L_{{{b}}}$ has nonzero columns for " + (", ".join(names) if names else "no coordinate")
               + ".")
    yd = eom.yd
    w_bar = A.T * (Jw * yd)
    v_bar = A.T * (Jv * yd)
    if planar:
        wz = ctx.short(w_bar[2])
        if wz is not None:
            out.append(r"\[ \bar\omega_{" + b + r"} = \omega_{" + b + r"} = e_z \big(" + ctx.tex(wz)
                       + r"\big) \]")
    else:
        wt = _vector_equation(ctx, r"\bar\omega_{" + b + "}", w_bar)
        if wt:
            out.append(wt)
    vt = _vector_equation(ctx, r"\bar v_{" + b + "}", v_bar)
    if vt:
        out.append(vt)
    return out


def _mass_block(ctx: _Context, body: str) -> list[str]:
    """The body's mass-matrix block, with its eta-dependent invariants explicit where short."""
    eom = ctx.eom
    sym: BodySymbols = eom.bodies[body]
    b = _rm(body)
    n = sym.n
    if n == 0:
        block = (r"M_{" + b + r"} = \begin{pmatrix} m I_3 & m\tilde d_C\T \\ m\tilde d_C & J_0 \end{pmatrix}")
        return [r"Mass matrix block (rigid, constant):", r"\[ " + block + r" \]"]
    sl = eom.eta_slices[body]
    eta = eom.y[sl, :]
    etad = eom.yd[sl, :]
    z3 = sympy.zeros(3, 1)
    terms = body_terms(sym, eta, etad, z3, z3, z3, eom.options.inertia)
    M = terms.M
    out = [r"Mass matrix block ($n = " + str(n) + r"$ elastic coordinates $\eta_{" + b + "} = ("
           + ", ".join(ctx.coord[f"{body}.eta{k + 1}"] for k in range(n)) + ")$):",
           r"\[ M_{" + b + r"}(\eta_{" + b + r"}) = \begin{pmatrix} m I_3 & m\tilde d_C\T(\eta) & C_t\T \\ "
           r"m\tilde d_C(\eta) & J(\eta) & C_r\T(\eta) \\ C_t & C_r(\eta) & M_e \end{pmatrix} \]"]
    first = _vector_equation(ctx, r"m\,d_C(\eta)", terms.Fz)
    if first:
        out.append(r"with" + first)
    shown, hidden = [], []
    J = M[3:6, 3:6]
    for i in range(3):
        for j in range(i, 3):
            if J[i, j] == 0:
                continue
            lhs = rf"J_{{{_AXES[i]}{_AXES[j]}}}(\eta)"
            e = ctx.short(J[i, j])
            (shown if e is not None else hidden).append(ctx.equation(lhs, e) if e is not None else f"${lhs}$")
    Cr = M[6:, 3:6]   # n x 3, the talk's C_r
    for k in range(n):
        for a in range(3):
            if Cr[k, a] == 0:
                continue
            lhs = rf"(C_r)_{{{k + 1},{_AXES[a]}}}(\eta)"
            e = ctx.short(Cr[k, a])
            (shown if e is not None else hidden).append(ctx.equation(lhs, e) if e is not None else f"${lhs}$")
    out += shown
    if hidden:
        out.append("Longer entries, shown by their definitions of section 2 only: " + ", ".join(hidden) + ".")
    if not any(Cr[k, a] != 0 for k in range(n) for a in range(3)):
        out.append(r"$C_r(\eta) = 0$ identically.")
    return out


def _invariants(ctx: _Context, body: str) -> list[str]:
    """Table of the body's invariants at their numeric values."""
    eom = ctx.eom
    sym: BodySymbols = eom.bodies[body]
    n = sym.n
    P00 = ctx.array(sym.P[(0, 0)])
    rows = [(r"$m$", "mass", number(ctx.num(sym.mass))),
            (r"$m\,d_{C,0}$", "first mass moment", numeric_matrix(ctx.array(sym.F[:, 0]))),
            (r"$J_0$", "inertia about the origin", numeric_matrix(np.trace(P00) * np.eye(3) - P00))]
    if n:
        F = ctx.array(sym.F)
        Cr0 = np.array([ctx.array(vex(sym.P[(0, k + 1)])).ravel() for k in range(n)])
        Me = np.array([[np.trace(ctx.array(sym.P[(k + 1, l + 1)])) for l in range(n)] for k in range(n)])
        Ke, De = ctx.array(sym.Ke), ctx.array(sym.De)
        rows += [(r"$C_t$", r"$\int\Phi\,dm$, $n\times 3$", numeric_matrix(F[:, 1:].T)),
                 (r"$C_{r,0}$", r"$\int c\times\phi_k\,dm$, $n\times 3$", numeric_matrix(Cr0)),
                 (r"$M_e$", "modal mass", numeric_matrix(Me)),
                 (r"$K_e$", "modal stiffness", numeric_matrix(Ke)),
                 (r"$D_e$", "modal damping", numeric_matrix(De))]
        if not (Ke - np.diag(np.diag(Ke))).any() and not (Me - np.diag(np.diag(Me))).any() \
                and (np.diag(Me) > 0).all():
            omega = np.sqrt(np.maximum(np.diag(Ke), 0.0) / np.diag(Me))
            rows.append((r"$\omega_k$", r"$\sqrt{K_{e,kk}/M_{e,kk}}$ [rad/s]",
                         "(" + ", ".join(number(w) for w in omega) + ")"))
    if sym.J_rot is not None:
        rows.append((r"$J^{rot}$", "section rotary inertia", numeric_matrix(ctx.array(sym.J_rot))))
    stiff = eom.stiffening.get(body)
    if stiff is not None:
        rows += [(r"$G_1$", r"$\int\rho A\,G\,dx$", numeric_matrix(ctx.array(stiff.G1))),
                 (r"$G_2$", r"$\int\rho A\,x\,G\,dx$", numeric_matrix(ctx.array(stiff.G2)))]
    for point, (c, Phi, Psi) in sorted(sym.nodes.items()):
        p = escape(point)
        rows.append((rf"$c_{{{p}}}$", rf"node {_tt(point)}", numeric_matrix(ctx.array(c))))
        if n:
            rows += [(rf"$\Phi_{{{p}}}$", r"translation shapes, $3\times n$", numeric_matrix(ctx.array(Phi))),
                     (rf"$\Psi_{{{p}}}$", r"rotation shapes, $3\times n$", numeric_matrix(ctx.array(Psi)))]
            if stiff is not None and point in stiff.nodes:
                rows.append((rf"$G(x_{{{p}}})$", "foreshortening", numeric_matrix(ctx.array(stiff.nodes[point]))))
    lines = [r"\begin{center}\begin{tabular}{lll}\toprule",
             r"invariant & meaning & value \\ \midrule"]
    for symbol, meaning, value in rows:
        shown = "$" + value + "$" if value is not None else r"(too large to list)"
        lines.append(f"{symbol} & {meaning} & {shown} " + r"\\[0.3ex]")
    lines.append(r"\bottomrule\end{tabular}\end{center}")
    return [rf"Invariants of {_tt(body)}:", "\n".join(lines)]


def _body(ctx: _Context, body: str) -> str:
    sys_body = ctx.system.body(body)
    if isinstance(sys_body, FlexibleBeam):
        what = rf"flexible beam, length {number(sys_body.length)}"
    elif isinstance(sys_body, RigidBody):
        what = "rigid body"
    else:
        what = "body"
    index = list(ctx.eom.bodies).index(body) + 1
    out = [rf"\subsection*{{3.{index}\quad Body {_tt(body)} ({what})}}"]
    out += _kinematics(ctx, body)
    out += _explicit_kinematics(ctx, body)
    out += _mass_block(ctx, body)
    out += _invariants(ctx, body)
    return "\n\n".join(out)


# --------------------------------------------------------- loads, assembly
def _point_name(body: str, point: str) -> str:
    return _tt(f"{body}.{point}")


def _loads(ctx: _Context) -> str:
    system = ctx.system
    if not system.springs and not system.forces:
        return (r"\subsection*{4\quad Springs and applied loads}" + "\n\n"
                r"None: $Q_s = Q_a = 0$.")
    from symflex.model.system import expression

    out = [r"\subsection*{4\quad Springs and applied loads}",
           r"A point $P$ of body $b$ is at $r_P = r_b + A_b (c_P + \Phi_P\eta_b)$; "
           r"$J_P = \partial r_P/\partial y$ is its velocity Jacobian."]
    for s in system.springs:
        k, d, rest = number(s.stiffness), number(s.damping), number(s.rest)
        if s.joint is not None:
            joint = system.joint(s.joint)
            name = joint.coordinate_names[s.coordinate]
            q = ctx.coord.get(name, _rm(name))
            out.append(rf"Spring {_tt(s.name)} on {_tt(name)}: "
                       rf"\[ Q_{{s}}[{q}] = -k\,({q} - q_0) - d\,{_dot(q)}, \quad k = {k},\ d = {d},\ q_0 = {rest} \]")
        else:
            a, b = _point_name(s.body_a, s.point_a), _point_name(s.body_b, s.point_b)
            out.append(rf"Spring {_tt(s.name)} from {a} to {b}, $\ell = |r_b - r_a|$, "
                       rf"$e = (r_b - r_a)/\ell$: "
                       rf"\[ Q_s \mathrel{{+}}= -(J_b - J_a)\T e\,N, \quad N = k(\ell - \ell_0) + d\,\dot\ell, "
                       rf"\quad k = {k},\ d = {d},\ \ell_0 = {rest} \]")
    user = {k: sympy.Symbol(re.sub(r"[^0-9A-Za-z_]", "_", k), real=True) for k, _ in system.parameters}
    for f in system.forces:
        comps = [expression(c, user, ctx.eom.t, f"forces.{f.name}.components") for c in f.components]
        texs = [ctx.tex(c) for c in comps]
        out.append(rf"Force {_tt(f.name)} at {_point_name(f.body, f.point)} (world components): "
                   rf"\[ F_{{{_rm(f.name)}}}(t) = {_vector(texs)}, \qquad Q_a \mathrel{{+}}= "
                   rf"J_{{{_rm(f.body + '.' + f.point)}}}\T F_{{{_rm(f.name)}}} \]")
    return "\n\n".join(out)


def _assembly(ctx: _Context) -> str:
    names = [_rm(b) for b in ctx.eom.bodies]
    m_sum = " + ".join(rf"L_{{{b}}}\T M_{{{b}}} L_{{{b}}}" for b in names)
    h_sum = " + ".join(rf"L_{{{b}}}\T (h_{{\omega,{b}}} + h_{{g,{b}}} + h_{{e,{b}}} - M_{{{b}}}\beta_{{{b}}})"
                       for b in names)
    out = [r"\subsection*{5\quad Assembly (Jourdain's principle)}",
           r"\[ M(y) = \sum_b L_b\T M_b L_b, \qquad "
           r"h(y, \dot y, t) = \sum_b L_b\T \big(h_{\omega,b} + h_{g,b} + h_{e,b} - M_b\,\beta_b\big) + Q_s + Q_a, \]",
           "here"]
    out.append(display("M", [m_sum]) if len(names) <= 3 else display("M", _split_sum(m_sum)))
    out.append(display("h", _split_sum(h_sum + " + Q_s + Q_a")))
    out.append(r"(The sums are evaluated by composite bodies accumulated from the leaves, "
               r"\texttt{symflex.eom.composite}: the same values.)")
    return "\n\n".join(out)


def _split_sum(text: str) -> list[str]:
    """A LaTeX sum ``a + b + c`` as display parts ``["a", "+ b", "+ c"]`` (split at top-level ``+``)."""
    parts, depth, current = [], 0, ""
    i = 0
    while i < len(text):
        ch = text[i]
        depth += ch in "({[" and 1 or 0
        depth -= ch in ")}]" and 1 or 0
        if depth == 0 and text.startswith(" + ", i):
            parts.append(current)
            current = "+ "
            i += 3
            continue
        current += ch
        i += 1
    parts.append(current)
    return parts


# ------------------------------------------------------------- constraints
def _constraints(ctx: _Context) -> str:
    from symflex.eom.derive import _rotation_conditions

    eom, system = ctx.eom, ctx.system
    if not eom.g.shape[0]:
        return r"\subsection*{6\quad Constraints}" + "\n\nNone: the system is a tree without drivers."
    out = [r"\subsection*{6\quad Constraints $g(y, t) = 0$}"]
    cuts = list(eom.topology.cut_joints)
    if cuts:
        out.append(r"A cut joint $J$ closes a loop: with its joint frames on both sides through the deforming "
                   r"nodes, $A_J = A_p R_P C_J$, $r_J = r_p + A_p d_P$ on the parent side and $A'_J$, $r'_J$ "
                   r"likewise on the child side, "
                   r"\[ d_J = A_J\T (r'_J - r_J), \qquad R_J = A_J\T A'_J, \]"
                   r"the constrained translations are components of $d_J$ and the constrained rotations "
                   r"entries of $R_J$ (which is $I + \tilde\theta$ near the identity).")
        for cut in cuts:
            joint = system.joint(cut)
            out.append(rf"Cut joint {_tt(cut)} ({joint.kind.value}): parent side "
                       rf"{_point_name(joint.parent, joint.parent_point)}, child side "
                       rf"{_point_name(joint.child, joint.child_point)}.")
    rows = []
    for i, name in enumerate(eom.constraint_names):
        row = eom.g[i]
        lhs = rf"g_{{{i + 1}}}"
        if name.startswith("driver."):
            drv = next(d for d in system.drivers if d.name == name[len("driver."):])
            coord = system.joint(drv.joint).coordinate_names[drv.coordinate]
            q = ctx.coord[coord]
            motion = eom.y[eom.coordinate_names.index(coord)] - row
            block = q + r" - s_{" + _rm(drv.name) + "}(t)"
            rows.append(rf"{_tt(name)} (driver on {_tt(coord)}): ")
            rows.append(r"\[ " + lhs + " = " + block + r" \]")
            s = ctx.short(motion)
            rows.append(ctx.equation(r"s_{" + _rm(drv.name) + "}(t)", s) if s is not None
                        else r"(the motion is longer than the limit; see the model file)")
            continue
        cut, _, label = name.rpartition(".")
        joint = system.joint(cut)
        J = _rm(cut)
        if label[0] == "t":
            block = rf"e_{label[1]}\T d_{{{J}}}"
        else:
            (i_, j_), = [ij for lab, ij in _rotation_conditions(joint, joint.kind.free_rotations) if lab == label]
            block = rf"(R_{{{J}}})_{{{_AXES[i_]}{_AXES[j_]}}}"
        rows.append(rf"{_tt(name)}: \[ {lhs} = {block} \]")
        s = ctx.short(row)
        rows.append(ctx.equation(r"\phantom{" + lhs + "}", s) if s is not None
                    else r"(explicit form longer than the limit: block form only)")
    out += rows
    out.append(r"$G = \partial g/\partial y$ ($n_g \times n_y$) by automatic differentiation.")
    return "\n\n".join(out)


def _final(ctx: _Context) -> str:
    eom = ctx.eom
    y = ", ".join(ctx.coord[n] for n in eom.coordinate_names)
    ng = eom.g.shape[0]
    out = [r"\subsection*{7\quad Equations of motion}",
           (r"\[ M(y)\,\ddot y = h(y, \dot y, t) + G(y)\T\lambda, \qquad g(y, t) = 0, \]" if ng
            else r"\[ M(y)\,\ddot y = h(y, \dot y, t), \]"),
           display("y", ["(" + y + r")\T"]) if _width(y) < LINE_WIDTH else r"with $y$ as in section 1"
           + (r", $\lambda_i$ the multiplier of $g_i$." if ng else ".")]
    if ng and _width(y) < LINE_WIDTH:
        out.append(r"$\lambda_i$ is the multiplier of $g_i$ (section 6).")
    shown, long_, zero = [], 0, 0
    for i in range(eom.ny):
        for j in range(i, eom.ny):
            if eom.M[i, j] == 0:
                zero += 1
                continue
            e = ctx.short(eom.M[i, j])
            if e is None:
                long_ += 1
            else:
                shown.append(ctx.equation(rf"M_{{{i + 1},{j + 1}}}", e))
    h_shown, h_long = [], 0
    for i in range(eom.ny):
        e = ctx.short(eom.h[i]) if eom.h[i] != 0 else sympy.Integer(0)
        if e is None:
            h_long += 1
        else:
            h_shown.append(ctx.equation(rf"h_{{{i + 1}}}", e))
    total = eom.ny * (eom.ny + 1) // 2
    out.append(rf"Of the {total} entries $M_{{ij}}$, $i \le j$ (indices of section 1), {zero} are zero, "
               rf"{len(shown)} are short and shown below, {long_} are longer than the limit and follow "
               rf"from the block form of section 5; of the {eom.ny} entries of $h$, {len(h_shown)} are shown.")
    out += shown + h_shown
    return "\n\n".join(out)
