"""IDAS on the compiled DAE gives the trajectory of the virtual-machine run."""

import numpy as np

from symflex.model import load_model
from symflex.simulate import simulate, summary
from symflex.build import with_modes
from symflex.simulate.from_system import initial_conditions, simulate_system


def test_compiled_dae_matches_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("SYMFLEX_CACHE", str(tmp_path))
    system = with_modes(load_model("examples/slider_crank.toml"), 2)
    model = simulate_system(system, t_end=1e-4, n_out=2).model
    kw = initial_conditions(system, model)
    t_end = 2 * np.pi / 150.0
    vm = simulate(model, t_end, n_out=101, **kw)
    cc = simulate(model, t_end, n_out=101, compiled=True, **kw)
    assert list(tmp_path.glob("*/*.so")), "no library was compiled"
    assert np.abs(vm.y - cc.y).max() < 1e-7            # both at reltol 1e-8: same solution
    assert summary(cc)["max_constraint_residual"] < 1e-9
    again = simulate(model, t_end, n_out=101, compiled=True, **kw)   # reuses the cached library
    assert len(list(tmp_path.glob("*/*.so"))) == 1
    assert np.array_equal(again.y, cc.y)
