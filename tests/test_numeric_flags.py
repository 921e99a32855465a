"""The optimisation level picked from the generated source (symflex.numeric.codegen).

Behaviour only, no timing: the statement count of the longest function,
the flags chosen either side of the threshold, what ``compile_shared`` and
the compiled DAE run by default, that both levels agree with the VM to
rounding, and that the rearranged product helper stays within the rounding
error bound of an exact product.
"""

from __future__ import annotations

import math
import shutil

import casadi as ca
import numpy as np
import pytest

from symflex.numeric import codegen
from symflex.numeric.codegen import (
    DEFAULT_FLAGS,
    LARGE_FUNCTION_FLAGS,
    LARGE_FUNCTION_STATEMENTS,
    compile_shared,
    default_flags,
    generate_c,
    largest_function_statements,
    load_external,
    optimisation_flags,
)

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

SOURCE = """\
#include <math.h>
/* a comment with a brace { and ; */
static const int table[3] = {1, 2, 3};
static double small(double x) {
  return x * x;
}
int wrapped(const double* a,
            double* b) {
  double s = 0;
  int i;
  for (i = 0; i < 3; ++i) {
    s += a[i];
  }
  b[0] = s;
  return 0;
}
"""


def test_statements_of_the_longest_function():
    # wrapped(): "double s", "int i", the for header's two, "s +=", "b[0]", "return": 7.
    assert largest_function_statements(SOURCE) == 7
    assert largest_function_statements(SOURCE.encode()) == 7
    assert largest_function_statements("int x = 1;\n") == 0


def _long_function(statements: int) -> str:
    body = "".join(f"  a = a * 1.5 + {i};\n" for i in range(statements - 1))
    return f"double f(double a) {{\n{body}  return a;\n}}\n"


def test_flags_switch_above_the_threshold():
    at = _long_function(LARGE_FUNCTION_STATEMENTS)
    above = _long_function(LARGE_FUNCTION_STATEMENTS + 1)
    assert largest_function_statements(at) == LARGE_FUNCTION_STATEMENTS
    assert optimisation_flags(at) == ("-O2",)
    assert optimisation_flags(above) == LARGE_FUNCTION_FLAGS
    assert LARGE_FUNCTION_FLAGS[0] == "-O1"
    # Many short functions are not one long one.
    many = "".join(_long_function(1000).replace("double f(", f"double f{i}(") for i in range(30))
    assert optimisation_flags(many) == ("-O2",)
    assert default_flags(at) == DEFAULT_FLAGS
    assert default_flags(above) == (*LARGE_FUNCTION_FLAGS, "-Wall", "-fPIC", "-shared")
    assert default_flags(above, ("-fPIC",)) == (*LARGE_FUNCTION_FLAGS, "-fPIC")


def _chain_like(n_terms: int) -> ca.Function:
    """An SX function whose generated body has about ``n_terms`` statements."""
    x = ca.SX.sym("x", 4)
    acc, out = x[0], []
    for i in range(n_terms):
        acc = ca.sin(acc) * x[i % 4] + 0.25 * i
        if i % 50 == 0:
            out.append(acc)
    return ca.Function("big", [x], [ca.vertcat(*out)], ["x"], ["r"])


@needs_gcc
def test_compile_shared_picks_the_level_and_both_levels_agree(tmp_path, monkeypatch):
    fn = _chain_like(400)
    code = generate_c([fn], tmp_path / "gen", name="big")
    statements = largest_function_statements(code.c_path.read_bytes())
    assert statements > 400
    small = compile_shared(code.c_path, tmp_path / "small.so")
    assert small.command[1:1 + len(DEFAULT_FLAGS)] == DEFAULT_FLAGS
    # Lower the threshold below this source: the same call now compiles at -O1.
    monkeypatch.setattr(codegen, "LARGE_FUNCTION_STATEMENTS", statements - 1)
    large = compile_shared(code.c_path, tmp_path / "large.so")
    assert large.command[1:1 + len(LARGE_FUNCTION_FLAGS)] == LARGE_FUNCTION_FLAGS
    explicit = compile_shared(code.c_path, tmp_path / "explicit.so", flags=("-O0", "-fPIC", "-shared"))
    assert explicit.command[1] == "-O0"
    x = np.linspace(0.1, 0.7, 4)
    ref = np.asarray(fn(x))
    for so in (small.so_path, large.so_path, explicit.so_path):
        val = np.asarray(load_external("big", so)(x))
        # No level reassociates sums; a target with FMA may fuse a multiply-add (one rounding less).
        # acc -> sin(acc) x + c contracts errors (|cos(acc) x| < 0.7): a few ulp of the result.
        np.testing.assert_allclose(val, ref, rtol=1e-13, atol=0)


@needs_gcc
def test_compiled_dae_uses_the_picked_flags(tmp_path, monkeypatch):
    from symflex.simulate import compiled
    from symflex.simulate.formulation import Dae, Formulation

    # A pendulum as a DAE with no algebraic states: x = (q, qd), qdd = -p sin q.
    x, p, t = ca.SX.sym("x", 2), ca.SX.sym("p", 1), ca.SX.sym("t")
    dae = Dae(formulation=Formulation.GGL, x=x, z=ca.SX(0, 1), t=t, p=p,
              ode=ca.vertcat(x[1], -p[0] * ca.sin(x[0])), alg=ca.SX(0, 1), ny=1, ng=0)
    seen = []
    real = compiled.compile_shared
    monkeypatch.setattr(compiled, "compile_shared", lambda c, so, flags: (seen.append(flags), real(c, so, flags))[1])
    compiled.compiled_dae_function(dae, "flagdae", cache=tmp_path)
    assert seen == [("-O2", "-fPIC", "-shared")]
    # Above the threshold (lowered to 1 statement) the same DAE is built again at -O1, in its own
    # cache folder (the flags are part of the source digest); not served from this process's cache.
    monkeypatch.setattr(codegen, "LARGE_FUNCTION_STATEMENTS", 1)
    monkeypatch.setattr(compiled, "_LOADED", {})
    fn = compiled.compiled_dae_function(dae, "flagdae", cache=tmp_path)
    assert seen[-1] == (*LARGE_FUNCTION_FLAGS, "-fPIC", "-shared")
    out = fn(0, [0.3, 0.1], [], [2.0], 0)
    assert float(out[0][1]) == pytest.approx(-2.0 * np.sin(0.3), rel=1e-15)


def _dense_products(rng) -> tuple[ca.Function, list, list]:
    """An MX function of dense products of every kind CasADi writes with casadi_mtimes_dense.

    Returns the function, its input values and, per output, the pair ``(x, y)`` of its product
    ``x y`` (``x`` already transposed for the ``A^T w`` products).
    """
    # (3, 12) and (1, 9) times 6 columns: the few-rows branch (four columns side by side and the rest);
    # 3 and 6 columns: the two-column passes and an odd one; A^T w, A^T W: sums of r terms (CasADi
    # transposes A and multiplies, tr = 0; no product here reaches the tr branch)
    shapes = [(324, 12), (12, 27), (27, 12), (5, 7), (3, 12), (1, 9), (13, 1)]
    args, outs, values, factors = [], [], [], []
    for r, c in shapes:
        A, x, X = ca.MX.sym(f"A{r}_{c}", r, c), ca.MX.sym(f"x{r}_{c}", c), ca.MX.sym(f"X{r}_{c}", c, 3)
        w, W, Y = ca.MX.sym(f"w{r}_{c}", r), ca.MX.sym(f"W{r}_{c}", r, 3), ca.MX.sym(f"Y{r}_{c}", c, 6)
        args += [A, x, X, w, W, Y]
        outs += [ca.mtimes(A, x), ca.mtimes(A, X), ca.mtimes(A.T, w), ca.mtimes(A.T, W), ca.mtimes(A, Y)]
        a, xv, Xv, wv, Wv, Yv = (rng.normal(size=(r, c)), rng.normal(size=(c, 1)), rng.normal(size=(c, 3)),
                                 rng.normal(size=(r, 1)), rng.normal(size=(r, 3)), rng.normal(size=(c, 6)))
        values += [a, xv, Xv, wv, Wv, Yv]
        factors += [(a, xv), (a, Xv), (a.T, wv), (a.T, Wv), (a, Yv)]
    return ca.Function("prods", args, outs), values, factors


def _two_product(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``a b = p + e`` exactly in doubles (Dekker's product with Veltkamp's split, no FMA needed)."""
    def halves(v):
        c = 134217729.0 * v                        # 2^27 + 1: 26-bit halves whose products are exact
        hi = c - (c - v)
        return hi, v - hi
    p = a * b
    (ah, al), (bh, bl) = halves(a), halves(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _product_error_ratio(z: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    r"""Largest ``|z_ij - (x y)_ij| / (n eps \sum_k |x_ik y_kj|)`` over the entries of ``z`` (``n`` terms).

    The exact ``(x y)_ij`` is the correctly rounded sum (``math.fsum``) of the exact products
    (:func:`_two_product`), so the reference's own error is half an ulp of the entry. Any order of
    summation, with or without fused multiply-adds, satisfies
    :math:`|\hat z - z| \le \gamma_n \sum_k |x_{ik} y_{kj}|`, :math:`\gamma_n = n u / (1 - n u)`,
    :math:`u = \epsilon / 2`; the bound used, :math:`n \epsilon \sum_k |x_{ik} y_{kj}|`, is twice that.
    A ratio above 1 is a wrong product.
    """
    n = x.shape[1]
    p, e = _two_product(x[:, :, None], y[None, :, :])          # (rows, n, columns)
    bound = n * np.finfo(float).eps * np.abs(p).sum(axis=1) * (1 + 4 * n * np.finfo(float).eps)
    exact = np.array([[math.fsum(np.concatenate([p[i, :, j], e[i, :, j]])) for j in range(y.shape[1])]
                      for i in range(x.shape[0])])
    err = np.abs(np.asarray(z, float).reshape(exact.shape, order="F") - exact)
    return float(np.max(np.where(bound > 0, err / np.where(bound > 0, bound, 1), np.where(err > 0, np.inf, 0))))


@needs_gcc
def test_fast_helpers_products_within_the_rounding_error_bound(tmp_path):
    """The rearranged casadi_mtimes_dense at -O3 (fused multiply-adds where the CPU has FMA), CasADi's
    own helper at -O1 and the VM: every entry within n eps sum_k |x_ik y_kj| of the exact product."""
    fn, values, factors = _dense_products(np.random.default_rng(7))
    code = generate_c([fn], tmp_path / "gen", name="prods")
    source = code.c_path.read_bytes()
    fast = codegen.fast_helpers(source)
    assert fast != source and codegen._FAST_MTIMES_DENSE in fast and b'optimize ("O3")' in fast
    (tmp_path / "fast.c").write_bytes(fast)
    plain = compile_shared(code.c_path, tmp_path / "plain.so", flags=(*LARGE_FUNCTION_FLAGS, "-fPIC", "-shared"))
    quick = compile_shared(tmp_path / "fast.c", tmp_path / "fast.so", flags=(*LARGE_FUNCTION_FLAGS, "-fPIC", "-shared"))
    runs = {"vm": fn, "plain": load_external("prods", plain.so_path), "fast": load_external("prods", quick.so_path)}
    outputs = {key: [np.asarray(v) for v in f(*values)] for key, f in runs.items()}
    worst = {key: max(_product_error_ratio(z, x, y) for z, (x, y) in zip(out, factors))
             for key, out in outputs.items()}
    # measured (Xeon, the FMA copy): at most 0.24 of the bound, the VM 0.23
    assert all(w <= 1.0 for w in worst.values()), worst
    # The bound catches a wrong product: one entry of B eta (324 x 12) off by 1e-12 of its sum of
    # |terms| (the bound there is 12 eps = 2.7e-15 of it), or one term of it left out.
    z, (x, y) = outputs["fast"][0].copy(), factors[0]
    z[100] += 1e-12 * np.abs(x[100] * y[:, 0]).sum()
    assert _product_error_ratio(z, x, y) > 1.0
    z = outputs["fast"][0].copy()
    z[100] -= x[100, -1] * y[-1, 0]
    assert _product_error_ratio(z, x, y) > 1.0
    # a source without CasADi's helpers is left alone
    assert codegen.fast_helpers(SOURCE.encode()) == SOURCE.encode()
