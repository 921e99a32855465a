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
``amssymb``, ``geometry``, ``booktabs``, ``longtable``) that compiles with ``pdflatex``.
"""

from __future__ import annotations

import math
import re

import numpy as np
import sympy
from sympy.printing.latex import LatexPrinter
from sympy.simplify.fu import TR10i

from symflex.eom.bodyterms import BodySymbols, InertiaOrder, body_terms, vex
from symflex.eom.frames import rotation_conditions
from symflex.model import FEBody, FlexibleBeam, Ground, InputKind, Motion, RigidBody
from symflex.model.system import expression

#: Expressions with more tree nodes than this are not simplified for display.
RAW_NODES = 1500
#: Expressions whose expansion has more terms than this are not simplified for display.
EXPANDED_TERMS = 400
#: Explicit forms longer than this (LaTeX characters) are shown by their block form only.
SHOWN_CHARS = 400
#: Matrices with more rows or columns than these are not listed in the tables.
MATRIX_ROWS = 12
MATRIX_COLUMNS = 6
#: Significant digits of the numbers shown.
DIGITS = 6
#: Target width of a displayed line, in rendered characters (see :func:`_width`).
LINE_WIDTH = 80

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
    """sympy's LaTeX printer with numbers to :data:`DIGITS` significant digits.

    Sums are ordered for a reader: the constant first, then by the first
    coordinate (in the order of ``y``, speeds after coordinates) a term holds.
    """

    def __init__(self, settings=None, rank: dict | None = None):
        super().__init__(settings)
        self._rank = rank or {}

    def _print_Float(self, expr):
        return number(float(expr))

    def _term_key(self, term):
        ranks = [self._rank[s] for s in term.free_symbols if s in self._rank]
        return (min(ranks) if ranks else -1, len(ranks), sympy.default_sort_key(term))

    def _as_ordered_terms(self, expr, order=None):
        if expr.is_Add and self._rank:
            return sorted(expr.args, key=self._term_key)
        return super()._as_ordered_terms(expr, order=order)


_SILENT = {"left", "right", "mathrm", "operatorname", "dot", "ddot", "bar", "tilde", "hat", "big", "Big",
           "bigg", "mathsf", "text", "texttt", "mathrel", "phantom", "begin", "end", "pmatrix", "T"}
_FUNCTIONS = {"cos", "sin", "tan", "exp", "log", "diag", "tr", "operatorname"}


def _width(tex: str) -> int:
    """Rough rendered width of a LaTeX math string, in widths of an average letter.

    Sub- and superscripts count 0.7, the spacing around ``+ - =`` 1.2 more,
    ``\\quad`` 2 and ``\\qquad`` 4; layout commands nothing. Used to break long
    sums into lines that fit the page.
    """
    width, i, scales, pending = 0.0, 0, [1.0], None
    while i < len(tex):
        ch = tex[i]
        scale = scales[-1] * (0.7 if pending else 1.0)
        if ch == "\\":
            m = re.match(r"\\([A-Za-z]+|.)", tex[i:])
            name = m.group(1)
            i += len(m.group(0))
            if name == "quad":
                width += 2 * scale
            elif name == "qquad":
                width += 4 * scale
            elif name in _FUNCTIONS:
                width += len(name) * scale
            elif name not in _SILENT and name not in ",;:!":
                width += scale
            pending = None if pending == "char" else pending
            continue
        if ch in "_^":
            pending = "char"
            i += 1
            continue
        if ch == "{":
            scales.append(scale)
            pending = None
        elif ch == "}":
            if len(scales) > 1:
                scales.pop()
        elif ch in "+-=":
            width += (1.0 + 1.2) * scale
            pending = None
        elif ch == "&":
            width += 1.5
        elif not ch.isspace():
            width += scale
            pending = None
        i += 1
    return int(width + 0.5)


def _pmatrix(rows: list[list[str]]) -> str:
    return r"\begin{pmatrix}" + r" \\ ".join(" & ".join(r) for r in rows) + r"\end{pmatrix}"


def _vector(entries: list[str]) -> str:
    return r"\begin{pmatrix}" + " & ".join(entries) + r"\end{pmatrix}\T"


def number_list(values) -> str:
    """``(a, b, c)`` of numbers, breakable after every comma (it may sit in a table cell)."""
    return "(" + r",\allowbreak\ ".join(number(v) for v in values) + ")"


def numeric_matrix(values: np.ndarray) -> str | None:
    """A small numeric matrix (``diag(...)`` when diagonal, ``0`` when zero); ``None`` if too large.

    At most :data:`MATRIX_ROWS` rows and :data:`MATRIX_COLUMNS` columns are
    listed (the table column is about 9 cm wide).
    """
    values = np.atleast_2d(np.asarray(values, dtype=float))
    r, c = values.shape
    if r == 0 or c == 0:
        return r"\text{(none)}"
    if not values.any():
        return "0" if r * c == 1 else rf"0_{{{r}\times {c}}}"
    if r == c and r > 1 and not (values - np.diag(np.diag(values))).any():
        return r"\mathrm{diag}" + number_list(np.diag(values))
    if r > MATRIX_ROWS or c > MATRIX_COLUMNS:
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

    return count(sympy.sympify(expr, strict=True))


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
    expr = sympy.sympify(expr, strict=True)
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
        rank = {s: i for i, s in enumerate(list(eom.y) + list(eom.yd))}
        self.printer = _Printer({"symbol_names": names}, rank=rank)
        # model parameters keep their names (the reader knows them); invariants become numbers
        user = {re.sub(r"[^0-9A-Za-z_]", "_", k) for k, _ in self.system.parameters}
        self.values = {s: sympy.Float(float(v)) for s, v in zip(eom.p, eom.p_values) if str(s) not in user}
        self.all_values = {s: float(v) for s, v in zip(eom.p, eom.p_values)}

    def tex(self, expr) -> str:
        return self.printer.doprint(_rounded(sympy.sympify(expr, strict=True)))

    def num(self, expr) -> float:
        return float(sympy.sympify(expr, strict=True).xreplace(self.all_values))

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

    def parts(self, expr) -> list[str]:
        """The terms of ``expr`` printed in reading order, signs attached (``["a", "- b", "+ c"]``)."""
        expr = _rounded(sympy.sympify(expr, strict=True))
        terms = self.printer._as_ordered_terms(expr) if expr.is_Add else [expr]
        parts = []
        for k, term in enumerate(terms):
            t = self.printer.doprint(term)
            if k and t.startswith("-"):
                parts.append("- " + t[1:].lstrip())
            elif k:
                parts.append("+ " + t)
            else:
                parts.append(t)
        return parts

    def rows(self, lhs: str, expr) -> list[str]:
        """``align*`` rows of ``lhs = expr``, broken at the terms of the sum."""
        return rows(lhs, self.parts(expr))

    def equation(self, lhs: str, expr) -> str:
        """A displayed equation ``lhs = expr``, broken over lines at the terms of the sum."""
        return display(lhs, self.parts(expr))


def rows(lhs: str, parts: list[str]) -> list[str]:
    """``align*`` rows ``lhs &= ...`` of a sum's printed terms, lines of :data:`LINE_WIDTH`."""
    lines, current = [], ""
    for part in parts:
        if current and _width(current + part) > LINE_WIDTH - (_width(lhs) if not lines else 6):
            lines.append(current)
            current = ""
        current = (current + " " + part).strip()
    lines.append(current)
    return [lhs + " &= " + lines[0]] + [r"&\quad " + line for line in lines[1:]]


def align(all_rows: list[str]) -> str:
    """One ``align*`` of the given rows (nothing if there are none)."""
    if not all_rows:
        return ""
    return "\\begin{align*}\n" + " \\\\\n".join(all_rows) + "\n\\end{align*}"


def display(lhs: str, parts: list[str]) -> str:
    """``lhs = parts...`` as one display, or an ``align*`` broken into lines of :data:`LINE_WIDTH`."""
    if _width(lhs + " ".join(parts)) <= LINE_WIDTH:
        return r"\[ " + lhs + " = " + " ".join(parts) + r" \]"
    return align(rows(lhs, parts))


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
\usepackage{longtable}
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
           r"\begin{center}\begin{tabular}{rllp{0.5\textwidth}}\toprule",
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
(M_e)_{kl} = \operatorname{tr} P_{kl}, \\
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
    factors = A_joint + motion_r + (["{" + frame_c + r"}\T"] if frame_c else []) + _transposed(rot_c)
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


class _Explicit:
    """Explicit forms collected for one paragraph: short ones inline, longer ones as ``align*`` rows.

    ``inline`` is the rendered width up to which a form stays in the running
    text (0: all displayed); displayed one-line forms are set two to a row when
    both are narrow.
    """

    def __init__(self, ctx: _Context, inline: int = 40):
        self.ctx, self.limit, self.inline, self.items = ctx, inline, [], []

    def scalar(self, lhs: str, expr) -> None:
        parts = self.ctx.parts(expr)
        if _width(lhs + " ".join(parts)) <= self.limit:
            self.inline.append("$" + lhs + " = " + " ".join(parts) + "$")
        else:
            self.items.append(rows(lhs, parts))

    def vector(self, lhs: str, vector) -> bool:
        """Add ``lhs = (v_x, v_y, v_z)^T`` if every entry is short; False if one is not."""
        entries = [self.ctx.short(e) for e in vector]
        if any(e is None for e in entries):
            return False
        if all(e == 0 for e in entries):
            self.inline.append("$" + lhs + " = 0$")
            return True
        texs = [self.ctx.tex(e) for e in entries]
        # a vector is never inline: a matrix cannot break at the end of a line
        if _width(lhs + " ".join(texs)) <= LINE_WIDTH:
            self.items.append([lhs + " &= " + _vector(texs)])
        else:
            for i, e in enumerate(entries):
                if e != 0:
                    self.items.append(self.ctx.rows(rf"({lhs})_{_AXES[i]}", e))
        return True

    def _blocks(self) -> list[list[str]]:
        """``align*`` blocks: a run of narrow one-line forms set two to a row, the rest one to a row.

        The runs are separate blocks because ``align*`` aligns its columns over
        all rows: one wide row would push the second column off the page.
        """
        narrow = [len(item) == 1 and _width(item[0]) <= LINE_WIDTH // 2 - 4 for item in self.items]
        # a narrow form between wide ones is not worth a block of its own
        narrow = [f and ((k > 0 and narrow[k - 1]) or (k + 1 < len(narrow) and narrow[k + 1]))
                  for k, f in enumerate(narrow)]
        blocks: list[tuple[bool, list[str]]] = []   # (paired, rows)
        for item, narrow in zip(self.items, narrow):
            if not blocks or blocks[-1][0] != narrow:
                blocks.append((narrow, []))
            blocks[-1][1].extend(item)
        return [[" & ".join(rows[k:k + 2]) for k in range(0, len(rows), 2)] if paired else rows
                for paired, rows in blocks]

    def text(self, lead: str) -> str:
        out = []
        if self.inline:
            out.append(lead + " " + ", ".join(self.inline) + ("," if self.items else "."))
        elif self.items:
            out.append(lead)
        out += [align(block) for block in self._blocks()]
        return "\n".join(out)


def _explicit_kinematics(ctx: _Context, body: str) -> list[str]:
    """Explicit rotation, origin and body-component velocities of a body, where short."""
    eom = ctx.eom
    A, r = eom.frames[body]
    Jv, Jw = eom.jacobians[body]
    b = _rm(body)
    out = []
    pose = _Explicit(ctx)
    phi = _z_angle(ctx, A, Jw)
    if phi is not None:
        if phi == 0:
            pose.inline.append("$A_{" + b + "} = I_3$")
        else:
            texs = ctx.parts(phi)
            if _width(" ".join(texs)) <= pose.limit:
                pose.inline.append("$A_{" + b + "} = R_z(" + " ".join(texs) + ")$")
            else:
                pose.inline.append("$A_{" + b + r"} = R_z(\varphi_{" + b + "})$")
                pose.scalar(r"\varphi_{" + b + "}", phi)
    else:
        entries = [[ctx.short(A[i, j]) for j in range(3)] for i in range(3)]
        if all(e is not None for row in entries for e in row):
            texs = [[ctx.tex(e) for e in row] for row in entries]
            if all(_width(" & ".join(row)) <= LINE_WIDTH - 10 for row in texs):
                pose.items.append(["A_{" + b + "} &= " + _pmatrix(texs)])
    if any(v != 0 for v in r):
        pose.vector("r_{" + b + "}", r)
    if pose.inline or pose.items:
        out.append(pose.text("Explicitly:"))
    columns = [j for j in range(eom.ny) if any(Jv[i, j] != 0 or Jw[i, j] != 0 for i in range(3))]
    own = eom.eta_slices.get(body)
    if own is not None:
        columns = sorted(set(columns) | set(range(own.start, own.stop)))
    names = [f"${ctx.coord[eom.coordinate_names[j]]}$" for j in columns]
    out.append(rf"$L_{{{b}}}$ has nonzero columns for " + (", ".join(names) if names else "no coordinate")
               + ".")
    speeds = _Explicit(ctx)
    w_bar = A.T * (Jw * eom.yd)
    v_bar = A.T * (Jv * eom.yd)
    if phi is not None:
        wz = ctx.short(w_bar[2])
        if wz is not None:
            speeds.scalar(r"\bar\omega_{" + b + ",z}", wz)
    else:
        speeds.vector(r"\bar\omega_{" + b + "}", w_bar)
    speeds.vector(r"\bar v_{" + b + "}", v_bar)
    if speeds.inline or speeds.items:
        lead = ("Velocities in body components (" + rf"$\bar\omega_{{{b},x}} = \bar\omega_{{{b},y}} = 0$):"
                if phi is not None else "Velocities in body components:")
        out.append(speeds.text(lead))
    return out


def _mass_block(ctx: _Context, body: str) -> list[str]:
    """The body's mass-matrix block, with its eta-dependent invariants explicit where short."""
    eom = ctx.eom
    sym: BodySymbols = eom.bodies[body]
    b = _rm(body)
    n = sym.n
    if n == 0:
        block = (r"M_{" + b + r"} = \begin{pmatrix} m I_3 & m\tilde d_C\T \\ m\tilde d_C & J_0 \end{pmatrix}")
        return [r"Mass matrix block (rigid, constant; values below):", r"\[ " + block + r" \]"]
    sl = eom.eta_slices[body]
    eta = eom.y[sl, :]
    etad = eom.yd[sl, :]
    z3 = sympy.zeros(3, 1)
    terms = body_terms(sym, eta, etad, z3, z3, z3, eom.options.inertia)
    M = terms.M
    out = [r"Mass matrix block ($n = " + str(n) + r"$ elastic coordinates $\eta_{" + b + "} = ("
           + r",\allowbreak ".join(ctx.coord[f"{body}.eta{k + 1}"] for k in range(n)) + ")$):",
           r"\[ M_{" + b + r"}(\eta_{" + b + r"}) = \begin{pmatrix} m I_3 & m\tilde d_C\T(\eta) & C_t\T \\ "
           r"m\tilde d_C(\eta) & J(\eta) & C_r\T(\eta) \\ C_t & C_r(\eta) & M_e \end{pmatrix} \]"]
    found = _Explicit(ctx, inline=0)
    hidden = []
    if not found.vector(r"m\,d_C(\eta)", terms.Fz):
        hidden.append(r"$m\,d_C(\eta)$")
    J = M[3:6, 3:6]
    Cr = M[6:, 3:6]   # n x 3: the talk's C_r (rows: modes)
    entries = [(rf"J_{{{_AXES[i]}{_AXES[j]}}}(\eta)", J[i, j]) for i in range(3) for j in range(i, 3)]
    entries += [(rf"(C_r)_{{{k + 1},{_AXES[a]}}}(\eta)", Cr[k, a]) for k in range(n) for a in range(3)]
    for lhs, entry in entries:
        if entry == 0:
            continue
        e = ctx.short(entry)
        if e is None:
            hidden.append(f"${lhs}$")
        else:
            found.scalar(lhs, e)
    if found.inline or found.items:
        out.append(found.text("with"))
    zero = []
    if all(J[i, j] == 0 for i in range(3) for j in range(3)):
        zero.append("J")
    if all(Cr[k, a] == 0 for k in range(n) for a in range(3)):
        zero.append("C_r")
    if zero:
        out.append(", ".join(f"${z}(\\eta) = 0$" for z in zero) + " identically.")
    if hidden:
        out.append("Longer entries, given by their definitions in section 2 only: " + ", ".join(hidden) + ".")
    if found.inline or found.items:
        out.append(r"Entries of $J$ and $C_r$ not listed are zero ($J$ is symmetric).")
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
            rows.append((r"$\omega_k$", r"$\sqrt{K_{e,kk}/M_{e,kk}}$ [rad/s]", number_list(omega)))
    if sym.J_rot is not None:
        rows.append((r"$J^{rot}$", "section rotary inertia", numeric_matrix(ctx.array(sym.J_rot))))
    stiff = eom.stiffening.get(body)
    if stiff is not None:
        rows += [(r"$G_1$", r"$\int\rho A\,G\,dx$", numeric_matrix(ctx.array(stiff.G1))),
                 (r"$G_2$", r"$\int\rho A\,x\,G\,dx$", numeric_matrix(ctx.array(stiff.G2)))]
    for point, (c, Phi, Psi) in sorted(sym.nodes.items()):
        p = _rm(body) + "," + escape(point)
        rows.append((rf"$c_{{{p}}}$", rf"node {_tt(point)}", numeric_matrix(ctx.array(c))))
        if n:
            # wide shape matrices are listed transposed (n x 3)
            t, shape = (r"\T", r"$n\times 3$") if n > MATRIX_COLUMNS else ("", r"$3\times n$")
            for sym_name, meaning, X in ((r"\Phi", "translation shapes", Phi), (r"\Psi", "rotation shapes", Psi)):
                X = ctx.array(X)
                rows.append((rf"${sym_name}_{{{p}}}{t}$", f"{meaning}, {shape}", numeric_matrix(X.T if t else X)))
            if stiff is not None and point in stiff.nodes:
                rows.append((rf"$G(x_{{{p}}})$", "foreshortening", numeric_matrix(ctx.array(stiff.nodes[point]))))
    # fixed column widths: every page of the table is as wide as the first, in one LaTeX run
    lines = [r"\begin{longtable}{@{}p{2.4cm}p{4.6cm}p{8.8cm}@{}}\toprule",
             r"invariant & meaning & value \\ \midrule\endhead"]
    for symbol, meaning, value in rows:
        shown = "$" + value + "$" if value is not None else r"(too large to list)"
        lines.append(f"{symbol} & {meaning} & {shown} " + r"\\[0.3ex]")
    lines.append(r"\bottomrule\end{longtable}")
    return [rf"Invariants of {_tt(body)}:", "\n".join(lines)]


def _body(ctx: _Context, body: str) -> str:
    sys_body = ctx.system.body(body)
    if isinstance(sys_body, FlexibleBeam):
        what = rf"flexible beam, length {number(sys_body.length)}"
    elif isinstance(sys_body, FEBody):
        what = rf"FE structure, {sys_body.modes.method.value} modes"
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
    r"""Springs (:math:`Q_s`) and applied forces (:math:`f_{a,b}`, :math:`L_b^T f_{a,b} = J_P^T F`)."""
    system = ctx.system
    out = [r"\subsection*{4\quad Springs and applied loads}"]
    if not system.springs and not system.forces:
        out.append(r"None: $f_{a,b} = 0$, $Q_s = 0$." if not system.inputs else
                   r"No springs or forces: $f_{a,b} = 0$, $Q_s = 0$.")
        out += _input_loads(ctx)
        return "\n\n".join(out)
    out.append(r"A point $P$ of body $b$ is at $r_P = r_b + A_b s_P$, $s_P = c_P + \Phi_P\eta_b$, with the "
               r"velocity Jacobian $J_P = \partial r_P/\partial y$. A force $F$ (world components) at $P$ gives "
               r"the body load $f_{a,b} = (\bar F,\ \tilde s_P \bar F,\ \Phi_P\T \bar F)$, $\bar F = A_b\T F$, "
               r"so that $L_b\T f_{a,b} = J_P\T F$.")
    user = {k: sympy.Symbol(re.sub(r"[^0-9A-Za-z_]", "_", k), real=True) for k, _ in system.parameters}
    for f in system.forces:
        if f.joint is not None:
            name = system.joint(f.joint).coordinate_names[f.coordinate]
            q = ctx.coord.get(name, _rm(name))
            value = ctx.tex(expression(f.components[0], user, ctx.eom.t, f"forces.{f.name}.value"))
            out.append(rf"Force {_tt(f.name)} on {_tt(name)}: $(Q_a)_{{{q}}} \mathrel{{+}}= {value}$.")
            continue
        comps = [expression(c, user, ctx.eom.t, f"forces.{f.name}.components") for c in f.components]
        out.append(rf"Force {_tt(f.name)} at {_point_name(f.body, f.point)}: "
                   rf"$F_{{{_rm(f.name)}}}(t) = {_vector([ctx.tex(c) for c in comps])}$.")
    for sp in system.springs:
        k, d, rest = number(sp.stiffness), number(sp.damping), number(sp.rest)
        if sp.joint is not None:
            name = system.joint(sp.joint).coordinate_names[sp.coordinate]
            q = ctx.coord.get(name, _rm(name))
            out.append(rf"Spring-damper {_tt(sp.name)} on {_tt(name)}: "
                       rf"$(Q_s)_{{{q}}} \mathrel{{+}}= -k\,({q} - q_0) - d\,{_dot(q)}$, "
                       rf"$k = {k}$, $d = {d}$, $q_0 = {rest}$.")
        else:
            a, b = _point_name(sp.body_a, sp.point_a), _point_name(sp.body_b, sp.point_b)
            out.append(rf"Spring-damper {_tt(sp.name)} from $a$ = {a} to $b$ = {b}: "
                       r"$Q_s \mathrel{+}= -(J_b - J_a)\T e\,N$, $N = k(\ell - \ell_0) + d\,\dot\ell$, "
                       r"$\ell = |r_b - r_a|$, $e = (r_b - r_a)/\ell$, "
                       rf"$k = {k}$, $d = {d}$, $\ell_0 = {rest}$.")
    out += _input_loads(ctx)
    return "\n\n".join(out)


def _input_loads(ctx: _Context) -> list[str]:
    r"""The load inputs: entries of :math:`u` the host sets, added to :math:`h` as :math:`Q_u`."""
    system, eom = ctx.system, ctx.eom
    out = []
    for inp in system.inputs:
        k = eom.input_names.index(inp.entry_names[0])
        if inp.kind is InputKind.JOINT:
            name = system.joint(inp.joint).coordinate_names[inp.coordinate]
            q = ctx.coord.get(name, _rm(name))
            out.append(rf"Input {_tt(inp.name)} on {_tt(name)}: $(Q_u)_{{{q}}} \mathrel{{+}}= u_{{{k + 1}}}$.")
        elif inp.kind is InputKind.FORCE:
            out.append(rf"Input {_tt(inp.name)}, a force at {_point_name(inp.body, inp.point)}: "
                       rf"$Q_u \mathrel{{+}}= J_P\T (u_{{{k + 1}}}, u_{{{k + 2}}}, u_{{{k + 3}}})$.")
        elif inp.kind is InputKind.TORQUE:
            out.append(rf"Input {_tt(inp.name)}, a torque at {_point_name(inp.body, inp.point)}: "
                       rf"$Q_u \mathrel{{+}}= J_{{\omega,P}}\T (u_{{{k + 1}}}, u_{{{k + 2}}}, u_{{{k + 3}}})$, "
                       r"$J_{\omega,P}$ the Jacobian of the section's angular velocity.")
    if out:
        out.insert(0, r"The inputs $u$ are set by the host at run time; their loads enter $h$ as $Q_u$.")
    return out


def _assembly(ctx: _Context) -> str:
    names = [_rm(b) for b in ctx.eom.bodies]
    m_parts = [("+ " if k else "") + rf"L_{{{b}}}\T M_{{{b}}} L_{{{b}}}" for k, b in enumerate(names)]
    h_parts = [("+ " if k else "") + rf"L_{{{b}}}\T (h_{{\omega,{b}}} + h_{{g,{b}}} + h_{{e,{b}}} + f_{{a,{b}}} "
               rf"- M_{{{b}}}\beta_{{{b}}})" for k, b in enumerate(names)] + ["+ Q_s"]
    if any(i.kind is not InputKind.MOTION for i in ctx.system.inputs):
        h_parts.append("+ Q_u")
    out = [r"\subsection*{5\quad Assembly (Jourdain's principle)}",
           r"\[ M(y) = \sum_b L_b\T M_b L_b, \qquad "
           r"h(y, \dot y, t) = \sum_b L_b\T \big(h_{\omega,b} + h_{g,b} + h_{e,b} + f_{a,b} - M_b\,\beta_b\big)"
           r" + Q_s, \]",
           "that is, for the bodies of this model,",
           align(rows("M", m_parts) + rows("h", h_parts)),
           r"(The sums are evaluated by composite bodies accumulated from the leaves, "
           r"\texttt{symflex.eom.composite}: the same values.)"]
    return "\n\n".join(out)


# ------------------------------------------------------------- constraints
def _joint_side(ctx: _Context, body: str, point: str, frame: str | None) -> tuple[str, str]:
    """Named rotation and origin of a joint frame on one side of a joint (through the deforming node)."""
    d, rot = _node_parts(ctx, body, point)
    ground = isinstance(ctx.system.body(body), Ground)
    A_b = [] if ground else [rf"A_{{{_rm(body)}}}"]
    factors = A_b + rot + ([frame] if frame else [])
    r_terms = [] if ground else [rf"r_{{{_rm(body)}}}"]
    if d:
        r_terms.append(" ".join(A_b + [d]))
    return (" ".join(factors) if factors else "I_3"), (" + ".join(r_terms) if r_terms else "0")


def _constraints(ctx: _Context) -> str:
    eom, system = ctx.eom, ctx.system
    out = [r"\subsection*{6\quad Constraints $g(y, t) = 0$}"]
    if not eom.g.shape[0]:
        out.append("None: the system is a tree without drivers.")
        return "\n\n".join(out)
    if eom.topology.cut_joints:
        out.append(r"A cut joint $J$ closes a loop. With its joint frames $(A_J, r_J)$ on the parent side and "
                   r"$(A'_J, r'_J)$ on the child side, both through the deforming nodes,"
                   r"\[ d_J = A_J\T (r'_J - r_J), \qquad R_J = A_J\T A'_J, \]"
                   r"the constrained translations are components of $d_J$ and the constrained rotations "
                   r"entries of $R_J$ ($R_J \approx I + \tilde\theta$ near the identity).")
    index = {name: i for i, name in enumerate(eom.constraint_names)}
    for cut in eom.topology.cut_joints:
        joint = system.joint(cut)
        J = _rm(cut)
        A_p, r_p = _joint_side(ctx, joint.parent, joint.parent_point, _joint_frame(joint, on_child=False))
        A_c, r_c = _joint_side(ctx, joint.child, joint.child_point, _joint_frame(joint, on_child=True))
        out.append(rf"Cut joint {_tt(cut)} ({joint.kind.value}) from "
                   rf"{_point_name(joint.parent, joint.parent_point)} to "
                   rf"{_point_name(joint.child, joint.child_point)}:")
        out.append(align([rf"A_{{{J}}} &= {A_p}, & r_{{{J}}} &= {r_p}",
                          rf"A'_{{{J}}} &= {A_c}, & r'_{{{J}}} &= {r_c}"]))
        lines = []
        for name in eom.constraint_names:
            if name.rpartition(".")[0] != cut:
                continue
            i = index[name]
            label = name.rpartition(".")[2]
            if label[0] == "t":
                block = rf"e_{label[1]}\T d_{{{J}}}"
            else:
                (a, b), = [ij for lab, ij in rotation_conditions(joint, joint.kind.free_rotations)
                           if lab == label]
                block = rf"(R_{{{J}}})_{{{_AXES[a]}{_AXES[b]}}}"
            lines.append(rf"g_{{{i + 1}}} &= {block} \quad \text{{({_tt(name)})}}")
            e = ctx.short(eom.g[i])
            if e is not None:
                lines += [r"&= " + row.partition("&= ")[2] if k == 0 else row
                          for k, row in enumerate(ctx.rows("", e))]
        out.append(align(lines))
    motions = [inp for inp in system.inputs if inp.kind is InputKind.MOTION]
    if motions:
        out.append(r"Motion inputs prescribe a joint coordinate from the host's values, $g = q - u$:")
        lines = []
        for inp in motions:
            i = index[f"input.{inp.name}"]
            coord = system.joint(inp.joint).coordinate_names[inp.coordinate]
            k = eom.input_names.index(inp.entry_names[0])
            lines.append(rf"g_{{{i + 1}}} &= {ctx.coord[coord]} - u_{{{k + 1}}} \quad \text{{({_tt('input.' + inp.name)})}}")
        out.append(align(lines))
    drivers = [n for n in eom.constraint_names if n.startswith("driver.")]
    if drivers:
        out.append(r"Drivers prescribe a joint coordinate, $g = q - s(t)$:")
        lines = []
        for name in drivers:
            i = index[name]
            drv = next(d for d in system.drivers if d.name == name[len("driver."):])
            coord = system.joint(drv.joint).coordinate_names[drv.coordinate]
            motion = eom.y[eom.coordinate_names.index(coord)] - eom.g[i]
            s_name = r"s_{" + _rm(drv.name) + "}(t)"
            lines.append(rf"g_{{{i + 1}}} &= {ctx.coord[coord]} - {s_name} \quad \text{{({_tt(name)})}}")
            e = ctx.short(motion)
            lines += ctx.rows(s_name, e) if e is not None else [s_name + r" &= \text{(longer than the limit)}"]
        out.append(align(lines))
    out.append(r"$G = \partial g/\partial y$ ($n_g \times n_y$) by automatic differentiation. "
               r"Rows whose explicit form is longer than the limit are shown by their block form only.")
    return "\n\n".join(out)


def _final(ctx: _Context) -> str:
    eom = ctx.eom
    ng = eom.g.shape[0]
    y_parts = [", ".join(ctx.coord[n] for n in eom.coordinate_names[k:k + 6]) for k in range(0, eom.ny, 6)]
    y_parts = ["(" + p if k == 0 else p for k, p in enumerate(y_parts)]
    y_parts[-1] += r")\T"
    y_parts = [p + ("," if k + 1 < len(y_parts) else "") for k, p in enumerate(y_parts)]
    out = [r"\subsection*{7\quad Equations of motion}",
           (r"\[ M(y)\,\ddot y = h(y, \dot y, t) + G(y)\T\lambda, \qquad g(y, t) = 0, \]" if ng
            else r"\[ M(y)\,\ddot y = h(y, \dot y, t), \]"),
           align(rows("y", y_parts)) if eom.ny else "",
           r"$\lambda_i$ is the multiplier of $g_i$ (section 6)." if ng else ""]
    entries = _Explicit(ctx, inline=0)
    zero = long_ = 0
    for i in range(eom.ny):
        for j in range(i, eom.ny):
            if eom.M[i, j] == 0:
                zero += 1
                continue
            e = ctx.short(eom.M[i, j])
            if e is None:
                long_ += 1
            else:
                entries.scalar(rf"M_{{{i + 1},{j + 1}}}", e)
    n_m = len(entries.items)
    h_zero = 0
    for i in range(eom.ny):
        if eom.h[i] == 0:
            h_zero += 1
            continue
        e = ctx.short(eom.h[i])
        if e is not None:
            entries.scalar(rf"h_{{{i + 1}}}", e)
    n_h = len(entries.items) - n_m
    total = eom.ny * (eom.ny + 1) // 2
    out.append(rf"Of the {total} entries $M_{{ij}}$, $i \le j$ (indices as in section 1), {zero} are zero, "
               rf"{n_m} are short and shown below and {long_} are longer than the limit (block form of "
               rf"section 5 only); of the {eom.ny} entries of $h$, {h_zero} are zero and {n_h} are shown.")
    if entries.items:
        out.append(entries.text(""))
    return "\n\n".join(p for p in out if p)
