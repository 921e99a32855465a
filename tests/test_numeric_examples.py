"""The numeric bridge on derived example models: model file -> sympy -> CasADi -> C.

Run as a script (``python test_numeric_examples.py EXAMPLE OUT_DIR``) it
writes the example's generated code into OUT_DIR; used to check that the
whole pipeline is reproducible across processes with different hash seeds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from symflex.eom import derive
from symflex.model import load_model
from symflex.numeric.codegen import compile_shared, generate_c, load_external
from symflex.numeric.model import casadi_model, model_functions

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


def _generate(example: str, out_dir: str | Path):
    eom = derive(load_model(EXAMPLES / f"{example}.toml"))
    model = casadi_model(eom)
    functions = model_functions(model)
    return eom, model, functions, generate_c(functions, out_dir, example)


def _sympy_value(expr, eom, y, yd, t):
    subs = {s: sp.Float(float(v), 30) for s, v in zip(eom.y, y)}
    subs.update({s: sp.Float(float(v), 30) for s, v in zip(eom.yd, yd)})
    subs.update({s: sp.Float(float(v), 30) for s, v in zip(eom.p, eom.p_values)})
    subs[eom.t] = sp.Float(float(t), 30)
    value = sp.N(sp.sympify(expr).xreplace(subs), 30)
    return np.array(value.tolist() if hasattr(value, "tolist") else [[value]], dtype=float)


@needs_gcc
@pytest.mark.parametrize("name", ["double_pendulum", "slider_crank"])
def test_example_sympy_sx_and_c_agree(name, tmp_path, example):
    prep = example(name)      # derive(load_model(...)) and casadi_model, as _generate, shared with other tests
    eom, model = prep.eom, prep.model
    functions = model_functions(model)
    gen = generate_c(functions, tmp_path, name)
    result = compile_shared(gen.c_path, tmp_path / f"{name}.so")
    assert result.diagnostics == ""  # -Wall clean on real equations
    by_name = {f.name(): f for f in functions}
    sym = {f"{name}_M": eom.M, f"{name}_h": eom.h, f"{name}_energy": eom.energy}
    if eom.g.shape[0]:
        sym[f"{name}_g"] = eom.g
    rng = np.random.default_rng(5)
    for _ in range(3):
        y = rng.uniform(-1, 1, model.ny)
        yd = rng.uniform(-1, 1, model.ny)
        t = rng.uniform(0, 1)
        values = {"y": y, "yd": yd, "t": t, "u": np.zeros(0), "p": model.p_values}
        for fname, expr in sym.items():
            f = by_name[fname]
            ext = load_external(fname, result.so_path)
            args = {n: values[n] for n in f.name_in()}
            ref = _sympy_value(expr, eom, y, yd, t)
            sx = np.array(f(**args)[f.name_out()[0]])
            c = np.array(ext(**args)[f.name_out()[0]])
            scale = max(1.0, float(np.max(np.abs(ref))))
            # relative to the largest entry: entries of M span many decades
            np.testing.assert_allclose(sx, ref, rtol=0, atol=1e-12 * scale, err_msg=fname)
            np.testing.assert_allclose(c, sx, rtol=0, atol=1e-13 * scale, err_msg=fname)


@pytest.mark.slow
def test_example_generation_reproducible_across_processes(tmp_path):
    trees = []
    for seed in ("3", "4"):
        out = tmp_path / seed
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run(
            [sys.executable, __file__, "double_pendulum", str(out)],
            check=True, env=env, capture_output=True,
        )
        trees.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert trees[0] == trees[1]
    assert "double_pendulum.c" in trees[0] and "double_pendulum_M.casadi" in trees[0]


if __name__ == "__main__":
    _generate(sys.argv[1], sys.argv[2])
