"""Beam data (length, rhoA, EI, EIy, EA, GJ, rhoIp), mode options and overrides against analytic beam theory.

The frequencies are those of the linearised generated model,
:math:`M \\ddot y + K y = 0` with ``M`` and :math:`K = -\\partial h/\\partial y`
at rest (rigid coordinates included), compared with the Euler-Bernoulli, bar
and torsion values of the end conditions the rule chose from the root joint
(fixed: clamped-free, revolute: pinned-free, transverse prismatic:
sliding-free, free: free-free). The characteristic equations are solved here:

====================  ================================  =====================
ends                  bending, :math:`x = \\beta L`      bar / shaft
====================  ================================  =====================
clamped-free          :math:`\\cos x \\cosh x = -1`       :math:`(2k-1)\\pi/2`
pinned-free           :math:`\\tan x = \\tanh x`
sliding-free          :math:`\\tan x = -\\tanh x`
free-free             :math:`\\cos x \\cosh x = 1`        :math:`k\\pi`
pinned-pinned         :math:`\\sin x = 0`
====================  ================================  =====================

with :math:`\\omega = x^2 \\sqrt{EI/(\\rho A L^4)}` (bending),
:math:`x\\sqrt{EA/\\rho A}/L` (axial), :math:`x\\sqrt{GJ/\\rho I_p}/L`
(torsion). Where the modes are the exact eigenfunctions the Ritz model
reproduces these to round-off.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

from elements_common import frequencies, linearised, model
from symflex.boundary import BoundaryWarning
from symflex.eom import derive
from symflex.flex.enums import AxialBC, BendingBC
from symflex.model import (BeamSection, DeformationKind, FlexibleBeam, Ground, Joint, JointKind, ModeRequest,
                           System)
from symflex.pipeline import flexible_invariants

BY, BZ, AX, TO = (DeformationKind.BENDING_Y, DeformationKind.BENDING_Z, DeformationKind.AXIAL,
                  DeformationKind.TORSION)

# characteristic functions, divided by cosh x so they stay O(1)
CHARACTERISTIC = {
    "clamped-free": lambda x: np.cos(x) + 1.0 / np.cosh(x),
    "pinned-free": lambda x: np.sin(x) - np.cos(x) * np.tanh(x),
    "sliding-free": lambda x: np.sin(x) + np.cos(x) * np.tanh(x),
    "free-free": lambda x: np.cos(x) - 1.0 / np.cosh(x),
    "pinned-pinned": lambda x: np.sin(x),
}


def roots(ends: str, n: int) -> np.ndarray:
    """The first ``n`` positive roots :math:`\\beta L` (above 1, past the rigid root at 0)."""
    f = CHARACTERISTIC[ends]
    x = np.arange(1.0, 60.0, 0.01)
    v = f(x)
    i = np.nonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0][:n]
    return np.array([brentq(f, x[k], x[k + 1], xtol=1e-15) for k in i])


def test_characteristic_roots_are_the_textbook_values():
    assert np.allclose(roots("clamped-free", 2), [1.875104069, 4.694091133], atol=1e-8)
    assert np.allclose(roots("pinned-free", 2), [3.926602312, 7.068582745], atol=1e-8)
    assert np.allclose(roots("sliding-free", 2), [2.365020372, 5.497803919], atol=1e-8)
    assert np.allclose(roots("free-free", 2), [4.730040745, 7.853204624], atol=1e-8)
    assert np.allclose(roots("pinned-pinned", 2), [np.pi, 2 * np.pi], atol=1e-12)


def bending(x, L, EI, rhoA):
    return x ** 2 * np.sqrt(EI / (rhoA * L ** 4))


def bar(x, L, stiffness, inertia):
    return x * np.sqrt(stiffness / inertia) / L


def beam_system(kind: JointKind, L, section: BeamSection, counts, gravity=(0.0, 0.0, 0.0), **modes) -> System:
    beam = FlexibleBeam("beam", L, section, {"A": 0.0, "B": L}, ModeRequest(counts=tuple(counts.items()), **modes))
    axes = {"axis": (0.0, 1.0, 0.0), "axis2": (1.0, 0.0, 0.0)} if kind is JointKind.PRISMATIC else {}
    joint = Joint("root", kind, "ground", "O", "beam", "A", **axes)
    return System("beam", (Ground(points={"O": (0.0, 0.0, 0.0)}), beam), (joint,), gravity=gravity)


def model_frequencies(system: System) -> np.ndarray:
    M, K, _ = linearised(derive(system))
    return frequencies(M, K)


SECTIONS = [
    (0.8, BeamSection(rhoA=1.5, EIz=40.0, EIy=90.0, EA=2.0e6, GJ=300.0, rhoIp=2.0e-3)),
    (1.7, BeamSection(rhoA=0.4, EIz=6.0, EIy=2.5, EA=5.0e5, GJ=20.0, rhoIp=5.0e-4)),
]


# ----------------------------------------------------------------------------- by the root joint
@pytest.mark.parametrize("L, s", SECTIONS, ids=["short-stiff", "long-soft"])
def test_clamped_root_every_kind(L, s):
    """Fixed joint: clamped-free bending in both planes (EIz, EIy), fixed-free bar (EA) and shaft (GJ, rhoIp)."""
    counts = {BY: 3, BZ: 2, AX: 2, TO: 2}
    got = model_frequencies(beam_system(JointKind.FIXED, L, s, counts))
    odd = (2 * np.arange(1, 3) - 1) * np.pi / 2
    expected = np.sort(np.concatenate([bending(roots("clamped-free", 3), L, s.EIz, s.rhoA),
                                       bending(roots("clamped-free", 2), L, s.EIy, s.rhoA),
                                       bar(odd, L, s.EA, s.rhoA), bar(odd, L, s.GJ, s.rhoIp)]))
    assert got.shape == expected.shape
    assert np.allclose(got, expected, rtol=1e-9)


@pytest.mark.parametrize("L, s", SECTIONS, ids=["short-stiff", "long-soft"])
def test_free_beam_every_kind(L, s):
    """Free joint (six rigid coordinates): free-free bending in both planes, free-free bar and shaft."""
    counts = {BY: 2, BZ: 1, AX: 1, TO: 1}
    got = model_frequencies(beam_system(JointKind.FREE, L, s, counts))
    expected = np.sort(np.concatenate([bending(roots("free-free", 2), L, s.EIz, s.rhoA),
                                       bending(roots("free-free", 1), L, s.EIy, s.rhoA),
                                       bar(np.array([np.pi]), L, s.EA, s.rhoA),
                                       bar(np.array([np.pi]), L, s.GJ, s.rhoIp)]))
    assert got.shape == expected.shape
    assert np.allclose(got, expected, rtol=1e-9)


@pytest.mark.parametrize("kind, ends", [(JointKind.REVOLUTE, "pinned-free"), (JointKind.PRISMATIC, "sliding-free")])
@pytest.mark.parametrize("L, s", SECTIONS, ids=["short-stiff", "long-soft"])
def test_hinged_and_sliding_root_bending(kind, ends, L, s):
    """Revolute root (pinned-free) and transverse slider (sliding-free), with their rigid coordinate."""
    got = model_frequencies(beam_system(kind, L, s, {BY: 3}))
    assert np.allclose(got, bending(roots(ends, 3), L, s.EIz, s.rhoA), rtol=1e-9)


def test_each_beam_datum_scales_its_frequencies():
    """Doubling EI, rhoA, EA, GJ, rhoIp or the length moves exactly the frequencies theory says."""
    L, s = SECTIONS[0]
    counts = {BY: 1, BZ: 1, AX: 1, TO: 1}
    base = model_frequencies(beam_system(JointKind.FIXED, L, s, counts))

    def changed(length=L, **section):
        fields = {k: getattr(s, k) for k in ("rhoA", "EIz", "EIy", "EA", "GJ", "rhoIp")} | section
        return model_frequencies(beam_system(JointKind.FIXED, length, BeamSection(**fields), counts))

    wy, wz = bending(roots("clamped-free", 1), L, s.EIz, s.rhoA)[0], bending(roots("clamped-free", 1), L, s.EIy, s.rhoA)[0]
    wa, wt = bar(np.pi / 2, L, s.EA, s.rhoA), bar(np.pi / 2, L, s.GJ, s.rhoIp)
    assert np.allclose(base, np.sort([wy, wz, wa, wt]), rtol=1e-9)
    r2 = np.sqrt(2.0)
    cases = [
        (changed(EIz=2 * s.EIz), [wy * r2, wz, wa, wt]),
        (changed(EIy=2 * s.EIy), [wy, wz * r2, wa, wt]),
        (changed(EA=2 * s.EA), [wy, wz, wa * r2, wt]),
        (changed(GJ=2 * s.GJ), [wy, wz, wa, wt * r2]),
        (changed(rhoIp=2 * s.rhoIp), [wy, wz, wa, wt / r2]),
        (changed(rhoA=2 * s.rhoA), [wy / r2, wz / r2, wa / r2, wt]),
        (changed(length=2 * L), [wy / 4, wz / 4, wa / 2, wt / 2]),
    ]
    for got, expected in cases:
        assert np.allclose(got, np.sort(expected), rtol=1e-9)


def test_rigid_beam_is_a_uniform_rod_pendulum():
    """No modes: the beam is a rigid rod, J_O = rhoA L^3 / 3, omega^2 = 3 g / (2 L) whatever rhoA.

    Gravity along +x: the beam (body x) hangs from its root at rest.
    """
    for L, rhoA in ((0.8, 1.5), (1.7, 0.4)):
        system = beam_system(JointKind.REVOLUTE, L, BeamSection(rhoA=rhoA, EIz=1.0), {BY: 0}, gravity=(9.81, 0, 0))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BoundaryWarning)   # a beam without modes may be noted as rigid
            M, K, _ = linearised(derive(system))
        assert M.shape == (1, 1) and M[0, 0] == pytest.approx(rhoA * L ** 3 / 3, rel=1e-12)
        assert np.sqrt(K[0, 0] / M[0, 0]) == pytest.approx(np.sqrt(1.5 * 9.81 / L), rel=1e-12)


# ----------------------------------------------------------------------------- mode options
def test_finite_element_modes_converge_to_the_analytic_ones():
    L, s = SECTIONS[0]
    exact = bending(roots("clamped-free", 3), L, s.EIz, s.rhoA)
    errors = []
    for elements in (4, 8, 16):
        got = model_frequencies(beam_system(JointKind.FIXED, L, s, {BY: 3}, fem_elements=elements))
        errors.append(float(np.abs(got / exact - 1).max()))
    print("FE bending modes, relative error of the first three at 4, 8, 16 elements:", errors)
    assert errors[2] < 1e-4
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10     # O(h^4) of cubic Hermite elements


def test_damping_ratio_is_the_modal_damping_of_the_linearised_model():
    """First-order eigenvalues -zeta omega +- i omega sqrt(1 - zeta^2) for every elastic mode."""
    L, s = SECTIONS[0]
    zeta = 0.03
    M, K, D = linearised(derive(beam_system(JointKind.FIXED, L, s, {BY: 3}, damping_ratio=zeta)))
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    lam = np.linalg.eigvals(np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D]]))
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    assert np.allclose(np.abs(lam), bending(roots("clamped-free", 3), L, s.EIz, s.rhoA), rtol=1e-9)
    assert np.allclose(-lam.real / np.abs(lam), zeta, rtol=1e-9)
    undamped = linearised(derive(beam_system(JointKind.FIXED, L, s, {BY: 3})))[2]
    assert np.abs(undamped).max() == 0.0


# ----------------------------------------------------------------------------- overrides
BEAM_ON = """
name = "override"
[[bodies]]
name = "ground"
type = "ground"
points = {{ O = [0.0, 0.0, 0.0] }}
[[bodies]]
name = "beam"
type = "beam"
length = 1.2
rhoA = 0.9
EI = 25.0
EA = 3.0e5
points = {{ A = 0.0, B = 1.2 }}
[bodies.modes]
{modes}
[[joints]]
name = "root"
kind = "{kind}"
parent = "ground.O"
child = "beam.A"
"""
L_O, RHOA_O, EI_O, EA_O = 1.2, 0.9, 25.0, 3.0e5


def first_set(text: str):
    """The mode set the generated model uses, and the elastic stiffness block of its linearisation."""
    system = model(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundaryWarning)       # an override against the rule is warned about
        inv = flexible_invariants(system)
        eom = derive(system, inv)
    _, K, _ = linearised(eom)
    sl = eom.eta_slices["beam"]
    return inv["beam"].modesets[0], K[sl, sl]


@pytest.mark.parametrize("kind, modes, bc, x1", [
    ("revolute", "bending_y = 2", (BendingBC.PINNED, BendingBC.FREE), roots("pinned-free", 1)[0]),
    ("revolute", 'bending_y = 2\noverride = { B = "pinned" }', (BendingBC.PINNED, BendingBC.PINNED), np.pi),
    ("revolute", 'bending_y = 2\noverride = { A = "clamped" }', (BendingBC.CLAMPED, BendingBC.FREE),
     roots("clamped-free", 1)[0]),
    ("fixed", 'bending_y = 2\noverride = { A = { bending_y = "sliding" } }', (BendingBC.SLIDING, BendingBC.FREE),
     roots("sliding-free", 1)[0]),
], ids=["rule", "B-pinned", "A-clamped", "A-sliding-table"])
def test_bending_override_gives_the_frequency_of_its_conditions(kind, modes, bc, x1):
    ms, K = first_set(BEAM_ON.format(modes=modes, kind=kind))
    assert ms.kind is BY and ms.bc == bc
    w1 = bending(x1, L_O, EI_O, RHOA_O)
    assert ms.omega[0] == pytest.approx(w1, rel=1e-10)
    # the generated model carries the overridden set's stiffness: K_ee = diag(omega^2) of mass-normalised modes
    assert np.allclose(K, np.diag(ms.omega ** 2), rtol=1e-10, atol=1e-10 * ms.omega[-1] ** 2)


@pytest.mark.parametrize("modes, bc, x1", [
    ("axial = 1\nbending_y = 0", (AxialBC.FIXED, AxialBC.FREE), np.pi / 2),
    ('axial = 1\nbending_y = 0\noverride = { A = { axial = "free" } }', (AxialBC.FREE, AxialBC.FREE), np.pi),
    ('axial = 1\nbending_y = 0\noverride = { B = { axial = "fixed" } }', (AxialBC.FIXED, AxialBC.FIXED), np.pi),
], ids=["rule", "A-free", "B-fixed"])
def test_axial_override_gives_the_frequency_of_its_conditions(modes, bc, x1):
    ms, _ = first_set(BEAM_ON.format(modes=modes, kind="fixed"))
    assert ms.kind is AX and ms.bc == bc
    assert ms.omega[0] == pytest.approx(bar(x1, L_O, EA_O, RHOA_O), rel=1e-10)


MATERIAL = """
name = "material"
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }
[[bodies]]
name = "beam"
type = "beam"
length = 0.9
E = 7.0e10
rho = 2700.0
A = 1.0e-4
Iz = 2.0e-10
Iy = 8.0e-10
G = 2.6e10
Ip = 1.0e-9
points = { A = 0.0, B = 0.9 }
[bodies.modes]
bending_y = 1
bending_z = 1
axial = 1
torsion = 1
[[joints]]
name = "weld"
kind = "fixed"
parent = "ground.O"
child = "beam.A"
"""


def test_material_and_section_keys_give_the_section_frequencies():
    """E, rho, A, Iz, Iy, G, Ip of the model file: EIz = E Iz, EIy = E Iy, EA = E A, GJ = G Ip, rhoIp = rho Ip."""
    E, rho, A, Iz, Iy, Gm, Ip, L = 7.0e10, 2700.0, 1.0e-4, 2.0e-10, 8.0e-10, 2.6e10, 1.0e-9, 0.9
    got = model_frequencies(model(MATERIAL))
    x = roots("clamped-free", 1)[0]
    expected = np.sort([bending(x, L, E * Iz, rho * A), bending(x, L, E * Iy, rho * A),
                        bar(np.pi / 2, L, E * A, rho * A), bar(np.pi / 2, L, Gm * Ip, rho * Ip)])
    assert np.allclose(got, expected, rtol=1e-9)
