"""The optimisation level picked from the generated source (symflex.numeric.codegen).

Behaviour only, no timing: the statement count of the longest function,
the flags chosen either side of the threshold, what ``compile_shared`` and
the compiled DAE run by default, and that both levels give the same numbers.
"""

from __future__ import annotations

import platform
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
        # No level reassociates floating-point operations: the same numbers bit for bit.
        _assert_same_numbers(val, ref)


def _assert_same_numbers(got, want) -> None:
    """Bit for bit where gcc does not contract ``a*b + c`` into fused multiply-adds by default (x86-64,
    whose baseline has no FMA); elsewhere (e.g. aarch64, where gcc's default ``-ffp-contract=fast``
    fuses them in CasADi's own code and in the VM's build) within the rounding of such a fusion, 1e-13 of
    the largest entry: a wrong or dropped product is off by O(1) of it and fails either way."""
    got, want = np.asarray(got), np.asarray(want)
    if platform.machine().lower() in ("x86_64", "amd64"):
        assert np.array_equal(got, want)
    else:
        assert np.abs(got - want).max(initial=0.0) <= 1e-13 * np.abs(want).max(initial=1.0)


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
    """An MX function of dense products of every kind CasADi writes with casadi_mtimes_dense, its input
    values and numpy's products of them."""
    # Rows: 324 (blocks of 32 / 16 rows and a last one), 38 (a last block of 6 after 32, or after
    # 16 + 16), 35 and 19 (one block of nine and five vectors, the last one overlapping), 27, 13 and 5
    # (row counts that are not multiples of four), 12; 3, 2, 1 rows (vectors across columns: blocks of
    # 8 and a last one of 4..11 columns, 4 x 4 transposes of y and the k's left over: 12, 7, 9). Columns
    # of the right factors: 1, 3, 6, 13 and 27; with A^T: z += x^T y.
    shapes = [(324, 12), (38, 5), (35, 3), (19, 4), (12, 27), (27, 12), (13, 1), (5, 7), (3, 12), (2, 7),
              (1, 9)]
    args, outs, values, want = [], [], [], []
    for r, c in shapes:
        A, x, X = ca.MX.sym(f"A{r}_{c}", r, c), ca.MX.sym(f"x{r}_{c}", c), ca.MX.sym(f"X{r}_{c}", c, 3)
        w, Y = ca.MX.sym(f"w{r}_{c}", r), ca.MX.sym(f"Y{r}_{c}", c, 6)
        Z, W = ca.MX.sym(f"Z{r}_{c}", c, 13), ca.MX.sym(f"W{r}_{c}", c, 27)
        args += [A, x, X, w, Y, Z, W]
        outs += [ca.mtimes(A, x), ca.mtimes(A, X), ca.mtimes(A.T, w), ca.mtimes(ca.mtimes(A.T, A), x),
                 ca.mtimes(A, Y), ca.mtimes(A, Z), ca.mtimes(A, W)]
        v = [rng.normal(size=(r, c)), rng.normal(size=c), rng.normal(size=(c, 3)), rng.normal(size=r),
             rng.normal(size=(c, 6)), rng.normal(size=(c, 13)), rng.normal(size=(c, 27))]
        values += v
        a = v[0]
        want += [a @ v[1], a @ v[2], a.T @ v[3], a.T @ (a @ v[1]), a @ v[4], a @ v[5], a @ v[6]]
    return ca.Function("prods", args, outs), values, want


@needs_gcc
def test_fast_helpers_give_the_same_products_bit_for_bit(tmp_path):
    """The rearranged casadi_mtimes_dense at -O3 (its AVX2 kernels where the CPU has AVX2, and with them
    switched off the plain loops every CPU runs) against CasADi's own helper at -O1 and the VM:
    identical bits; and all of them against numpy's products."""
    fn, values, want = _dense_products(np.random.default_rng(7))
    code = generate_c([fn], tmp_path / "gen", name="prods")
    source = code.c_path.read_bytes()
    fast = codegen.fast_helpers(source)
    assert fast != source and codegen._FAST_MTIMES_DENSE in fast and b'optimize ("O3")' in fast
    (tmp_path / "fast.c").write_bytes(fast)
    flags = (*LARGE_FUNCTION_FLAGS, "-fPIC", "-shared")
    plain = compile_shared(code.c_path, tmp_path / "plain.so", flags=flags)
    quick = compile_shared(tmp_path / "fast.c", tmp_path / "fast.so", flags=flags)
    loops = compile_shared(tmp_path / "fast.c", tmp_path / "loops.so", flags=("-DSYMFLEX_NO_AVX2_KERNELS", *flags))
    ref = [np.asarray(v) for v in fn(*values)]
    for a, b in zip(ref, want):
        # the VM against numpy (a different order of summation: round-off only)
        assert np.abs(a.ravel() - np.ravel(b)).max() <= 1e-12 * np.abs(b).max()
    for so in (plain.so_path, quick.so_path, loops.so_path):
        got = [np.asarray(v) for v in load_external("prods", so)(*values)]
        for a, b in zip(got, ref):
            _assert_same_numbers(a, b)
    # a source without CasADi's helpers is left alone
    assert codegen.fast_helpers(SOURCE.encode()) == SOURCE.encode()
