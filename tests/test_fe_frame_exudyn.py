"""An FE space frame on a revolute joint in symflex and in Exudyn's ObjectFFRFreducedOrder.

``examples/fe_truss.toml`` (the space truss mast of ``examples/fe_truss/`` hung from a hinge, a
pendulum bob on a ball joint at its apex) against ``benchmarks/fe_frame.py``: Exudyn reads the same
``K.mtx``, ``M.mtx`` and nodes, computes its own modes with the same interface conditions (the two
hinge nodes fixed, the rigid rotation about their axis dropped) and integrates with
generalised-alpha. Checks: the same modes (frequencies, spans), the apex (the interface point where
the bob hangs) and the bob agree with symflex's to 1e-4 of the apex's deflection peak, Exudyn
converging to symflex's answer at its second order; symflex's undamped run conserves energy (< 1e-8).
Skipped only when Exudyn (the ``bench`` extra) is not installed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("exudyn", reason="exudyn is not installed (the bench extra: pip install -e '.[bench]')")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "examples"))

import fe_frame  # noqa: E402  (benchmarks/fe_frame.py)

from symflex.flex.structure import load_structure  # noqa: E402
from symflex.model import load_model  # noqa: E402
from symflex.pipeline import fe_modes  # noqa: E402


@pytest.fixture(scope="module")
def system():
    return load_model(fe_frame.MODEL)


@pytest.fixture(scope="module")
def sym(system):
    return fe_frame.symflex_truss(system)


def test_example_files_are_the_generator_s_free_truss(tmp_path):
    """examples/fe_truss/ is what make_fe_truss.py writes; the truss is free with no mechanism (exactly six
    zero eigenvalues of M^-1/2 K M^-1/2), so the hinge's two fixed nodes leave exactly one rigid mode."""
    import make_fe_truss

    fresh = load_structure(make_fe_truss.write(tmp_path / "truss"))
    shipped = load_structure(ROOT / "examples" / "fe_truss" / "structure.json")
    assert abs(fresh.K - shipped.K).max() <= 1e-12 * abs(shipped.K).max()
    assert abs(fresh.M - shipped.M).max() <= 1e-12 * abs(shipped.M).max()
    d = 1 / np.sqrt(shipped.M.diagonal())
    lam = np.linalg.eigvalsh(d[:, None] * shipped.K.toarray() * d[None, :])
    assert np.sum(lam < 1e-10 * lam.max()) == 6 and lam[6] > 1e-4 * lam.max()


def test_both_tools_use_the_same_modes(system):
    """Exudyn's eigenmodes with the hinge nodes fixed equal symflex's modes with the rule's conditions:
    frequencies to 1e-10 (measured 8e-14), and each Exudyn mode lies in symflex's span (residual of its
    M-projection < 1e-8); the dropped Exudyn vector is the rigid rotation (omega < 1e-5 of the first)."""
    from exudyn.FEM import FEMinterface

    mast = system.body("mast")
    coords, K, M, sets = fe_frame.read_structure_files(Path(mast.structure))
    fem = FEMinterface()
    fem.nodes = {"Position": coords}
    fem.massMatrix, fem.stiffnessMatrix = M, K
    Psi, omega_e, omega_rigid = fe_frame.exudyn_modes(fem, sets["hinge"], mast.modes.count)

    from symflex.boundary import choose
    from symflex.topology import analyse

    topology = analyse(system)
    sm = fe_modes(system, mast, choose(system, topology).body("mast"))
    assert sm.frame == "partial_buckens"
    np.testing.assert_allclose(omega_e, sm.omega, rtol=1e-10)
    assert omega_rigid < 1e-5
    st = sm.structure
    rows = np.array([3 * st.node_index(n) + c for n, c in zip(st.dof_node, st.dof_comp)])
    V = np.zeros_like(Psi)
    V[rows] = sm.vectors                             # symflex's vectors in Exudyn's node-major order
    proj = V @ (V.T @ (M @ Psi))                     # both M-orthonormal
    assert np.abs(proj - Psi).max() < 1e-8 * np.abs(Psi).max()


def test_apex_and_bob_agree_with_exudyn_and_energy_is_conserved(system, sym):
    """Exudyn at 12800 and 25600 steps: its apex error against symflex falls by 4 per halving (3.5..4.5:
    second order, converging to symflex's answer; measured 4.0), and the Richardson extrapolation of
    the pair agrees with symflex to 1e-4 of the apex's deflection peak (measured 2.5e-7 at a peak of
    0.13 mm; the bob 1.8e-8). symflex's undamped run: energy drift < 1e-8 (measured 2.4e-13)."""
    assert sym["energy_drift_rel"] < 1e-8
    assert np.abs(sym["hinge"]).max() < 1e-10                  # the hinge interface stays on the axis (the origin)
    peak = np.linalg.norm(sym["deflection"], axis=1).max()
    assert peak > 1e-5                               # the mast does deflect: the error is measured against that
    runs = [fe_frame.exudyn_truss(system, n) for n in (12800, 25600)]
    rows = fe_frame.compare(sym, runs)
    coarse, fine, extrapolated = rows
    assert extrapolated["richardson"] and not fine["richardson"]
    assert 3.5 < coarse["tip_err_rel"] / fine["tip_err_rel"] < 4.5
    assert extrapolated["tip_err_rel"] < 1e-4
    assert extrapolated["bob_err_rel"] < 1e-4


@pytest.mark.slow
def test_apex_agrees_with_exudyn_without_extrapolation(system, sym):
    """Exudyn's plain run at 51200 steps (about 3 s): apex and bob within 1e-4 of the apex's deflection
    peak of symflex's (measured 2.9e-5, 1.3e-5)."""
    row = fe_frame.compare(sym, [fe_frame.exudyn_truss(system, 51200)])[0]
    assert row["tip_err_rel"] < 1e-4
    assert row["bob_err_rel"] < 1e-4
