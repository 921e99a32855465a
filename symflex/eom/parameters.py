"""The parameter vector ``p``: named physical data and modal invariants.

Every number that enters the equations is either a symbol of ``p`` (so one
generated model serves many values) or, with ``bake=True``, the number itself
(smaller code). Exact zeros are always kept as zeros: they are structure (a
planar mode has no out-of-plane component), not data, and keeping them lets
sympy drop whole terms. A study that shares one derivation among several
mode sets (:mod:`symflex.studies.runner`) names the entries to ``keep`` as
parameters where they are zero for one set but not for another, so that every
set of the group registers the same parameters (a kept zero is a parameter of
value 0).
"""

from __future__ import annotations

import re

import numpy as np
import sympy


class ParameterTable:
    """Collects parameters in the order they are first used.

    Parameters
    ----------
    bake : bool
        Put numbers into the expressions instead of symbols.
    zero_tol : float
        Relative size below which an invariant entry counts as a structural
        zero (quadrature noise of a mode that has no such component).
    keep : frozenset of str
        Names of entries that stay parameters even where they are structural
        zeros (their value is then exactly 0): the union of the nonzero
        entries of the data that share one derivation.
    """

    def __init__(self, bake: bool = False, zero_tol: float = 1e-14, keep: frozenset = frozenset()):
        self.bake = bake
        self.zero_tol = zero_tol
        self.keep = frozenset(keep)
        self.symbols: list[sympy.Symbol] = []
        self.values: list[float] = []
        self._by_name: dict[str, sympy.Symbol] = {}

    def scalar(self, name: str, value: float) -> sympy.Expr:
        """A parameter with a value; 0 stays 0 (unless ``name`` is kept)."""
        value = float(value)
        name = _clean(name)
        if value == 0.0 and name not in self.keep:
            return sympy.Integer(0)
        if self.bake:
            return sympy.Float(value, 17)
        if name in self._by_name:
            raise ValueError(f"parameter {name} registered twice")
        sym = sympy.Symbol(name, real=True)
        self._by_name[name] = sym
        self.symbols.append(sym)
        self.values.append(value)
        return sym

    def entry(self, name: str, value: float, scale: float) -> sympy.Expr:
        """One invariant entry: a structural zero (0) when :math:`|v| \\le` ``zero_tol * scale``, else a parameter.

        A kept name stays a parameter, of value exactly 0 where this entry is a structural zero.
        """
        if abs(value) <= self.zero_tol * scale:
            return self.scalar(name, 0.0) if _clean(name) in self.keep else sympy.Integer(0)
        return self.scalar(name, value)

    def array(self, name: str, values: np.ndarray, scale: float | None = None) -> np.ndarray:
        """An array of parameters (object array of sympy expressions).

        Entries below ``zero_tol * scale`` (``scale`` defaults to the largest
        magnitude) become structural zeros.
        """
        values = np.asarray(values, dtype=float)
        scale = float(np.abs(values).max()) if scale is None and values.size else (scale or 0.0)
        out = np.empty(values.shape, dtype=object)
        for index in np.ndindex(values.shape):
            out[index] = self.entry(name + "_" + "_".join(map(str, index)), values[index], scale)
        return out

    def symmetric(self, name: str, values, n: int) -> sympy.Matrix:
        """A symmetric n x n matrix of parameters, one per entry of the upper triangle.

        The entries are the symmetric part :math:`(V + V^T)/2` of ``values``
        (removes round-off asymmetry); those below ``zero_tol`` of the
        largest magnitude are structural zeros.
        """
        values = np.asarray(values, dtype=float).reshape(n, n)
        out = sympy.zeros(n, n)
        scale = max(abs(values).max(initial=0.0), 1e-300)
        for i in range(n):
            for j in range(i, n):
                out[i, j] = self.entry(f"{name}_{i}_{j}", 0.5 * (values[i, j] + values[j, i]), scale)
                out[j, i] = out[i, j]
        return out

    def named(self, name: str, value: float) -> sympy.Symbol:
        """A user-named model parameter; always a symbol unless baked."""
        if self.bake:
            return sympy.Float(float(value), 17)
        sym = sympy.Symbol(_clean(name), real=True)
        self._by_name[_clean(name)] = sym
        self.symbols.append(sym)
        self.values.append(float(value))
        return sym

    @property
    def vector(self) -> np.ndarray:
        """Current parameter values in symbol order."""
        return np.asarray(self.values, dtype=float)


def _clean(name: str) -> str:
    return re.sub(r"[^0-9A-Za-z_]", "_", name)
