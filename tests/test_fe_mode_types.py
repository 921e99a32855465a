"""Mode types (``[bodies.modes] method``) for beams and FE bodies: Craig-Bampton sets and eigenmodes
plus static (attachment) modes, checked against direct static solutions, the analytic beam, and each
other; their convergence on the double pendulum's loaded free interface (slow)."""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest
import scipy.linalg as sla

from symflex.boundary import choose
from symflex.flex.modes import modes_for_bc
from symflex.flex.section import Section
from symflex.flex.structure import load_structure
from symflex.model import FEModes, ModeMethod, load_model
from symflex.pipeline import beam_mode_sets, fe_modes

from fe_common import LINK1, ROD, ROOT, beam_structure, with_fe_body


def _system(tmp_path, example, body, data, method, count=3, extra=""):
    structure = beam_structure(tmp_path, **data)
    path = tmp_path / "m.toml"
    path.write_text(with_fe_body(example, body, structure, count=count, extra=f'method = "{method}"\n{extra}'))
    return load_model(path), structure


def _residual(u, V, M):
    """Relative part of ``u`` outside span(V) (M-orthogonal projection)."""
    c = np.linalg.lstsq(V.T @ (M @ V), V.T @ (M @ u), rcond=None)[0]
    return np.sqrt((u - V @ c) @ (M @ (u - V @ c)) / (u @ (M @ u)))


def test_craig_bampton_set_contains_the_analytic_end_moment_deflection(tmp_path):
    """Slider crank rod (loop rule: pinned-pinned, no rigid mode): the Craig-Bampton set's constraint
    modes are the static shapes of the free interface directions (r_z at both pins), so it carries the
    analytic deflection under an end moment, w = M0 x (x^2 - L^2) / (6 EI L), to round-off; the same
    number of eigenmodes does not (1e-3 off)."""
    system, structure = _system(tmp_path, "slider_crank.toml", "rod", ROD, "craig-bampton", count=3)
    b = choose(system).body("rod")
    sm = fe_modes(system, system.body("rod"), b)
    assert sm.n == 5 and sm.method == "craig-bampton"        # 3 fixed-interface + r_z at A and B
    assert sm.verify_frame()["held"] < 1e-13
    st = load_structure(structure)
    L, EI = ROD["length"], ROD["section"].EIz
    x = st.coords[st.dof_node - 1, 0]
    u = np.zeros(st.n_dof)
    u[st.dof_comp == 1] = (x * (x ** 2 - L ** 2) / (6 * EI * L))[st.dof_comp == 1]
    u[st.dof_comp == 5] = ((3 * x ** 2 - L ** 2) / (6 * EI * L))[st.dof_comp == 5]
    M = st.M.toarray()
    assert _residual(u, sm.vectors, M) < 1e-9
    eig = fe_modes(system, dataclasses.replace(system.body("rod"), modes=FEModes(count=5)), b)
    assert _residual(u, eig.vectors, M) > 1e-3
    # Ritz eigenvectors of the set: M-orthonormal, K diagonal, frequencies above the eigenmodes'
    np.testing.assert_allclose(sm.vectors.T @ (M @ sm.vectors), np.eye(5), atol=1e-12)
    K = sm.vectors.T @ (st.K @ sm.vectors)
    np.testing.assert_allclose(K, np.diag(sm.omega ** 2), atol=1e-9 * sm.omega.max() ** 2)
    assert np.all(sm.omega >= eig.omega * (1 - 1e-12))


def test_attachment_modes_carry_the_static_elbow_load(tmp_path):
    """Double pendulum link (tree rule: pinned at A, free elbow B with a joint): eigen+static adds the
    attachment modes of the loads the elbow transmits (u_x, u_y). Their span holds the static response
    to a unit transverse force at B with inertia relief about the pin, solved here directly from K, M
    (pin DOF removed, the rigid rotation u_y = x, r_z = 1), to round-off; plain eigenmodes do not."""
    system, structure = _system(tmp_path, "double_pendulum.toml", "link1", LINK1, "eigen+static", count=3)
    sm = fe_modes(system, system.body("link1"), choose(system).body("link1"))
    assert sm.n == 5                                            # 3 eigenmodes + u_x, u_y at the elbow
    st = load_structure(structure)
    K, M = st.K.toarray(), st.M.toarray()
    free = np.nonzero(~((st.dof_node == 1) & (st.dof_comp < 2)))[0]
    Kf, Mf = K[np.ix_(free, free)], M[np.ix_(free, free)]
    x = st.coords[st.dof_node[free] - 1, 0]
    r = np.where(st.dof_comp[free] == 1, x, 0.0) + np.where(st.dof_comp[free] == 5, 1.0, 0.0)
    f = np.zeros(len(free))
    f[np.nonzero((st.dof_node[free] == 25) & (st.dof_comp[free] == 1))[0]] = 1.0
    rel = f - Mf @ r * (r @ f) / (r @ Mf @ r)
    A = np.block([[Kf, (Mf @ r)[:, None]], [(Mf @ r)[None, :], np.zeros((1, 1))]])
    u = np.zeros(st.n_dof)
    u[free] = sla.solve(A, np.concatenate([rel, [0.0]]))[:-1]
    assert _residual(u, sm.vectors, M) < 1e-9
    eig = fe_modes(system, dataclasses.replace(system.body("link1"), modes=FEModes(count=5)),
                   choose(system).body("link1"))
    assert _residual(u, eig.vectors, M) > 1e-3
    assert sm.verify_frame()["rigid"] < 1e-12                  # still mass-orthogonal to the pin rotation


@pytest.mark.parametrize("method", ["craig-bampton", "eigen+static"])
def test_beam_method_equals_the_fe_body_method(tmp_path, method):
    """The same set two ways: a beam (``type = "beam"``, ``method``, 24 elements, the kind's DOF of the
    line mesh) and the FE body of the same beam (``type = "fe"``, in-plane DOF, RBE2 points, the rule's
    held rows): equal frequencies (1e-9) and node shapes at the elbow (1e-8, up to sign)."""
    fe_sys, _ = _system(tmp_path, "double_pendulum.toml", "link1", LINK1, method, count=3)
    sm = fe_modes(fe_sys, fe_sys.body("link1"), choose(fe_sys).body("link1"))
    beam_sys = load_model(ROOT / "examples" / "double_pendulum.toml")
    link = beam_sys.body("link1")
    link = dataclasses.replace(link, modes=dataclasses.replace(link.modes, method=method, fem_elements=24,
                                                                counts=((link.modes.counts[0][0], 3),)))
    beam_sys = dataclasses.replace(beam_sys, bodies=tuple(link if b.name == "link1" else b for b in beam_sys.bodies))
    (ms,) = beam_mode_sets(link, choose(beam_sys), beam_sys)
    # the beam set is bending only: compare the FE body's bending vectors (the axial static mode is extra)
    bending = sm.omega < 5000.0
    np.testing.assert_allclose(ms.omega, sm.omega[bending], rtol=1e-9)
    beam_tip = ms.fields(np.array([1.0]))[0][:, 1, 0]
    fe_tip = sm.master_shapes["B"][0][1][bending]
    np.testing.assert_allclose(np.abs(beam_tip), np.abs(fe_tip), rtol=1e-8)
    assert ms.source == method


def test_method_and_static_points_in_the_model_file(tmp_path):
    system, _ = _system(tmp_path, "double_pendulum.toml", "link1", LINK1, "eigen+static", count=2,
                        extra='static_points = ["M"]')
    body = system.body("link1")
    assert body.modes.method is ModeMethod.EIGEN_STATIC and body.modes.static_points == ("M",)
    sm = fe_modes(system, body, choose(system).body("link1"))
    assert sm.n == 2 + 2        # M has no joint: unit forces along x and y (a planar structure has no z)
    text = (ROOT / "examples" / "double_pendulum.toml").read_text().replace(
        "bending_y = 3", 'bending_y = 2\nmethod = "craig-bampton"\nfem_elements = 12')
    (tmp_path / "beam.toml").write_text(text)
    beam = load_model(tmp_path / "beam.toml").body("link1")
    assert beam.modes.method is ModeMethod.CRAIG_BAMPTON
    with pytest.raises(Exception, match="unknown mode method 'modal'"):
        (tmp_path / "bad.toml").write_text(text.replace('"craig-bampton"', '"modal"'))
        load_model(tmp_path / "bad.toml")


def test_ritz_sets_of_a_beam_against_the_analytic_beam():
    """Eigen+static on a pinned-free beam with a unit tip force: the first three Ritz frequencies are
    the analytic pinned-free ones (the eigenmodes are in the set; 24 elements: 3e-5), the added one lies
    above the analytic fourth (a Rayleigh-Ritz bound); the Craig-Bampton frequencies bound the analytic
    ones from above too."""
    sec = Section(rhoA=2.7, EIz=50.0)
    es = modes_for_bc(1.0, sec, "pinned-free", 3, fem=24, method="eigen+static", loads=((1.0, 0),))
    exact = modes_for_bc(1.0, sec, "pinned-free", 4)
    np.testing.assert_allclose(es.omega[:3], exact.omega[:3], rtol=3e-5)
    assert es.n == 4 and es.omega[3] > exact.omega[3]
    cb = modes_for_bc(1.0, sec, "pinned-free", 3, fem=24, method="craig-bampton", interfaces=(0.0, 1.0))
    assert cb.n == 5 and np.all(cb.omega[:4] >= exact.omega[:4] * (1 - 1e-9))   # Rayleigh-Ritz bounds


def _example():
    spec = importlib.util.spec_from_file_location("fe_mode_types", ROOT / "examples" / "fe_mode_types.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_craig_bampton_and_eigen_static_converge_faster_on_the_loaded_elbow(tmp_path):
    """examples/fe_mode_types.py: against the 16-eigenmode reference (its own error 1.6e-5), with 6 and
    7 modal coordinates eigen+static and Craig-Bampton are closer than the rule's eigenmodes, and their
    error falls faster from 5 to 7 coordinates; the clamped-free override does not converge (the
    linear model's known drift in the tangent frame, docs/studies.md)."""
    err = _example().table(ns=(5, 6, 7), folder=tmp_path)
    for n in (6, 7):
        assert err[("eigen+static", n)] < err[("eigen (rule)", n)] / 3
        assert err[("craig-bampton", n)] < err[("eigen (rule)", n)]
    rule_rate = err[("eigen (rule)", 5)] / err[("eigen (rule)", 7)]
    for name in ("eigen+static", "craig-bampton"):
        assert err[(name, 5)] / err[(name, 7)] > 2 * rule_rate
    assert err[("eigen (clamped)", 7)] > 10 * err[("eigen (rule)", 7)]


def test_static_modes_only_pinned_free_tip_load_against_the_analytic_deflection():
    """Eigen+static with no eigenmode (n = 0, one unit tip force): the one mode is the static deflection
    of the pinned-free beam under the tip force with inertia relief about the pin, solved analytically:
    :math:`EI w'''' = -3 F x / L^2` (the d'Alembert load of the rotation the force would cause),
    :math:`w(0) = w''(0) = w''(L) = 0`, :math:`EI w'''(L) = -F`, the free rotation fixed by
    :math:`\\int \\rho A\\, x\\, w\\, dx = 0`. Its frequency is the Rayleigh quotient of that shape. (A
    set of 0 eigenmodes used to raise IndexError.)"""
    import sympy as sp
    L, EI, rhoA = 1.2, 50.0, 2.7
    X = sp.Symbol("x")
    c = sp.symbols("c0:6")
    w = sum(ci * X ** i for i, ci in enumerate(c))
    eqs = [sp.expand(EI * sp.diff(w, X, 4) + 3 * X / L ** 2).coeff(X, k) for k in (0, 1)]
    eqs += [w.subs(X, 0), sp.diff(w, X, 2).subs(X, 0), sp.diff(w, X, 2).subs(X, L),
            EI * sp.diff(w, X, 3).subs(X, L) + 1, sp.integrate(rhoA * X * w, (X, 0, L))]
    w = w.subs(sp.solve(eqs, c))
    wf = sp.lambdify(X, w)
    norm = float(sp.sqrt(sp.integrate(rhoA * w ** 2, (X, 0, L))))
    omega = np.sqrt(float(sp.integrate(EI * sp.diff(w, X, 2) ** 2, (X, 0, L))) / norm ** 2)
    ms = modes_for_bc(L, Section(rhoA=rhoA, EIz=EI), "pinned-free", 0, fem=24, method="eigen+static",
                      loads=((L, 0),))
    assert ms.n == 1
    x = np.linspace(0.0, L, 37)
    phi = ms.fields(x)[0][0, 1]                               # the bending_y displacement of the mode
    exact = wf(x) / norm
    phi *= np.sign(phi[-1] * exact[-1])
    np.testing.assert_allclose(phi, exact, atol=1e-6 * np.abs(exact).max())
    assert ms.omega[0] == pytest.approx(omega, rel=1e-6)


def test_a_beam_kind_at_count_zero_gets_its_static_modes_only_with_eigen_static():
    """``axial = 0`` with ``eigen+static``: the kind's static mode (the elbow's axial load), no eigenmode; with
    ``eigen`` the kind gets nothing, and ``--modes 0`` is the rigid beam with either method."""
    from symflex.model import DeformationKind
    from symflex.model.system import with_modes

    def link1(method, counts):
        s = load_model(ROOT / "examples" / "double_pendulum.toml")
        return dataclasses.replace(s, bodies=tuple(
            dataclasses.replace(b, modes=dataclasses.replace(b.modes, counts=counts, method=method))
            if b.name == "link1" else b for b in s.bodies))

    def sets(system):
        return {m.kind: m for m in beam_mode_sets(system.body("link1"), choose(system), system)}

    counts = ((DeformationKind.BENDING_Y, 2), (DeformationKind.AXIAL, 0))
    static = sets(link1(ModeMethod.EIGEN_STATIC, counts))
    # one axial vector: the bar held at A under a unit axial load at B, u = x / EA (linear), at the
    # frequency of that single Ritz function, sqrt((EA / L) / (rhoA L / 3)); bending: 2 eigen + 1 static
    axial = static[DeformationKind.AXIAL]
    assert axial.n == 1 and axial.omega[0] == pytest.approx(np.sqrt(7.0e7 / (2.7 / 3)), rel=1e-6)
    assert static[DeformationKind.BENDING_Y].n == 3
    assert set(sets(link1(ModeMethod.EIGEN, counts))) == {DeformationKind.BENDING_Y}
    for method in (ModeMethod.EIGEN_STATIC, ModeMethod.EIGEN):
        assert sets(with_modes(link1(method, counts), 0)) == {}
