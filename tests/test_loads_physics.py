"""The loads reach the equations: forces, point and joint springs, dampers, gravity.

Every case is checked against an answer symflex does not compute (closed-form
solutions, static beam theory, sympy.physics.mechanics' KanesMethod, the
energy balance) and run through all three backends of
:mod:`loads_bench`: IDAS, in-process dopri5, and the C program built from
what ``symflex generate`` writes. A load dropped from ``h`` (as the applied
forces and point springs once were, through 490 green tests) or dropped or
mis-signed by one backend fails here by orders of magnitude.

Tolerances: the integrators at ``rtol`` 1e-10 to 1e-12 (``atol = rtol / 100``,
what the exported program uses), and agreement with the independent answer
to 1e-8 (1e-4 for the beam against static beam theory, 1e-10 for ``M`` and
``h`` against Kane). The measured errors are stated next to each bound; with
any one load left out of ``h`` (or mis-signed) 29 to 32 of the module's tests
fail, with modal damping left out 6.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi
import numpy as np
import pytest

from symflex.model import (BeamSection, DeformationKind, FlexibleBeam, Force, Ground, Joint, JointKind, ModeRequest,
                           RigidBody, SpringDamper, System, load_model)

from loads_bench import BACKENDS, HAVE_GCC, Bench

pytestmark = pytest.mark.skipif(not HAVE_GCC, reason="gcc not installed (dopri5 and the exported C need it)")

RTOL = 1e-11

# -- blocks on prismatic joints --------------------------------------------------------------------
#
# Each block (mass MASS) slides along its own unit vector E through the ground origin: its position
# is s E, s = <joint>.tz. Its point spring runs from the ground anchor -D_SPRING E to the block
# (length s + D_SPRING), its point damper from the block to the anchor +D_DAMPER E (length
# D_DAMPER - s). Along the line every load is a generalised force:
#
#     MASS s'' = F.E + MASS g.E - K_P (s + D_SPRING - REST_P) - D_S s' - D_P s' - K_J (s - REST_J) - D_J s'.
#
# Several blocks share one System (and so one compiled model per backend): their coordinates are
# decoupled, so every block follows its own closed form, and a load that reaches the wrong block
# fails two of them.

MASS = 2.0
FORCE = np.array([12.0, 4.0, -6.0])      # world components: only F.E drives a block
GRAVITY = np.array([0.0, -9.81, 0.0])
K_P, REST_P, D_SPRING = 40.0, 2.5, 3.0   # point spring: alone, the equilibrium is s = REST_P - D_SPRING
D_S = 1.5                                # damping of the point spring-damper (one element)
D_P, D_DAMPER = 1.0, 3.0                 # point damper (no stiffness)
K_J, D_J, REST_J = 10.0, 0.6, 0.4        # joint spring-damper on the block's coordinate
S0, V0 = 0.3, -0.7                       # initial position and speed along E
T_END, N_OUT = 3.0, 61


def _unit(v) -> np.ndarray:
    return np.asarray(v, float) / np.linalg.norm(v)


LEVEL = _unit([1.0, 0.0, 0.5])           # perpendicular to gravity
OBLIQUE = _unit([1.0, 2.0, 0.5])


@dataclass(frozen=True)
class Block:
    """One block on its prismatic joint, with the loads it carries (flags) and its initial state."""

    name: str
    axis: np.ndarray
    force: bool = False
    point_spring: bool = False
    spring_damping: float = 0.0
    point_damper: bool = False
    joint_k: float = 0.0
    joint_d: float = 0.0
    s0: float = S0
    v0: float = V0

    def coefficients(self, gravity: np.ndarray) -> tuple[float, float, float]:
        """``(c, K, b)`` of ``MASS s'' + c s' + K s = b`` from the loads above."""
        E = self.axis
        c = self.spring_damping * self.point_spring + D_P * self.point_damper + self.joint_d
        K = K_P * self.point_spring + self.joint_k
        b = (FORCE @ E * self.force + MASS * gravity @ E + K_P * (REST_P - D_SPRING) * self.point_spring
             + self.joint_k * REST_J)
        return c, K, b

    def elements(self):
        """Its ground points, body, joint, springs and forces."""
        n, E = self.name, self.axis
        points = {f"S_{n}": tuple(-D_SPRING * E), f"Q_{n}": tuple(D_DAMPER * E)}
        body = RigidBody(n, MASS, inertia=(0.1, 0.2, 0.3), points={"P": (0.0, 0.0, 0.0)})
        joint = Joint(f"track_{n}", JointKind.PRISMATIC, "ground", "O", n, "P", axis=tuple(E), axis2=(0.0, 0.0, 1.0))
        springs = []
        if self.point_spring:
            springs.append(SpringDamper(f"strut_{n}", K_P, self.spring_damping, rest=REST_P, body_a="ground",
                                        point_a=f"S_{n}", body_b=n, point_b="P"))
        if self.point_damper:
            springs.append(SpringDamper(f"dashpot_{n}", 0.0, D_P, body_a=n, point_a="P", body_b="ground",
                                        point_b=f"Q_{n}"))
        if self.joint_k or self.joint_d:
            springs.append(SpringDamper(f"rail_{n}", self.joint_k, self.joint_d, rest=REST_J, joint=f"track_{n}"))
        forces = [Force(f"push_{n}", n, "P", ("F0", "F1", "F2"))] if self.force else []
        return points, body, joint, springs, forces


def blocks_system(name: str, blocks, gravity) -> System:
    ground_points = {"O": (0.0, 0.0, 0.0)}
    bodies, joints, springs, forces = [], [], [], []
    for blk in blocks:
        points, body, joint, sp, fo = blk.elements()
        ground_points.update(points)
        bodies.append(body)
        joints.append(joint)
        springs += sp
        forces += fo
    return System(name=name, gravity=tuple(gravity), parameters={"F0": FORCE[0], "F1": FORCE[1], "F2": FORCE[2]},
                  bodies=(Ground("ground", points=ground_points), *bodies), joints=tuple(joints),
                  springs=tuple(springs), forces=tuple(forces))


ALL = dict(force=True, point_spring=True, point_damper=True, joint_k=K_J, joint_d=D_J)
#: the loads of one block each
SINGLES = (
    # 1. a constant force from rest, perpendicular to gravity: s = (F.E) t^2 / (2 m)
    Block("force", LEVEL, force=True, s0=0.0, v0=0.0),
    # 2. the point spring from rest: s = se + (s0 - se) cos(sqrt(K_P / m) t), se = REST_P - D_SPRING
    Block("spring", LEVEL, point_spring=True, v0=0.0),
    # 3. the point spring-damper: the damped oscillator
    Block("spring_damper", LEVEL, point_spring=True, spring_damping=D_S),
    # the point damper alone, under gravity: s' relaxes to MASS g.E / D_P as exp(-D_P t / m)
    Block("damper", OBLIQUE, point_damper=True),
    # the joint spring, and the joint spring-damper, under gravity
    Block("joint_spring", OBLIQUE, joint_k=K_J, s0=-0.5, v0=0.0),
    Block("joint_spring_damper", _unit([-1.0, 0.5, 2.0]), joint_k=K_J, joint_d=D_J),
    # gravity alone: free fall along the line, s = s0 + v0 t + (g.E) t^2 / 2
    Block("falling", OBLIQUE),
    # all of them
    Block("all", OBLIQUE, **ALL),
)
ALL_BLOCK = SINGLES[-1]
#: removing one load from "all": the block without it
WITHOUT = {
    "force": Block("no_force", OBLIQUE, **{**ALL, "force": False}),
    "point_spring": Block("no_spring", OBLIQUE, **{**ALL, "point_spring": False}),
    "point_damper": Block("no_damper", OBLIQUE, **{**ALL, "point_damper": False}),
    "joint_spring": Block("no_joint_k", OBLIQUE, **{**ALL, "joint_k": 0.0}),
    "joint_damper": Block("no_joint_d", OBLIQUE, **{**ALL, "joint_d": 0.0}),
}
#: and without gravity: the "all" block in a System of its own with zero gravity
WEIGHTLESS = ALL_BLOCK
ZERO = np.zeros(3)


def line_response(t, *, c: float, K: float, b: float, s0: float, v0: float, m: float = MASS):
    """Closed-form solution of ``m s'' + c s' + K s = b`` (constant b), underdamped or K = 0.

    Returns ``(s, s')`` at the times ``t``.
    """
    t = np.asarray(t, float)
    if K > 0:
        w0 = np.sqrt(K / m)
        zeta = c / (2.0 * np.sqrt(K * m))
        assert zeta < 1.0
        wd = w0 * np.sqrt(1.0 - zeta ** 2)
        se = b / K
        A = s0 - se
        B = (v0 + zeta * w0 * A) / wd
        decay = np.exp(-zeta * w0 * t)
        s = se + decay * (A * np.cos(wd * t) + B * np.sin(wd * t))
        v = decay * ((B * wd - zeta * w0 * A) * np.cos(wd * t) - (A * wd + zeta * w0 * B) * np.sin(wd * t))
        return s, v
    if c == 0:
        return s0 + v0 * t + b * t ** 2 / (2.0 * m), v0 + b * t / m
    vinf = b / c
    decay = np.exp(-c * t / m)
    return s0 + vinf * t + (v0 - vinf) * m / c * (1.0 - decay), vinf + (v0 - vinf) * decay


def block_reference(blk: Block, gravity, t):
    c, K, b = blk.coefficients(np.asarray(gravity, float))
    return line_response(t, c=c, K=K, b=b, s0=blk.s0, v0=blk.v0)


@pytest.fixture(scope="module")
def block_runs(tmp_path_factory):
    """(system, backend) -> {block name: (t, s, s')}: each System derived and compiled once per module."""
    root = tmp_path_factory.mktemp("loads_blocks")
    systems = {"singles": (SINGLES, GRAVITY), "without": (tuple(WITHOUT.values()), GRAVITY),
               "weightless": ((WEIGHTLESS,), ZERO)}
    benches: dict = {}
    runs: dict = {}

    def get(which: str, backend: str) -> dict:
        if (which, backend) not in runs:
            blocks, gravity = systems[which]
            if which not in benches:
                benches[which] = Bench.of(blocks_system(f"blocks_{which}", blocks, gravity), root)
            bench = benches[which]
            names = bench.model.coordinate_names
            y0 = [next(b.s0 for b in blocks if f"track_{b.name}.tz" == n) for n in names]
            yd0 = [next(b.v0 for b in blocks if f"track_{b.name}.tz" == n) for n in names]
            run = bench.run(backend, T_END, N_OUT, y0, yd0, rtol=RTOL)
            runs[which, backend] = {n.split(".")[0][len("track_"):]: (run.t, run.y[:, i], run.yd[:, i])
                                    for i, n in enumerate(names)}
        return runs[which, backend]

    return get


@pytest.mark.parametrize("backend", BACKENDS)
def test_blocks_follow_their_closed_forms(block_runs, backend):
    for blk in SINGLES:
        t, s, v = block_runs("singles", backend)[blk.name]
        s_ref, v_ref = block_reference(blk, GRAVITY, t)
        if blk.name == "force":
            np.testing.assert_allclose(s_ref, (FORCE @ LEVEL) * t ** 2 / (2 * MASS), rtol=1e-14, atol=0)
        if blk.name == "spring":
            se = REST_P - D_SPRING
            np.testing.assert_allclose(s_ref, se + (S0 - se) * np.cos(np.sqrt(K_P / MASS) * t), rtol=0, atol=1e-14)
        # every block moves by 0.2 m or more: a dropped load misses by that much
        assert np.ptp(s_ref) > 0.2, blk.name
        err_s, err_v = np.max(np.abs(s - s_ref)), np.max(np.abs(v - v_ref))
        print(f"{blk.name} {backend}: |s - s_ref| {err_s:.2e}, |s' - s'_ref| {err_v:.2e}")
        # Measured at most 4.6e-10 m / 1.8e-9 m/s (IDAS, the undamped spring), 1.2e-11 / 4.9e-11
        # (dopri5 and the exported C).
        assert err_s <= 1e-8 and err_v <= 1e-8 * max(1.0, np.sqrt(blk.coefficients(GRAVITY)[1] / MASS)), blk.name


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("load", [*WITHOUT, "gravity"])
def test_removing_a_load_changes_the_motion_by_its_physics(block_runs, load, backend):
    """s(all loads) - s(all but one) on the backend = the same difference of the closed forms."""
    t, s_all, v_all = block_runs("singles", backend)["all"]
    if load == "gravity":
        cut, gravity = WEIGHTLESS, ZERO
        _, s_cut, v_cut = block_runs("weightless", backend)["all"]
    else:
        cut, gravity = WITHOUT[load], GRAVITY
        _, s_cut, v_cut = block_runs("without", backend)[cut.name]
    all_ref, cut_ref = block_reference(ALL_BLOCK, GRAVITY, t), block_reference(cut, gravity, t)
    ds_ref, dv_ref = all_ref[0] - cut_ref[0], all_ref[1] - cut_ref[1]
    assert np.max(np.abs(ds_ref)) > 0.1  # the load matters: 10 cm or more
    err_s, err_v = np.max(np.abs((s_all - s_cut) - ds_ref)), np.max(np.abs((v_all - v_cut) - dv_ref))
    print(f"without {load} {backend}: max |ds_ref| {np.max(np.abs(ds_ref)):.3f}, error {err_s:.2e} / {err_v:.2e}")
    # Measured: the loads move the block by 0.14 m (joint damper) to 1.08 m (point spring); the
    # differences agree to 4.9e-10 m / 2.6e-9 m/s (IDAS), 8.3e-12 / 4.0e-11 (dopri5, exported C).
    assert err_s <= 1e-8 and err_v <= 1e-8 * np.sqrt((K_P + K_J) / MASS)


# -- a force on a flexible cantilever's tip, and a cantilever's own weight ----------------------------
#
# Two beams clamped to the ground by fixed joints (the rule gives clamped-free modes), in one
# System. The first bends in the x-y plane under a tip force in y, ramped up over two periods of
# its first mode and then held; the second bends in the x-z plane under gravity (along -z, which
# the first cannot feel: it has no x-z modes). Modal damping (ratio 0.5) lets the transients die
# out. The tip deflections then are the static ones of Euler-Bernoulli theory, F L^3 / (3 EI) and
# -rhoA g L^4 / (8 EI), up to the truncation of the mode series: with 10 modes
# sum_i phi_i(L)^2 / (beta_i^4 EI) misses 4.1e-5 of the first.

BEAM_L, BEAM_EI, BEAM_RHOA = 1.0, 1.0, 1.0
TIP_F = 0.3                               # static tip deflection 0.1
BEAM_G = 0.4                              # static tip deflection -0.05
BEAM_MODES, BEAM_ZETA = 10, 0.5
OMEGA1 = 1.8751040687 ** 2 * np.sqrt(BEAM_EI / BEAM_RHOA) / BEAM_L ** 2   # first clamped-free frequency
RAMP = 2 * (2 * np.pi / OMEGA1)
BEAM_T_END = 12.0


def cantilever_system() -> System:
    section = BeamSection(rhoA=BEAM_RHOA, EIz=BEAM_EI, EIy=BEAM_EI)

    def beam(name, kind):
        return FlexibleBeam(name, BEAM_L, section, points={"A": 0.0, "B": BEAM_L},
                            modes=ModeRequest(counts=((kind, BEAM_MODES),), damping_ratio=BEAM_ZETA))

    return System(name="cantilevers", gravity=(0.0, 0.0, -BEAM_G), parameters={"F0": TIP_F, "Tr": RAMP},
                  bodies=(Ground("ground", points={"O": (0.0, 0.0, 0.0), "O2": (0.0, 0.0, 3.0)}),
                          beam("pushed", DeformationKind.BENDING_Y), beam("heavy", DeformationKind.BENDING_Z)),
                  joints=(Joint("clamp", JointKind.FIXED, "ground", "O", "pushed", "A"),
                          Joint("clamp2", JointKind.FIXED, "ground", "O2", "heavy", "A")),
                  forces=(Force("tip", "pushed", "B", ("0", "where(t < Tr, F0*t/Tr, F0)", "0")),))


@pytest.fixture(scope="module")
def cantilever(tmp_path_factory):
    return Bench.of(cantilever_system(), tmp_path_factory.mktemp("loads_cantilever"))


def test_cantilever_has_clamped_free_modes(cantilever):
    """The rule's modes: omega_1 = 1.8751^2 sqrt(EI / rhoA) / L^2 from M and K = -dh/dy at rest, twice."""
    cm = cantilever.model
    zero = np.zeros(cm.ny)
    M = np.array(casadi.Function("M", [cm.y, cm.t, cm.p], [cm.M])(zero, 0.0, cm.p_values))
    K = -np.array(casadi.Function("K", [cm.y, cm.yd, cm.t, cm.p], [casadi.jacobian(cm.h, cm.y)])(
        zero, zero, 0.0, cm.p_values))
    omega = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    assert omega.size == 2 * BEAM_MODES
    # clamped-free beta_2 L, beta_3 L: 4.694091, 7.854757; each frequency twice (two equal beams)
    ratios = [1.0, (4.6940911 / 1.8751041) ** 2, (7.8547574 / 1.8751041) ** 2]
    np.testing.assert_allclose(omega[:6] / OMEGA1, np.repeat(ratios, 2), rtol=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_slow_tip_force_and_own_weight_give_the_static_cantilever_deflections(cantilever, backend):
    eom = cantilever.eom
    ny = cantilever.model.ny
    # 10 damped modes over 12 s are stiff for an explicit method (its step is bound by stability at
    # omega_10 ~ 890 rad/s): dopri5 runs on past its stiffness test here, the answer is under test
    run = cantilever.run(backend, BEAM_T_END, 25, np.zeros(ny), np.zeros(ny), rtol=1e-10, stop_stiff=False)
    expected = {"pushed": (1, TIP_F * BEAM_L ** 3 / (3 * BEAM_EI)),
                "heavy": (2, -BEAM_RHOA * BEAM_G * BEAM_L ** 4 / (8 * BEAM_EI))}
    for body, (axis, static) in expected.items():
        _, Phi, _ = eom.bodies[body].nodes["B"]
        tip = np.array(Phi.subs(cantilever.p), float)[axis]   # u(L) along the load = tip . eta
        u = run.y[:, eom.eta_slices[body]] @ tip
        rel = u[-1] / static - 1
        print(f"{body} {backend}: u(t_end) / static - 1 = {rel:.3e}")
        # Measured on all three backends: the tip force -4.088e-5 (the 10-mode truncation is
        # -4.086e-5), the weight -5.0e-7; over the last quarter of the run within 4.1e-5.
        assert abs(rel) <= 1e-4
        assert np.max(np.abs(u[-6:] / static - 1)) <= 1e-4
        # and it got there by bending in the load's direction, from zero
        assert u[0] == 0.0 and np.all(u[1:] * np.sign(static) > 0)


# -- a rigid double pendulum with every load, against sympy.physics.mechanics ---------------------
#
# Two rigid links on revolute joints about z, under gravity (-y), with a time-dependent force at the
# tip T of link 2 (with an out-of-plane component that the joints carry), a constant-plus-harmonic
# force at a point C of link 1, a spring-damper on the elbow, a damper on the shoulder, a
# point spring-damper from a ground anchor S to T and one between C and T (both ends moving). Kane's method with the same coordinates
# (q1 = shoulder.rz, absolute; q2 = elbow.rz, relative) and speeds u = q' gives
# M_K(q) u' = f_K(q, u, t), which must be symflex's M and h.

DP = dict(m1=1.3, m2=0.8, L1=1.0, L2=0.8, c1=(0.45, 0.05), c2=(0.35, -0.04), C=(0.5, 0.1),
          I1=(0.01, 0.09, 0.11), I2=(0.005, 0.05, 0.06), g=9.81, S=(0.6, -2.4),
          k_e=6.0, d_e=0.3, rest_e=0.4, d_s=0.15, k_t=25.0, d_t=0.4, rest_t=1.2, k_c=8.0, d_c=0.6, rest_c=0.5,
          F0=2.0, F1=1.5, w=3.0)
DP_FORCES = {"tip": ("F0*sin(w*t)", "F1*cos(2*t) - 0.5", "3*t"), "mid": ("2*cos(3*t)", "1.5", "0")}
DP_Y0, DP_YD0 = (-0.6, 0.9), (0.5, -1.0)
DP_T_END, DP_N_OUT = 2.0, 41


def double_pendulum_system() -> System:
    d = DP
    return System(
        name="loaded_double_pendulum", gravity=(0.0, -d["g"], 0.0),
        parameters={"F0": d["F0"], "F1": d["F1"], "w": d["w"]},
        bodies=(Ground("ground", points={"O": (0.0, 0.0, 0.0), "S": (*d["S"], 0.0)}),
                RigidBody("link1", d["m1"], com=(*d["c1"], 0.0), inertia=d["I1"],
                          points={"A": (0.0, 0.0, 0.0), "B": (d["L1"], 0.0, 0.0), "C": (*d["C"], 0.0)}),
                RigidBody("link2", d["m2"], com=(*d["c2"], 0.0), inertia=d["I2"],
                          points={"A": (0.0, 0.0, 0.0), "T": (d["L2"], 0.0, 0.0)})),
        joints=(Joint("shoulder", JointKind.REVOLUTE, "ground", "O", "link1", "A"),
                Joint("elbow", JointKind.REVOLUTE, "link1", "B", "link2", "A")),
        springs=(SpringDamper("elbow_sd", d["k_e"], d["d_e"], rest=d["rest_e"], joint="elbow"),
                 SpringDamper("shoulder_d", 0.0, d["d_s"], joint="shoulder"),
                 SpringDamper("tether", d["k_t"], d["d_t"], rest=d["rest_t"], body_a="ground", point_a="S",
                              body_b="link2", point_b="T"),
                 SpringDamper("coupler", d["k_c"], d["d_c"], rest=d["rest_c"], body_a="link1", point_a="C",
                              body_b="link2", point_b="T")),
        forces=(Force("tip", "link2", "T", DP_FORCES["tip"]), Force("mid", "link1", "C", DP_FORCES["mid"])))


def kane_double_pendulum():
    """``(M_K(q), f_K(q, u, t))`` as numeric functions, from sympy.physics.mechanics.KanesMethod."""
    import sympy as sp
    from sympy.physics import mechanics as me

    d = DP
    q1, q2, u1, u2 = me.dynamicsymbols("q1 q2 u1 u2")
    t = me.dynamicsymbols._t
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", [q1, N.z])
    B = A.orientnew("B", "Axis", [q2, A.z])
    A.set_ang_vel(N, u1 * N.z)
    B.set_ang_vel(A, u2 * A.z)
    O = me.Point("O")
    O.set_vel(N, 0)
    S = O.locatenew("S", d["S"][0] * N.x + d["S"][1] * N.y)
    G1 = O.locatenew("G1", d["c1"][0] * A.x + d["c1"][1] * A.y)
    C = O.locatenew("C", d["C"][0] * A.x + d["C"][1] * A.y)
    E = O.locatenew("E", d["L1"] * A.x)
    for P in (G1, C, E):
        P.v2pt_theory(O, N, A)
    G2 = E.locatenew("G2", d["c2"][0] * B.x + d["c2"][1] * B.y)
    T = E.locatenew("T", d["L2"] * B.x)
    for P in (G2, T):
        P.v2pt_theory(E, N, B)
    link1 = me.RigidBody("link1", G1, A, d["m1"], (me.inertia(A, *d["I1"]), G1))
    link2 = me.RigidBody("link2", G2, B, d["m2"], (me.inertia(B, *d["I2"]), G2))
    F0, F1, w = d["F0"], d["F1"], d["w"]
    tip = F0 * sp.sin(w * t) * N.x + (F1 * sp.cos(2 * t) - 0.5) * N.y + 3 * t * N.z
    mid = 2 * sp.cos(3 * t) * N.x + 1.5 * N.y
    tau_e = -d["k_e"] * (q2 - d["rest_e"]) - d["d_e"] * u2
    tau_s = -d["d_s"] * u1
    rel = T.pos_from(S)
    length = rel.magnitude()
    e = rel / length
    tension = d["k_t"] * (length - d["rest_t"]) + d["d_t"] * T.vel(N).dot(e)
    rel_c = T.pos_from(C)  # the coupler, between two moving points: equal and opposite forces
    length_c = rel_c.magnitude()
    e_c = rel_c / length_c
    tension_c = d["k_c"] * (length_c - d["rest_c"]) + d["d_c"] * (T.vel(N) - C.vel(N)).dot(e_c)
    loads = [(G1, -d["m1"] * d["g"] * N.y), (G2, -d["m2"] * d["g"] * N.y), (T, tip), (C, mid),
             (B, tau_e * N.z), (A, -tau_e * N.z + tau_s * N.z), (T, -tension * e),
             (T, -tension_c * e_c), (C, tension_c * e_c)]
    kane = me.KanesMethod(N, q_ind=[q1, q2], u_ind=[u1, u2], kd_eqs=[q1.diff(t) - u1, q2.diff(t) - u2])
    kane.kanes_equations([link1, link2], loads)
    x = [q1, q2, u1, u2, t]
    return sp.lambdify(x, kane.mass_matrix, "numpy"), sp.lambdify(x, kane.forcing, "numpy")


LOADED_DOUBLE_PENDULUM_TOML = """
name = "loaded_double_pendulum"
gravity = [0.0, -9.81, 0.0]

[parameters]
F0 = 2.0
F1 = 1.5
w = 3.0

[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0], S = [0.6, -2.4, 0.0] }

[[bodies]]
name = "link1"
mass = 1.3
com = [0.45, 0.05, 0.0]
inertia = [0.01, 0.09, 0.11]
points = { A = [0.0, 0.0, 0.0], B = [1.0, 0.0, 0.0], C = [0.5, 0.1, 0.0] }

[[bodies]]
name = "link2"
mass = 0.8
com = [0.35, -0.04, 0.0]
inertia = [0.005, 0.05, 0.06]
points = { A = [0.0, 0.0, 0.0], T = [0.8, 0.0, 0.0] }

[[joints]]
name = "shoulder"
kind = "revolute"
parent = "ground.O"
child = "link1.A"

[[joints]]
name = "elbow"
kind = "revolute"
parent = "link1.B"
child = "link2.A"

[[springs]]
name = "elbow_sd"
joint = "elbow"
stiffness = 6.0
damping = 0.3
rest = 0.4

[[springs]]
name = "shoulder_d"
joint = "shoulder"
damping = 0.15

[[springs]]
name = "tether"
a = "ground.S"
b = "link2.T"
stiffness = 25.0
damping = 0.4
rest = 1.2

[[springs]]
name = "coupler"
a = "link1.C"
b = "link2.T"
stiffness = 8.0
damping = 0.6
rest = 0.5

[[forces]]
name = "tip"
at = "link2.T"
components = ["F0*sin(w*t)", "F1*cos(2*t) - 0.5", "3*t"]

[[forces]]
name = "mid"
at = "link1.C"
components = ["2*cos(3*t)", "1.5", "0"]
"""


def test_model_file_carries_the_same_loads(tmp_path):
    """The TOML form of the loaded double pendulum builds the System the tests above derive."""
    path = tmp_path / "loaded_double_pendulum.toml"
    path.write_text(LOADED_DOUBLE_PENDULUM_TOML)
    system = load_model(path)
    assert system == double_pendulum_system()
    assert len(system.springs) == 4 and len(system.forces) == 2


@pytest.fixture(scope="module")
def double_pendulum(tmp_path_factory):
    bench = Bench.of(double_pendulum_system(), tmp_path_factory.mktemp("loads_dp"))
    assert bench.model.coordinate_names == ("shoulder.rz", "elbow.rz")
    return bench


@pytest.fixture(scope="module")
def kane():
    return kane_double_pendulum()


def _kane_rhs(kane):
    M_K, f_K = kane

    def rhs(t, x):
        M = np.asarray(M_K(*x, t), float)
        return np.concatenate([x[2:], np.linalg.solve(M, np.asarray(f_K(*x, t), float).ravel())])

    return rhs


@pytest.mark.parametrize("source", ["casadi", "c_export"])
def test_double_pendulum_M_and_h_equal_kanes(double_pendulum, kane, source):
    """On 20 random states and times: symflex's M and h (CasADi, or the exported C) = Kane's M_K, f_K."""
    M_K, f_K = kane
    cm = double_pendulum.model
    if source == "casadi":
        fM = casadi.Function("M", [cm.y, cm.t, cm.u, cm.p], [cm.M])
        fh = casadi.Function("h", [cm.y, cm.yd, cm.t, cm.u, cm.p], [cm.h])
    else:
        fns = double_pendulum.exported_functions()
        fM, fh = fns["M"], fns["h"]
    rng = np.random.default_rng(5)
    worst_M = worst_h = 0.0
    for _ in range(20):
        q, u, t = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3.0, 3.0, 2), float(rng.uniform(0.0, 2.0))
        M_ref = np.asarray(M_K(*q, *u, t), float)
        h_ref = np.asarray(f_K(*q, *u, t), float).ravel()
        M = np.array(fM(q, t, [], cm.p_values))      # no inputs: the empty u after t
        h = np.array(fh(q, u, t, [], cm.p_values)).ravel()
        worst_M = max(worst_M, np.max(np.abs(M - M_ref)) / np.max(np.abs(M_ref)))
        worst_h = max(worst_h, np.max(np.abs(h - h_ref)) / np.max(np.abs(h_ref)))
    # Measured: 5.7e-16 (M) and 4.0e-15 (h) relative to the largest entry, on both.
    print(f"{source}: M {worst_M:.1e}, h {worst_h:.1e}")
    assert worst_M <= 1e-10 and worst_h <= 1e-10


@pytest.fixture(scope="module")
def kane_trajectory(kane):
    from scipy.integrate import solve_ivp

    t = np.linspace(0.0, DP_T_END, DP_N_OUT)
    sol = solve_ivp(_kane_rhs(kane), (0.0, DP_T_END), [*DP_Y0, *DP_YD0], method="DOP853", t_eval=t,
                    rtol=1e-13, atol=1e-13)
    assert sol.success
    return t, sol.y.T


@pytest.mark.parametrize("backend", BACKENDS)
def test_double_pendulum_trajectory_equals_kanes(double_pendulum, kane_trajectory, backend):
    t_ref, x_ref = kane_trajectory
    run = double_pendulum.run(backend, DP_T_END, DP_N_OUT, DP_Y0, DP_YD0, rtol=1e-12)
    np.testing.assert_allclose(run.t, t_ref, rtol=1e-14, atol=1e-14)
    err_y = np.max(np.abs(run.y - x_ref[:, :2]))
    err_yd = np.max(np.abs(run.yd - x_ref[:, 2:])) / np.max(np.abs(x_ref[:, 2:]))
    print(f"{backend}: |y - y_K| {err_y:.2e} rad, |yd - yd_K| / max|yd_K| {err_yd:.2e}")
    # Measured 3.0e-11 / 4.1e-11 (IDAS), 6.0e-13 / 1.1e-12 (dopri5 and the exported C).
    assert np.ptp(x_ref[:, 0]) > 0.5  # it does swing
    assert err_y <= 1e-8 and err_yd <= 1e-8


# -- energy balance: E(t) - E(0) = work of the applied forces - dissipation -----------------------
#
# The double pendulum above, and the same with link 1 a flexible beam (3 pinned-free bending modes,
# modal damping) carrying the second force and the coupler's end at its midpoint M, and a third
# point spring-damper (the brace) from a ground anchor S2 to M. E is symflex's energy (1/2 yd^T M yd + gravity + springs + strain); the
# power of the loads comes from this file's own planar kinematics of the force and spring points
# (for the beam: its mode shapes at the nodes, Phi, Psi, as data):
#
#     dE/dt = F_tip . v_T + F_mid . v_C - d_e q2'^2 - d_s q1'^2 - sum d l'^2 - eta'^T D_e eta'
#
# (the sum over the point dampers: tether, coupler, and on the beam the brace).
#
# Integrated by Romberg's method over 2^12 + 1 samples and checked at t_end / 4, t_end / 2 and
# t_end, to 1e-8 of the sum of the terms' magnitudes (at most 2.2e-7 J); every term reaches 0.1 J,
# so a load missing from h (or from one backend) misses the balance by 4e5 times that or more.

FLEX = dict(EI=5.0, rhoA=2.7, zeta=0.02, modes=3, S2=(0.5, 1.2), k_b=15.0, d_b=0.3, rest_b=0.8)
EB_T_END, EB_N_OUT = 2.0, 2 ** 12 + 1


def flexible_double_pendulum_system() -> System:
    rigid = double_pendulum_system()
    d, f = DP, FLEX
    beam = FlexibleBeam("link1", d["L1"], BeamSection(rhoA=f["rhoA"], EIz=f["EI"]),
                        points={"A": 0.0, "M": d["L1"] / 2, "B": d["L1"]},
                        modes=ModeRequest(counts=((DeformationKind.BENDING_Y, f["modes"]),), damping_ratio=f["zeta"]))
    ground = Ground("ground", points={"O": (0.0, 0.0, 0.0), "S": (*d["S"], 0.0), "S2": (*f["S2"], 0.0)})
    brace = SpringDamper("brace", f["k_b"], f["d_b"], rest=f["rest_b"], body_a="ground", point_a="S2",
                         body_b="link1", point_b="M")
    # the coupler runs from the beam's midpoint M
    springs = tuple(dataclasses.replace(sp, point_a="M") if sp.name == "coupler" else sp for sp in rigid.springs)
    return dataclasses.replace(
        rigid, name="loaded_flexible_pendulum", bodies=(ground, beam, rigid.bodies[2]),
        springs=(*springs, brace),
        forces=(rigid.forces[0], Force("mid", "link1", "M", DP_FORCES["mid"])))


def applied_forces(t) -> dict:
    """World components (planar x, y) of the two forces at the times t, from DP_FORCES written out."""
    d = DP
    return {"tip": np.stack([d["F0"] * np.sin(d["w"] * t), d["F1"] * np.cos(2 * t) - 0.5], axis=-1),
            "mid": np.stack([2 * np.cos(3 * t), np.full_like(t, 1.5)], axis=-1)}


def planar_velocities(bench: Bench, mid: str):
    """Numeric ``(y, yd) -> {point: (r, v)}`` of the points T (link 2 tip) and ``link1.<mid>``.

    Link 1's frame follows the shoulder angle and, for a beam, turns back by the section rotation
    at its joint node A (the joint angle is measured between the sections): A_1 = R(q1 - psi_A),
    r_1 = -A_1 (c_A + Phi_A eta); link 2 turns with the section at B: A_2 = A_1 R(psi_B + q2).
    """
    import sympy as sp

    ny = bench.model.ny
    y, yd = sp.Matrix(sp.symbols(f"y0:{ny}")), sp.Matrix(sp.symbols(f"v0:{ny}"))
    eta = y[2:, :]

    def R(a):
        return sp.Matrix([[sp.cos(a), -sp.sin(a)], [sp.sin(a), sp.cos(a)]])

    flexible = ny > 2
    if flexible:
        def node(point):
            c, Phi, Psi = (np.array(m.subs(bench.p), float) for m in bench.eom.bodies["link1"].nodes[point])
            # planar bending only: u_y and theta_z alone
            assert not Phi[[0, 2]].any() and not Psi[:2].any()
            return c.ravel()[:2], sp.Matrix(Phi[:2]) * eta, (sp.Matrix(Psi[2:3]) * eta)[0]

        cA, uA, psiA = node("A")
        A1 = R(y[0] - psiA)
        r1 = -A1 * (sp.Matrix(cA) + uA)

        def on_link1(point):
            c, u, psi = node(point)
            return r1 + A1 * (sp.Matrix(c) + u), psi
    else:
        A1 = R(y[0])
        body = bench.system.body("link1")

        def on_link1(point):
            return A1 * sp.Matrix(body.point(point)[:2]), 0

    rB, psiB = on_link1("B")
    T = rB + A1 * R(psiB + y[1]) * sp.Matrix([DP["L2"], 0])
    P = on_link1(mid)[0]
    args = [*y, *yd]
    out = {}
    for name, r in (("T", T), (mid, P)):
        r_fn, v_fn = sp.lambdify(args, list(r), "numpy"), sp.lambdify(args, list(r.jacobian(y) * yd), "numpy")

        def along(Y, V, r_fn=r_fn, v_fn=v_fn):
            """Positions and velocities (n, 2) along a trajectory's samples."""
            cols = [*Y.T, *V.T]
            # a constant entry (e.g. 0) comes back as a scalar: broadcast it to the samples
            return tuple(np.column_stack([np.broadcast_to(c, Y.shape[:1]) for c in fn(*cols)]) for fn in (r_fn, v_fn))

        out[name] = along
    return out


@pytest.fixture(scope="module")
def flexible_pendulum(tmp_path_factory):
    bench = Bench.of(flexible_double_pendulum_system(), tmp_path_factory.mktemp("loads_fdp"))
    assert bench.model.coordinate_names == ("shoulder.rz", "elbow.rz", "link1.eta1", "link1.eta2", "link1.eta3")
    return bench


@pytest.fixture(scope="module")
def energy_cases(double_pendulum, flexible_pendulum):
    """which -> (bench, the point of the mid force, its kinematics), built once."""
    return {"rigid": (double_pendulum, "C", planar_velocities(double_pendulum, "C")),
            "flexible": (flexible_pendulum, "M", planar_velocities(flexible_pendulum, "M"))}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("which", ["rigid", "flexible"])
def test_energy_balance_with_forces_and_dampers(energy_cases, which, backend):
    from scipy.integrate import romb

    bench, mid, kin = energy_cases[which]
    cm = bench.model
    y0 = np.zeros(cm.ny)
    y0[:2] = DP_Y0
    yd0 = np.zeros(cm.ny)
    yd0[:2] = DP_YD0
    run = bench.run(backend, EB_T_END, EB_N_OUT, y0, yd0, rtol=1e-12)
    t, Y, V = run.t, run.y, run.yd
    energy = (bench.exported_functions()["energy"] if backend == "c_export"
              else casadi.Function("E", [cm.y, cm.yd, cm.t, cm.u, cm.p], [cm.energy]))
    E = np.array(energy.map(t.size)(Y.T, V.T, t, np.zeros((0, t.size)), cm.p_values)).ravel()
    F = applied_forces(t)
    rT, vT = kin["T"](Y, V)
    rP, vP = kin[mid](Y, V)
    d, f = DP, FLEX
    terms = {"work tip": np.sum(F["tip"] * vT, axis=1), "work mid": np.sum(F["mid"] * vP, axis=1),
             "elbow damper": -d["d_e"] * V[:, 1] ** 2, "shoulder damper": -d["d_s"] * V[:, 0] ** 2}
    eT = (rT - np.array(d["S"])) / np.linalg.norm(rT - np.array(d["S"]), axis=1)[:, None]
    terms["tether damper"] = -d["d_t"] * np.sum(eT * vT, axis=1) ** 2
    eC = (rT - rP) / np.linalg.norm(rT - rP, axis=1)[:, None]
    terms["coupler damper"] = -d["d_c"] * np.sum(eC * (vT - vP), axis=1) ** 2
    if which == "flexible":
        eP = (rP - np.array(f["S2"])) / np.linalg.norm(rP - np.array(f["S2"]), axis=1)[:, None]
        terms["brace damper"] = -f["d_b"] * np.sum(eP * vP, axis=1) ** 2
        De = np.array(bench.eom.bodies["link1"].De.subs(bench.p), float)
        terms["modal damping"] = -np.einsum("ni,ij,nj->n", V[:, 2:], De, V[:, 2:])
    dt = t[1] - t[0]
    # the balance at t_end / 4, t_end / 2 and t_end (2^k + 1 samples each, for Romberg)
    for n in (2 ** 10 + 1, 2 ** 11 + 1, 2 ** 12 + 1):
        parts = {k: romb(p[:n], dt) for k, p in terms.items()}
        balance = E[n - 1] - E[0] - sum(parts.values())
        scale = sum(abs(v) for v in parts.values())
        # Measured imbalance at most 1.7e-10 J (IDAS, rigid), 9e-12 (IDAS, flexible), 6.1e-12
        # (dopri5 and C, rigid), 1.4e-13 (dopri5 and C, flexible) against sums of the terms of
        # 11.7-21.7 J.
        print(f"{which} {backend} t={t[n - 1]:.2f}: dE {E[n - 1] - E[0]:+.4f}, "
              + ", ".join(f"{k} {v:+.4f}" for k, v in parts.items()) + f"; imbalance {balance:.2e}")
        assert abs(balance) <= 1e-8 * scale
    assert all(abs(v) >= 0.1 for v in parts.values()), parts
