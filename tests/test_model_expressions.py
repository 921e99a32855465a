"""The whitelist parser of model-file expressions: what it builds, and what it refuses without running it."""

import ast
import pathlib

import pytest
import sympy

from symflex.errors import ModelError
from symflex.model.expressions import check_parameter_name, parse_expression

W, T, F0 = sympy.symbols("W T F0", real=True)
NAMES = {"W": W, "T": T, "F0": F0}
t = sympy.Symbol("t", real=True)


def parse(text):
    return parse_expression(text, NAMES, item="drivers.d.motion", t=t)


@pytest.mark.parametrize("text, expected", [
    ("W*t**2/2", W * t ** 2 / 2),
    ("-F0*sin(2*pi*t)", -F0 * sympy.sin(2 * sympy.pi * t)),
    ("sqrt(t) + exp(-t) + log(1 + t) + tan(t) + cos(t)", sympy.sqrt(t) + sympy.exp(-t) + sympy.log(1 + t)
     + sympy.tan(t) + sympy.cos(t)),
    ("abs(t - T) + min(t, T) + max(t, T, W)", sympy.Abs(t - T) + sympy.Min(t, T) + sympy.Max(t, T, W)),
    ("atan2(t, 1) + tanh(t)", sympy.atan2(t, 1) + sympy.tanh(t)),
    ("1.5e-3", sympy.Float(1.5e-3)),
    ("2**10*t", 1024 * t),
    ("e**t", sympy.exp(t)),
    ("+t - -t", 2 * t),
])
def test_builds_the_same_expression_as_written_in_sympy(text, expected):
    assert sympy.simplify(parse(text) - expected) == 0


def test_where_and_piecewise_switch_at_the_condition():
    ramp = parse("where(t < T, F0*t/T, F0)")
    same = parse("Piecewise((F0*t/T, t < T), (F0, True))")
    for tv in (0.0, 0.3, 0.99, 1.0, 2.5):
        vals = {t: tv, T: 1.0, F0: 4.0}
        expected = 4.0 * min(tv, 1.0)
        assert float(ramp.subs(vals)) == pytest.approx(expected, abs=1e-15)
        assert float(same.subs(vals)) == pytest.approx(expected, abs=1e-15)
    both = parse("where(t > 0.5 and t < T or not t < 3, 1, 0)")
    assert [float(both.subs({t: v, T: 1.0})) for v in (0.1, 0.7, 2.0, 4.0)] == [0, 1, 0, 1]


def test_the_examples_spin_up_profile_reads_and_is_smooth_at_T():
    text = "Piecewise((W/T*(t**2/2 + (T/(2*pi))**2*(cos(2*pi*t/T) - 1)), t <= T), (W*t - W*T/2, True))"
    e = parse(text)
    vals = {W: 6.0, T: 15.0}
    left = e.subs(vals).subs(t, 15.0 - 1e-9)
    right = e.subs(vals).subs(t, 15.0 + 1e-9)
    assert float(left) == pytest.approx(float(right), abs=1e-7)
    assert float(e.subs(vals).subs(t, 15.0)) == pytest.approx(6.0 * 15.0 / 2, rel=1e-14)


@pytest.mark.parametrize("text, token", [
    ("__import__('os').system('touch marker')", "__import__"),
    ("W*t + 0*__import__('os').system('touch marker')", "__import__"),
    ("exec('import os')", "exec"),
    ("eval('1')", "eval"),
    ("().__class__.__bases__", "().__class__.__bases__"),
    ("t.real", "t.real"),
    ("(lambda: 1)()", "lambda"),
    ("[x for x in (1, 2)]", "[x for x in (1, 2)]"),
    ("sum(x for x in (1, 2))", "sum"),
    ("__builtins__", "__builtins__"),
    ("_secret", "_secret"),
    ("'text'", "'text'"),
    ("f'{t}'", "f'{t}'"),
    ("t if t > 0 else 0", "t if t > 0 else 0"),
    ("W[0]", "W[0]"),
    ("sin(x=t)", "x=t"),
    ("(y := 3)", "y := 3"),
    ("2^3*t", "2^3*t"),
    ("open('/etc/passwd')", "open"),
    ("shoulder.rz", "shoulder.rz"),
])
def test_refuses_code_and_names_the_offending_token(text, token):
    with pytest.raises(ModelError) as err:
        parse(text)
    assert token in str(err.value)
    assert err.value.item == "drivers.d.motion"
    assert "\n" not in str(err.value)


def test_nothing_is_executed(tmp_path):
    marker = tmp_path / "marker"
    for text in (f"__import__('os').system('touch {marker}')", f"exec(\"open('{marker}', 'w')\")",
                 f"[__import__('os').system('touch {marker}') for _ in (1,)]"):
        with pytest.raises(ModelError):
            parse(text)
    assert not marker.exists()


@pytest.mark.parametrize("text, words", [
    ("q1", "unknown name 'q1'"),
    ("Omega*t", "unknown name 'Omega'"),
    ("1/0", "division by zero"),
    ("F0/(T - T)", "division by zero"),
    ("10**10**10", "not a finite real number"),
    ("(-1)**0.5", "not a finite real number"),
    ("1e999", "non-finite"),
    ("t < 1", "a condition, not a value"),
    ("where(t, 1, 0)", "a value used as a condition"),
    ("sin(t, t)", "sin() takes 1 argument"),
    ("min(t)", "min() takes two or more"),
    ("", "empty"),
    ("t +", "cannot read"),
    ("sin(" * 80 + "t" + ")" * 80, "nested deeper"),
    ("t+" * 1500 + "t", "too long"),
])
def test_malformed_expressions_get_one_clear_line(text, words):
    with pytest.raises(ModelError) as err:
        parse(text)
    assert words in str(err.value)
    assert "\n" not in str(err.value)


def test_numbers_are_taken_as_they_are():
    assert parse(2) == 2
    assert float(parse(0.25)) == 0.25
    with pytest.raises(ModelError):
        parse(True)
    with pytest.raises(ModelError):
        parse([1, 2])


@pytest.mark.parametrize("name", ["t", "pi", "sin", "where", "e", "__class__", "_x", "2x", "a.b"])
def test_reserved_or_odd_parameter_names_are_refused(name):
    with pytest.raises(ModelError) as err:
        check_parameter_name(name, f"parameters.{name}")
    assert err.value.item == f"parameters.{name}"


def test_no_sympify_or_eval_in_the_package():
    """No call of eval, exec, parse_expr or a non-strict sympify anywhere in symflex/ (read by ast)."""
    root = pathlib.Path(__file__).resolve().parent.parent / "symflex"
    offenders = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Call):
                continue
            name = getattr(node.func, "id", None) or getattr(node.func, "attr", None)
            strict = any(k.arg == "strict" and getattr(k.value, "value", None) is True for k in node.keywords)
            if name in ("eval", "exec", "parse_expr") or (name == "sympify" and not strict):
                offenders.append(f"{path.relative_to(root)}:{node.lineno}: {name}")
    assert offenders == []
