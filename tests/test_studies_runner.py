"""Study runner: cache, resume after an interruption, parallel workers, tables end to end."""

import dataclasses
import io

import numpy as np
import pytest

from symflex.errors import StudyError
from symflex.model import load_model
from symflex.studies import runner
from symflex.studies.comparison import run_study
from symflex.studies.runner import Backend, RunCache, RunResult, Scenario, Variant, run_all, specs_for
from symflex.studies.heckmann2010 import MODELS, double_pendulum

SYSTEM = load_model(MODELS / "double_pendulum.toml")
SCENARIO = Scenario(t_end=0.1, n_out=11)


def fake_execute(spec):
    """A cheap stand-in for a run: a result that depends on the variant."""
    t = np.linspace(0.0, spec.scenario.t_end, spec.scenario.n_out)
    n = spec.variant.n
    eta = np.outer(t, np.arange(1, n + 1)) * (2.0 if spec.variant.bc == "clamped-free" else 1.0)
    return RunResult(spec.variant, t, np.zeros((t.size, 3)), np.tile(np.eye(3), (t.size, 1, 1)), eta,
                     np.arange(1.0, n + 1), 1.0, {"derive": 0.0, "simulate": 0.0})


class Interrupted(Exception):
    pass


def killed_after(k, calls):
    def execute(spec):
        if len(calls) >= k:
            raise Interrupted
        calls.append(spec.variant)
        return fake_execute(spec)
    return execute


def variants():
    return [Variant("link1", bc, n) for bc in ("pinned-free", "clamped-free") for n in (1, 2, 3)]


def test_interrupted_study_resumes_without_recomputing(tmp_path):
    specs = specs_for(SYSTEM, variants(), SCENARIO)
    cache = RunCache(tmp_path)
    first = []
    with pytest.raises(Interrupted):
        run_all(specs, cache, jobs=1, execute_fn=killed_after(4, first), progress=False)
    assert len(first) == 4 and len(list(tmp_path.glob("*.npz"))) == 4
    second = []
    rep = run_all(specs, cache, jobs=1, execute_fn=killed_after(100, second), progress=False)
    assert rep.computed == 2 and rep.cached == 4 and len(second) == 2
    assert not set(second) & set(first)
    for s in specs:  # cached and fresh results are the same numbers
        assert np.array_equal(rep.results[s.key()].eta, fake_execute(s).eta)
    third = []
    rep = run_all(specs, cache, jobs=1, execute_fn=killed_after(100, third), progress=False)
    assert rep.computed == 0 and third == []
    assert not list(tmp_path.glob(".tmp-*"))


def test_key_depends_on_model_variant_and_scenario():
    s = specs_for(SYSTEM, [Variant("link1", "pinned-free", 2)], SCENARIO)[0]
    assert s.key() == specs_for(SYSTEM, [Variant("link1", "pinned-free", 2)], SCENARIO)[0].key()
    other = [dataclasses.replace(s, variant=Variant("link1", "pinned-free", 3)),
             dataclasses.replace(s, scenario=dataclasses.replace(SCENARIO, t_end=0.2)),
             dataclasses.replace(s, system=dataclasses.replace(SYSTEM, gravity=(0.0, -9.0, 0.0))),
             dataclasses.replace(s, variant=Variant("link1", "pinned-free", 2, stiffening=True))]
    assert len({o.key() for o in other} | {s.key()}) == 5


def test_parallel_workers_give_serial_results(tmp_path):
    specs = specs_for(SYSTEM, variants(), SCENARIO)
    err = io.StringIO()
    par = run_all(specs, RunCache(tmp_path / "p"), jobs=2, backend=Backend.PROCESSES, execute_fn=fake_execute,
                  progress=err)
    ser = run_all(specs, None, backend=Backend.SERIAL, execute_fn=fake_execute, progress=False)
    assert par.computed == 6
    assert all(np.array_equal(par.results[k].eta, ser.results[k].eta) for k in ser.results)
    assert "6/6" in err.getvalue()


def test_bad_jobs_and_unknown_parameter():
    with pytest.raises(StudyError):
        run_all([], None, jobs=0)
    with pytest.raises(StudyError, match="unknown model parameter"):
        runner.variant_system(SYSTEM, Variant("link1", "pinned-free", 1, parameters=(("nope", 1.0),)))


def test_dask_backend_on_local_cluster(tmp_path):
    pytest.importorskip("dask.distributed")
    specs = specs_for(SYSTEM, variants()[:2], SCENARIO)
    rep = run_all(specs, RunCache(tmp_path), jobs=1, backend=Backend.DASK, execute_fn=fake_execute, progress=False)
    assert rep.computed == 2


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    st = dataclasses.replace(double_pendulum(modes=(1, 2)), reference_n=(3, 4),
                             bcs=("pinned-free", "clamped-free"), scenario=Scenario(t_end=0.3, n_out=121))
    return st, run_study(st, tmp_path_factory.mktemp("cache"), jobs=1, progress=False)


def test_small_study_tables_layout(small_study):
    st, res = small_study
    ev = res["linear"]
    assert set(ev["tables"]) == {"A", "B", "C"}
    for tab in ev["tables"].values():
        assert tab["n"] == [1, 2] and len(tab["V"]) == 2 and all(v > 0 for v in tab["V"])
    # the first column of A, B and C is the same pair (1 other vs 1 rule)
    assert ev["tables"]["A"]["V"][0] == ev["tables"]["B"]["V"][0] == ev["tables"]["C"]["V"][0]
    # B compares with one other mode throughout; B[n] vs A[n] differ where the other set changes
    assert ev["tables"]["A"]["V"][1] != ev["tables"]["B"]["V"][1]
    ref = ev["reference"]
    assert ref["n"] == 3 and ref["check_n"] == 4 and ref["rel_check"] < 0.05
    assert set(ev["modes_needed"]) == {"pinned-free", "clamped-free"}
    assert ev["errors"]["pinned-free"]["omega1"] > 0
    assert res["runs"]["computed"] == res["runs"]["total"] == 6


def test_small_study_resumes_from_cache(small_study, tmp_path):
    st, res = small_study
    again = run_study(st, tmp_path, jobs=1, progress=False)
    once_more = run_study(st, tmp_path, jobs=1, progress=False)
    assert once_more["runs"]["computed"] == 0 and once_more["runs"]["cached"] == 6
    assert once_more["linear"]["tables"] == again["linear"]["tables"]


def test_cache_version_is_part_of_the_key(monkeypatch):
    s = specs_for(SYSTEM, [Variant("link1", "pinned-free", 2)], SCENARIO)[0]
    old = s.key()
    monkeypatch.setattr(runner, "CACHE_VERSION", runner.CACHE_VERSION + 1)
    assert s.key() != old


def test_slider_crank_mode_counts_start_from_the_same_motion():
    # Regression: a minimum-norm initial velocity correction over all speeds closed the loop
    # through the rod's modal speeds, so each mode count started with its own spurious vibration
    # (1 mode was 838 % off). Held modal coordinates and speeds: all start undeformed, at rest,
    # and the rule's set with 1 and 3 modes gives nearly the same mid-point deflection.
    from symflex.studies.comparison import _series
    from symflex.studies.heckmann2010 import slider_crank
    from symflex.studies.sets import StudyWarning
    with pytest.warns(StudyWarning, match="clamped-pinned is statically indeterminate"):
        st = slider_crank()     # its [study] table names the indeterminate set, as Heckmann's report does
    sc = Scenario(t_end=0.02, n_out=81)
    res = {n: runner.execute(runner.RunSpec(st.system, Variant("rod", "pinned-pinned", n), sc)) for n in (1, 3)}
    for r in res.values():
        assert not r.error and np.all(r.eta[0] == 0.0)
    mid = {n: _series(st, r) for n, r in res.items()}
    peak = np.max(np.abs(mid[3]))
    assert 1e-3 < peak < 1e-2                               # a few millimetres
    assert np.max(np.abs(mid[1] - mid[3])) < 0.05 * peak


def test_code_fingerprint_is_part_of_the_key(monkeypatch):
    s = specs_for(SYSTEM, [Variant("link1", "pinned-free", 2)], SCENARIO)[0]
    old = s.key()
    monkeypatch.setattr(runner, "code_fingerprint", lambda: "other code")
    assert s.key() != old


def test_key_leaves_out_the_study_table_and_where_the_model_was_read():
    from symflex.model import StudySettings

    s = specs_for(SYSTEM, [Variant("link1", "pinned-free", 2)], SCENARIO)[0]
    other = dataclasses.replace(s, system=dataclasses.replace(SYSTEM, study=StudySettings(threshold=0.01),
                                                              source="/elsewhere/model.toml"))
    assert other.key() == s.key()


def test_tangent_is_the_derivative_of_the_material_points():
    # a rotating, bending beam: the tangent from the section rotations (Psi) against a central
    # difference of the positions r(x) = R + A (c + Phi eta), both in absolute axes
    v = Variant("link1", "pinned-free", 3)
    t = np.linspace(0.0, 1.0, 7)
    th = 0.4 + 2.0 * t
    A = np.zeros((t.size, 3, 3))
    A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1], A[:, 2, 2] = np.cos(th), -np.sin(th), np.sin(th), np.cos(th), 1
    eta = np.outer(np.sin(3 * t), [2e-2, -5e-3, 1e-3])
    res = RunResult(v, t, np.zeros((t.size, 3)), A, eta, np.zeros(3), 1.0)
    for x0 in (0.0, 0.37, 1.0):
        h = 1e-5
        xs = np.array([max(x0 - h, 0.0), min(x0 + h, 1.0)])
        p = res.points(SYSTEM, xs)
        fd = (p[:, 1] - p[:, 0]) / (xs[1] - xs[0])
        tan = res.tangent(SYSTEM, x0)
        unit = lambda a: a / np.linalg.norm(a, axis=1)[:, None]  # noqa: E731
        assert np.max(np.abs(unit(tan) - unit(fd))) < 1e-4, x0
