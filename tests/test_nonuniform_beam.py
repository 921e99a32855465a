"""Non-uniform beams: sections that vary along the beam (expressions in x and L, or pieces), modes by FE,
against an independent shooting solution of (EI w'')'' = omega^2 rhoA w and the exact mass integrals."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate as si
import scipy.optimize as so

from symflex.cli import main
from symflex.flex.modes import modes_for_bc
from symflex.model import BeamSection, FlexibleBeam, PiecewiseSection
from symflex.model.modelfile import system_from_dict
from symflex.pipeline import flexible_invariants, section_of
from symflex.simulate import simulate_system

L = 1.0
TAPER = dict(rhoA="2.7*(1 - 0.5*x/L)", EIz="50*(1 - 0.5*x/L)**3")     # a truncated wedge: depth halves


def shooting_frequencies(rhoA, EI, guesses, breaks=()):
    """Clamped-free frequencies of (EI w'')'' = w^2 rhoA w by shooting: the state (w, w', EI w'', (EI w'')')
    from x = 0 (w = w' = 0) with unit moment or unit shear, integrated piece by piece (DOP853, 1e-12);
    the frequencies are the roots of the determinant of the end moment and shear (free end), each
    bracketed within 2 % of a guess (a sign change of the determinant there is required)."""
    edges = [0.0, *breaks, L]

    def det(w):
        ends = []
        for y0 in ([0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]):
            y = np.array(y0)
            for a, b in zip(edges[:-1], edges[1:]):
                mid = 0.5 * (a + b)
                f = lambda x, s, m=mid: [s[1], s[2] / EI(x, m), s[3], w ** 2 * rhoA(x, m) * s[0]]  # noqa: E731
                y = si.solve_ivp(f, (a, b), y, rtol=1e-12, atol=1e-14, method="DOP853").y[:, -1]
            ends.append(y[2:])
        return np.linalg.det(np.array(ends).T)

    return np.array([so.brentq(det, 0.98 * g, 1.02 * g, xtol=1e-13) for g in guesses])


def test_tapered_cantilever_frequencies_against_shooting():
    """A tapered cantilever (rhoA and EI as expressions in x): FE frequencies converge to the shooting
    solution at fourth order (24 elements: 3 modes within 1e-5; error ratio 12 -> 24 elements above 12)."""
    beam = FlexibleBeam("b", L, BeamSection(**TAPER))
    coarse = modes_for_bc(L, section_of(beam), "clamped-free", 3, fem=12).omega
    fine = modes_for_bc(L, section_of(beam), "clamped-free", 3, fem=24).omega
    exact = shooting_frequencies(lambda x, m: 2.7 * (1 - 0.5 * x), lambda x, m: 50 * (1 - 0.5 * x) ** 3, coarse)
    np.testing.assert_allclose(fine, exact, rtol=1e-5)
    assert np.all((coarse - exact) / (fine - exact) > 12)


def test_stepped_beam_in_pieces_against_shooting():
    """A stepped cantilever given in pieces (thicker root half): a node at the step, frequencies within
    1e-5 of the shooting solution across the step (24 elements)."""
    section = PiecewiseSection(((0.0, BeamSection(rhoA=4.0, EIz=90.0)), (0.5, BeamSection(rhoA=2.0, EIz=30.0))))
    beam = FlexibleBeam("b", L, section)
    assert beam.breaks == (0.5,) and beam.mass == pytest.approx(3.0, rel=1e-14)
    ms = modes_for_bc(L, section_of(beam), "clamped-free", 3, fem=24, nodes_at=beam.breaks)
    exact = shooting_frequencies(lambda x, m: 4.0 if m < 0.5 else 2.0, lambda x, m: 90.0 if m < 0.5 else 30.0,
                                 ms.omega, breaks=(0.5,))
    np.testing.assert_allclose(ms.omega, exact, rtol=1e-5)


def test_constant_expressions_are_the_uniform_beam():
    """Expressions that do not vary give the uniform beam's FE modes exactly."""
    varying = FlexibleBeam("b", L, BeamSection(rhoA="2.7 + 0*x", EIz="50"))
    uniform = FlexibleBeam("b", L, BeamSection(rhoA=2.7, EIz=50.0))
    a = modes_for_bc(L, section_of(varying), "pinned-free", 3, fem=16)
    b = modes_for_bc(L, section_of(uniform), "pinned-free", 3, fem=16)
    np.testing.assert_allclose(a.omega, b.omega, rtol=1e-13)


MODEL = """name = "tapered_pendulum"
gravity = [0.0, -9.81, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = {{ O = [0.0, 0.0, 0.0] }}
[[bodies]]
name = "link"
type = "beam"
length = 1.0
{section}
points = {{ A = 0.0, B = 1.0 }}
[bodies.modes]
bending_y = 3
{modes}
[[joints]]
name = "pin"
kind = "revolute"
parent = "ground.O"
child = "link.A"
"""


def _model(section, modes=""):
    import tomllib
    return system_from_dict(tomllib.loads(MODEL.format(section=section, modes=modes)), source="test.toml")


def test_body_data_of_a_tapered_link_have_the_exact_mass_integrals():
    """The tapered link's body data (24 FE elements, the default for a varying section): mass, first and
    second moments equal int rhoA x^k dx (2.025, 0.9, 0.5625) to 1e-12; the pinned-free modes meet the
    partial Buckens frame (int x phi rhoA dx = 0)."""
    system = _model('rhoA = "2.7*(1 - 0.5*x/L)"\nEI = "50*(1 - 0.5*x/L)**3"')
    data = flexible_invariants(system)["link"]
    assert data.mass == pytest.approx(2.025, rel=1e-12)
    assert data.F[0, 0] == pytest.approx(0.9, rel=1e-12)
    assert data.inertia_origin[2, 2] == pytest.approx(0.5625, rel=1e-12)
    assert np.abs(data.P[0, 1, 0, 1:]).max() < 1e-12 * np.abs(data.P).max()
    assert data.modesets[0].source == "fem"


def test_tapered_pendulum_conserves_energy():
    system = _model('rhoA = "2.7*(1 - 0.5*x/L)"\nEI = "50*(1 - 0.5*x/L)**3"\nEA = 7e7')
    tr = simulate_system(system, t_end=0.5, n_out=51, integrator="dopri5", reltol=1e-10, abstol=1e-12).trajectory
    assert tr.energy_drift_rel < 1e-8 and tr.column("pin.rz")[-1] < -0.5


def test_pieces_in_the_model_file():
    system = _model('sections = [{ from = 0.0, rhoA = 4.0, EI = 90.0 }, { from = 0.5, rhoA = 2.0, EI = 30.0 }]')
    beam = system.body("link")
    assert isinstance(beam.section, PiecewiseSection) and beam.mass == pytest.approx(3.0)
    data = flexible_invariants(system)["link"]
    assert data.F[0, 0] == pytest.approx(4.0 * 0.125 + 2.0 * 0.375, rel=1e-12)   # int rhoA x dx


@pytest.mark.parametrize("section, modes, item, what", [
    ('rhoA = 2.7\nEI = "50*(1 - 2*x/L)"', "", "bodies.link.EIz", "must be positive along the beam"),
    ('rhoA = "2.7*t"\nEI = 50.0', "", "bodies.link.rhoA", "may use x and L only"),
    ('rhoA = "2.7*__import__(1)"\nEI = 50.0', "", "bodies.link.rhoA", "function '__import__' is not allowed"),
    ('sections = [{ from = 0.2, rhoA = 4.0, EI = 90.0 }]', "", "bodies.link.sections", "start at x = 0"),
    ('rhoA = "2.7*(1 - 0.5*x/L)"\nEI = 50.0', "stiffening = true", "bodies.link.modes.stiffening",
     "not available for a beam whose section varies"),
])
def test_bad_varying_sections(tmp_path, capsys, section, modes, item, what):
    path = tmp_path / "bad.toml"
    path.write_text(MODEL.format(section=section, modes=modes))
    assert main(["bcs", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and item in err and what in err and "(fix: " in err
