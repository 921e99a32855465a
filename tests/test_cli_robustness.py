"""Bad and hostile input at the command line: one line on stderr, exit 2, no traceback, nothing run.

Every case goes through ``symflex.cli.main`` (or ``python -m symflex`` where
the process itself matters: a closed pipe, a damaged compiled library) and
checks the one-line form ``symflex: <file>: <item>: <what> (fix: <how>)``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from symflex import cli
from symflex.errors import CacheWarning
from symflex.eom import derive
from symflex.model import load_model
from symflex.simulate.assembly import dependent_rows
from symflex.simulate.compiled import cached_library
from symflex.studies.runner import RunCache, RunResult, Scenario, Variant, run_all, specs_for

ROOT = Path(__file__).resolve().parents[1]
DP = ROOT / "examples" / "double_pendulum.toml"
COMMANDS = ("bcs", "derive", "simulate")


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_process(*argv, env=None, **kw):
    """``python -m symflex ARGV`` in a fresh interpreter (30 s at most: a hang fails the test)."""
    return subprocess.run([sys.executable, "-m", "symflex", *map(str, argv)], capture_output=True, text=True,
                          cwd=ROOT, timeout=30, env={**os.environ, **(env or {})}, **kw)


def one_line(err: str, source, *fragments) -> str:
    """The single stderr line of a user error, checked for its form and fragments."""
    assert "Traceback" not in err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    line = err.rstrip("\n")
    assert line.startswith(f"symflex: {source}: ") and "(fix: " in line, line
    for f in fragments:
        assert f in line, f"{f!r} not in {line!r}"
    return line


def refused(capsys, command, path, *fragments) -> str:
    code, out, err = run(capsys, command, path)
    assert code == 2 and out == ""
    return one_line(err, path, *fragments)


def double_pendulum_with(tmp_path, extra: str, name: str = "model.toml") -> Path:
    """The double pendulum example with TOML tables appended."""
    path = tmp_path / name
    path.write_text(DP.read_text() + "\n" + extra + "\n")
    return path


def driver(motion: str, name: str = "m", joint: str = "shoulder") -> str:
    return f'[[drivers]]\nname = "{name}"\njoint = "{joint}"\nmotion = {json.dumps(motion)}\n'


def force(*components: str) -> str:
    return f'[[forces]]\nname = "f"\nat = "link2.A"\ncomponents = {json.dumps(list(components))}\n'


# --------------------------------------------------------------- 1. what the file is
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x10"


@pytest.mark.parametrize("command", COMMANDS)
def test_binary_model_file_is_one_line(capsys, tmp_path, command):
    path = tmp_path / "picture.toml"
    path.write_bytes(PNG)
    refused(capsys, command, path, "not UTF-8 text", "byte 0x89 at offset 0", "binary file")


def test_first_undecodable_byte_is_named_with_its_line(capsys, tmp_path):
    path = tmp_path / "bytes.toml"
    path.write_bytes(bytes(range(256)))  # ASCII up to 0x7f (one newline, 0x0a), then 0x80
    refused(capsys, "bcs", path, "byte 0x80 at offset 128 (line 2)")


def test_utf8_bom_is_named_and_the_same_text_without_it_reads(capsys, tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + DP.read_bytes())
    line = refused(capsys, "bcs", path, "UTF-8 byte-order mark (BOM)", "without BOM")
    assert "byte 0" in line
    path.write_bytes(DP.read_bytes())  # the BOM was the only fault
    code, out, _ = run(capsys, "bcs", path, "--json")
    assert code == 0 and json.loads(out)["model"] == "double_pendulum"


@pytest.mark.parametrize("encoding,name", [("utf-16", "UTF-16"), ("utf-16-be", "UTF-16"), ("utf-32", "UTF-32")])
def test_utf16_and_utf32_files_are_named(capsys, tmp_path, encoding, name):
    path = tmp_path / "wide.toml"
    text = DP.read_text()
    # utf-16 / utf-32 write their own mark (little endian here); utf-16-be gets the big-endian one
    path.write_bytes(("\ufeff" + text).encode(encoding) if encoding.endswith("-be") else text.encode(encoding))
    refused(capsys, "derive", path, f"{name} byte-order mark (BOM)", f"iconv -f {name} -t UTF-8")


def test_an_endless_device_is_refused_not_read(capsys):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    refused(capsys, "bcs", "/dev/zero", "larger than 16 MiB")


def test_binary_model_in_a_fresh_interpreter(tmp_path):
    path = tmp_path / "picture.toml"
    path.write_bytes(PNG)
    result = run_process("simulate", path)
    assert result.returncode == 2 and result.stdout == ""
    one_line(result.stderr, path, "not UTF-8 text")


# ------------------------------------------------------------- 2. study --out a file
def test_study_out_an_existing_file_is_refused_and_left_alone(capsys, tmp_path):
    out = tmp_path / "results.txt"
    out.write_bytes(b"precious\n")
    before = out.stat()
    code, stdout, err = run(capsys, "study", "double-pendulum", "--modes", "1", "--out", out)
    assert code == 2 and stdout == ""
    one_line(err, out, "--out", "exists and is not a directory")
    assert out.read_bytes() == b"precious\n" and out.stat().st_mtime_ns == before.st_mtime_ns
    code, _, err = run(capsys, "study", "double-pendulum", "--modes", "1", "--out", out / "sub")
    assert code == 2
    one_line(err, out / "sub", "--out", "cannot create the output folder")
    assert out.read_bytes() == b"precious\n"


def test_study_cache_folder_that_is_a_file_is_refused(capsys, tmp_path):
    (tmp_path / "cache").write_text("not a folder")
    code, _, err = run(capsys, "study", "double-pendulum", "--modes", "1", "--out", tmp_path)
    assert code == 2
    one_line(err, tmp_path / "cache", "--out", "exists and is not a directory")
    assert (tmp_path / "cache").read_text() == "not a folder"


# -------------------------------------------------------- 3. corrupt cache entries
SYSTEM = load_model(ROOT / "symflex" / "data" / "double_pendulum.toml")


def cheap_run(spec):
    """A deterministic stand-in for a study run (the cache, not the simulation, is under test)."""
    t = np.linspace(0.0, spec.scenario.t_end, spec.scenario.n_out)
    eta = np.outer(np.sin(t), np.arange(1, spec.variant.n + 1))
    return RunResult(spec.variant, t, np.zeros((t.size, 3)), np.tile(np.eye(3), (t.size, 1, 1)), eta,
                     np.arange(1.0, spec.variant.n + 1), 1.0, {"simulate": 0.0})


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _garbage(path: Path) -> None:
    path.write_bytes(b"\x00garbage" * 40)


def _wrong_shapes(path: Path) -> None:
    meta = json.dumps({"length": 1.0, "seconds": {}, "error": ""})
    with open(path, "wb") as fh:
        np.savez(fh, t=np.zeros(5), R=np.zeros((4, 3)), A=np.zeros((5, 3, 3)), eta=np.zeros((5, 2)),
                 omega=np.zeros(2), meta=np.array(meta))


@pytest.mark.parametrize("damage", [_truncate, _garbage, _wrong_shapes])
def test_corrupt_study_cache_entry_is_recomputed_with_one_warning(tmp_path, damage):
    specs = specs_for(SYSTEM, [Variant("link1", "pinned-free", n) for n in (2, 3)], Scenario(t_end=0.2, n_out=21))
    cache = RunCache(tmp_path)
    run_all(specs, cache, execute_fn=cheap_run, progress=False)
    bad = cache.path(specs[0].key())
    damage(bad)
    calls = []

    def counted(spec):
        calls.append(spec.variant)
        return cheap_run(spec)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rep = run_all(specs, cache, execute_fn=counted, progress=False)
    messages = [str(w.message) for w in caught if issubclass(w.category, CacheWarning)]
    assert len(messages) == 1 and str(bad) in messages[0] and "computing the run again" in messages[0]
    assert calls == [specs[0].variant] and rep.computed == 1 and rep.cached == 1
    assert np.array_equal(rep.results[specs[0].key()].eta, cheap_run(specs[0]).eta)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the entry was replaced: it reads again without a warning
        assert np.array_equal(cache.get(specs[0]).eta, cheap_run(specs[0]).eta)


def test_cached_library_rebuilds_a_damaged_entry_and_warns_once(tmp_path):
    so = tmp_path / "lib.so"
    builds = []

    def build():
        builds.append(1)
        so.write_bytes(b"library-bytes")

    def load(path):
        data = path.read_bytes()
        if data != b"library-bytes":
            raise OSError("invalid ELF header")
        return data

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither a first build nor a cache hit warns
        assert cached_library(so, build, load) == b"library-bytes" and len(builds) == 1
        assert cached_library(so, build, load) == b"library-bytes" and len(builds) == 1
    so.write_bytes(b"library")  # truncated: the checksum beside it no longer matches
    with pytest.warns(CacheWarning, match="checksum does not match") as caught:
        assert cached_library(so, build, load) == b"library-bytes"
    assert len(caught) == 1 and len(builds) == 2
    so.write_bytes(b"junk")  # garbage with a checksum to match: the load itself fails
    (tmp_path / "lib.so.sha256").write_text(__import__("hashlib").sha256(b"junk").hexdigest())
    with pytest.warns(CacheWarning, match="does not load"):
        assert cached_library(so, build, load) == b"library-bytes"
    assert len(builds) == 3


@pytest.mark.slow  # two real studies (six runs, references of 12 and 16 modes): about 25 s
def test_study_recomputes_a_corrupt_cache_entry(capsys, tmp_path):
    argv = ("study", "double-pendulum", "--modes", "1", "--no-stiffening", "--backend", "serial",
            "--out", tmp_path, "--json")
    code, out, _ = run(capsys, *argv)
    assert code == 0
    first = json.loads(out)
    entry = sorted((tmp_path / "cache").glob("*.npz"))[0]
    _truncate(entry)
    code, out, err = run(capsys, *argv)
    assert code == 0 and "Traceback" not in err
    said = [ln for ln in err.splitlines() if ln.startswith("symflex: warning:")]
    assert len(said) == 1 and str(entry) in said[0] and "computing the run again" in said[0]
    again = json.loads(out)
    assert len(first) == len(again) == 1 and first[0]["tables"]
    for a, b in zip(first, again):  # the recomputed run gives the study the same numbers
        for name, table in a["tables"].items():
            assert np.allclose(b["tables"][name]["V"], table["V"], rtol=1e-9, atol=0.0)


PENDULUM = """
name = "pendulum"
gravity = [0.0, -9.81, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }
[[bodies]]
name = "bob"
mass = 2.0
com = [0.5, 0.0, 0.0]
inertia = [0.0, 0.0, 0.0]
points = { A = [0.0, 0.0, 0.0] }
[[joints]]
name = "pivot"
kind = "revolute"
parent = "ground.O"
child = "bob.A"
[initial]
"pivot.rz" = 0.5
[simulation]
t_end = 0.5
n_out = 6
"""


@pytest.mark.parametrize("how", [["--compiled"], ["--integrator", "dopri5"]], ids=["idas-compiled", "dopri5"])
def test_damaged_compiled_library_is_recompiled_with_one_warning(capsys, monkeypatch, tmp_path, how):
    model = tmp_path / "pendulum.toml"
    model.write_text(PENDULUM)
    cache = tmp_path / "cache"
    monkeypatch.setenv("SYMFLEX_CACHE", str(cache))
    code, out, err = run(capsys, "simulate", model, *how)
    assert code == 0 and err == ""
    first = json.loads(out)["final"]
    (so,) = cache.glob("*/*.so")
    # a new file over the old name: this process keeps its mapping of the old one
    damaged = so.with_name("damaged")
    damaged.write_bytes(so.read_bytes()[:4096])
    os.replace(damaged, so)
    result = run_process("simulate", model, *how, env={"SYMFLEX_CACHE": str(cache)})
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr and result.stderr.count("\n") == 1
    assert result.stderr.startswith(f"symflex: warning: {so}: damaged compiled-library cache entry")
    again = json.loads(result.stdout)["final"]
    for key in ("y", "yd"):  # the same C from the same model: the same numbers
        assert again[key]["pivot.rz"] == pytest.approx(first[key]["pivot.rz"], rel=1e-12, abs=1e-14)
    # the pendulum swings down from 0.5 rad in 0.5 s: the run is a real one
    assert first["y"]["pivot.rz"] < 0.0


# ------------------------------------------------ 4. coordinates in an expression
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("extra,item", [
    (driver("shoulder.rz"), "drivers.m.motion"),
    (driver("q1"), "drivers.m.motion"),
    (driver("0.1*sin(elbow.rz)", joint="elbow"), "drivers.m.motion"),
    (force("0", "-10*shoulder.rz", "0"), "forces.f.components"),
])
def test_joint_coordinate_in_an_expression_is_refused(capsys, tmp_path, command, extra, item):
    path = double_pendulum_with(tmp_path, extra)
    refused(capsys, command, path, item, "joint coordinates and speeds cannot appear in an expression")


# ------------------------------------------------------------- 5. locked loops
LOCKED_3D = """
name = "locked3d"
gravity = [0.0, -9.81, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0], P = [1.0, 0.0, 0.0] }
[[bodies]]
name = "a"
mass = 1.0
com = [0.25, 0.0, 0.0]
inertia = [0.01, 0.02, 0.02]
points = { A = [0.0, 0.0, 0.0], B = [0.5, 0.0, 0.0] }
[[bodies]]
name = "b"
mass = 1.0
com = [0.25, 0.0, 0.0]
inertia = [0.01, 0.02, 0.02]
points = { A = [0.0, 0.0, 0.0], B = [0.5, 0.0, 0.0] }
[[joints]]
name = "j1"
kind = "revolute"
parent = "ground.O"
child = "a.A"
[[joints]]
name = "j2"
kind = "revolute"
parent = "a.B"
child = "b.A"
axis = [0.0, 1.0, 0.0]
axis2 = [1.0, 0.0, 0.0]
[[joints]]
name = "j3"
kind = "revolute"
parent = "b.B"
child = "ground.P"
axis = [1.0, 0.0, 0.0]
axis2 = [0.0, 1.0, 0.0]
[simulation]
t_end = 0.1
n_out = 11
"""


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_locked_spatial_loop_names_its_redundant_constraints(capsys, monkeypatch, tmp_path, integrator):
    """Three revolutes with axes z, y, x close a loop through two bodies: no mobility (6*2 - 5*3 < 0).

    The named constraints must be exactly the ones that G = dg/dy, built here
    independently with sympy from the derived g, cannot separate from the
    others at the assembled configuration y = 0.
    """
    monkeypatch.setenv("SYMFLEX_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "locked3d.toml"
    path.write_text(LOCKED_3D)
    assert run(capsys, "bcs", path)[0] == 0  # the topology is fine: one loop
    code, out, err = run(capsys, "simulate", path, "--integrator", integrator)
    assert code == 2 and out == ""
    line = one_line(err, path, "redundant constraints at t=0", "(fix: loosen the joint that closes the loop")
    assert "LinAlgError" not in line and "singular" not in line.split("(fix:")[0]
    eom = derive(load_model(path))
    names = list(eom.constraint_names)
    at = {**{s: 0 for s in eom.y}, **dict(zip(eom.p, eom.p_values)), eom.t: 0}
    G = np.array(eom.g.jacobian(eom.y).subs(at).evalf(), dtype=float)
    assert G.shape == (4, 2) and np.linalg.matrix_rank(G) == 2
    listed = line.split("redundant constraints at t=0: ")[1].split(" depend on")[0].split(", ")
    assert set(listed) <= set(names) and len(listed) == len(names) - np.linalg.matrix_rank(G)
    kept = [i for i, n in enumerate(names) if n not in listed]
    assert np.linalg.matrix_rank(G[kept]) == len(kept)  # what is left is independent
    assert f"rank 2 for {len(names)} constraints" in line and "joints." in line


TRIANGLE = """
name = "triangle"
gravity = [0.0, -9.81, 0.0]
fixed_initial = []
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0], P = [0.8, 0.0, 0.0] }
[[bodies]]
name = "a"
mass = 1.0
com = [0.25, 0.0, 0.0]
inertia = [0.0, 0.02, 0.02]
points = { A = [0.0, 0.0, 0.0], B = [0.5, 0.0, 0.0] }
[[bodies]]
name = "b"
mass = 1.0
com = [0.25, 0.0, 0.0]
inertia = [0.0, 0.02, 0.02]
points = { A = [0.0, 0.0, 0.0], B = [0.5, 0.0, 0.0] }
[[joints]]
name = "j1"
kind = "revolute"
parent = "ground.O"
child = "a.A"
[[joints]]
name = "j2"
kind = "revolute"
parent = "a.B"
child = "b.A"
[[joints]]
name = "j3"
kind = "revolute"
parent = "b.B"
child = "ground.P"
[initial]
"j1.rz" = 0.5
"j3.rz" = 0.5
[simulation]
t_end = 0.5
n_out = 6
"""


def test_locked_planar_loop_without_redundancy_stands_still(capsys, tmp_path):
    """A triangle of two bars (0.5 m) on a 0.8 m base: no mobility, but every constraint independent.

    The answer is a structure: it assembles at the base angle acos(0.8) (law
    of cosines), does not move, and the pin between the bars carries the
    statics' force: the moments about O and P of each bar under its weight
    m g = 9.81 N (lever (L/2) cos(alpha) = 0.2 m) give a horizontal pin force
    m g (L/2) cos(alpha) / h with the apex height h = L sin(alpha) = 0.3 m: 6.54 N.
    """
    path = tmp_path / "triangle.toml"
    path.write_text(TRIANGLE)
    code, out, err = run(capsys, "simulate", path)
    assert code == 0 and err == ""
    doc = json.loads(out)
    alpha = np.arccos(0.8)
    for name in ("j1.rz", "j3.rz"):
        assert doc["final"]["y"][name] == pytest.approx(alpha, abs=1e-9)
        assert abs(doc["final"]["yd"][name]) < 1e-9
    assert np.linalg.norm(doc["final"]["lam"]) == pytest.approx(9.81 * 0.2 / 0.3, rel=1e-9)


def test_a_driver_on_a_locked_loop_is_named_as_the_redundant_constraint(capsys, tmp_path):
    """The triangle has no motion left for a driver: its row is a combination of the loop's two rows."""
    path = tmp_path / "driven_triangle.toml"
    path.write_text(TRIANGLE + driver(repr(float(np.arccos(0.8))), joint="j1"))
    refused(capsys, "simulate", path, "drivers.m: redundant constraints at t=0: driver.m depend on",
                   "rank 2 for 3 constraints; 3 constraints on 2 coordinates")


def test_dependent_rows_finds_combinations_and_spares_independent_rows():
    a, b = np.array([1.0, 2.0, 0.0, 1.0]), np.array([0.0, 1.0, 3.0, -1.0])
    assert dependent_rows(np.array([a, b, 2 * a - 0.5 * b, np.zeros(4)])) == (2, 3)
    assert dependent_rows(np.array([a, a * 1e-3])) == (1,)   # a multiple, whatever its scale
    assert dependent_rows(np.array([a, b, a + b + 1e-6 * np.array([0, 0, 0, 1])])) == ()  # near, not equal
    rng = np.random.default_rng(1)
    assert dependent_rows(rng.normal(size=(3, 5))) == ()
    assert dependent_rows(np.zeros((0, 3))) == ()
    assert dependent_rows(np.array([a, np.full(4, np.nan)])) == ()  # no verdict on a broken G (no LinAlgError)


# --------------------------------------------------------- 6. two drivers, one coordinate
@pytest.mark.parametrize("command", COMMANDS)
def test_two_drivers_on_one_coordinate_name_both(capsys, tmp_path, command):
    path = double_pendulum_with(tmp_path, driver("t", "m1") + driver("2*t", "m2"))
    refused(capsys, command, path, "drivers.m2", "'m1' and 'm2'", "'shoulder.rz'")


def test_drivers_on_different_coordinates_are_fine(capsys, tmp_path):
    path = double_pendulum_with(tmp_path, driver("0.1*t", "m1") + driver("0.2*t", "m2", joint="elbow"))
    code, out, _ = run(capsys, "derive", path, "--json")
    assert code == 0 and json.loads(out)["constraints"] == ["driver.m1", "driver.m2"]


# --------------------------------------------------------------- 7. only a ground
GROUND_ONLY = '[[bodies]]\nname = "ground"\ntype = "ground"\npoints = { O = [0.0, 0.0, 0.0] }\n'


def test_ground_only_model_bcs_and_derive_answer_simulate_refuses(capsys, tmp_path):
    """bcs: an empty tree; derive: no coordinates, no equations; simulate: nothing to integrate (exit 2)."""
    path = tmp_path / "ground.toml"
    path.write_text(GROUND_ONLY)
    code, out, err = run(capsys, "bcs", path, "--json")
    doc = json.loads(out)
    assert code == 0 and err == "" and doc["tree"] == [] and doc["loops"] == [] and doc["bodies"] == []
    code, out, err = run(capsys, "derive", path, "--json")
    doc = json.loads(out)
    assert code == 0 and err == "" and (doc["ny"], doc["ng"], doc["coordinates"]) == (0, 0, [])
    refused(capsys, "simulate", path, "bodies", "no coordinates to integrate", "degree of freedom")


def test_a_welded_body_has_nothing_to_simulate_either(capsys, tmp_path):
    path = tmp_path / "welded.toml"
    path.write_text(PENDULUM.replace('kind = "revolute"', 'kind = "fixed"').split("[initial]")[0])
    code, out, _ = run(capsys, "derive", path, "--json")
    assert code == 0 and json.loads(out)["ny"] == 0
    refused(capsys, "simulate", path, "no coordinates to integrate")


# ------------------------------------------------------- 8., 9. parameters, division by zero
@pytest.mark.parametrize("command", COMMANDS)
def test_parameter_named_t_is_refused(capsys, tmp_path, command):
    path = double_pendulum_with(tmp_path, "[parameters]\nt = 1.0\n" + driver("0.1*t"))
    refused(capsys, command, path, "parameters.t", "reserved (time)", "rename the parameter")


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("extra,item", [
    (driver("1/0"), "drivers.m.motion"),
    ("[parameters]\nF0 = 1.0\nT = 2.0\n" + driver("F0/(T-T)"), "drivers.m.motion"),
    ("[parameters]\nF0 = 1.0\nT = 2.0\n" + force("0", "F0/(T-T)*sin(t)", "0"), "forces.f.components"),
    ("[parameters]\nF0 = 1.0\nT = 2.0\n" + force("0", "F0/(T-2)", "0"), "forces.f.components"),  # by value
])
def test_division_by_zero_is_refused(capsys, tmp_path, command, extra, item):
    path = double_pendulum_with(tmp_path, extra)
    refused(capsys, command, path, item, "division by zero")


def test_a_guarded_division_by_a_zero_parameter_is_fine(capsys, tmp_path):
    """where(T > 0, F0/T, 0) with T = 0 never divides: the value check must not refuse it."""
    guarded = force("0", "where(T > 0, F0/T, 0)", "0")
    path = double_pendulum_with(tmp_path, "[parameters]\nF0 = 1.0\nT = 0.0\n" + guarded)
    code, out, err = run(capsys, "derive", path, "--json")
    assert code == 0 and err == "" and json.loads(out)["ny"] == 5


# ----------------------------------------------------------------- 10. a closed pipe
@pytest.mark.parametrize("argv", [("bcs", DP, "--json"), ("modes", "--bc", "pinned-free", "-n", "40")])
def test_stdout_closed_by_its_reader_exits_quietly(argv):
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first byte: every write fails with EPIPE
    try:
        result = subprocess.run([sys.executable, "-m", "symflex", *map(str, argv)], stdout=write_end,
                                stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=30)
    finally:
        os.close(write_end)
    assert result.returncode == cli.EXIT_BROKEN_PIPE and result.stderr == ""


def test_symflex_piped_into_a_reader_that_is_gone(tmp_path):
    """The shell form, ``symflex bcs ... --json | true``: ``true`` exits at once, long before symflex's
    first write (its imports alone take longer), so the write meets a closed pipe."""
    err = tmp_path / "err.txt"
    script = (f'"{sys.executable}" -m symflex bcs examples/double_pendulum.toml --json 2>"{err}" | true; '
              'echo "${PIPESTATUS[0]}"')
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=30)
    assert int(result.stdout) == cli.EXIT_BROKEN_PIPE and err.read_text() == ""


# ----------------------------------------------------------------- hostile expressions
def _hostile(marker: Path) -> list[str]:
    m = str(marker)
    return [
        f"__import__('os').system('touch {m}')",
        f"exec(\"open('{m}', 'w')\")",
        f"eval(\"__import__('os').system('touch {m}')\")",
        f"open('{m}', 'w')",
        "().__class__.__bases__[0].__subclasses__()",
        f"(lambda: __import__('os').system('touch {m}'))()",
        f"[__import__('os').system('touch {m}') for _ in (1,)]",
        "__builtins__",
        "t.__class__",
        "sin(t)[0]",
        f"'{m}'",
    ]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("where", ["motion", "force"])
def test_hostile_expressions_are_refused_and_never_run(capsys, monkeypatch, tmp_path, command, where):
    monkeypatch.chdir(tmp_path)
    marker = tmp_path / "MARKER"
    for k, text in enumerate(_hostile(marker)):
        extra = driver(text) if where == "motion" else force("0", text, "0")
        path = double_pendulum_with(tmp_path, extra, name=f"hostile{k}.toml")
        line = refused(capsys, command, path, "drivers.m.motion" if where == "motion" else "forces.f.components")
        assert "not allowed" in line or "unknown name" in line or "cannot appear" in line, line
        assert not marker.exists(), f"{text!r} was run"


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("table,fragment", [
    ("[parameters]\nF0 = \"__import__('os').system('touch MARKER')\"\n", "parameters.F0: expected a number"),
    ("[parameters]\nF0 = \"1.5\"\n", "parameters.F0: expected a number"),
    ("[parameters]\n__import__ = 1.0\n", "parameters.__import__: parameter name '__import__' is not a plain"),
    ("[parameters]\n__class__ = 1.0\n", "parameters.__class__: parameter name '__class__' is not a plain"),
    ("[parameters]\n\"os.system\" = 1.0\n", "parameters.os.system: parameter name 'os.system' is not a plain"),
    ("[parameters]\nsin = 1.0\n", "parameters.sin: parameter name 'sin' is reserved"),
])
def test_hostile_parameters_are_refused(capsys, monkeypatch, tmp_path, command, table, fragment):
    monkeypatch.chdir(tmp_path)
    path = double_pendulum_with(tmp_path, table)
    refused(capsys, command, path, fragment)
    assert not (tmp_path / "MARKER").exists()


def test_an_expression_that_is_fine_still_reads(capsys, tmp_path):
    """The refusals above are not everything refused: a driven shoulder derives, with g = q - f(t)."""
    path = double_pendulum_with(tmp_path, "[parameters]\nOmega = 2.0\n" + driver("where(t < 1, Omega*t, Omega)"))
    code, out, _ = run(capsys, "derive", path, "--json")
    assert code == 0 and json.loads(out)["constraints"] == ["driver.m"]
    eom = derive(load_model(path))
    q = eom.y[list(eom.coordinate_names).index("shoulder.rz")]
    g = eom.g[0].subs(dict(zip(eom.p, eom.p_values)))
    for time, motion in ((0.5, 2.0 * 0.5), (2.0, 2.0)):  # Omega t before t = 1, Omega after
        assert float(g.subs({q: 0.3, eom.t: time})) == pytest.approx(0.3 - motion, abs=1e-15)
