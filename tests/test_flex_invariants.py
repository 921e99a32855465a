"""Modal invariants: rigid part, modal mass from P, analytic vs FE, persistence."""

import numpy as np
import pytest

from symflex.errors import ModeError
from symflex.flex.enums import DeformationKind as K
from symflex.flex.invariants import BodyData, invariants_from_beam, modal_damping
from symflex.flex.modes import modes_for_bc
from symflex.flex.section import Section

SEC = Section.uniform(rhoA=2.0, EI=3.0, EA=40.0, GJ=1.5, rhoIp=0.05)
L = 1.5
M_TOT = SEC.rhoA * L


def spatial_sets(fem=None):
    return [modes_for_bc(L, SEC, "clamped-free", 4, fem=fem),
            modes_for_bc(L, SEC, "clamped-free", 3, kind=K.BENDING_Z, fem=fem),
            modes_for_bc(L, SEC, "fixed-free", 2, kind=K.AXIAL, fem=fem),
            modes_for_bc(L, SEC, "fixed-free", 2, kind=K.TORSION, fem=fem)]


def test_rigid_part_matches_beam_values():
    inv = invariants_from_beam(spatial_sets(), {"tip": L})
    assert inv.mass == pytest.approx(M_TOT, rel=1e-14)
    np.testing.assert_allclose(inv.F[:, 0], [M_TOT * L / 2, 0, 0], atol=1e-14)
    P00 = inv.P[:, :, 0, 0]
    assert P00[0, 0] == pytest.approx(M_TOT * L**2 / 3, rel=1e-13)
    assert np.abs(P00[1:, 1:]).max() < 1e-15
    assert inv.quadrature_error < 1e-12


def test_modal_mass_from_P_is_identity():
    inv = invariants_from_beam(spatial_sets(), {})
    n = inv.n
    Me_P = np.einsum("iikl->kl", inv.P[:, :, 1:, 1:]) + inv.J_rot[3:, 3:]
    np.testing.assert_allclose(Me_P, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(inv.Me, np.eye(n), atol=1e-12)
    # torsion modes get their modal mass from the section inertia only
    np.testing.assert_allclose(np.einsum("iikl->kl", inv.P[:, :, -2:, -2:]), 0, atol=1e-15)
    np.testing.assert_allclose(inv.J_rot[0, 0], SEC.rhoIp * L, rtol=1e-13)


def test_node_shapes_follow_sign_conventions():
    bz = modes_for_bc(L, SEC, "clamped-free", 2, kind=K.BENDING_Z)
    inv = invariants_from_beam(bz, {"tip": L})
    tip = inv.nodes["tip"]
    np.testing.assert_allclose(tip.c, [L, 0, 0])
    np.testing.assert_allclose(tip.Phi[2], bz.shapes([L])[:, 0])
    np.testing.assert_allclose(tip.Psi[1], -bz.shapes([L], 1)[:, 0])  # theta_y = -u_z'
    by = invariants_from_beam(modes_for_bc(L, SEC, "clamped-free", 2), {"tip": L}).nodes["tip"]
    np.testing.assert_allclose(by.Psi[2], modes_for_bc(L, SEC, "clamped-free", 2).shapes([L], 1)[:, 0])


def test_analytic_and_fe_invariants_agree_as_mesh_refines():
    ana = invariants_from_beam(spatial_sets(), {"tip": L})
    errs = []
    for ne in (8, 16, 32):
        fe = invariants_from_beam(spatial_sets(ne), {"tip": L})
        errs.append(max(np.abs(fe.F - ana.F).max(), np.abs(fe.P - ana.P).max(),
                        np.abs(fe.nodes["tip"].Phi - ana.nodes["tip"].Phi).max()))
    # linear axial/torsion shapes converge as h^2 (the Hermite bending ones faster)
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 1.8) and errs[2] < 1e-3 * np.abs(ana.P).max()
    # the first moments are non-trivial in a tangent frame (guards the comparison)
    assert np.abs(ana.F[1, 1:5]).min() > 1e-3


def test_save_load_roundtrip(tmp_path):
    inv = invariants_from_beam(spatial_sets(), {"root": 0.0, "tip": L}, damping_ratio=0.02)
    for suffix in (".npz", ".json"):
        path = inv.save(tmp_path / f"beam{suffix}")
        back = BodyData.load(path)
        for name in ("F", "P", "Me", "Ke", "De", "omega", "J_rot"):
            np.testing.assert_allclose(getattr(back, name), getattr(inv, name), rtol=1e-15, atol=0)
        assert back.mass == inv.mass and back.frame == inv.frame
        np.testing.assert_allclose(back.nodes["tip"].Psi, inv.nodes["tip"].Psi)
    with pytest.raises(ModeError):
        inv.save(tmp_path / "beam.txt")
    assert not list(tmp_path.glob("*.tmp"))


def test_damping():
    inv = invariants_from_beam(modes_for_bc(L, SEC, "pinned-free", 3), {}, damping_ratio=0.05)
    np.testing.assert_allclose(inv.De, np.diag(2 * 0.05 * inv.omega), atol=1e-10)
    D = modal_damping(np.eye(2), np.diag([4.0, 9.0]), rayleigh=(0.1, 0.01))
    np.testing.assert_allclose(D, np.diag([0.14, 0.19]))
    with pytest.raises(ModeError):
        modal_damping(np.eye(2), np.eye(2))


def test_rigid_body_constructor():
    J_C = np.diag([0.1, 0.4, 0.5])
    d = np.array([0.5, 0.1, 0.0])
    r = BodyData.rigid(2.0, d, J_C, {"a": [0, 0, 0], "b": [1, 0, 0]})
    assert r.n == 0 and r.F.shape == (3, 1)
    np.testing.assert_allclose(r.F[:, 0], 2.0 * d)
    J_o = J_C + 2.0 * (d @ d * np.eye(3) - np.outer(d, d))
    np.testing.assert_allclose(r.P[:, :, 0, 0], 0.5 * np.trace(J_o) * np.eye(3) - J_o)
    np.testing.assert_allclose(r.inertia_origin, J_o)
    # a uniform rod on the x axis: P00_xx = m L^2 / 3
    rod = BodyData.rigid(M_TOT, [L / 2, 0, 0], np.diag([0, M_TOT * L**2 / 12] * 1 + [M_TOT * L**2 / 12]), {})
    beam = invariants_from_beam(modes_for_bc(L, SEC, "free-free", 1), {})
    np.testing.assert_allclose(rod.P[:, :, 0, 0], beam.P[:, :, 0, 0], atol=1e-13)
    with pytest.raises(ModeError):
        BodyData.rigid(-1.0, d, J_C, {})


def test_point_outside_beam():
    with pytest.raises(ModeError, match="outside"):
        invariants_from_beam(modes_for_bc(L, SEC, "pinned-free", 2), {"p": 2 * L})
