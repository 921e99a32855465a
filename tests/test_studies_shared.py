"""Shared derivations of a study: one sympy derivation for the mode sets of one count, each with its own p."""

import casadi
import numpy as np
import pytest

from symflex.studies import runner
from symflex.studies.heckmann2010 import MODELS
from symflex.model import load_model
from symflex.studies.runner import RunSpec, Scenario, Variant, execute, run_all, specs_for, structure_key

SYSTEM = load_model(MODELS / "double_pendulum.toml")
SETS = ("pinned-free", "clamped-free", "free-free")


@pytest.fixture
def fresh(monkeypatch):
    """Empty per-process caches of the runner, so that derivations are counted from zero."""
    for name in ("_DATA", "_REGISTRATIONS", "_SHARED", "_MODELS"):
        monkeypatch.setattr(runner, name, {})
    monkeypatch.setattr(runner, "DERIVATIONS", runner.collections.Counter())


def _equations(model, p):
    """M, h and the energy as one function of (y, yd) at the parameters p."""
    f = casadi.Function("f", [model.y, model.yd, model.t, model.u, model.p], [model.M, model.h, model.energy])
    return lambda y, yd: [np.asarray(v, float) for v in f(y, yd, 0.3, np.zeros(model.nu), p)]


@pytest.mark.parametrize("n, stiffening", [(3, False), (4, True)])
def test_shared_derivation_gives_the_equations_of_separate_ones(fresh, n, stiffening):
    """M, h and E of each set from the shared derivation equal those of its own derivation (1e-12 relative)
    at random states, though the shared one carries the other sets' nonzero entries as parameters of value 0."""
    variants = [Variant("link1", bc, n, stiffening) for bc in SETS]
    rng = np.random.default_rng(14)
    for v in variants:
        shared, _, _, _, _, p_shared = runner.variant_model(SYSTEM, v, variants)
        own, _, _, _, _, p_own = runner.variant_model(SYSTEM, v)
        # the union has more parameters than this set's own derivation; its extra ones are 0 for this set
        assert shared.p.numel() > own.p.numel()
        extra = [i for i, name in enumerate(shared.parameter_names) if name not in own.parameter_names]
        assert extra and np.all(p_shared[extra] == 0.0)
        common = {name: k for k, name in enumerate(own.parameter_names)}
        assert all(p_shared[i] == p_own[common[name]] for i, name in enumerate(shared.parameter_names)
                   if name in common)
        a, b = _equations(shared, p_shared), _equations(own, p_own)
        for _ in range(4):
            y = rng.uniform(-1.0, 1.0, shared.ny) * np.r_[1.0, 1.0, 1e-2 * np.ones(n)]
            yd = rng.uniform(-3.0, 3.0, shared.ny)
            for x, ref in zip(a(y, yd), b(y, yd)):
                assert np.max(np.abs(x - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert runner.DERIVATIONS[structure_key(SYSTEM, variants[0])] == 1 + len(SETS)   # one shared, one per set


def test_stiffened_sets_of_one_count_run_on_one_derivation(fresh):
    """Three stiffened sets of n = 2 and one of n = 3 through run_all: two derivations, each run counting
    its own; the shared runs follow the separately derived ones (a wrong p would move them entirely)."""
    scenario = Scenario(t_end=0.2, n_out=21)
    variants = [Variant("link1", bc, 2, True) for bc in SETS] + [Variant("link1", "pinned-free", 3, True)]
    specs = specs_for(SYSTEM, variants, scenario)
    assert [len(s.shares) for s in specs] == [3, 3, 3, 1]
    rep = run_all(specs, None, jobs=1, progress=False)
    assert sum(runner.DERIVATIONS.values()) == 2
    assert sorted(rep.results[s.key()].derivations for s in specs) == [0, 0, 1, 1]
    for s in specs[:3]:
        alone = execute(RunSpec(SYSTEM, s.variant, scenario))
        got = rep.results[s.key()]
        assert not got.error and np.max(np.abs(got.eta)) > 1e-6
        assert np.max(np.abs(got.eta - alone.eta)) <= 1e-6 * np.max(np.abs(alone.eta))
        assert np.max(np.abs(got.R - alone.R)) <= 1e-8


def test_linear_runs_keep_their_own_derivation():
    """Linear runs share no derivation across sets: their tables stay those of separate derivations."""
    specs = specs_for(SYSTEM, [Variant("link1", bc, 2) for bc in SETS], Scenario(t_end=0.1))
    assert all(s.shares == () for s in specs)
    assert len({s.share_key() for s in specs}) == len(SETS)


def test_foreshortening_at_many_points_is_that_of_each_point():
    """The study's foreshortening field in one evaluation equals the equations' G(x) point by point, on both
    sides of an anchor inside the beam, and G(x) = int phi' phi'^T from the anchor (signed) is symmetric."""
    from symflex.flex.invariants import beam_fields
    from symflex.flex.stiffening import foreshortening_G, foreshortening_G_many
    ms = runner.variant_modeset(SYSTEM, Variant("link1", "pinned-free", 5))
    fields = lambda xs: beam_fields((ms,), xs)  # noqa: E731
    xs = np.linspace(0.0, 1.0, 21)
    for anchor in (0.0, 0.35):
        many = foreshortening_G_many(fields, anchor, xs)
        each = np.stack([foreshortening_G(fields, anchor, float(x)) for x in xs])
        assert np.max(np.abs(many - each)) <= 1e-14 * np.max(np.abs(each))
        assert np.allclose(many, many.transpose(0, 2, 1), rtol=0, atol=1e-15 * np.max(np.abs(each)))
        below = xs < anchor
        assert np.all(np.linalg.eigvalsh(many[~below]) >= -1e-12) and np.all(np.linalg.eigvalsh(many[below]) <= 1e-12)


def _fake(spec):
    """A cheap stand-in for a run (its eta depends on the set and the count)."""
    t = np.linspace(0.0, spec.scenario.t_end, 5)
    eta = np.outer(t, np.arange(1, spec.variant.n + 1)) * (1.0 + SETS.index(spec.variant.bc))
    return runner.RunResult(spec.variant, t, np.zeros((t.size, 3)), np.tile(np.eye(3), (t.size, 1, 1)), eta,
                            np.arange(1.0, spec.variant.n + 1), 1.0, {"derive": 0.0, "simulate": 0.0})


def _failing(spec):
    if spec.variant.bc == "free-free":
        raise RuntimeError("run failed: " + spec.variant.label)
    return _fake(spec)


def test_groups_in_two_workers_give_the_serial_results_run_by_run(tmp_path):
    """Stiffened groups as worker tasks: every run cached and counted once, the numbers of the serial
    backend; a run that fails in a worker's group stops the study with its error."""
    import io
    from symflex.studies.runner import Backend, RunCache
    specs = specs_for(SYSTEM, [Variant("link1", bc, n, True) for bc in SETS for n in (1, 2)], Scenario(t_end=0.1))
    assert len({s.share_key() for s in specs}) == 2 and all(len(s.shares) == 3 for s in specs)
    err = io.StringIO()
    par = run_all(specs, RunCache(tmp_path / "p"), jobs=2, backend=Backend.PROCESSES, execute_fn=_fake, progress=err)
    ser = run_all(specs, None, backend=Backend.SERIAL, execute_fn=_fake, progress=False)
    assert par.computed == 6 and len(list((tmp_path / "p").glob("*.npz"))) == 6 and "6/6" in err.getvalue()
    assert all(np.array_equal(par.results[k].eta, ser.results[k].eta) for k in ser.results)
    with pytest.raises(RuntimeError, match="run failed: free-free"):
        run_all(specs, RunCache(tmp_path / "f"), jobs=2, backend=Backend.PROCESSES, execute_fn=_failing, progress=False)


@pytest.mark.parametrize("model", ["slider_crank", "double_pendulum"])
def test_simulation_without_diagnostics_gives_the_same_coordinates(model):
    """diagnostics=False (the study runner's) skips only evaluations at the samples: y and yd bit for bit
    those of the full simulation (projected onto the slider crank's loop), the skipped ones NaN."""
    from symflex.build import build
    from symflex.simulate import initial_conditions, run_model
    system = load_model(MODELS / f"{model}.toml")
    cm = build(system, modes=2).model
    kw = dict(t_end=0.02, n_out=41, **initial_conditions(system, cm))
    full, _ = run_model(cm, system, **kw)
    lean, _ = run_model(cm, system, diagnostics=False, **kw)
    assert np.array_equal(full.y, lean.y) and np.array_equal(full.yd, lean.yd) and np.array_equal(full.t, lean.t)
    assert lean.projected == full.projected == (model == "slider_crank")
    assert np.all(np.isnan(lean.energy)) and np.all(np.isfinite(full.energy))
