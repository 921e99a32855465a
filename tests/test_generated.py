"""The checked-in generated code: reproducible, compiles cleanly, agrees with CasADi."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import casadi
import numpy as np
import pytest

from symflex.commands.generate import render
from symflex.numeric.codegen import (SERIALIZED_SUFFIX, casadi_banner_version, compile_shared, differing_files,
                                     load_external)
from symflex.numeric.model import model_functions
from symflex.simulate.explicit import explicit_functions

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("double_pendulum", "slider_crank")
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


@pytest.fixture(params=MODELS)
def prepared(request, example):
    return request.param, example(request.param)


def written_by_casadi(fname: str, data: bytes) -> bool:
    """A file whose text is CasADi's (its code shape may change with CasADi's version)."""
    return fname.endswith(SERIALIZED_SUFFIX) or casadi_banner_version(data) is not None


def test_regeneration_reproduces_generated_dir(prepared):
    """generated/ is what ``symflex generate`` writes, by the rule of ``--check``.

    The text exactly, the floating literals (LAPACK's parameters) to 1e-12
    relative. CasADi's files are compared so only under the CasADi version
    that wrote them (their banner: another version writes other code); under
    another one test_compiles_with_wall_and_evaluates_as_the_fresh_functions
    compares their functions by evaluation instead, and the C-driver tests
    compile against their headers.
    """
    name, prep = prepared
    out = ROOT / "generated" / name
    files = render(prep)
    assert sorted(p.name for p in out.iterdir()) == sorted(files)
    writer = casadi_banner_version((out / f"{name}.c").read_bytes())
    assert writer is not None
    if writer != casadi.__version__:
        files = {f: data for f, data in files.items() if not written_by_casadi(f, data)}
        assert f"{name}_data.h" in files and "sfx_dopri5.c" in files
    assert differing_files(files, out) == [], "rerun symflex generate"


def _random_arguments(f: casadi.Function, p: np.ndarray, rng: np.random.Generator) -> dict:
    """Inputs of ``f`` by name: the default parameters, t = 0.3, the rest uniform in [-1, 1]."""
    args = {}
    for i in range(f.n_in()):
        args[f.name_in(i)] = p if f.name_in(i) == "p" else 0.3 if f.name_in(i) == "t" else \
            rng.uniform(-1, 1, f.numel_in(i))
    return args


def _assert_same_values(got: dict, ref: dict, label: str) -> None:
    for key, b in ref.items():
        a, b = np.asarray(casadi.DM(got[key])), np.asarray(casadi.DM(b))
        assert a.shape == b.shape, f"{label}: {key}"
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max(initial=0.0)),
                                   err_msg=f"{label}: {key}")


def _load_serialized(path: Path, source: Path) -> casadi.Function:
    """``casadi.Function.load``, failing with the two versions when this CasADi cannot read the file
    (3.8.1 reads serialisation versions up to 8, 3.8.2 writes 9)."""
    try:
        return casadi.Function.load(str(path))
    except RuntimeError as exc:
        pytest.fail(f"{path.name}, written by CasADi {casadi_banner_version(source.read_bytes())}, does not load "
                    f"in the installed CasADi {casadi.__version__}: {str(exc).strip().splitlines()[-1]}")


@needs_gcc
def test_compiles_with_wall_and_evaluates_as_the_fresh_functions(prepared, tmp_path):
    """Every function of generated/, compiled from its C (-Wall clean) and loaded from its .casadi file,
    gives the values of the function derived now at random inputs (1e-12): the check under any CasADi
    version (but an older CasADi cannot read a newer one's .casadi files: that fails, naming both)."""
    name, prep = prepared
    out = ROOT / "generated" / name
    rng = np.random.default_rng(7)
    p = prep.model.p_values
    sources = {f"{name}.c": model_functions(prep.model), f"{name}_sim.c": explicit_functions(prep.model, f"{name}_")}
    cases = []
    for source, functions in sources.items():
        result = compile_shared(out / source, tmp_path / source.replace(".c", ".so"), warnings_as_errors=True)
        assert result.warnings == []
        for f in functions:
            args = _random_arguments(f, p, rng)
            ref = f(**args)
            _assert_same_values(load_external(f.name(), result.so_path)(**args), ref, f"{source}: {f.name()}")
            cases.append((f.name(), out / source, args, ref))
    for fname, source, args, ref in cases:   # after all the C: an older CasADi reads no newer .casadi file
        path = out / (fname + SERIALIZED_SUFFIX)
        _assert_same_values(_load_serialized(path, source)(**args), ref, path.name)


@needs_gcc
@pytest.mark.parametrize("name", MODELS)
def test_c_driver_matches_casadi(name, tmp_path, example):
    prep = example(name)
    exe = tmp_path / f"driver_{name}"
    subprocess.run(["make", "-s", "-C", str(ROOT / "examples" / "c_driver"), f"MODEL={name}",
                    f"DIR={ROOT / 'generated' / name}", f"driver_{name}"], check=True)
    built = ROOT / "examples" / "c_driver" / f"driver_{name}"
    shutil.move(str(built), exe)
    cm = prep.model
    rng = np.random.default_rng(11)
    fM = casadi.Function("M", [cm.y, cm.t, cm.p], [cm.M])
    fh = casadi.Function("h", [cm.y, cm.yd, cm.t, cm.p], [cm.h])
    for _ in range(3):
        t = float(rng.uniform(0, 0.1))
        y = rng.uniform(-1, 1, cm.ny) * np.where(np.arange(cm.ny) < prep.eom.n_q, 1.0, 1e-3)
        yd = rng.uniform(-1, 1, cm.ny)
        out = subprocess.run([str(exe), repr(t), *(repr(float(v)) for v in y), *(repr(float(v)) for v in yd)], capture_output=True, text=True,
                             check=True).stdout.splitlines()
        lines = {ln.split()[0]: np.array(ln.split()[1:], float) for ln in out}
        M = np.asarray(fM(y, t, cm.p_values))
        h = np.asarray(fh(y, yd, t, cm.p_values)).ravel()
        assert np.allclose(lines["M"].reshape(cm.ny, cm.ny), M, rtol=0, atol=1e-12 * np.abs(M).max())
        assert np.allclose(lines["h"], h, rtol=0, atol=1e-12 * np.abs(h).max())
        ydd = np.linalg.solve(M, h)
        assert np.allclose(lines["ydd"], ydd, rtol=1e-9, atol=1e-12 * np.abs(ydd).max())


@needs_gcc
def test_c_driver_rejects_bad_arguments(tmp_path):
    subprocess.run(["make", "-s", "-C", str(ROOT / "examples" / "c_driver"), "driver_double_pendulum"], check=True)
    exe = ROOT / "examples" / "c_driver" / "driver_double_pendulum"
    try:
        assert subprocess.run([str(exe), "1", "2"], capture_output=True).returncode == 2
        assert subprocess.run([str(exe), *["x"] * 11], capture_output=True).returncode == 2
    finally:
        exe.unlink()


def _p_default(data_h: str, name: str) -> np.ndarray:
    """The array ``<name>_p_default`` of a data header, one ``%.17g`` value per line."""
    block = data_h.split(f"{name}_p_default[", 1)[1].split("{", 1)[1].split("};", 1)[0]
    return np.array([float(line.split(",")[0]) for line in block.strip().splitlines()])


@needs_gcc
@pytest.mark.parametrize("name", MODELS)
def test_c_simulation_matches_python_dopri5(name, tmp_path, example):
    """examples/c_driver/simulate.c over the generated integrator = simulate(integrator="dopri5").

    The same C (sfx_dopri5.c and the generated right-hand side and
    projections) runs in both, built by two compiler runs, on the same
    inputs: the parameters of the checked-in data header (which the C
    program uses; this machine's LAPACK may differ in their last bits). On
    the slider crank the initial state is made consistent in Python first.
    """
    from symflex.simulate import consistent_initial_values, simulate
    from symflex.simulate.from_system import initial_conditions

    prep = example(name)
    cm = prep.model
    folder = ROOT / "examples" / "c_driver"
    subprocess.run(["make", "-s", "-C", str(folder), f"MODEL={name}", f"DIR={ROOT / 'generated' / name}",
                    f"sim_{name}"], check=True)
    exe = tmp_path / f"sim_{name}"
    shutil.move(str(folder / f"sim_{name}"), exe)
    kw = initial_conditions(prep.system, cm)
    t_end, n_out, rtol = 0.05, 11, 1e-9
    iv = consistent_initial_values(cm, kw.get("y0"), kw.get("yd0"), fixed=kw.get("fixed"),
                                   fixed_speeds=kw.get("fixed_speeds"))
    x0 = np.concatenate([iv.y, iv.yd])
    run = subprocess.run([str(exe), repr(t_end), str(n_out), repr(rtol), *(repr(float(v)) for v in x0)],
                         capture_output=True, text=True, check=True)
    rows = np.array([ln.split() for ln in run.stdout.splitlines()], float)
    p_default = _p_default((ROOT / "generated" / name / f"{name}_data.h").read_text(), name)
    np.testing.assert_allclose(p_default, cm.p_values, rtol=1e-12)
    traj = simulate(cm, t_end, y0=iv.y, yd0=iv.yd, fixed=range(cm.ny), fixed_speeds=range(cm.ny), n_out=n_out,
                    reltol=rtol, abstol=rtol * 1e-2, integrator="dopri5", p_values=p_default)
    assert rows.shape == (n_out, 1 + 2 * cm.ny)
    assert np.array_equal(rows[:, 0], traj.t)
    steps = int(run.stderr.split()[1])
    assert steps == traj.stats["nsteps"] > 10
    # Same code, same inputs: the compiler runs may only differ in round-off.
    ref = np.hstack([traj.y, traj.yd])
    assert np.allclose(rows[:, 1:], ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@needs_gcc
def test_c_simulation_rejects_bad_arguments(tmp_path):
    folder = ROOT / "examples" / "c_driver"
    subprocess.run(["make", "-s", "-C", str(folder), "sim_double_pendulum"], check=True)
    exe = folder / "sim_double_pendulum"
    try:
        assert subprocess.run([str(exe), "1", "2"], capture_output=True).returncode == 2
        assert subprocess.run([str(exe), "-1", "11", "1e-6", *["0"] * 10], capture_output=True).returncode == 2
    finally:
        exe.unlink()
