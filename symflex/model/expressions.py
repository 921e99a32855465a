r"""Expressions in model files, parsed by a whitelist, never evaluated.

Driver motions and force components are short formulas in time ``t`` and the
model's ``[parameters]``, e.g. ``"Omega*t"`` or
``"where(t < T, F0*t/T, F0)"``. A model file is exchanged between colleagues,
so reading one must never run code: this module reads the text with Python's
:mod:`ast` (parsing only; nothing is compiled or run), accepts a fixed set of
node types, and builds the sympy expression itself. ``sympy.sympify``,
``parse_expr`` and ``eval`` are not used on user text anywhere in symflex.

Accepted
--------
- numbers (``2``, ``0.5``, ``1e-3``); ``pi``, ``e``;
- the names of the model's parameters, and ``t``;
- ``+ - * / **`` and unary ``+ -`` (``^`` is refused: Python reads ``2^3*t`` as
  ``2^(3*t)``, sympy as ``8*t``; ``**`` is unambiguous);
- comparisons ``< <= > >=`` and ``and``, ``or``, ``not`` inside conditions;
- the functions of :data:`FUNCTIONS` (``sin``, ``cos``, ``tan``, ``exp``,
  ``log``, ``sqrt``, ``abs``, ``min``, ``max``, ``where``, ``Piecewise``, ...).

``where(c, a, b)`` is ``a`` where the condition ``c`` holds and ``b``
elsewhere; ``Piecewise((a, c1), (b, c2), ..., (z, True))`` is sympy's form.
Everything else (attribute access, subscripts, lambdas, comprehensions,
strings, keyword arguments, unknown names) is refused with a
:class:`~symflex.errors.ModelError` that names the offending token.
"""

from __future__ import annotations

import ast
import math
from typing import Callable, Mapping

import sympy

from symflex.errors import ModelError

#: Functions an expression may call: name -> (argument count or None for 2+, builder).
FUNCTIONS: dict[str, tuple[int | None, Callable[..., sympy.Basic]]] = {
    "sin": (1, sympy.sin), "cos": (1, sympy.cos), "tan": (1, sympy.tan),
    "asin": (1, sympy.asin), "acos": (1, sympy.acos), "atan": (1, sympy.atan),
    "atan2": (2, sympy.atan2),
    "sinh": (1, sympy.sinh), "cosh": (1, sympy.cosh), "tanh": (1, sympy.tanh),
    "exp": (1, sympy.exp), "log": (1, sympy.log), "sqrt": (1, sympy.sqrt),
    "abs": (1, sympy.Abs), "sign": (1, sympy.sign),
    "min": (None, sympy.Min), "max": (None, sympy.Max),
}

#: Names with a fixed meaning; a parameter may not take them.
CONSTANTS: dict[str, sympy.Basic] = {"pi": sympy.pi, "e": sympy.E}

#: Every name an expression may use besides the parameters.
RESERVED = frozenset({"t", "where", "Piecewise", "True", "False"} | set(FUNCTIONS) | set(CONSTANTS))

#: Longest accepted expression (characters) and deepest nesting: a formula,
#: not a program; deeper texts would only exhaust the parser's recursion.
MAX_LENGTH = 2000
MAX_DEPTH = 60

_BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}
_COMPARE = {ast.Lt: sympy.Lt, ast.LtE: sympy.Le, ast.Gt: sympy.Gt, ast.GtE: sympy.Ge}

def _is_condition(v) -> bool:
    """A truth value (relation, and/or/not, True/False); sympy's Symbol is also a Boolean, so test Expr."""
    return isinstance(v, sympy.logic.boolalg.Boolean) and not isinstance(v, sympy.Expr)


_FIX = ("write a formula in t and the model's [parameters] with + - * / ** and "
        "sin, cos, tan, exp, log, sqrt, abs, min, max, where, Piecewise, pi")


#: Why a coordinate cannot appear in an expression, and what to use instead.
_NO_COORDINATES = ("joint coordinates and speeds cannot appear in an expression: a driver motion or a force is "
                   "a function of time and the parameters only; for a load that depends on the motion use a "
                   "spring or damper")


def parse_expression(text: object, names: Mapping[str, sympy.Symbol], *, item: str = "expression",
                     t: sympy.Symbol | None = None) -> sympy.Expr:
    r"""Parse a model-file expression into a sympy expression.

    Parameters
    ----------
    text : str or number
        The expression, e.g. ``"F0*sin(2*pi*t)"``; a number is taken as it is.
    names : mapping of str to sympy.Symbol
        The model's parameters (by name) and the symbols they stand for.
    item : str
        The model item the expression belongs to, for error messages.
    t : sympy.Symbol, optional
        The time symbol (default ``Symbol("t", real=True)``).

    Returns
    -------
    sympy.Expr
        Free symbols only among ``names.values()`` and ``t``.

    Raises
    ------
    ModelError
        On any construct outside the whitelist, naming the offending token; on
        an expression that is undefined (a division by zero) or not finite.

    Examples
    --------
    >>> import sympy
    >>> W = sympy.Symbol("W")
    >>> parse_expression("W*t**2/2", {"W": W})
    W*t**2/2
    """
    t = t if t is not None else sympy.Symbol("t", real=True)
    if isinstance(text, bool):
        raise ModelError(f"expected an expression, got {text!r}", item=item, fix=_FIX)
    if isinstance(text, (int, float)):
        text = repr(text)
    if not isinstance(text, str):
        raise ModelError(f"expected an expression, got {type(text).__name__} {text!r}", item=item, fix=_FIX)
    if len(text) > MAX_LENGTH:
        raise ModelError(f"expression of {len(text)} characters is too long (at most {MAX_LENGTH})",
                         item=item, fix="split it with [parameters] or simplify it")
    if not text.strip():
        raise ModelError("empty expression", item=item, fix=_FIX)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, MemoryError, RecursionError) as exc:
        reason = exc.msg if isinstance(exc, SyntaxError) else type(exc).__name__
        raise ModelError(f"cannot read expression {text!r} ({reason})", item=item, fix=_FIX) from None
    builder = _Builder(text, dict(names), t, item)
    expr = builder.build(tree.body, 0)
    if _is_condition(expr):
        raise ModelError(f"expression {text!r} is a condition, not a value", item=item,
                         fix="use the condition inside where(condition, value, other)")
    if expr.has(sympy.zoo, sympy.oo, -sympy.oo, sympy.nan):
        raise ModelError(f"expression {text!r} is undefined or infinite (a division by zero?)", item=item,
                         fix="check the denominators and the parameter values")
    return expr


class _Builder:
    """One expression's walk over its syntax tree."""

    def __init__(self, text: str, names: dict[str, sympy.Symbol], t: sympy.Symbol, item: str):
        self.text, self.names, self.t, self.item = text, names, t, item

    def refuse(self, node: ast.AST, what: str) -> ModelError:
        token = ast.get_source_segment(self.text.strip(), node) or type(node).__name__
        return ModelError(f"expression {self.text!r}: {what} {token!r} is not allowed", item=self.item, fix=_FIX)

    def build(self, node: ast.AST, depth: int):
        if depth > MAX_DEPTH:
            raise ModelError(f"expression nested deeper than {MAX_DEPTH} levels", item=self.item,
                             fix="simplify it or split it with [parameters]")
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            a, b = self.value(node.left, depth), self.value(node.right, depth)
            if isinstance(node.op, ast.Pow):
                return self.power(node, a, b)
            return _BINARY[type(node.op)](a, b)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitXor):
            raise self.refuse(node, "'^' (write powers with **):")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = self.value(node.operand, depth)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return sympy.Not(self.condition(node.operand, depth))
        if isinstance(node, ast.BoolOp):
            parts = [self.condition(v, depth) for v in node.values]
            return sympy.And(*parts) if isinstance(node.op, ast.And) else sympy.Or(*parts)
        if isinstance(node, ast.Compare):
            return self.compare(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and not (
                node.attr.startswith("_") or node.value.id.startswith("_")):
            # "joint.rz" reads as attribute access: it names a joint coordinate
            token = ast.get_source_segment(self.text.strip(), node)
            raise ModelError(f"expression {self.text!r}: {token!r} is not a parameter or t ({_NO_COORDINATES})",
                             item=self.item, fix=_FIX)
        kind = {ast.Attribute: "attribute access", ast.Subscript: "subscript", ast.Lambda: "lambda",
                ast.ListComp: "comprehension", ast.GeneratorExp: "comprehension", ast.SetComp: "comprehension",
                ast.DictComp: "comprehension", ast.NamedExpr: "assignment", ast.Starred: "unpacking",
                ast.JoinedStr: "string", ast.IfExp: "if-else (use where(c, a, b))"}.get(type(node), "construct")
        raise self.refuse(node, kind)

    def value(self, node: ast.AST, depth: int) -> sympy.Expr:
        v = self.build(node, depth + 1)
        if _is_condition(v):
            raise self.refuse(node, "a condition used as a value")
        return v

    def condition(self, node: ast.AST, depth: int):
        v = self.build(node, depth + 1)
        if not _is_condition(v):
            raise self.refuse(node, "a value used as a condition")
        return v

    def constant(self, node: ast.Constant):
        v = node.value
        if isinstance(v, bool):
            return sympy.true if v else sympy.false
        if isinstance(v, int):
            return sympy.Integer(v)
        if isinstance(v, float):
            if not math.isfinite(v):
                raise self.refuse(node, "a non-finite number")
            return sympy.Float(v)
        raise self.refuse(node, "constant")

    def name(self, node: ast.Name):
        n = node.id
        if n == "t":
            return self.t
        if n in self.names:
            return self.names[n]
        if n in CONSTANTS:
            return CONSTANTS[n]
        if n.startswith("_"):
            raise self.refuse(node, "name")
        if n in ("True", "False"):
            return sympy.true if n == "True" else sympy.false
        known = ", ".join(sorted(self.names)) or "none"
        # An unknown name is often a coordinate ("q1", "phi"): say that those cannot appear.
        raise ModelError(f"expression {self.text!r} uses unknown name {n!r} ({_NO_COORDINATES})", item=self.item,
                         fix=f"define it in [parameters] (defined: {known}) or use t")

    def power(self, node: ast.AST, base, exponent):
        # sympy evaluates number ** number exactly: 10**10**10 would not return. Fold it in floats.
        if base.is_Number and exponent.is_Number:
            try:
                value = float(base) ** float(exponent)
            except (OverflowError, ZeroDivisionError):
                value = math.inf
            if isinstance(value, complex) or not math.isfinite(value):
                raise self.refuse(node, "a power that is not a finite real number:")
            if base.is_Integer and exponent.is_Integer and 0 <= exponent <= 64:
                return base ** exponent
            return sympy.Float(value)
        return base ** exponent

    def compare(self, node: ast.Compare, depth: int):
        parts, left = [], self.value(node.left, depth)
        for op, right_node in zip(node.ops, node.comparators):
            if type(op) not in _COMPARE:
                raise self.refuse(node, "comparison (use < <= > >=)")
            right = self.value(right_node, depth)
            parts.append(_COMPARE[type(op)](left, right))
            left = right
        return sympy.And(*parts) if len(parts) > 1 else parts[0]

    def call(self, node: ast.Call, depth: int):
        if not isinstance(node.func, ast.Name):
            raise self.refuse(node.func, "call of")
        fname = node.func.id
        if node.keywords:
            raise self.refuse(node.keywords[0], "keyword argument")
        if fname == "where":
            if len(node.args) != 3:
                raise self.refuse(node, "where() takes (condition, value, other):")
            c = self.condition(node.args[0], depth)
            a, b = self.value(node.args[1], depth), self.value(node.args[2], depth)
            return sympy.Piecewise((a, c), (b, True))
        if fname == "Piecewise":
            pieces = []
            for arg in node.args:
                if not (isinstance(arg, ast.Tuple) and len(arg.elts) == 2):
                    raise self.refuse(arg, "Piecewise takes (value, condition) pairs, not")
                pieces.append((self.value(arg.elts[0], depth), self.condition(arg.elts[1], depth)))
            if not pieces:
                raise self.refuse(node, "empty Piecewise")
            return sympy.Piecewise(*pieces)
        if fname not in FUNCTIONS:
            raise self.refuse(node.func, "function")
        arity, fn = FUNCTIONS[fname]
        args = [self.value(a, depth) for a in node.args]
        if (arity is not None and len(args) != arity) or (arity is None and len(args) < 2):
            want = f"{arity} argument{'s' * (arity != 1)}" if arity else "two or more arguments"
            raise self.refuse(node, f"{fname}() takes {want}; the call")
        return fn(*args)


def check_parameter_name(name: str, item: str) -> None:
    """A parameter name must be an identifier that no built-in name of the expressions takes."""
    if not name.isidentifier() or name.startswith("_"):
        raise ModelError(f"parameter name {name!r} is not a plain identifier", item=item,
                         fix="use letters, digits and '_' (not first), e.g. Omega or F_0")
    if name in RESERVED:
        what = "time" if name == "t" else "a built-in name of the expressions"
        raise ModelError(f"parameter name {name!r} is reserved ({what})", item=item,
                         fix=f"rename the parameter, e.g. {name}_0")
