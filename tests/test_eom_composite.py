"""The composite-body assembly equals the per-body projection, and its mass matrix grows as N^2."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from symflex.eom import derive
from symflex.eom.derive import Assembly, DeriveOptions
from symflex.model import System, load_model
from symflex.numeric.model import casadi_model, model_functions

ROOT = Path(__file__).resolve().parents[1]

sys.path.insert(0, str(ROOT / "benchmarks"))
from chain import flexible_chain as chain  # noqa: E402  (the benchmarks' chain: one model for both)


def functions(system: System, assembly: Assembly):
    eom = derive(system, options=DeriveOptions(assembly=assembly))
    fns = model_functions(casadi_model(eom))
    return eom, fns[0], fns[1]


def assert_same_equations(system: System, states: int = 4) -> None:
    """M and h of both assemblies at random states, relative to their largest entry."""
    eom_p, M_p, h_p = functions(system, Assembly.PROJECTION)
    eom_c, M_c, h_c = functions(system, Assembly.COMPOSITE)
    assert eom_p.p == eom_c.p
    rng = np.random.default_rng(7)
    for _ in range(states):
        y, yd, t = rng.normal(size=eom_p.ny), rng.normal(size=eom_p.ny), float(rng.uniform())
        u = np.zeros(0)   # no inputs: the empty u after t
        Mp, Mc = np.array(M_p(y, t, u, eom_p.p_values)), np.array(M_c(y, t, u, eom_c.p_values))
        hp, hc = np.array(h_p(y, yd, t, u, eom_p.p_values)), np.array(h_c(y, yd, t, u, eom_c.p_values))
        assert np.abs(Mc - Mp).max() <= 1e-10 * np.abs(Mp).max()
        assert np.abs(hc - hp).max() <= 1e-10 * np.abs(hp).max()


def test_composite_is_the_default_below_the_recursive_threshold():
    """``Assembly.AUTO`` (the default) is the composite assembly on the examples' small trees."""
    assert DeriveOptions().assembly is Assembly.AUTO
    eom = derive(load_model(ROOT / "examples" / "branched_tree.toml"))
    assert eom.options.assembly is Assembly.COMPOSITE


@pytest.mark.parametrize("model", ["branched_tree", "slider_crank", "spatial_beam"])
def test_example_models_agree(model):
    assert_same_equations(load_model(ROOT / "examples" / f"{model}.toml"))


def test_branched_tree_has_rigid_and_flexible_bodies():
    system = load_model(ROOT / "examples" / "branched_tree.toml")
    eom = derive(system)
    assert eom.eta_slices and len(eom.eta_slices) < len(system.bodies) - 1


def test_chain_of_four_flexible_beams_agrees():
    assert_same_equations(chain(4, 3))


def test_stiffened_chain_agrees():
    assert_same_equations(chain(2, 2, stiffening=True))


def test_mass_matrix_grows_at_most_quadratically():
    """CasADi node count of M on chains of N = 2, 4, 8 beams with 2 modes: fitted exponent <= 2.2."""
    N = np.array([2, 4, 8])
    nodes = []
    for n_bodies in N:
        eom = derive(chain(int(n_bodies), 2), options=DeriveOptions(assembly=Assembly.COMPOSITE))
        nodes.append(model_functions(casadi_model(eom))[0].n_nodes())
    exponent = np.polyfit(np.log(N), np.log(nodes), 1)[0]
    assert exponent <= 2.2, (nodes, exponent)
