"""Tests of symflex.numeric.codegen: sympy == SX == compiled C, determinism,
clean compilation and all-or-nothing writing.

Run as a script (``python test_numeric_codegen.py OUT_DIR``) it generates the
test model into OUT_DIR; the determinism test uses that to compare runs in
separate processes with different hash seeds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from symflex.errors import SymflexError
from symflex.numeric import SympyToCasadi, make_function
from symflex import atomic as _atomic
from symflex.numeric.codegen import (
    check_reproducible,
    compile_shared,
    differing_files,
    generate_c,
    load_external,
    render_c,
    same_generated,
    same_text,
)

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


def build_model():
    """A small model in the vocabulary of the architecture page.

    ``y = (q1, q2, eta)``, parameters ``p``; ``M(y, p)`` is a double pendulum
    with one modal coordinate, ``h`` touches every function class the
    converter supports (so the C code exercises them all), ``g`` a
    constraint.  Returns the sympy groups, expressions and CasADi functions.
    """
    q1, q2, eta = sp.symbols("q1 q2 eta", real=True)
    qd1, qd2, etad = sp.symbols("qd1 qd2 etad", real=True)
    t = sp.Symbol("t", real=True)
    m1, m2, l1, l2, grav, k, c = sp.symbols("m1 m2 l1 l2 g k c", positive=True)
    groups = {
        "y": [q1, q2, eta],
        "yd": [qd1, qd2, etad],
        "t": [t],
        "p": [m1, m2, l1, l2, grav, k, c],
    }
    c12 = sp.cos(q2)
    M = sp.Matrix(
        [
            [(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c12, m2 * l2**2 + m2 * l1 * l2 * c12, m2 * l2 * eta / 3],
            [m2 * l2**2 + m2 * l1 * l2 * c12, m2 * l2**2, 0],
            [m2 * l2 * eta / 3, 0, m2 * sp.Rational(1, 3)],
        ]
    )
    h = sp.Matrix(
        [
            m2 * l1 * l2 * sp.sin(q2) * (2 * qd1 * qd2 + qd2**2)
            - (m1 + m2) * grav * l1 * sp.sin(q1)
            - sp.Piecewise((c * qd1, sp.Abs(qd1) < 1), (c * sp.sign(qd1), True)),
            -m2 * l1 * l2 * sp.sin(q2) * qd1**2
            - sp.Max(-5, sp.Min(5, k * sp.atan2(q2, 1 + q1**2)))
            + sp.Heaviside(t - sp.Rational(1, 2)) * sp.exp(-t) * sp.tanh(qd2),
            -k * eta * (1 + eta**2) ** sp.Rational(-1, 2)
            - c * etad * sp.cosh(eta) / (sp.E + sp.log(1 + qd1**2))
            + sp.asin(sp.tanh(q1) / 2) * sp.acos(sp.tanh(q2) / 2) * sp.atan(etad),
        ]
    )
    g = sp.Matrix([l1 * sp.sin(q1) + l2 * sp.sin(q1 + q2) - sp.sqrt(l1 * l2) * sp.pi / 4])
    conv = SympyToCasadi(groups)
    sx_M = conv.convert(M)
    sx_h = conv.convert(h)
    sx_g = conv.convert(g)
    sx_G = ca.jacobian(sx_g, conv.sx["y"])
    inputs = conv.inputs
    functions = [
        make_function("mass_matrix", [("y", conv.sx["y"]), ("p", conv.sx["p"])], [("M", sx_M)]),
        make_function("forces", inputs, [("h", sx_h)]),
        make_function(
            "constraints", [("y", conv.sx["y"]), ("t", conv.sx["t"]), ("p", conv.sx["p"])],
            [("g", sx_g), ("G", sx_G)],
        ),
    ]
    sym = {"mass_matrix": [M], "forces": [h], "constraints": [g]}
    return groups, sym, functions


@pytest.fixture(scope="module")
def model():
    return build_model()


@pytest.fixture(scope="module")
def built(model, tmp_path_factory):
    """Generated and compiled model: (GeneratedCode, CompileResult)."""
    _, _, functions = model
    out = tmp_path_factory.mktemp("gen")
    gen = generate_c(functions, out, "model")
    result = compile_shared(gen.c_path, out / "model.so")
    return gen, result


def _random_inputs(rng):
    return {
        "y": rng.uniform(-1.5, 1.5, 3),
        "yd": rng.uniform(-2, 2, 3),
        "t": rng.uniform(0, 1, 1),
        "p": rng.uniform(0.5, 2.0, 7),
    }


def _sympy_value(expr: sp.Matrix, groups, values) -> np.ndarray:
    subs = {}
    for name, syms in groups.items():
        for s, v in zip(syms, values[name]):
            subs[s] = sp.Float(float(v), 30)
    return np.array(sp.N(expr.xreplace(subs), 30).tolist(), dtype=float)


# --------------------------------------------------------------------------
# numerics: sympy == SX == C
# --------------------------------------------------------------------------


@needs_gcc
def test_sympy_sx_and_compiled_c_agree(model, built):
    groups, sym, functions = model
    gen, result = built
    rng = np.random.default_rng(7)
    for f in functions:
        ext = load_external(f.name(), result.so_path)
        assert ext.name_in() == f.name_in() and ext.name_out() == f.name_out()
        for _ in range(10):
            values = _random_inputs(rng)
            args = {n: values[n] for n in f.name_in()}
            sx_out = f(**args)
            c_out = ext(**args)
            ref = _sympy_value(sym[f.name()][0], groups, values)
            first = f.name_out()[0]
            np.testing.assert_allclose(np.array(sx_out[first]), ref, rtol=1e-12, atol=1e-12)
            for name in f.name_out():
                np.testing.assert_allclose(
                    np.array(c_out[name]), np.array(sx_out[name]), rtol=1e-12, atol=1e-14
                )


def test_serialized_files_load_and_agree(model, built):
    _, _, functions = model
    gen, _ = built
    rng = np.random.default_rng(3)
    for f in functions:
        loaded = ca.Function.load(str(gen.serialized[f.name()]))
        values = _random_inputs(rng)
        args = {n: values[n] for n in f.name_in()}
        for name in f.name_out():
            np.testing.assert_array_equal(np.array(loaded(**args)[name]), np.array(f(**args)[name]))


@needs_gcc
def test_gcc_wall_prints_no_warning(built):
    _, result = built
    assert "-Wall" in result.command
    assert result.diagnostics == ""
    assert result.warnings == []


# --------------------------------------------------------------------------
# determinism
# --------------------------------------------------------------------------


def _tree_bytes(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.suffix != ".so"}


def test_generation_is_deterministic_in_process(model, tmp_path):
    _, _, functions = model
    generate_c(functions, tmp_path / "a", "model")
    generate_c(functions, tmp_path / "b", "model")
    a, b = _tree_bytes(tmp_path / "a"), _tree_bytes(tmp_path / "b")
    assert sorted(a) == sorted(["model.c", "model.h", "mass_matrix.casadi", "forces.casadi", "constraints.casadi"])
    assert a == b
    # nothing environment-specific in the text
    for data in a.values():
        assert str(tmp_path).encode() not in data
        assert b"symflex-codegen-" not in data


def test_generation_is_deterministic_across_processes(tmp_path):
    """Fresh interpreters with different hash seeds (set iteration order
    differs) must write the same bytes: the whole sympy -> C path."""
    outs = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}"
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run([sys.executable, __file__, str(out)], check=True, env=env, capture_output=True)
        outs.append(_tree_bytes(out))
    assert outs[0] == outs[1]
    assert len(outs[0]) == 5


def test_check_reproducible(model, tmp_path):
    _, _, functions = model
    generate_c(functions, tmp_path, "model")
    assert check_reproducible(functions, tmp_path, "model") == []
    c_file = tmp_path / "model.c"
    c_file.write_bytes(c_file.read_bytes().replace(b"casadi_f0", b"casadi_fX", 1))
    (tmp_path / "forces.casadi").unlink()
    assert check_reproducible(functions, tmp_path, "model") == ["forces.casadi", "model.c"]
    # a changed model is noticed too
    x = ca.SX.sym("y", 3)
    other = [ca.Function("mass_matrix", [x], [x * 2], ["y"], ["M"])] + list(functions[1:])
    generate_c(functions, tmp_path, "model")
    assert "model.c" in check_reproducible(other, tmp_path, "model")


def _ulps(value: float, n: int) -> str:
    """``value`` moved by n units in the last place, written as %.17g does."""
    for _ in range(abs(n)):
        value = float(np.nextafter(value, np.inf if n > 0 else -np.inf))
    return "%.17g" % value


DATA = """/* sizes and defaults, 3.8.2 */
#define M_NP 3
static const double m_p[3] = {{
{a:>24}, /* link1_F_1_1 */
{b:>24}, /* link1_K_0_0 */
{c:>24}, /* link2_m */
}};
a0=(a1-{d});
"""


def _data(a="-0.60853983470021156", b="4402.2419913169733", c="1", d="2.5000000000000000e-01",
          replace: tuple[str, str] = ("", "")) -> bytes:
    """A data header and a line of code with the literals a-d, and one text replacement."""
    return DATA.format(a=a, b=b, c=c, d=d).replace(*replace).encode()


def test_same_text_takes_round_off_in_floating_literals_only():
    ref = _data()
    # what another CPU's LAPACK kernel writes: a few ulps off, the padding of the column changed
    assert same_text(ref, _data(a=_ulps(-0.60853983470021156, 3), b=_ulps(4402.2419913169733, -2),
                                c="1.0000000000000002", d="2.5000000000000006e-01"))
    assert _data(b=_ulps(4402.2419913169733, -2)) != ref
    assert same_text(_data(c="0"), _data(c="1e-17")) and same_text(_data(c="-1e-17"), _data(c="2e-17"))
    # a real change of a value, of an integer (a size), of text or of an identifier's digit is seen
    assert not same_text(ref, _data(a="-0.60853983530021156"))       # 1e-9 relative
    assert not same_text(_data(c="0"), _data(c="1e-13"))
    assert not same_text(ref, _data(c="2"))
    assert not same_text(ref, _data(replace=("M_NP 3", "M_NP 4")))
    assert not same_text(ref, _data(replace=("link1_F", "link2_F")))
    assert not same_text(ref, _data(replace=("a1-", "a2-")))
    assert not same_text(ref, _data(replace=("3.8.2", "3.8.3")))     # a dotted version is text
    assert not same_text(ref, _data(d="2.5e-01 + 1"))                # one literal more
    assert not same_text(ref, _data(replace=("= {", "= {,")))


def test_serialised_functions_are_compared_by_their_code(tmp_path):
    x = ca.SX.sym("x", 2)

    def saved(expr) -> bytes:
        path = tmp_path / "f.casadi"
        ca.Function("f", [x], [expr], ["x"], ["y"]).save(str(path))
        return path.read_bytes()

    third = 1.0 / 3.0
    ref = saved(x * third)
    near = saved(x * float(np.nextafter(third, 1.0)))
    assert near != ref and same_generated("f.casadi", ref, near)
    assert not same_generated("f.casadi", ref, saved(x * third * (1 + 1e-9)))
    assert not same_generated("f.casadi", ref, saved(x + third))
    assert not same_generated("f.casadi", ref, b"not a serialised function")


def test_check_reproducible_takes_round_off_of_a_constant(model, tmp_path):
    """A last-digit change of a floating constant in the C is reproduced; a change of the constant is not."""
    _, _, functions = model
    generate_c(functions, tmp_path, "model")
    c_file = tmp_path / "model.c"
    source = c_file.read_bytes()
    assert b"-7.8539816339744828e-01" in source         # -pi/4 of g
    c_file.write_bytes(source.replace(b"-7.8539816339744828e-01", b"-7.8539816339744839e-01"))
    assert check_reproducible(functions, tmp_path, "model") == []
    assert differing_files(render_c(functions, "model"), tmp_path) == []
    c_file.write_bytes(source.replace(b"-7.8539816339744828e-01", b"-7.8539816339e-01"))
    assert check_reproducible(functions, tmp_path, "model") == ["model.c"]


# --------------------------------------------------------------------------
# atomic writing
# --------------------------------------------------------------------------


class _NoCodegen(ca.Callback):
    """A Python callback: CasADi cannot generate C for it."""

    def __init__(self):
        ca.Callback.__init__(self)
        self.construct("py_callback", {})

    def eval(self, arg):
        return [arg[0] * 2]


def test_failing_generation_writes_nothing(model, tmp_path):
    _, _, functions = model
    generate_c(functions, tmp_path, "model")
    before = _tree_bytes(tmp_path)
    x = ca.SX.sym("y", 3)
    changed = [ca.Function("mass_matrix", [x], [x * 2], ["y"], ["M"])] + list(functions[1:])
    callback = _NoCodegen()
    with pytest.raises(SymflexError, match="CallbackInternal"):
        generate_c([*changed, callback], tmp_path, "model")
    assert _tree_bytes(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)


def test_step_raising_midway_leaves_old_files(model, tmp_path, monkeypatch):
    _, _, functions = model
    generate_c(functions, tmp_path, "model")
    before = _tree_bytes(tmp_path)
    x = ca.SX.sym("y", 3)
    changed = [ca.Function("mass_matrix", [x], [x * 2], ["y"], ["M"])] + list(functions[1:])

    # (1) a failure after the C code exists, while serialising the functions
    calls = {"n": 0}
    real_save = ca.Function.save

    def failing_save(self, fname, *args):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("disk on fire")
        return real_save(self, fname, *args)

    monkeypatch.setattr(ca.Function, "save", failing_save)
    with pytest.raises(SymflexError, match="disk on fire"):
        generate_c(changed, tmp_path, "model")
    monkeypatch.undo()
    assert _tree_bytes(tmp_path) == before

    # (2) a failure in the middle of renaming the files into place
    real_replace = os.replace
    renames = {"n": 0}

    def failing_replace(src, dst):
        if str(src).endswith(".tmp"):
            renames["n"] += 1
            if renames["n"] == 3:
                raise OSError("rename failed")
        return real_replace(src, dst)

    monkeypatch.setattr(_atomic.os, "replace", failing_replace)
    with pytest.raises(OSError, match="rename failed"):
        generate_c(changed, tmp_path, "model")
    monkeypatch.undo()
    assert renames["n"] == 3  # two files had already been replaced
    assert _tree_bytes(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)


def test_invalid_names_are_rejected(model, tmp_path):
    _, _, functions = model
    with pytest.raises(SymflexError, match="C identifier"):
        render_c(functions, "my-model")
    with pytest.raises(SymflexError, match="share a name"):
        render_c([functions[0], functions[0]], "model")
    with pytest.raises(SymflexError, match="no functions"):
        render_c([], "model")
    assert not any(tmp_path.iterdir())


# --------------------------------------------------------------------------
# compiling and loading
# --------------------------------------------------------------------------


@needs_gcc
def test_compiler_error_reports_first_error_line(tmp_path):
    good = tmp_path / "lib.so"
    src = tmp_path / "ok.c"
    src.write_text("double twice(double x) { return 2 * x; }\n")
    compile_shared(src, good)
    before = good.read_bytes()
    bad = tmp_path / "bad.c"
    bad.write_text("int f(void) { return undefined_name; }\n")
    with pytest.raises(SymflexError) as info:
        compile_shared(bad, good)
    assert "error" in info.value.message and "undefined_name" in info.value.message
    assert info.value.source == str(bad)
    assert good.read_bytes() == before  # the old library survives
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.c", "lib.so", "ok.c"]


@needs_gcc
def test_warnings_are_reported(tmp_path):
    src = tmp_path / "warn.c"
    src.write_text("int f(void) { int unused; return 0; }\n")
    result = compile_shared(src, tmp_path / "warn.so")
    assert result.warnings and "unused" in result.warnings[0]
    with pytest.raises(SymflexError, match="warning"):
        compile_shared(src, tmp_path / "warn2.so", warnings_as_errors=True)
    assert not (tmp_path / "warn2.so").exists()


def test_missing_compiler_and_source(tmp_path):
    src = tmp_path / "a.c"
    src.write_text("int x;\n")
    with pytest.raises(SymflexError, match="not found"):
        compile_shared(src, tmp_path / "a.so", compiler="no-such-compiler-xyz")
    with pytest.raises(SymflexError, match="not found"):
        compile_shared(tmp_path / "missing.c", tmp_path / "a.so")


@needs_gcc
def test_load_external_errors(built, tmp_path):
    _, result = built
    with pytest.raises(SymflexError, match="no_such_function"):
        load_external("no_such_function", result.so_path)
    with pytest.raises(SymflexError, match="not found"):
        load_external("forces", tmp_path / "missing.so")


if __name__ == "__main__":
    generate_c(build_model()[2], sys.argv[1], "model")
