"""Convert sympy expressions into CasADi ``SX`` graphs.

The equations of motion derived by :mod:`symflex.eom` are large sympy
expression DAGs in which the same subexpression (a rotation matrix entry, a
modal invariant, a velocity product) appears many times.  Printing them to a
string and re-parsing (``lambdify``) would flatten that sharing and blow the
code size up exponentially in the nesting depth, so this module walks the DAG
once, bottom-up, and keeps a memo ``{sympy node: casadi.SX}``: a node is turned
into CasADi exactly once, however often it is referenced, and the CasADi graph
has the same sharing as the sympy one.

The walk is an explicit-stack post-order traversal, so expressions nested
thousands of levels deep do not hit Python's recursion limit.

Which sympy symbols are inputs is declared up front in named *argument
groups* (``y``, ``yd``, ``t``, ``p`` in the vocabulary of
``docs/architecture.md``); each group becomes one CasADi column vector.  A
free symbol that no group declares is a modelling error, reported as a
:class:`~symflex.errors.ModelError` naming every such symbol.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.logic.boolalg import BooleanFalse, BooleanTrue

from symflex.errors import ModelError

__all__ = [
    "SympyToCasadi",
    "make_function",
    "substitute_parameters",
    "free_symbols_sx",
]


def _fold(op: Callable[[Any, Any], Any]) -> Callable[..., Any]:
    """Return ``f(a, b, c, ...) = op(op(a, b), c) ...`` for n-ary sympy heads."""

    def folded(*args: Any) -> Any:
        acc = args[0]
        for a in args[1:]:
            acc = op(acc, a)
        return acc

    return folded


def _heaviside(x: Any, h0: Any = 0.5) -> Any:
    r"""Heaviside step with sympy's convention for the value at zero.

    .. math:: H(x) = 0 \ (x<0), \quad H(0) = H_0, \quad H(x) = 1 \ (x>0)

    CasADi's ``heaviside`` is :math:`(1+\operatorname{sign} x)/2`, i.e.
    :math:`H_0 = 1/2`, sympy's default; any other :math:`H_0` is patched in.
    """
    base = ca.heaviside(x)
    h0 = ca.SX(h0)
    if h0.is_constant() and float(ca.evalf(h0)) == 0.5:
        return base
    return ca.if_else(x == 0, h0, base)


# sympy head -> callable on already converted arguments.  Only functions with
# an exact CasADi counterpart are listed; anything else is refused by name
# rather than approximated.
_FUNCTIONS: dict[type, Callable[..., Any]] = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.cot: lambda x: 1 / ca.tan(x),
    sp.sec: lambda x: 1 / ca.cos(x),
    sp.csc: lambda x: 1 / ca.sin(x),
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
    sp.atan2: ca.atan2,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.tanh: ca.tanh,
    sp.asinh: ca.asinh,
    sp.acosh: ca.acosh,
    sp.atanh: ca.atanh,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
    sp.floor: ca.floor,
    sp.ceiling: ca.ceil,
    sp.erf: ca.erf,
    sp.Min: _fold(ca.fmin),
    sp.Max: _fold(ca.fmax),
    sp.Heaviside: _heaviside,
    # Booleans, for Piecewise conditions.
    sp.And: _fold(ca.logic_and),
    sp.Or: _fold(ca.logic_or),
    sp.Not: ca.logic_not,
    # sympy rewrites nested Piecewise conditions into ITE and Xor.
    sp.ITE: ca.if_else,
    sp.Xor: _fold(lambda a, b: ca.logic_not(a) != ca.logic_not(b)),
    sp.StrictLessThan: lambda a, b: a < b,
    sp.LessThan: lambda a, b: a <= b,
    sp.StrictGreaterThan: lambda a, b: a > b,
    sp.GreaterThan: lambda a, b: a >= b,
    sp.Equality: lambda a, b: a == b,
    sp.Unequality: lambda a, b: a != b,
}


def _power(base: Any, exponent: Any, sym_exponent: sp.Expr) -> Any:
    r"""Convert :math:`b^e`, choosing the cheapest exact CasADi form.

    Integer exponents use ``constpow`` (CasADi expands it by repeated
    squaring, so :math:`b^3` becomes ``b*sq(b)`` and negative bases stay
    valid), :math:`e=-1` a division, :math:`e=\pm 1/2` ``sqrt``; other
    numeric exponents ``constpow`` and symbolic ones ``pow``.
    """
    if sym_exponent.is_Integer:
        n = int(sym_exponent)
        if n == -1:
            return 1 / base
        return ca.constpow(base, n)
    if sym_exponent == sp.S.Half:
        return ca.sqrt(base)
    if sym_exponent == -sp.S.Half:
        return 1 / ca.sqrt(base)
    if sym_exponent.is_Number:
        return ca.constpow(base, float(sym_exponent))
    return ca.power(base, exponent)


def _piecewise(pairs: Sequence[tuple[Any, Any]], conds_sym: Sequence[sp.Basic]) -> Any:
    r"""Nested ``if_else`` for ``Piecewise((e1, c1), (e2, c2), ...)``.

    .. math:: \operatorname{if}(c_1, e_1, \operatorname{if}(c_2, e_2, \dots))

    sympy leaves a Piecewise without a ``True`` branch undefined outside all
    conditions; NaN is the honest value there.
    """
    if conds_sym[-1] == sp.true:
        result = pairs[-1][0]
        pairs = pairs[:-1]
    else:
        result = ca.SX(float("nan"))
    for value, cond in reversed(pairs):
        result = ca.if_else(cond, value, result)
    return result


def _number(node: sp.Basic) -> float | None:
    """Float value of a numeric sympy atom, or None if ``node`` is not one."""
    if isinstance(node, (BooleanTrue, BooleanFalse)):
        return 1.0 if node else 0.0
    if node.is_Number:
        if node is sp.zoo:
            raise ModelError(
                "complex infinity (zoo) cannot be converted to a real value",
                item="zoo",
                fix="check the model for a division by an exact zero",
            )
        return float(node)
    if isinstance(node, sp.NumberSymbol):
        return float(node)
    if node is sp.I:
        raise ModelError(
            "the imaginary unit I occurs in a real-valued expression",
            item="I",
            fix="declare symbols real/positive so sympy does not introduce complex values",
        )
    return None


def _children(node: sp.Basic) -> tuple[sp.Basic, ...]:
    """The operands the converter needs before it can convert ``node``."""
    if isinstance(node, sp.Piecewise):
        # ExprCondPair is not a value; flatten to (e1, c1, e2, c2, ...).
        return tuple(x for pair in node.args for x in pair.args)
    return node.args


class SympyToCasadi:
    r"""Memoised converter from sympy expressions to CasADi ``SX``.

    Parameters
    ----------
    groups : Mapping[str, Sequence[sympy.Basic]]
        Argument groups in order, e.g. ``{"y": y, "yd": yd, "t": [t], "p": p}``.
        Each entry is a sympy ``Symbol``, an undefined function application
        such as ``q1(t)`` or a derivative ``Derivative(q1(t), t)``: anything
        that should become an input leaf.  A sympy object may belong to one
        group only.
    sx : Mapping[str, casadi.SX], optional
        Pre-made CasADi column vectors for some or all groups (same length as
        the group).  Groups not given get ``casadi.SX.sym(name, len(group))``.

    Attributes
    ----------
    sx : dict[str, casadi.SX]
        The CasADi input vector of every group, in declaration order.

    Notes
    -----
    The memo ``{sympy node: SX}`` persists across :meth:`convert` calls, so
    ``M``, ``h`` and ``g`` converted by one converter share their common
    subexpressions in CasADi as well.  The cost of a conversion is linear in
    the number of *distinct* nodes of the sympy DAG, not in the size of the
    expanded tree.

    Examples
    --------
    >>> import sympy as sp
    >>> x, y = sp.symbols("x y")
    >>> conv = SympyToCasadi({"q": [x, y]})
    >>> conv.convert((x + y) ** 2 * sp.sin(x + y))
    SX(@1=(q_0+q_1), (sq(@1)*sin(@1)))
    """

    def __init__(
        self,
        groups: Mapping[str, Sequence[sp.Basic]],
        sx: Mapping[str, ca.SX] | None = None,
    ):
        sx = dict(sx or {})
        unknown = sorted(set(sx) - set(groups))
        if unknown:
            raise ModelError(
                "pre-made CasADi symbols given for undeclared groups",
                item=", ".join(unknown),
                fix="pass a sympy group of the same name for each CasADi vector",
            )
        self.groups: dict[str, tuple[sp.Basic, ...]] = {}
        self.sx: dict[str, ca.SX] = {}
        self._memo: dict[sp.Basic, ca.SX] = {}
        owner: dict[sp.Basic, str] = {}
        for name, members in groups.items():
            members = tuple(sp.sympify(m, strict=True) for m in members)
            for m in members:
                if not isinstance(m, (sp.Symbol, AppliedUndef, sp.Derivative)):
                    raise ModelError(
                        f"group member {m} is not a symbol, function of time or derivative",
                        item=f"group '{name}'",
                        fix="list only input symbols in an argument group",
                    )
                if m in owner:
                    raise ModelError(
                        f"{m} is declared in both group '{owner[m]}' and group '{name}'",
                        item=str(m),
                        fix="declare every input symbol in exactly one group",
                    )
                owner[m] = name
            vec = sx.get(name)
            if vec is None:
                vec = ca.SX.sym(name, len(members))
            else:
                vec = ca.SX(vec)
                if vec.numel() != len(members) or not vec.is_valid_input():
                    raise ModelError(
                        f"CasADi vector has {vec.numel()} elements, group has {len(members)},"
                        " or it is not purely symbolic",
                        item=f"group '{name}'",
                        fix="pass casadi.SX.sym(name, n) with one element per symbol",
                    )
                vec = ca.vec(vec)
            self.groups[name] = members
            self.sx[name] = vec
            for i, m in enumerate(members):
                self._memo[m] = vec[i]

    def define(self, values: Mapping[sp.Symbol, ca.SX]) -> None:
        """Give symbols that are no input a CasADi value (e.g. the outputs of a function call).

        They are converted to that value wherever they occur, like a shared
        subexpression. A symbol of an argument group cannot be redefined.
        """
        clash = sorted(str(s) for s in values if s in self._memo)
        if clash:
            raise ModelError(
                "symbols already have a CasADi value",
                item=", ".join(clash),
                fix="define each symbol once, and never an input symbol",
            )
        for sym, value in values.items():
            if not isinstance(sym, sp.Symbol):
                raise ModelError(f"{sym} is not a symbol", item=str(sym), fix="define symbols only")
            self._memo[sym] = ca.SX(value)

    @property
    def inputs(self) -> list[tuple[str, ca.SX]]:
        """``[(group name, SX vector), ...]`` ready for :func:`make_function`."""
        return list(self.sx.items())

    def convert(self, expr: Any, *, structural_zeros: bool = False) -> ca.SX:
        r"""Convert a sympy scalar or matrix into a CasADi ``SX``.

        Parameters
        ----------
        expr : sympy.Expr, sympy.MatrixBase, number, or nested sequence
            The expression.  A matrix keeps its shape; a scalar gives a 1x1
            ``SX``; a (nested) list is read as ``sympy.Matrix(expr)``.
        structural_zeros : bool, default False
            If True, entries that are exactly zero in sympy become structural
            zeros of a sparse ``SX`` (less generated code for block-sparse
            matrices such as ``M``); otherwise the result is dense.

        Returns
        -------
        casadi.SX

        Raises
        ------
        ModelError
            If the expression has free symbols (or undefined functions,
            derivatives) that no group declares (all of them are named), or
            uses a function without a CasADi counterpart.
        """
        if isinstance(expr, sp.MatrixBase):
            mat = expr
        elif isinstance(expr, (list, tuple, np.ndarray)):
            mat = sp.Matrix(expr)
        else:
            mat = sp.Matrix([[sp.sympify(expr, strict=True)]])  # strict: never parses a string
        entries = list(mat)  # row-major
        new = self._convert_nodes(entries)
        self._memo.update(new)
        nrow, ncol = mat.shape
        memo = self._memo
        # Only literal zeros are dropped: a zero sympy could merely prove
        # (is_zero by assumptions) is still computed, as written.
        out = ca.SX(nrow, ncol) if structural_zeros else ca.SX.zeros(nrow, ncol)
        for k, e in enumerate(entries):
            if structural_zeros and e.is_Number and e == 0:
                continue
            out[k // ncol, k % ncol] = memo[e]
        return out

    def _convert_nodes(self, roots: Iterable[sp.Basic]) -> dict[sp.Basic, ca.SX]:
        """Post-order walk from ``roots``; return the newly converted nodes.

        New results go to a local dict that is merged into the persistent
        memo only on success, so a failed conversion leaves the converter
        exactly as it was.
        """
        memo = self._memo
        new: dict[sp.Basic, ca.SX] = {}
        missing: dict[str, sp.Basic] = {}
        unsupported: dict[str, sp.Basic] = {}
        for root in roots:
            if root in memo or root in new:
                continue
            # Stack of (node, children_pushed).  A node is converted on its
            # second visit, when all its children are in memo/new.
            stack: list[tuple[sp.Basic, bool]] = [(root, False)]
            while stack:
                node, expanded = stack.pop()
                if node in new or node in memo:
                    continue
                if not expanded:
                    value = _number(node)
                    if value is not None:
                        new[node] = ca.SX(value)
                        continue
                    if isinstance(node, sp.Derivative) and not isinstance(
                        node.expr, AppliedUndef
                    ):
                        # d/dx of an expression: the model should have
                        # evaluated it (doit) before conversion.
                        unsupported["Derivative"] = node
                        new[node] = ca.SX(float("nan"))
                        continue
                    if isinstance(node, (sp.Symbol, AppliedUndef, sp.Derivative)):
                        # Declared leaves were seeded into memo at __init__.
                        missing[str(node)] = node
                        new[node] = ca.SX(float("nan"))
                        continue
                    stack.append((node, True))
                    for child in _children(node):
                        if child not in new and child not in memo:
                            stack.append((child, False))
                    continue
                args = [new[c] if c in new else memo[c] for c in _children(node)]
                new[node] = self._apply(node, args, unsupported)
        if missing:
            names = ", ".join(sorted(missing))
            fix = "add them to an argument group (e.g. parameters p) or substitute values"
            declared = {str(m) for members in self.groups.values() for m in members}
            twins = sorted(set(missing) & declared)
            if twins:
                # sympy symbols with equal names but different assumptions
                # (real=True vs none) are different symbols.
                fix = (
                    f"{', '.join(twins)} is declared with different assumptions;"
                    " create the model and the group with the same sympy symbol"
                )
            raise ModelError(
                f"expression depends on undeclared symbol(s) {names}",
                item=names,
                fix=fix,
            )
        if unsupported:
            names = ", ".join(sorted(unsupported))
            raise ModelError(
                f"no CasADi counterpart for sympy function(s) {names}",
                item=names,
                fix="rewrite the expression with elementary functions before conversion",
            )
        return new

    @staticmethod
    def _apply(node: sp.Basic, args: list[Any], unsupported: dict[str, sp.Basic]) -> Any:
        """Build the CasADi node for ``node`` from converted ``args``."""
        if isinstance(node, sp.Add):
            acc = args[0]
            for a in args[1:]:
                acc = acc + a
            return acc
        if isinstance(node, sp.Mul):
            acc = args[0]
            for a in args[1:]:
                acc = acc * a
            return acc
        if isinstance(node, sp.Pow):
            return _power(args[0], args[1], node.args[1])
        if isinstance(node, sp.Piecewise):
            pairs = [(args[2 * i], args[2 * i + 1]) for i in range(len(node.args))]
            return _piecewise(pairs, [pair.cond for pair in node.args])
        func = _FUNCTIONS.get(type(node))
        if func is None:
            # Derived classes (e.g. user subclasses of sin) map by their base.
            for head, f in _FUNCTIONS.items():
                if isinstance(node, head):
                    func = f
                    break
        if func is None:
            unsupported[type(node).__name__] = node
            return ca.SX(float("nan"))
        return func(*args)


def free_symbols_sx(expr: ca.SX) -> list[str]:
    """Names of the CasADi symbolic primitives ``expr`` depends on."""
    return [str(s) for s in ca.symvar(ca.SX(expr))]


def make_function(
    name: str,
    inputs: Sequence[tuple[str, ca.SX]],
    outputs: Sequence[tuple[str, ca.SX]],
) -> ca.Function:
    r"""Build a ``casadi.Function`` with named inputs and outputs.

    .. math:: (\mathrm{out}_1, \dots, \mathrm{out}_m) = f(\mathrm{in}_1, \dots, \mathrm{in}_n)

    Parameters
    ----------
    name : str
        Function name; also the C symbol in generated code, so it must be a C
        identifier.
    inputs, outputs : sequence of (str, casadi.SX)
        Named arguments and results.  Inputs must be purely symbolic.

    Returns
    -------
    casadi.Function

    Raises
    ------
    ModelError
        On an invalid or repeated name, a non-symbolic input, or an output
        that depends on a symbol that is not among the inputs (named).
    """
    if not name.isidentifier() or not name.isascii():
        raise ModelError(
            "function name is not a C identifier",
            item=repr(name),
            fix="use letters, digits and underscores, not starting with a digit",
        )
    in_names = [n for n, _ in inputs]
    out_names = [n for n, _ in outputs]
    for kind, names in (("input", in_names), ("output", out_names)):
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(
                f"repeated {kind} name(s) {', '.join(dup)}",
                item=f"function '{name}'",
                fix=f"give every {kind} a distinct name",
            )
    in_sx = [ca.SX(v) for _, v in inputs]
    for n, v in zip(in_names, in_sx):
        if not v.is_valid_input():
            raise ModelError(
                "input is not purely symbolic",
                item=f"function '{name}' input '{n}'",
                fix="pass casadi.SX.sym vectors as inputs",
            )
    out_sx = [ca.SX(v) for _, v in outputs]
    known = {str(s) for v in in_sx for s in ca.symvar(v)}
    free = sorted({s for v in out_sx for s in free_symbols_sx(v)} - known)
    if free:
        raise ModelError(
            f"outputs depend on symbol(s) {', '.join(free)} that are not inputs",
            item=f"function '{name}'",
            fix="add the group holding them to the inputs, or substitute them",
        )
    return ca.Function(name, in_sx, out_sx, in_names, out_names)


def substitute_parameters(sx: ca.SX, p_sym: ca.SX, p_values: Any) -> ca.SX:
    r"""Bake numeric parameter values into an expression.

    .. math:: e(y, p) \mapsto e(y, p_0)

    CasADi rebuilds the graph while substituting and folds operations whose
    operands are all constants, so the result (and its generated C code) is
    smaller than the parametric expression.

    Parameters
    ----------
    sx : casadi.SX
        Expression in terms of ``p_sym`` (and other symbols, kept).
    p_sym : casadi.SX
        Symbolic parameter vector (e.g. ``conv.sx["p"]``).
    p_values : array_like
        One finite value per element of ``p_sym``.

    Returns
    -------
    casadi.SX
        Same shape and sparsity as ``sx``.
    """
    p_sym = ca.SX(p_sym)
    values = np.asarray(p_values, dtype=float).reshape(-1)
    if values.size != p_sym.numel():
        raise ModelError(
            f"{values.size} parameter values for {p_sym.numel()} parameters",
            item="p_values",
            fix="give one value per parameter, in the order of the group",
        )
    if not np.all(np.isfinite(values)):
        bad = [int(i) for i in np.flatnonzero(~np.isfinite(values))]
        raise ModelError(
            f"parameter value(s) at index {bad} are not finite",
            item="p_values",
            fix="give finite parameter values",
        )
    if values.size == 0:
        return ca.SX(sx)
    return ca.substitute(ca.SX(sx), ca.vec(p_sym), ca.DM(values))
