"""The recursive assembly (per-body templates called from CasADi) against the composite one and Kane's method.

The composite assembly (sympy ``M``, ``h``) is the reference: both must give
the same ``M``, ``h`` and energy at random states. Independently of it, the
rigid chain is compared with Kane's method of ``sympy.physics.mechanics``, and
a simulated flexible chain must conserve its energy.
"""

from __future__ import annotations

import sys

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from symflex.build import build
from symflex.eom import derive
from symflex.eom.derive import RECURSIVE_FROM_BODIES, Assembly, DeriveOptions
from symflex.errors import ModelError
from symflex.model import Input, InputKind, System, load_model
from symflex.numeric.codegen import generate_c
from symflex.numeric.model import casadi_model, model_functions
from symflex.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
RECURSIVE = DeriveOptions(assembly=Assembly.RECURSIVE)
COMPOSITE = DeriveOptions(assembly=Assembly.COMPOSITE)

sys.path.insert(0, str(ROOT / "benchmarks"))
from chain import flexible_chain as chain  # noqa: E402  (the benchmarks' chain: one model for both)


def functions(system: System, options: DeriveOptions):
    eom = derive(system, options=options)
    return eom, model_functions(casadi_model(eom))


def max_differences(system: System, states: int = 4, seed: int = 3) -> tuple[float, float, float]:
    """Largest relative differences of M, h, E between both assemblies over random states."""
    eom_c, (M_c, h_c, E_c) = functions(system, COMPOSITE)
    eom_r, (M_r, h_r, E_r) = functions(system, RECURSIVE)
    assert eom_r.recursive is not None and eom_c.recursive is None
    assert eom_r.p == eom_c.p and eom_r.coordinate_names == eom_c.coordinate_names
    p = eom_c.p_values
    rng = np.random.default_rng(seed)
    dM = dh = dE = 0.0
    for _ in range(states):
        y, yd, t = rng.normal(size=eom_c.ny), rng.normal(size=eom_c.ny), float(rng.uniform())
        Mc, Mr = np.array(M_c(y, t, [], p)), np.array(M_r(y, t, [], p))
        hc, hr = np.array(h_c(y, yd, t, [], p)), np.array(h_r(y, yd, t, [], p))
        Ec, Er = float(E_c(y, yd, t, [], p)), float(E_r(y, yd, t, [], p))
        dM = max(dM, np.abs(Mr - Mc).max() / np.abs(Mc).max())
        dh = max(dh, np.abs(hr - hc).max() / np.abs(hc).max())
        dE = max(dE, abs(Er - Ec) / abs(Ec))
    return dM, dh, dE


def test_chain_of_three_flexible_beams_agrees_with_the_composite_form():
    assert max(max_differences(chain(3, 4))) <= 1e-12


@pytest.mark.parametrize("model", ["branched_tree", "spatial_beam", "double_pendulum"])
def test_example_trees_agree_with_the_composite_form(model):
    """Rigid and flexible bodies in a tree, spatial joints, beams bending in two planes."""
    assert max(max_differences(load_model(ROOT / "examples" / f"{model}.toml"), states=3)) <= 1e-12


def test_fe_body_on_a_ball_joint_agrees_with_the_composite_form():
    system = dataclasses.replace(load_model(ROOT / "examples" / "fe_tower.toml"), output_points=())
    assert max(max_differences(system, states=2)) <= 1e-12


def test_rigid_chain_against_kane():
    """M and h of the rigid 4-link pendulum against Kane's method (sympy.physics.mechanics): the
    benchmarks' peer model, :func:`derivation.kane_pendulum`."""
    import sympy as sm

    from derivation import kane_pendulum

    N = 4
    kane, q, u, constants = kane_pendulum(N)
    qs, us = sm.symbols(f"q0:{N}"), sm.symbols(f"u0:{N}")
    # the chain's bars: 2.7 kg/m over 1 m, gravity 9.81 m/s^2 (benchmarks/chain.py)
    subs = dict(zip(q, qs)) | dict(zip(u, us)) | dict(zip(constants, (2.7, 1.0, 9.81)))
    M_k = sm.lambdify([qs], kane.mass_matrix.subs(subs))
    f_k = sm.lambdify([qs, us], kane.forcing.subs(subs))
    with pytest.warns(Warning):   # every link a rigid bar: the rule says so
        eom, (M_r, h_r, _) = functions(chain(N, 0), RECURSIVE)
    rng = np.random.default_rng(11)
    for _ in range(3):
        y, yd = rng.normal(size=N), rng.normal(size=N)
        Mk, fk = np.array(M_k(y), float), np.array(f_k(y, yd), float).ravel()
        assert np.abs(np.array(M_r(y, 0.0, [], eom.p_values)) - Mk).max() <= 1e-12 * np.abs(Mk).max()
        assert np.abs(np.array(h_r(y, yd, 0.0, [], eom.p_values)).ravel() - fk).max() <= 1e-12 * np.abs(fk).max()


def test_templates_are_shared_by_equal_links():
    """A chain of equal links: one template for the link on the ground, one for all the others."""
    eom = derive(chain(6, 2), options=RECURSIVE)
    assert len(eom.recursive.templates) == 2
    assert [c.template for c in eom.recursive.calls] == [0, 1, 1, 1, 1, 1]


def test_generated_code_grows_linearly(tmp_path):
    """C of the recursive M, h, energy: twice the links, at most about twice the source (composite: ~4x)."""
    size = {}
    for N in (4, 8):
        built = build(chain(N, 2), options=RECURSIVE)
        size[N] = len(generate_c(model_functions(built.model), tmp_path / f"c{N}", name=f"c{N}").c_path.read_bytes())
    assert size[8] <= 2.3 * size[4]


def test_flexible_chain_conserves_energy():
    """The recursive model simulated (IDAS on CasADi's VM) keeps T + V to the integrator's tolerance."""
    built = build(chain(4, 2), options=RECURSIVE)
    y0 = np.zeros(built.model.ny)
    y0[:4] = (0.6, -0.3, 0.2, 0.1)
    traj = simulate(built.model, 0.3, y0=y0, n_out=31, reltol=1e-10, abstol=1e-10)
    assert traj.energy_drift_rel is not None and traj.energy_drift_rel <= 1e-7
    assert np.ptp(traj.y[:, 0]) > 0.05   # it moved


def test_simulation_follows_the_composite_form():
    """IDAS on both models of the same chain: the trajectories agree to the integrator's tolerance."""
    runs = []
    for options in (RECURSIVE, COMPOSITE):
        model = build(chain(4, 1), options=options).model
        y0 = np.zeros(model.ny)
        y0[:4] = (0.6, -0.3, 0.2, 0.1)
        runs.append(simulate(model, 0.2, y0=y0, n_out=11, reltol=1e-10, abstol=1e-10).y)
    assert np.abs(runs[0] - runs[1]).max() <= 1e-7
    assert np.abs(runs[0][-1] - runs[0][0]).max() > 0.05


def test_auto_picks_by_size_and_coverage():
    small, large = chain(RECURSIVE_FROM_BODIES - 1, 1), chain(RECURSIVE_FROM_BODIES, 1)
    assert derive(small).options.assembly is Assembly.COMPOSITE
    assert derive(large).options.assembly is Assembly.RECURSIVE
    looped = load_model(ROOT / "examples" / "two_loop.toml")   # five bodies, but closed loops and drivers
    assert derive(looped).options.assembly is Assembly.COMPOSITE
    # Inputs enter h as generalised forces the templates do not carry: a large chain with one stays composite,
    # and its exported functions still take u after t.
    driven = dataclasses.replace(large, inputs=(Input(name="tau", kind=InputKind.JOINT, joint="j1"),))
    eom = derive(driven)
    assert eom.options.assembly is Assembly.COMPOSITE and eom.u.shape == (1, 1)
    with pytest.raises(ModelError, match="inputs"):
        derive(driven, options=RECURSIVE)
    M_fn = model_functions(casadi_model(derive(large)))[0]
    assert M_fn.name_in() == ["y", "t", "u", "p"] and M_fn.size1_in(2) == 0


def test_recursive_on_what_it_does_not_cover_is_refused():
    with pytest.raises(ModelError, match="closed loops") as err:
        derive(load_model(ROOT / "examples" / "slider_crank.toml"), options=RECURSIVE)
    assert "composite" in err.value.fix


def test_sympy_consumers_of_a_recursive_derivation_are_told_why():
    eom = derive(chain(2, 1), options=RECURSIVE)
    assert eom.M is None and eom.h is None
    with pytest.raises(ModelError, match="no sympy"):
        eom.latex()
    with pytest.raises(ModelError, match="no sympy"):
        _ = eom.energy
