"""Geometric stiffening (foreshortening): invariants, spin-up beam, hanging pendulum, energy, frames."""

import dataclasses
import sys
from pathlib import Path

import casadi
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import sympy

from symflex.eom import derive
from symflex.flex.stiffening import foreshortening_G
from symflex.model import DeformationKind, load_model
from symflex.numeric.model import casadi_model
from symflex.numeric.sympy_to_casadi import SympyToCasadi
from symflex.flex.invariants import beam_fields
from symflex.pipeline import flexible_invariants
from symflex.simulate import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
sys.path.insert(0, str(EXAMPLES))
import spin_up_beam  # noqa: E402


def set_beam(system, name, **modes):
    """``system`` with the mode request of beam ``name`` changed."""
    bodies = tuple(dataclasses.replace(b, modes=dataclasses.replace(b.modes, **modes)) if b.name == name else b
                   for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


# ----------------------------------------------------------------- invariants
def test_foreshortening_matrix_is_integral_of_slope_squared():
    """G(L) from the modes' slopes equals int (dPhi_y/dx)^2 by finite differences of Phi."""
    system = set_beam(load_model(EXAMPLES / "double_pendulum.toml"), "link1", stiffening=True)
    inv = flexible_invariants(system)["link1"]
    fields = lambda xs: beam_fields(inv.modesets, xs)  # noqa: E731
    x = np.linspace(0.0, 1.0, 20001)
    Phi = fields(x)[0][1]                                     # u_y of each mode, (n, m)
    slope = np.gradient(Phi, x, axis=1)
    ref = np.einsum("nm,lm->nl", slope[:, :-1] * 0.5 + slope[:, 1:] * 0.5,
                    slope[:, :-1] * 0.5 + slope[:, 1:] * 0.5) * (x[1] - x[0])
    G = foreshortening_G(fields, 0.0, 1.0)
    assert np.allclose(G, ref, rtol=2e-4, atol=2e-4 * np.abs(ref).max())
    assert np.allclose(inv.stiffening.nodes["B"], G, rtol=1e-12, atol=1e-12)
    # G1 = int rhoA G(x) dx by nested quadrature on a coarse grid of G(x)
    xs = np.linspace(0.0, 1.0, 401)
    Gx = np.array([foreshortening_G(fields, 0.0, xi) for xi in xs])
    G1 = 2.7 * np.trapezoid(Gx, xs, axis=0)
    G2 = 2.7 * np.trapezoid(Gx * xs[:, None, None], xs, axis=0)
    assert np.allclose(inv.stiffening.G1, G1, rtol=1e-4, atol=1e-4 * np.abs(G1).max())
    assert np.allclose(inv.stiffening.G2, G2, rtol=1e-4, atol=1e-4 * np.abs(G2).max())


def test_stiffening_off_leaves_the_equations_unchanged():
    base = load_model(EXAMPLES / "double_pendulum.toml")
    off = derive(base)
    assert not any("G1" in str(s) for s in off.p)
    on = derive(set_beam(base, "link1", stiffening=True))
    assert any("G1" in str(s) for s in on.p)
    assert flexible_invariants(base)["link1"].stiffening is None


# ----------------------------------------------------------------- spin-up beam
def test_spin_up_fast_bounded_with_stiffening_divergent_without():
    """2 modes, 20 s: stiffened tip lag bounded well under a metre, unstiffened diverges."""
    base = load_model(EXAMPLES / "spin_up_beam.toml")
    t, tip, omega_1 = spin_up_beam.tip_history(spin_up_beam.with_stiffening(base, True, 2), 20.0, n_out=201)
    assert t[-1] == pytest.approx(20.0)
    assert omega_1 == pytest.approx(1.875104069 ** 2 * np.sqrt(1.4e4 / 1.2 / 10.0 ** 4), rel=1e-6)
    assert -0.7 < tip.min() < -0.4          # lag negative, about half a metre (Kane et al. 1987)
    assert np.abs(tip[t > 16.0]).max() < 0.02   # settles at steady speed
    t_off, tip_off, _ = spin_up_beam.tip_history(spin_up_beam.with_stiffening(base, False, 2), 20.0,
                                                 n_out=201)
    assert np.abs(tip_off).max() > 100.0    # grows without bound past omega_1 (about t = 8.7 s)
    assert np.abs(tip_off[t_off < 6.0]).max() < 1.0


@pytest.mark.slow
def test_spin_up_script_json(tmp_path, capsys):
    assert spin_up_beam.main(["--json", "--modes", "4", "--png", str(tmp_path / "p.png")]) == 0
    import json
    out = json.loads(capsys.readouterr().out)
    assert -0.7 < out["tip_min_stiffened"] < -0.4
    assert out["tip_max_abs_unstiffened"] > 100.0
    assert (tmp_path / "p.png").stat().st_size > 1000


# ----------------------------------------------------------------- energy
def test_energy_free_spinning_beam_on_offset_hub():
    """Undriven hub with inertia, beam clamped off the axis (moving frame origin): T + V conserved."""
    s = load_model(EXAMPLES / "spin_up_beam.toml")
    hub = dataclasses.replace(s.body("hub"), points=(("C", (0.0, 0.0, 0.0)), ("R", (0.5, 0.0, 0.0))))
    bodies = tuple(hub if b.name == "hub" else b for b in s.bodies)
    joints = tuple(dataclasses.replace(j, parent_point="R") if j.name == "clamp" else j for j in s.joints)
    free = set_beam(dataclasses.replace(s, bodies=bodies, joints=joints, drivers=()), "beam",
                    counts=((DeformationKind.BENDING_Y, 3),))
    cm = casadi_model(derive(free))
    tr = simulate(cm, 4.0, y0={"spin.rz": 0.0, "beam.eta1": 0.3, "beam.eta2": 0.02},
                  yd0={"spin.rz": 6.0, "beam.eta1": -0.5}, n_out=201, reltol=1e-10, abstol=1e-12)
    assert tr.energy_drift_rel < 1e-6
    assert np.ptp(tr.yd[:, 0]) > 1e-3       # the beam and hub do exchange momentum


# ----------------------------------------------------------------- double pendulum
def dp_variant(n, clamped, stiff):
    base = load_model(EXAMPLES / "double_pendulum.toml")
    overrides = (("A", DeformationKind.BENDING_Y, "clamped"),) if clamped else ()
    return set_beam(base, "link1", counts=((DeformationKind.BENDING_Y, n),), overrides=overrides,
                    stiffening=stiff)


def dp_end_points(system, t_end=1.0):
    """Trajectory and absolute positions of link1's end B (= link2's origin) and link2's far end."""
    with pytest.warns(Warning) if system.body("link1").modes.overrides else _nothing():
        eom = derive(system)
    cm = casadi_model(eom)
    conv = SympyToCasadi({"y": list(eom.y), "yd": list(eom.yd), "t": [eom.t], "p": list(eom.p)})
    A2, r2 = eom.frames["link2"]
    pts = conv.convert(sympy.Matrix.vstack(r2, r2 + A2 * sympy.Matrix([1, 0, 0])))
    f = casadi.Function("pts", [conv.sx["y"], conv.sx["p"]], [pts])
    tr = simulate(cm, t_end, n_out=1001, reltol=1e-10, abstol=1e-12)
    return tr, np.array([np.asarray(f(y, cm.p_values)).ravel() for y in tr.y])


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.fixture(scope="module")
def double_pendulum_runs():
    return {(stiff, clamped): dp_end_points(dp_variant(4, clamped, stiff))
            for stiff in (False, True) for clamped in (False, True)}


def test_double_pendulum_energy_with_stiffening(double_pendulum_runs):
    for clamped in (False, True):
        tr, _ = double_pendulum_runs[(True, clamped)]
        assert tr.energy_drift_rel < 1e-6


def test_double_pendulum_clamped_and_supported_agree_only_with_stiffening(double_pendulum_runs):
    """V_B = int_0^1 |r_B(clamped) - r_B(supported)| dt, 4 modes each."""
    v = {}
    for stiff in (False, True):
        (ts, ps), (_, pc) = double_pendulum_runs[(stiff, False)], double_pendulum_runs[(stiff, True)]
        v[stiff] = np.trapezoid(np.linalg.norm(ps[:, :3] - pc[:, :3], axis=1), ts.t)
    assert v[False] > 5e-4          # ~1.1e-3 m s: the frames' first-order gap
    assert v[True] < 3e-5           # ~1e-5 m s
    assert v[False] > 30 * v[True]


# ----------------------------------------------------------------- hanging pendulum
def fe_hanging_frequencies(L, rhoA, EI, m_tip, g, n_el=80, tension=True):
    """Pinned-free Hermite beam with tip mass and the geometric stiffness of N(x) = g (rhoA (L-x) + m_tip)."""
    h = L / n_el
    ndof = 2 * (n_el + 1)
    K, M = np.zeros((ndof, ndof)), np.zeros((ndof, ndof))
    xg, wg = np.polynomial.legendre.leggauss(6)
    for e in range(n_el):
        idx = slice(2 * e, 2 * e + 4)
        ke, me = np.zeros((4, 4)), np.zeros((4, 4))
        for xi, wi in zip(xg, wg):
            s = (xi + 1) / 2
            x = (e + s) * h
            Nf = np.array([1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, h * (s**3 - s**2)])
            dN = np.array([-6 * s + 6 * s**2, h * (1 - 4 * s + 3 * s**2), 6 * s - 6 * s**2, h * (3 * s**2 - 2 * s)]) / h
            d2N = np.array([-6 + 12 * s, h * (-4 + 6 * s), 6 - 12 * s, h * (6 * s - 2)]) / h**2
            w = wi * h / 2
            ke += w * EI * np.outer(d2N, d2N)
            if tension:
                ke += w * g * (rhoA * (L - x) + m_tip) * np.outer(dN, dN)
            me += w * rhoA * np.outer(Nf, Nf)
        K[idx, idx] += ke
        M[idx, idx] += me
    M[-2, -2] += m_tip
    keep = np.arange(1, ndof)        # w(0) = 0: pinned
    lam = scipy.linalg.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True)
    return np.sqrt(np.clip(lam, 0.0, None))


def model_hanging_frequencies(system):
    cm = casadi_model(derive(system))
    f = casadi.Function("lin", [cm.y, cm.yd, cm.t, cm.p], [cm.M, -casadi.jacobian(cm.h, cm.y)])
    y = np.zeros(cm.y.numel())
    y[0] = -np.pi / 2                # hanging straight down: an equilibrium
    M, K = (np.asarray(a) for a in f(y, 0 * y, 0.0, cm.p_values))
    return np.sqrt(np.sort(scipy.linalg.eigvals(K, M).real))


def test_hanging_pendulum_frequency_rise_matches_beam_theory():
    s = load_model(EXAMPLES / "hanging_pendulum.toml")
    beam, bob = s.body("beam"), s.body("bob")
    args = (beam.length, beam.section.rhoA, beam.section.EIz, bob.mass, 9.81)
    fe_on, fe_off = fe_hanging_frequencies(*args), fe_hanging_frequencies(*args, tension=False)
    on = model_hanging_frequencies(s)
    off = model_hanging_frequencies(set_beam(s, "beam", stiffening=False))
    # pendulum mode and first bending mode (1 + 4 pinned-free modes in the model): 18.929 vs 18.918 rad/s
    assert np.allclose(on[:2], fe_on[:2], rtol=1e-3)
    # second bending mode: a Ritz upper bound of unstressed modes, 59.80 vs 59.58 rad/s with 4 modes
    assert fe_on[2] <= on[2] <= 1.005 * fe_on[2]
    assert off[1] < 0.85 * fe_on[1]         # the linear Ritz field misses the rise (15.24 rad/s)
    # the rise itself: 3.69 vs 3.64 rad/s; the baselines differ by the pendulum coupling of the
    # model without tension stiffness (15.237 vs 15.273 rad/s)
    rise_model = on[1:3] - off[1:3]
    rise_fe = fe_on[1:3] - fe_off[1:3]
    assert rise_fe[0] > 0.15 * fe_off[1]     # a strong effect: ~24 % on the first bending mode
    assert np.allclose(rise_model, rise_fe, rtol=0.02)


# ----------------------------------------------------------------- exact form
def spatial_beam_system():
    """Hub on a spherical joint, beam clamped off the axis with axial, y- and z-bending modes, gravity."""
    from symflex.model import JointKind
    s = load_model(EXAMPLES / "spin_up_beam.toml")
    hub = dataclasses.replace(s.body("hub"), points=(("C", (0.0, 0.0, 0.0)), ("R", (0.5, 0.2, -0.1))))
    beam = s.body("beam")
    beam = dataclasses.replace(
        beam, length=2.0, points=(("root", 0.0), ("tip", 2.0)),
        section=dataclasses.replace(beam.section, EIz=beam.section.EIy, EA=2.8e5),
        modes=dataclasses.replace(beam.modes, counts=((DeformationKind.AXIAL, 1), (DeformationKind.BENDING_Y, 2),
                                                      (DeformationKind.BENDING_Z, 2))))
    joints = tuple(dataclasses.replace(j, parent_point="R") if j.name == "clamp"
                   else dataclasses.replace(j, kind=JointKind.SPHERICAL) for j in s.joints)
    bodies = tuple(beam if b.name == "beam" else hub if b.name == "hub" else b for b in s.bodies)
    return dataclasses.replace(s, bodies=bodies, joints=joints, drivers=(), gravity=(0.3, -9.81, 1.0))


def test_exact_form_mass_matrix_is_gram_matrix_and_h_is_lagrange():
    r"""M = int L^T L dm of the field s = c + Phi eta + e_x w by quadrature, and h from Lagrange of T.

    The reference builds each material point's world position from the floating
    frame (A, r) and the foreshortening G(x) of that point, independently of the
    invariants G1..G4; h is compared with
    :math:`-\dot M\dot y + \partial T/\partial y - \partial V/\partial y`.
    """
    system = spatial_beam_system()
    eom = derive(system)
    cm = casadi_model(eom)
    conv = SympyToCasadi({"y": list(eom.y), "p": list(eom.p)})
    Y, P = conv.sx["y"], conv.sx["p"]
    Ab, rb = (conv.convert(sympy.Matrix(v)) for v in eom.frames["beam"])
    Ah, rh = (conv.convert(sympy.Matrix(v)) for v in eom.frames["hub"])
    inv = flexible_invariants(system)["beam"]
    fields = lambda xs: beam_fields(inv.modesets, xs)  # noqa: E731
    xg, wg = np.polynomial.legendre.leggauss(16)
    xs = np.concatenate([(p + (xg + 1) / 2) * 0.25 for p in range(8)])
    ws = np.tile(wg * 0.125, 8)
    Phi = fields(xs)[0]
    sl = eom.eta_slices["beam"]
    eta = Y[sl.start:sl.stop]
    Mref = casadi.SX.zeros(Y.numel(), Y.numel())
    for j, x in enumerate(xs):
        w = -0.5 * casadi.mtimes([eta.T, casadi.DM(foreshortening_G(fields, 0.0, x)), eta])
        pos = rb + casadi.mtimes(Ab, casadi.vertcat(x + w, 0, 0) + casadi.mtimes(casadi.DM(Phi[:, :, j]), eta))
        J = casadi.jacobian(pos, Y)
        Mref += system.body("beam").section.rhoA * ws[j] * casadi.mtimes(J.T, J)
    # hub: unit mass at its frame origin, unit inertia: m |v|^2 + |omega|^2
    Jv = casadi.jacobian(rh, Y)
    dA = casadi.jacobian(casadi.vec(Ah), Y)
    cols = []
    for i in range(Y.numel()):
        W = casadi.mtimes(dA[:, i].reshape((3, 3)), Ah.T)
        cols.append(casadi.vertcat(W[2, 1], W[0, 2], W[1, 0]))
    Jw = casadi.horzcat(*cols)
    Mref += casadi.mtimes(Jv.T, Jv) + casadi.mtimes(Jw.T, Jw)
    fref = casadi.Function("Mref", [Y, P], [Mref])
    M0 = casadi.substitute(cm.M, cm.yd, 0 * cm.yd)
    T = 0.5 * casadi.mtimes([cm.yd.T, M0, cm.yd])
    V = casadi.substitute(cm.energy, cm.yd, 0 * cm.yd)
    hL = -casadi.jtimes(casadi.mtimes(M0, cm.yd), cm.y, cm.yd) + casadi.gradient(T, cm.y) - casadi.gradient(V, cm.y)
    f = casadi.Function("f", [cm.y, cm.yd, cm.t, cm.p], [cm.M, cm.h, hL])
    rng = np.random.default_rng(3)
    for _ in range(3):
        y, yd = 0.3 * rng.normal(size=cm.y.numel()), rng.normal(size=cm.y.numel())
        M, h, h_lagrange = (np.asarray(a) for a in f(y, yd, 0.0, cm.p_values))
        ref = np.asarray(fref(y, cm.p_values))
        assert np.abs(M - ref).max() < 1e-12 * np.abs(ref).max()
        assert np.abs(h - h_lagrange).max() < 1e-12 * np.abs(h_lagrange).max()


def slider_crank_clamped_free(n, form):
    from symflex.flex.stiffening import with_form
    from symflex.pipeline import beam_body_data
    from symflex.simulate.from_system import initial_conditions
    from symflex.studies import heckmann2010
    from symflex.studies.runner import Variant, _beam, variant_modeset, variant_system
    st = heckmann2010.study("slider-crank")
    var = Variant(st.body, "clamped-free", n, True)
    system = variant_system(st.system, var)
    inv = with_form({var.body: beam_body_data(_beam(system, var.body), (variant_modeset(system, var),))}, form)
    eom = derive(system, invariants=inv)
    cm = casadi_model(eom)
    return cm, st.scenario, initial_conditions(system, cm)


def test_mass_matrix_stays_positive_definite_along_stiffened_clamped_free_run():
    """Slider crank, rod clamped-free n=4 stiffened, two revolutions (the first-order form fails at 4.5 ms)."""
    from symflex.flex.stiffening import StiffeningForm
    from symflex.errors import SymflexError
    cm, sc, kw = slider_crank_clamped_free(4, StiffeningForm.EXACT)
    tr = simulate(cm, sc.t_end, n_out=201, formulation=sc.formulation, reltol=sc.reltol, abstol=sc.abstol, **kw)
    assert tr.t[-1] == pytest.approx(sc.t_end)
    fM = casadi.Function("M", [cm.y, cm.yd, cm.t, cm.p], [cm.M])
    lam = np.array([np.linalg.eigvalsh(np.asarray(fM(y, yd, t, cm.p_values)))[0]
                    for y, yd, t in zip(tr.y, tr.yd, tr.t)])
    assert lam.min() > 0.5 * lam[0] > 0.0     # 8.2e-7 throughout
    with pytest.warns(UserWarning, match="first-order"):
        cm1, _, kw1 = slider_crank_clamped_free(4, StiffeningForm.FIRST_ORDER)
    with pytest.raises(SymflexError, match="IDAS failed"):
        simulate(cm1, sc.t_end, n_out=201, formulation=sc.formulation, reltol=sc.reltol, abstol=sc.abstol, **kw1)


# ----------------------------------------------------------------- low-rank factors of G3, G4
def _dp_stiffened(n):
    from symflex.build import with_modes
    return set_beam(with_modes(load_model(EXAMPLES / "double_pendulum.toml"), n), "link1", stiffening=True)


def test_gram_factors_reproduce_G3_and_G4():
    """sum_rho B_rho (x) B_rho = G4 and sum_rho H_rho B_rho = G3 to round-off; rank 2n+3 of 16 modes' G(x)."""
    system = set_beam(spatial_beam_system(), "beam", counts=((DeformationKind.AXIAL, 2), (DeformationKind.BENDING_Y, 3),
                                                              (DeformationKind.BENDING_Z, 3)))
    for st in (flexible_invariants(system)["beam"].stiffening, flexible_invariants(_dp_stiffened(16))["link1"].stiffening):
        f = st.factors
        G4 = np.einsum("rkl,rms->klms", f.B, f.B)
        G3 = np.einsum("akr,rlm->aklm", f.H, f.B)
        assert np.abs(G4 - st.G4).max() < 1e-12 * np.abs(st.G4).max()
        assert np.abs(G3 - st.G3).max() < 1e-12 * np.abs(st.G3).max()
        assert f.dropped < 1e-13
        assert f.rank < st.G1.shape[0] ** 2 / 2
    assert f.rank == 2 * 16 + 3


@pytest.mark.parametrize("n", [4, 8])
def test_factored_and_full_invariants_give_the_same_equations(n):
    """M and h with the factors of G3, G4 equal those of the full tensors (random states, 1e-10 relative)."""
    system = _dp_stiffened(n)
    inv = flexible_invariants(system)
    full = {k: v if v.stiffening is None else dataclasses.replace(v, stiffening=dataclasses.replace(
        v.stiffening, factors=None)) for k, v in inv.items()}
    funcs = []
    for invariants in (inv, full):
        eom = derive(system, invariants=invariants)
        cm = casadi_model(eom)
        funcs.append((casadi.Function("f", [cm.y, cm.yd, cm.t, cm.p], [cm.M, cm.h]), cm.p_values, len(eom.p)))
    assert funcs[0][2] < funcs[1][2] or n < 8     # fewer parameters from n = 8 on
    rng = np.random.default_rng(11)
    ny = funcs[0][0].size1_in(0)
    for _ in range(4):
        y, yd = 0.5 * rng.normal(size=ny), 2.0 * rng.normal(size=ny)
        (M1, h1), (M2, h2) = ([np.asarray(a) for a in f(y, yd, 0.0, p)] for f, p, _ in funcs)
        assert np.abs(M1 - M2).max() < 1e-10 * np.abs(M2).max()
        assert np.abs(h1 - h2).max() < 1e-10 * np.abs(h2).max()


# ----------------------------------------------------------------- contractions called from the generated code
@pytest.fixture
def always_called(monkeypatch):
    """Calls even for the small products that casadi_model inlines by default (INLINE_UP_TO)."""
    import symflex.numeric.contractions as contractions
    monkeypatch.setattr(contractions, "INLINE_UP_TO", 0)


@pytest.mark.parametrize("n", [3, 5])
def test_called_and_expanded_contractions_give_the_same_equations(n, always_called):
    """M, h and T + V with the contractions as a function call equal the expanded sympy ones (1e-12 relative)."""
    from symflex.eom import Contractions, DeriveOptions
    system = _dp_stiffened(n)
    inv = flexible_invariants(system)
    funcs = []
    for how in (Contractions.CALLED, Contractions.EXPANDED):
        eom = derive(system, invariants=inv, options=DeriveOptions(contractions=how))
        assert bool(eom.calls) == (how is Contractions.CALLED)
        cm = casadi_model(eom)
        funcs.append((casadi.Function("f", [cm.y, cm.yd, cm.t, cm.p], [cm.M, cm.h, cm.energy]), cm.p_values))
    assert len(funcs[0][1]) < len(funcs[1][1])       # the factors are constants of the called functions
    rng = np.random.default_rng(5)
    ny = funcs[0][0].size1_in(0)
    for _ in range(4):
        y, yd = 0.5 * rng.normal(size=ny), 2.0 * rng.normal(size=ny)
        called, expanded = ([np.asarray(a) for a in f(y, yd, 0.0, p)] for f, p in funcs)
        for a, b in zip(called, expanded):
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


def test_called_contractions_keep_the_mass_matrix_free_of_the_speeds(always_called):
    """The position function's outputs (M, V) do not depend on yd through the call; h does."""
    from symflex.eom.stiffening import CONTRACTION_OUTPUTS, MOMENT_OUTPUTS
    from symflex.numeric.contractions import POSITION_OUTPUTS, VELOCITY_OUTPUTS
    assert sorted(POSITION_OUTPUTS + VELOCITY_OUTPUTS) == sorted(CONTRACTION_OUTPUTS + MOMENT_OUTPUTS)
    cm = casadi_model(derive(_dp_stiffened(4)))
    assert "fs_pos" in str(cm.M) and "fs_vel" in str(cm.h)      # called, not inlined
    assert not casadi.depends_on(cm.M, cm.yd)
    assert not casadi.depends_on(casadi.substitute(cm.energy, cm.yd, 0 * cm.yd), cm.yd)
    assert casadi.depends_on(cm.h, cm.yd)


# ----------------------------------------------------------------- quartic curvature energy
def _fd_curvature_energy(fields, eta, EIz, EIy=None, m=40001, L=1.0):
    """1/2 int [EIz p_y^2 + EIy p_z^2 + (EIz + EIy) p_y p_z] dx, p = u'' u', by finite differences of Phi."""
    x = np.linspace(0.0, L, m)
    Phi = fields(x)[0]
    u = [np.einsum("nm,n->m", Phi[a], eta) for a in (1, 2)]
    d1 = [np.gradient(v, x, edge_order=2) for v in u]
    d2 = [np.gradient(v, x, edge_order=2) for v in d1]
    py, pz = d1[0] * d2[0], d1[1] * d2[1]
    EIy = EIz if EIy is None else EIy
    return 0.5 * scipy.integrate.simpson(EIz * py ** 2 + EIy * pz ** 2 + (EIz + EIy) * py * pz, x=x)


def test_curvature_energy_of_the_model_matches_quadrature():
    """V = T + V at rest minus 1/2 eta^T Ke eta (no gravity) is 1/2 int EI u''^2 u'^2 dx at random eta."""
    system = dataclasses.replace(_dp_stiffened(6), gravity=(0.0, 0.0, 0.0))
    inv = flexible_invariants(system)["link1"]
    cm = casadi_model(derive(system))
    V = casadi.Function("V", [cm.y, cm.p], [casadi.substitute(cm.energy, cm.yd, 0 * cm.yd)])
    fields = lambda xs: beam_fields(inv.modesets, xs)  # noqa: E731
    rng = np.random.default_rng(2)
    for _ in range(3):
        eta = 0.05 * rng.normal(size=6)
        y = np.concatenate([rng.normal(size=2), eta])
        V4 = float(V(y, cm.p_values)) - 0.5 * eta @ inv.Ke @ eta
        ref = _fd_curvature_energy(fields, eta, 50.0)
        assert V4 == pytest.approx(ref, rel=1e-5)
        assert V4 > 1e-3 * 0.5 * eta @ inv.Ke @ eta     # not negligible at these slopes


def test_curvature_factors_of_two_bending_planes_match_quadrature():
    """EIy != EIz: the signed factors reproduce the energy with the cross term of the two planes."""
    system = set_beam(spatial_beam_system(), "beam", counts=((DeformationKind.BENDING_Y, 3),
                                                             (DeformationKind.BENDING_Z, 3)))
    beam = system.body("beam")
    system = dataclasses.replace(system, bodies=tuple(
        dataclasses.replace(b, section=dataclasses.replace(b.section, EIy=3.0 * b.section.EIz)) if b.name == "beam"
        else b for b in system.bodies))
    st = flexible_invariants(system)["beam"].stiffening
    f = st.curvature
    assert (f.sign < 0).any() and (f.sign > 0).any()      # indefinite with EIy != EIz
    assert f.dropped < 1e-13
    fields = lambda xs: beam_fields(flexible_invariants(system)["beam"].modesets, xs)  # noqa: E731
    rng = np.random.default_rng(4)
    for _ in range(3):
        eta = 0.05 * rng.normal(size=6)
        ref = _fd_curvature_energy(fields, eta, beam.section.EIz, 3.0 * beam.section.EIz, L=beam.length)
        assert f.energy(eta) == pytest.approx(ref, rel=1e-5)


def test_curvature_energy_is_conserved_in_a_free_swing():
    """Double pendulum, link1 bent at the start so that V4 is a visible share: T + V conserved.

    V4 is ~2 % of |T + V| here: its gradient missing from h (or off by a
    factor) would show as a drift of that size; the integration's own is ~3e-9.
    """
    system = _dp_stiffened(4)
    cm = casadi_model(derive(system))
    eta0 = {"link1.eta1": 0.08, "link1.eta2": -0.02}
    tr = simulate(cm, 0.5, y0=eta0, n_out=101, reltol=1e-10, abstol=1e-12)
    inv = flexible_invariants(system)["link1"]
    V4 = inv.stiffening.curvature.energy(np.array([0.08, -0.02, 0.0, 0.0]))
    assert V4 > 1e-2 * abs(tr.energy[0])
    assert tr.energy_drift_rel < 1e-7


def test_dopri5_runs_the_called_contractions(always_called):
    """The compiled Dormand-Prince loop on a stiffened model (its functions call the contraction functions,
    which need argument arrays past their inputs): same motion as IDAS, energy conserved."""
    cm = casadi_model(derive(_dp_stiffened(3)))
    assert "fs_vel" in str(cm.h)
    kw = dict(n_out=51, reltol=1e-10, abstol=1e-12)
    explicit = simulate(cm, 0.5, integrator="dopri5", **kw)
    idas = simulate(cm, 0.5, **kw)
    assert np.abs(explicit.y - idas.y).max() < 1e-7
    assert explicit.energy_drift_rel < 1e-8


def _ode_pair(cm):
    """The dopri5 right-hand sides of ``cm``: with ``M``, ``h`` from one ``fs_mh`` call per body, and from the
    separate ``fs_pos``, ``fs_vel``, ``fs_F`` calls (the model's own ``M``, ``h``)."""
    from symflex.simulate.explicit import explicit_functions
    return explicit_functions(cm), explicit_functions(dataclasses.replace(cm, fused_mh=None))


def _called(f) -> list:
    """The names of the functions the SX function ``f`` calls (directly: the contraction functions' own
    calls of small SX helpers are not among them)."""
    return [g.name() for g in f.find_functions(0)]


def _relative_gaps(f, g, states, p, extra=()):
    """max |f - g| / max |g| of every output of two functions at ``states``."""
    gaps = []
    for x in states:
        for a, b in zip(f(*x, p, *extra), g(*x, p, *extra)):
            a, b = np.asarray(a), np.asarray(b)
            if b.size:                                    # lam of a tree is empty
                gaps.append(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))
    return max(gaps)


@pytest.mark.parametrize("n", [3, 8])
def test_fused_ode_right_hand_side_equals_the_separate_calls(n, always_called):
    """dopri5's xdot from one ``fs_mh`` call per body (beta = [B_r eta] once per state) equals the one from
    the separate position, speed and F calls at random states (1e-12 relative; ``M`` and ``h`` too; measured 0,
    the same sums), and the generated right-hand side calls nothing but ``fs_mh``."""
    cm = casadi_model(derive(_dp_stiffened(n)))
    M, h = cm.fused_mh
    (fused,), (separate,) = _ode_pair(cm)
    assert _called(fused) == ["link1_fs_mh"]
    assert sorted(_called(separate)) == ["link1_fs_F", "link1_fs_node", "link1_fs_pos", "link1_fs_vel"]
    rng = np.random.default_rng(11)
    states = [(np.concatenate([0.3 * rng.normal(size=cm.ny), 2.0 * rng.normal(size=cm.ny)]), 0.0, [])
              for _ in range(6)]
    assert _relative_gaps(fused, separate, states, cm.p_values, ([0.0, 0.0],)) <= 1e-12
    mh = casadi.Function("mh", [cm.y, cm.yd, cm.t, cm.u, cm.p], [M, h])
    own = casadi.Function("own", [cm.y, cm.yd, cm.t, cm.u, cm.p], [cm.M, cm.h])
    yy = [(x[:cm.ny], x[cm.ny:], 0.0, []) for x, _, _ in states]
    assert _relative_gaps(mh, own, yy, cm.p_values) <= 1e-12


def test_unfused_model_runs_dopri5_on_the_separate_calls(always_called):
    """``casadi_model(fused=False)`` (the studies on IDAS: no second conversion of M and h) has no
    ``fused_mh``; its dopri5 right-hand side calls the separate functions and equals the fused model's
    at random states (1e-12 relative)."""
    eom = derive(_dp_stiffened(3))
    cm, plain = casadi_model(eom), casadi_model(eom, fused=False)
    assert plain.fused_mh is None and cm.fused_mh is not None
    from symflex.simulate.explicit import explicit_functions
    (fused,), (separate,) = explicit_functions(cm), explicit_functions(plain)
    assert _called(fused) == ["link1_fs_mh"]
    assert "link1_fs_mh" not in _called(separate)
    rng = np.random.default_rng(13)
    states = [(np.concatenate([0.3 * rng.normal(size=cm.ny), 2.0 * rng.normal(size=cm.ny)]), 0.0, [])
              for _ in range(4)]
    assert _relative_gaps(fused, separate, states, cm.p_values, ([0.0, 0.0],)) <= 1e-12


def test_fused_ode_of_a_closed_loop_keeps_the_projections_on_the_position_calls(always_called):
    """Flexible four-bar with both beams stiffened: the ODE (KKT solve with the fused ``M``) equals the
    separate one (1e-12 relative, ``xdot`` and ``lam``), so do the index-1 systems of the initial values and
    the sampled multipliers (``M, h, G, gamma``), and the projections, functions of ``y`` alone, use the
    position calls (``fs_mh`` takes the speeds: a projection on it could not be built)."""
    system = load_model(EXAMPLES / "four_bar_flexible.toml")
    for beam in ("coupler", "rocker"):
        system = set_beam(system, beam, stiffening=True)
    cm = casadi_model(derive(system))
    fused, separate = _ode_pair(cm)
    assert [f.name() for f in fused] == ["sfx_ode", "sfx_proj_pos", "sfx_proj_vel"]
    assert {"coupler_fs_mh", "rocker_fs_mh"} <= set(_called(fused[0]))      # g's derivatives: fs_node's
    assert not {k for k in _called(fused[0]) if k.endswith(("fs_pos", "fs_vel", "fs_F"))}
    assert not any(k.endswith("fs_mh") for f in fused[1:] for k in _called(f))
    rng = np.random.default_rng(12)
    states = [(np.concatenate([0.2 * rng.normal(size=cm.ny), rng.normal(size=cm.ny)]), 0.1, cm.input_start)
              for _ in range(4)]
    assert _relative_gaps(fused[0], separate[0], states, cm.p_values, ([10.0, 10.0],)) <= 1e-12
    # the index-1 systems of the initial values and of the sampled multipliers: (M, h, G, gamma) the same
    from symflex.simulate.constraints import dynamics_function
    from symflex.simulate.sampling import multiplier_function
    formed = dataclasses.replace(cm, fused_mh=None)
    yy = [(x[:cm.ny], x[cm.ny:], t, u) for x, t, u in states]
    for make in (dynamics_function, multiplier_function):
        assert {"coupler_fs_mh", "rocker_fs_mh"} <= set(_called(make(cm)))
        assert _relative_gaps(make(cm), make(formed), yy, cm.p_values) <= 1e-12


@pytest.mark.parametrize("integrator", ["idas", "dopri5"])
def test_stiffened_model_with_an_input_balances_the_work_of_its_torque(integrator):
    r"""Stiffened double pendulum with a constant shoulder torque :math:`\tau = 2` N m (an input held by the
    integrators: :func:`symflex.simulate.inputs.held_model`): :math:`E(t) - E(0) = \tau(\varphi(t) -
    \varphi(0))` to 1e-8 of the work (~1 J; measured 3e-10 IDAS, 2e-11 dopri5). Regression: the held
    model kept the low-rank residual ``res`` (and would keep ``fused_mh``) in the input symbols it
    replaces, so IDAS failed on every stiffened model with inputs (``u`` free in the DAE)."""
    system = set_beam(load_model(EXAMPLES / "double_pendulum_torque.toml"), "link1", stiffening=True)
    cm = casadi_model(derive(system))
    assert cm.nu == 1 and cm.res is not None and cm.fused_mh is not None
    tr = simulate(cm, 0.3, n_out=31, integrator=integrator, inputs=[2.0], reltol=1e-10, abstol=1e-12)
    work = 2.0 * (tr.y[:, 0] - tr.y[0, 0])
    assert np.abs(work).max() > 0.5
    assert np.abs(np.asarray(tr.energy) - tr.energy[0] - work).max() < 1e-8 * np.abs(work).max()


@pytest.mark.parametrize("n, R, Rc", [(4, 10, 10), (4, 2, 2), (7, 20, 21)])
def test_mass_block_and_curvature_forms_match_their_definitions(n, R, Rc):
    r"""F = sum_r (B_r eta)(B_r eta)^T, V4 = 1/2 sum_r sigma_r t_r^2 (t_r = eta^T C_r eta), dV4 = its gradient
    (central differences) and P_a = H_a beta^T from the functions' chosen forms (pair-product quadratic forms
    for few modes, dense products of beta, gamma otherwise: (4, 2, 2) takes the dense ones, the others the
    quadratic forms) against numpy at random factors and eta: 1e-13 relative (dV4: 1e-8, the differences)."""
    from symflex.eom.stiffening import FactorNumbers
    from symflex.numeric import contractions as c
    rng = np.random.default_rng(n + R)
    sym = lambda a: (a + np.transpose(a, (0, 2, 1))) / 2      # noqa: E731
    num = FactorNumbers(sym(rng.normal(size=(R, n, n))), rng.normal(size=(3, n, R)), sym(rng.normal(size=(Rc, n, n))),
                        rng.choice([-1.0, 1.0], size=Rc))
    eta = casadi.MX.sym("eta", n)
    cv = c._curvature_terms(num, n, eta)
    P = c._third_order_terms(num, (0, 1), n, eta)                # [P_0, P_1] side by side
    f = casadi.Function("f", [eta], [casadi.densify(c._gram_upper(num, n, eta)), cv["V4"], cv["dV4"], P[:, :n],
                                     P[:, n:]])
    V4 = lambda e: 0.5 * np.sum(num.sign * np.einsum("k,rkl,l->r", e, num.C, e) ** 2)      # noqa: E731
    for _ in range(3):
        e = rng.normal(size=n)
        F, v4, dv4, P0, P1 = (np.asarray(v) for v in f(e))
        beta = np.einsum("rkl,l->kr", num.B, e)
        assert np.abs(F - np.triu(beta @ beta.T)).max() <= 1e-13 * np.abs(beta @ beta.T).max()
        assert v4.item() == pytest.approx(V4(e), rel=1e-13)
        grad = np.array([(V4(e + 1e-6 * u) - V4(e - 1e-6 * u)) / 2e-6 for u in np.eye(n)])
        assert np.abs(dv4.ravel() - grad).max() <= 1e-8 * np.abs(grad).max()
        for a, Pa in ((0, P0), (1, P1)):
            assert np.abs(Pa - num.H[a] @ beta.T).max() <= 1e-13 * np.abs(num.H[a] @ beta.T).max()


def test_exported_frames_of_a_called_model_are_self_contained():
    """eom.frames (points, outputs, studies) hold no placeholders of the calls: symbols of y, p only,
    and link2's origin equals link1's end B moved by Phi eta and the foreshortening -eta^T G(L) eta / 2."""
    eom = derive(_dp_stiffened(4))
    assert eom.calls
    A1, r1 = eom.frames["link1"]
    A2, r2 = eom.frames["link2"]
    allowed = set(eom.y) | set(eom.p)
    assert sympy.Matrix.hstack(A2, r2).free_symbols <= allowed
    inv = flexible_invariants(_dp_stiffened(4))["link1"]
    rng = np.random.default_rng(8)
    y = 0.2 * rng.normal(size=eom.ny)
    subs = dict(zip(eom.y, y)) | dict(zip(eom.p, eom.p_values))
    eta = y[eom.eta_slices["link1"]]
    node = inv.nodes["B"]
    d = np.asarray(node.c, float).ravel() + np.asarray(node.Phi, float) @ eta
    d[0] += -0.5 * eta @ inv.stiffening.nodes["B"] @ eta
    ref = np.asarray(r1.xreplace(subs), float).ravel() + np.asarray(A1.xreplace(subs), float) @ d
    assert np.allclose(np.asarray(r2.xreplace(subs), float).ravel(), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [3, 8])
def test_low_rank_residual_equals_the_formed_mass_matrix(n, always_called):
    """The DAE's M a - h (one call, F a = beta (beta^T a), F never formed) equals mtimes(M, a) - h (1e-13)."""
    from symflex.simulate.formulation import build_dae
    cm = casadi_model(derive(_dp_stiffened(n)))
    text = str(cm.res)
    assert cm.res is not None and "fs_res" in text and "fs_F(" not in text and "fs_pos" not in text
    assert "fs_F(" in str(cm.M)
    f = casadi.Function("f", [cm.y, cm.yd, cm.a, cm.p], [cm.res, casadi.mtimes(cm.M, cm.a) - cm.h])
    rng = np.random.default_rng(3)
    for _ in range(4):
        y, yd, a = 0.3 * rng.normal(size=cm.ny), rng.normal(size=cm.ny), rng.normal(size=cm.ny)
        low, full = (np.asarray(v).ravel() for v in f(y, yd, a, cm.p_values))
        assert np.abs(low - full).max() <= 1e-13 * np.abs(full).max()
    dae = build_dae(cm)
    assert casadi.depends_on(dae.alg, cm.a) and "fs_res" in str(dae.alg)


def test_compiled_low_rank_run_follows_the_formed_mass_matrix_run():
    """Stiffened double pendulum, 4 modes, 0.3 s at reltol 1e-11: IDAS on the compiled library (the DAE's
    one ``fs_res`` call per step, ``F a = beta (beta^T a)``, its products batched in the rearranged
    AVX2/baseline helper) against IDAS on CasADi's virtual machine with ``M`` formed (``fs_F``) and
    ``mtimes(M, a) - h``: the same trajectory to 1e-8 of each group's range (rigid angles and link1's
    modal coordinates, coordinates and speeds; measured 1.6e-11 .. 5.3e-10: the two runs' own error
    control), both conserving energy (measured 5.7e-12; a term of the residual off would drift by its
    size)."""
    cm = casadi_model(derive(_dp_stiffened(4)))
    assert cm.res is not None
    formed = dataclasses.replace(cm, a=None, res=None)
    kw = {"n_out": 61, "reltol": 1e-11, "abstol": 1e-13}
    new, ref = simulate(cm, 0.3, compiled=True, **kw), simulate(formed, 0.3, **kw)
    eta = [i for i, name in enumerate(cm.coordinate_names) if name.startswith("link1.eta")]
    rigid = [i for i in range(cm.ny) if i not in eta]
    for got, want in ((new.y, ref.y), (new.yd, ref.yd)):
        for group in (rigid, eta):
            assert np.abs(got[:, group] - want[:, group]).max() <= 1e-8 * np.abs(want[:, group]).max()
    assert new.energy_drift_rel < 1e-9 and ref.energy_drift_rel < 1e-9


# ----------------------------------------------------------------- axial modes with stiffening
def _dp_axial(method, bending, axial, **system):
    """The stiffened double pendulum with link 1's modes: ``bending`` bending_y and ``axial`` axial ones."""
    s = set_beam(load_model(EXAMPLES / "double_pendulum.toml"), "link1", stiffening=True, method=method,
                 counts=((DeformationKind.BENDING_Y, bending), (DeformationKind.AXIAL, axial)))
    return dataclasses.replace(s, **system)


def _hanging_tip(method, bending, axial):
    """Link 1's tip after the axial vibration of the release has died out (both links along g e_x)."""
    from symflex.build import build
    from symflex.simulate import run_model
    s = set_beam(_dp_axial(method, bending, axial, gravity=(9.81, 0.0, 0.0)), "link1", damping_ratio=0.3)
    built = build(s, samples=2)
    tr, _ = run_model(built.model, built.system, t_end=0.012, n_out=4, reltol=1e-9, abstol=1e-14, integrator="idas")
    return s, built, np.asarray(tr.outputs["link1.r"])[-1, 3:5]


def test_axial_stretch_of_the_stiffened_hanging_pendulum_matches_bar_theory():
    r"""Both links hanging along the gravity g e_x: link 1's tip settles at the static stretch of a bar

    .. math:: u(L) = (\rho A g L^2 / 2 + m_2 g L) / EA = 3.2934\cdot10^{-7}\ \mathrm{m}

    (own weight and the second link's). The static (attachment) mode of a unit axial load at the
    tip makes the tip value of the Ritz solution exact (Maxwell-Betti: u_R(L) = a(psi_B, u_R) =
    f(psi_B) = u(L)), with the axial eigenmode (``axial = 1``) or without (``axial = 0``: the static
    mode only); the pinned-free eigenmodes alone (u' = 0 at the free end) miss it by 6 % (one mode).
    Modal damping only lets the axial vibration the release excites die out.
    """
    for axial, n_axial in ((1, 2), (0, 1)):
        s, built, tip = _hanging_tip("eigen+static", 1, axial)
        link1, m2 = s.body("link1"), s.body("link2").mass
        exact = (link1.section.rhoA * 9.81 * link1.length ** 2 / 2 + m2 * 9.81 * link1.length) / link1.section.EA
        # the coordinates: two joint angles, the bending eigenmode and static mode, the axial ones
        assert built.model.ny == 2 + 2 + n_axial
        assert tip[0] - link1.length == pytest.approx(exact, rel=1e-6)
        assert abs(tip[1]) < 1e-15                       # nothing bends: the load is along the axis
    _, _, tip = _hanging_tip("eigen", 1, 1)
    assert tip[0] - link1.length < 0.97 * exact


def test_stiffened_swing_with_axial_and_static_modes_conserves_energy():
    """The released double pendulum, link 1 stiffened with eigen, static and axial modes (axial stretch
    coupled to bending through the exact form's field): T + V conserved along 0.3 s of the swing."""
    from symflex.build import build
    from symflex.simulate import run_model
    built = build(_dp_axial("eigen+static", 2, 1), samples=2)
    tr, _ = run_model(built.model, built.system, t_end=0.3, n_out=31, reltol=1e-10, abstol=1e-13,
                      integrator="idas")
    assert np.max(np.asarray(tr.kinetic)) > 1.0             # a swing of joules, the drift is measured on it
    assert tr.energy_drift_rel < 1e-7


@pytest.mark.parametrize("scalar", [True, False])
@pytest.mark.parametrize("mass", [True, False])
def test_contractions_on_the_nonzero_blocks_match_their_definitions(mass, scalar):
    r"""Factors with whole zero rows and columns (mode 0 in no B_r, C_r, as a static axial mode; H_x zero
    but in row 0, H_y zero in row 0) take the products on the nonzero blocks of the constants: every output
    of the factor and curvature terms against numpy at random eta, etad, a (1e-13 relative):
    beta = [B_r eta], s = beta^T eta, d_r = etad^T B_r etad, P_a = H_a beta^T, C = P_a (eta, etad), H_a d,
    D = P_a^T (eta, etad), F eta = beta s, E eta = beta d, F a = beta beta^T a, W2 = s^T s / 4,
    etad^T F eta / 2, F = triu(beta beta^T), V4 = 1/2 sum sigma_r t_r^2 and dV4 = 2 sum sigma_r t_r C_r eta; the
    gathers both as small SX functions (``scalar``, as in fs_mh) and as MX index ops."""
    import contextlib
    from symflex.eom.stiffening import FactorNumbers
    from symflex.numeric import contractions as c
    n, R, Rc = 6, 14, 13
    rng = np.random.default_rng(14)
    sym = lambda a: (a + np.transpose(a, (0, 2, 1))) / 2      # noqa: E731
    B, C = sym(rng.normal(size=(R, n, n))), sym(rng.normal(size=(Rc, n, n)))
    B[:, 0, :] = B[:, :, 0] = C[:, 0, :] = C[:, :, 0] = 0.0
    H = rng.normal(size=(3, n, R))
    H[0, 1:, :] = H[1, 0, :] = 0.0
    num = FactorNumbers(B, H, C, rng.choice([-1.0, 1.0], size=Rc))
    assert c._support(c._stacked(num.B))[1] == list(range(1, n))          # the zero column is there
    eta, etad, acc = (casadi.MX.sym(k, n) for k in ("eta", "etad", "a"))
    with c._scalar_glue() if scalar else contextlib.nullcontext():
        pair = c._pair_forms(num, n, eta, mass)
        assert ("F" in pair) == mass and "V4" in pair                     # the pair forms are taken
        out = {**c._factor_terms(num, (0, 1), n, eta, etad, acc, mass, pair.get("F")),
               **c._curvature_terms(num, n, eta, pair)}
    names = sorted(out)
    f = casadi.Function("f", [eta, etad, acc], [casadi.densify(out[k]) for k in names])
    assert bool(f.find_functions(0)) == scalar                            # the SX helpers are called
    for _ in range(3):
        e, ed, a = rng.normal(size=(3, n))
        got = dict(zip(names, (np.asarray(v) for v in f(e, ed, a))))
        beta = np.einsum("rkl,l->kr", B, e)
        s, d = beta.T @ e, np.einsum("k,rkl,l->r", ed, B, ed)
        P = [H[i] @ beta.T for i in range(2)]
        t = np.einsum("k,rkl,l->r", e, C, e)
        want = {"C_ee": [Pa @ e for Pa in P], "C_de": [Pa @ ed for Pa in P], "C_dd": [H[i] @ d for i in range(2)],
                "D_ee": [Pa.T @ e for Pa in P], "D_de": [Pa.T @ ed for Pa in P], "Px": P[0],
                "Feta": beta @ s, "Eeta": beta @ d, "Fa": beta @ (beta.T @ a), "W2": s @ s / 4,
                "wdw": ed @ beta @ s / 2, "V4": 0.5 * np.sum(num.sign * t ** 2),
                "dV4": 2 * np.einsum("r,r,rkl,l->k", num.sign, t, C, e)}
        if mass:
            want["F"] = np.triu(beta @ beta.T)
        assert set(want) == set(names)
        for k, w in want.items():
            w = np.asarray(w, float)
            g = got[k][:2] if k in ("C_ee", "C_de", "C_dd", "D_ee", "D_de") else got[k]
            assert np.abs(g.reshape(w.shape) - w).max() <= 1e-13 * max(np.abs(w).max(), 1.0), k
            if k in ("C_ee", "C_de", "C_dd", "D_ee", "D_de"):
                assert not got[k][2].any(), k                                   # the z row: no terms
