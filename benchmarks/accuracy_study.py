r"""Where the part-4 differences (symflex vs Exudyn ANCF, ``accuracy.py``) come from.

Usage::

    python benchmarks/accuracy_study.py [--only rod pendulum bounds] [--no-ritz]

Prints Markdown tables (about 14 minutes on one core; the Ritz models built here
take about 6 of them, ``--no-ritz`` skips them). Everything runs one case at a
time in this process.

Question: with geometric stiffening the rod's mid-point deflection differed
from ANCF by 0.17 % (7.9e-6 m) in one run of part 4 and 0.48 % (2.3e-5 m) in a
later one. Candidates: the stiffening form (first-order vs exact kinetic
energy of the foreshortened field), the initial conditions, symflex's mode
count and tolerance, the ANCF mesh, step and element options. The tables:

1. **Reproduction** of the benchmark's rows with the functions of
   ``accuracy.py`` (8 modes, reltol 1e-10, ANCF 32 elements; slider crank
   8400 steps, pendulum 8000).
2. **Causes, one at a time** (rod, pendulum): symflex's form, initial
   conditions (``old``: the rule before commit 757561c, all coordinates free
   in the consistent initialisation, so its minimum-norm correction starts the
   rod with elastic speeds), modes 4/8/12, reltol, formulation; ANCF mesh
   16/32/64, steps, ``useReducedOrderIntegration`` 1/2, ``EA`` scaled (the
   axial stretch); and an independent geometrically exact, *inextensible*
   reference: the flexible body as a chain of ``n`` rigid segments (mass
   :math:`\rho A\ell`, inertia :math:`\rho A\ell^3/12`: the centre line's
   mass) joined by revolute joints with rotational springs :math:`EI/\ell`.
3. **Ritz models built here** from their energies (CasADi, Lagrange's
   equations by AD, integrated by symflex's own ``simulate``), which
   reproduce symflex's two forms and add the terms both leave out:
   ``T``: ``first`` (:math:`T_{lin} + \int \dot R_0\cdot\dot U\,dm`),
   ``exact`` (:math:`\tfrac12\int|v|^2 dm` of the field :math:`(x + w, u)`),
   ``first+T3`` (first plus the cubic part :math:`\dot\theta\int\rho A(\dot u w
   - u\dot w)` of the exact one, i.e. without its quartic part
   :math:`T_4 = \tfrac12\int\rho A(\dot w^2 + \dot\theta^2 w^2)`);
   ``w``: ``quad`` (:math:`-\tfrac12\int u'^2`) or ``exact``
   (:math:`-\int(1-\sqrt{1-u'^2})`); ``V``: ``lin``
   (:math:`\tfrac12\int EI u''^2`), ``quartic`` (:math:`\tfrac12\int EI
   u''^2(1+u'^2)`) or ``exact`` (:math:`\tfrac12\int EI u''^2/(1-u'^2)`, the
   inextensible beam's curvature :math:`u''/\sqrt{1-u'^2}`).
4. **Bounds** of the small-deformation theory with the rod's actual axial
   force and deflection.

Differences are the max over the 201-point grid of the benchmark's measures
(rod: mid-point deflection from the chord; pendulum: link-1 tip position,
tip deflection from the pin tangent, mid-point deflection from the chord).

Findings (this script's run, rod unless said):

* The form moved it: first-order 7.94e-6 m, exact 2.29e-5 m against ANCF
  32 x 8400, same initial conditions. The old initial conditions give 1.8e-4 m
  (the rod starts with elastic speeds), so neither earlier run used them.
  Exact form with 4 or 12 modes: 1.0e-6 / 4e-8 m from 8 modes; reltol
  1e-8..1e-12 and GGL: < 1e-9 m; ANCF mesh 16/32/64: 1.7e-7 m;
  useReducedOrderIntegration: < 1e-9 m; ANCF steps 8400 -> 33600: 3.8e-6 m.
* Truth: the 128-segment chain agrees with ANCF at EA x 100 to 2.8e-7 m and
  with ANCF at the real EA to 3.8e-6 m (the axial stretch). The first-order
  form is 7.0e-6 m from the chain, the exact form 2.37e-5 m.
* No implementation error: Lagrange's equations of the two documented kinetic
  energies, built here independently, reproduce symflex's runs to 3e-11 and
  6e-11 m. The exact form keeps the quartic inertia terms T4 (effect 2.7e-5 m)
  but, like the first-order form, only the linear bending energy: the quartic
  curvature energy 1/2 EI u''^2 u'^2 of the same order has an effect of
  2.3e-5 m the other way. Both dropped (first-order form) nearly cancel; exact
  T plus that energy is 1.1e-6 m from the chain, with exact foreshortening and
  curvature 3.1e-7 m.
* Pendulum: at 8 modes the difference is mode truncation (4/8/12/16 modes:
  6.5e-5/1.2e-5/9.7e-6/9.6e-6 m tip, exact form, vs ANCF 64 x 32000); with 16-20
  modes the first-order form is 2.8e-6 m (tip) / 3.3e-6 m (mid) from ANCF, the
  exact form 9.6e-6 / 1.8e-5 m. ANCF's own pendulum run at 32 x 8000 was off the
  output grid before the fix of exudyn_models (1.54e-5 s).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _env  # noqa: E402,F401  (single-threaded BLAS before numpy)
import accuracy as acc  # noqa: E402
import exudyn_models as em  # noqa: E402
import numpy as np  # noqa: E402

N_OUT = 201
DELTA = 1e-4           # pendulum: the pin tangent from the points at 0 and DELTA * L (as accuracy.run)
SC_STEPS, DP_STEPS = 8400, 8000


# --------------------------------------------------------------------------------------------- symflex
def old_initial_conditions(system, model):
    """``initial_conditions`` as before commit 757561c: the modal coordinates and speeds not held."""
    from symflex.simulate.from_system import initial_conditions

    kw = initial_conditions(system, model)
    names = tuple(model.coordinate_names)
    flexible = {b.name for b in system.flexible_bodies}
    modal = {n for n in names if n.rsplit(".", 1)[0] in flexible and n.rsplit(".", 1)[-1].startswith("eta")}
    kw["fixed"] = [k for k in kw["fixed"] if k not in modal]
    kw["fixed_speeds"] = [k for k in kw["fixed_speeds"] if k not in modal]
    if not system.drivers:
        kw["fixed_speeds"] = sorted(set(kw["fixed"]) | set(kw["yd0"]))
    return kw


def symflex_run(system, body, xs, *, modes=8, stiff=True, form="exact", ic="current", reltol=acc.REF_TOL,
                formulation=None):
    """(t, points (n_t, len(xs), 2), trajectory) as :func:`accuracy.symflex_points`, with the study's switches."""
    from symflex.eom import derive
    from symflex.flex.stiffening import StiffeningForm, with_form
    from symflex.numeric.model import casadi_model
    from symflex.pipeline import flexible_invariants
    from symflex.simulate import simulate
    from symflex.build import with_modes
    from symflex.simulate.from_system import initial_conditions

    system = with_modes(system, modes)
    if stiff:
        system = acc.with_stiffening(system, body)
    inv = flexible_invariants(system)
    if stiff and form == "first":
        inv = with_form(inv, StiffeningForm.FIRST_ORDER)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")         # the first-order form's definiteness warning
        eom = derive(system, inv)
    cm = casadi_model(eom, samples={body: inv[body].shape_samples(np.asarray(xs, float))})
    kw = initial_conditions(system, cm) if ic == "current" else old_initial_conditions(system, cm)
    if formulation:
        kw["formulation"] = formulation
    traj = simulate(cm, system.simulation.t_end, n_out=N_OUT, reltol=reltol, abstol=reltol * 1e-2, **kw)
    pts = np.asarray(traj.outputs[f"{body}.r"]).reshape(len(traj.t), len(xs), 3)[:, :, :2]
    return np.asarray(traj.t), pts, traj


# ---------------------------------------------------------------------------------------------- Exudyn
@contextlib.contextmanager
def ancf_options(**kw):
    """Extra keyword arguments for every ``ObjectANCFCable2D`` that ``exudyn_models`` builds."""
    import exudyn.itemInterface as ii

    orig = ii.ObjectANCFCable2D

    def patched(*a, **k):
        k.update(kw)
        return orig(*a, **k)

    ii.ObjectANCFCable2D = patched
    try:
        yield
    finally:
        ii.ObjectANCFCable2D = orig


@contextlib.contextmanager
def exudyn_settings(**kw):
    """``exudyn_models._settings`` with attributes overridden (dotted paths of SimulationSettings)."""
    orig = em._settings

    def patched(exu, *a, **k):
        s = orig(exu, *a, **k)
        for path, value in kw.items():
            obj = s
            *head, last = path.split(".")
            for part in head:
                obj = getattr(obj, part)
            setattr(obj, last, value)
        return s

    em._settings = patched
    try:
        yield
    finally:
        em._settings = orig


# exudyn_models' Newton settings before the fix of this study (adaptive step on, relative 1e-7).
OLD_EXUDYN = {"timeIntegration.newton.relativeTolerance": 1e-7, "timeIntegration.adaptiveStep": True}


@contextlib.contextmanager
def interpolating_on():
    """``accuracy._on`` as before the fix: Exudyn's samples interpolated to ``t``, off the grid or not."""
    orig = acc._on

    def _on(t, run, key):
        arr = run.points[key] if key != "slope0" else run.slope0
        return np.column_stack([np.interp(t, run.t, arr[:, k]) for k in range(2)])

    acc._on = _on
    try:
        yield
    finally:
        acc._on = orig


def scale_EA(system, body, factor):
    """``system`` with the axial stiffness of ``body`` times ``factor`` (used by Exudyn only)."""
    bodies = tuple(dataclasses.replace(b, section=dataclasses.replace(b.section, EA=b.section.EA * factor))
                   if b.name == body else b for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


def _rigid2d(mbs, ii, x, y, m, J, v=(0.0, 0.0, 0.0)):
    n = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[x, y, 0.0], initialVelocities=list(v)))
    return n, mbs.AddObject(ii.ObjectRigidBody2D(physicsMass=m, physicsInertia=J, nodeNumber=n))


def _segment_chain(mbs, ii, beam, origin, n_links, first_marker, velocity=None, gvec=None):
    """Rigid segments along +x from ``origin``, the first pinned to ``first_marker``; returns end markers, nodes."""
    sec, l = beam.section, beam.length / n_links
    nodes, ends = [], []
    for i in range(n_links):
        s = (i + 0.5) * l
        v = (0.0, 0.0, 0.0) if velocity is None else velocity(s)
        n, o = _rigid2d(mbs, ii, origin[0] + s, origin[1], sec.rhoA * l, sec.rhoA * l ** 3 / 12, v)
        if gvec is not None:
            mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=o)),
                                                loadVector=gvec))
        ends.append((mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o, localPosition=[-l / 2, 0.0, 0.0])),
                     mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o, localPosition=[l / 2, 0.0, 0.0]))))
        nodes.append(n)
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[first_marker, ends[0][0]]))
    for i in range(n_links - 1):
        mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[ends[i][1], ends[i + 1][0]]))
        ma = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=nodes[i], coordinate=2))
        mb = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=nodes[i + 1], coordinate=2))
        mbs.AddObject(ii.ObjectConnectorCoordinateSpringDamper(markerNumbers=[ma, mb], stiffness=sec.EIz / l))
    return ends, nodes


def _chain_run(mbs, exu, ii, ends, nodes, n_links, t_end, n_steps, slope=False):
    P = exu.OutputVariableType.Position
    sensors = {k: mbs.AddSensor(ii.SensorMarker(markerNumber=m, storeInternal=True, outputVariableType=P))
               for k, m in (("A", ends[0][0]), ("mid", ends[n_links // 2][0]), ("B", ends[-1][1]))}
    s_rot = mbs.AddSensor(ii.SensorNode(nodeNumber=nodes[0], storeInternal=True,
                                        outputVariableType=exu.OutputVariableType.Coordinates))
    wall = em._solve(mbs, exu, em._settings(exu, t_end, n_steps, N_OUT, sparse=True))
    data = {k: mbs.GetSensorStoredData(s) for k, s in sensors.items()}
    ang = mbs.GetSensorStoredData(s_rot)[:, 3]
    slope0 = np.column_stack([np.cos(ang), np.sin(ang)]) if slope else None
    return em.ExudynRun(data["A"][:, 0], {k: d[:, 1:3] for k, d in data.items()}, slope0, wall, n_links, n_steps)


def slider_crank_chain(system, n_links, n_steps):
    """The slider crank of ``exudyn_models.slider_crank`` with the rod as a chain of rigid segments."""
    import exudyn as exu
    import exudyn.itemInterface as ii

    b = {x.name: x for x in system.bodies}
    crank, rod, slider = b["crank"], b["rod"], b["slider"]
    omega = float(dict(system.parameters)["Omega"])
    r = float(np.linalg.norm(np.subtract(crank.point("B"), crank.point("A"))))
    xc, L = float(crank.com[0]), rod.length
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ii.ObjectGround())
    m_gc = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=mbs.AddNode(ii.NodePointGround(
        referenceCoordinates=[0.0, 0.0, 0.0])), coordinate=0))
    m_g0 = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    n_c, o_c = _rigid2d(mbs, ii, xc, 0.0, crank.mass, crank.inertia[2][2], (0.0, xc * omega, omega))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_g0, mbs.AddMarker(ii.MarkerBodyPosition(
        bodyNumber=o_c, localPosition=[-xc, 0.0, 0.0]))]))
    m_cB = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_c, localPosition=[r - xc, 0.0, 0.0]))
    mbs.AddObject(ii.ObjectConnectorCoordinate(markerNumbers=[m_gc, mbs.AddMarker(ii.MarkerNodeCoordinate(
        nodeNumber=n_c, coordinate=2))], velocityLevel=True, offset=omega))
    w_rod = -omega * r / L
    ends, nodes = _segment_chain(mbs, ii, rod, (r, 0.0), n_links, m_cB,
                                 velocity=lambda s: (0.0, omega * r + w_rod * s, w_rod))
    n_s = mbs.AddNode(ii.NodePoint2D(referenceCoordinates=[r + L, 0.0]))
    mbs.AddObject(ii.ObjectMassPoint2D(physicsMass=slider.mass, nodeNumber=n_s))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[ends[-1][1], mbs.AddMarker(ii.MarkerNodePosition(
        nodeNumber=n_s))]))
    mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[m_gc, mbs.AddMarker(ii.MarkerNodeCoordinate(
        nodeNumber=n_s, coordinate=1))]))
    return _chain_run(mbs, exu, ii, ends, nodes, n_links, system.simulation.t_end, n_steps)


def double_pendulum_chain(system, n_links, n_steps):
    """The double pendulum of ``exudyn_models.double_pendulum`` with link 1 as a chain of rigid segments
    (``slope0``: the first segment's direction, the pin tangent to O(l))."""
    import exudyn as exu
    import exudyn.itemInterface as ii

    b = {x.name: x for x in system.bodies}
    link1, link2 = b["link1"], b["link2"]
    gvec = [float(system.gravity[0]), float(system.gravity[1]), 0.0]
    L, xc = link1.length, float(link2.com[0])
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ii.ObjectGround())
    m_g0 = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    ends, nodes = _segment_chain(mbs, ii, link1, (0.0, 0.0), n_links, m_g0, gvec=gvec)
    _, o_2 = _rigid2d(mbs, ii, L + xc, 0.0, link2.mass, link2.inertia[2][2])
    mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=o_2)),
                                        loadVector=gvec))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[ends[-1][1], mbs.AddMarker(ii.MarkerBodyPosition(
        bodyNumber=o_2, localPosition=[-xc, 0.0, 0.0]))]))
    return _chain_run(mbs, exu, ii, ends, nodes, n_links, system.simulation.t_end, n_steps, slope=True)


# ------------------------------------------------------------------------------ Ritz models built here
def _field_terms(casadi, P0, P1, P2, Q1, eta, deta, w_form, h):
    u, u1, u2 = (casadi.mtimes(casadi.DM(P), eta) for P in (P0, P1, P2))
    um1, ud = casadi.mtimes(casadi.DM(Q1), eta), casadi.mtimes(casadi.DM(P0), deta)
    if w_form == "quad":
        f, fm = 0.5 * u1 ** 2, 0.5 * um1 ** 2
    else:
        f, fm = 1 - casadi.sqrt(1 - u1 ** 2), 1 - casadi.sqrt(1 - um1 ** 2)
    w = -casadi.vertcat(0, casadi.cumsum(h / 6 * (f[:-1] + 4 * fm + f[1:])))     # Simpson per interval
    return u, u1, u2, ud, w, casadi.jtimes(w, eta, deta)


def _strain_energy(casadi, W, EI, u1, u2, V_form):
    k2 = {"lin": u2 ** 2, "quartic": u2 ** 2 * (1 + u1 ** 2), "exact": u2 ** 2 / (1 - u1 ** 2)}[V_form]
    return 0.5 * EI * casadi.dot(W, k2)


def _beam_kinetic(casadi, W, X, rhoA, th, dth, base_v, u, ud, w, wd, T_form):
    """Kinetic energy of the field (x + w, u) in a frame at angle th whose origin moves at base_v."""
    c, s = casadi.cos(th), casadi.sin(th)

    def vel(sx, sy, sdx, sdy):
        return (base_v[0] + c * sdx - s * sdy - dth * (s * sx + c * sy),
                base_v[1] + s * sdx + c * sdy + dth * (c * sx - s * sy))

    if T_form == "exact":
        vx, vy = vel(X + w, u, wd, ud)
        return 0.5 * rhoA * casadi.dot(W, vx ** 2 + vy ** 2)
    z = 0 * X
    vx, vy = vel(X, u, z, ud)
    T = 0.5 * rhoA * casadi.dot(W, vx ** 2 + vy ** 2)
    r0x, r0y = vel(X, z, z, z)                                    # dR0/dt
    T += rhoA * casadi.dot(W, r0x * (c * wd - dth * s * w) + r0y * (s * wd + dth * c * w))   # . dU/dt
    if T_form == "first+T3":
        T += rhoA * dth * casadi.dot(W, ud * w - u * wd)
    return T


def _simpson(N, L):
    h = L / N
    sw = np.full(N + 1, 2.0)
    sw[1::2], sw[0], sw[-1] = 4.0, 1.0, 1.0
    return h, np.linspace(0.0, L, N + 1), sw * h / 3


def _lagrange_model(casadi, name, y, yd, t, T, V, g, outputs, names):
    from symflex.numeric.model import CasadiModel

    M = casadi.hessian(T, yd)[0]
    h = casadi.gradient(T, y) - casadi.jtimes(casadi.gradient(T, yd), y, yd) - casadi.gradient(V, y)
    return CasadiModel(name=name, y=y, yd=yd, t=t, p=casadi.SX.sym("p", 0, 1), p_values=np.zeros(0), M=M, h=h,
                       g=g, energy=T + V, coordinate_names=names, outputs=outputs)


def ritz_slider_crank(system, n, T_form, w_form, V_form, N=192):
    """Slider crank with the rod as n pinned-pinned sine modes in the chord frame (symflex's rod modes)."""
    import casadi

    b = {x.name: x for x in system.bodies}
    crank, rod, slider = b["crank"], b["rod"], b["slider"]
    L, rhoA, EI = rod.length, rod.section.rhoA, rod.section.EIz
    r = float(np.linalg.norm(np.subtract(crank.point("B"), crank.point("A"))))
    Jc = crank.inertia[2][2] + crank.mass * crank.com[0] ** 2
    omega = float(dict(system.parameters)["Omega"])
    y, yd, t = casadi.SX.sym("y", 3 + n), casadi.SX.sym("yd", 3 + n), casadi.SX.sym("t")
    phi, xs, psi, eta = y[0], y[1], y[2], y[3:]
    dphi, dxs, dpsi, deta = yd[0], yd[1], yd[2], yd[3:]
    th, dth = phi + psi, dphi + dpsi
    k, a = np.arange(1, n + 1) * np.pi / L, np.sqrt(2.0 / (rhoA * L))
    h, xn, sw = _simpson(N, L)

    def fields(x):
        S, C = np.sin(np.outer(x, k)), np.cos(np.outer(x, k))
        return a * S, a * C * k, -a * S * k ** 2

    P0, P1, P2 = fields(xn)
    Q1 = fields(xn[:-1] + h / 2)[1]
    u, u1, u2, ud, w, wd = _field_terms(casadi, P0, P1, P2, Q1, eta, deta, w_form, h)
    W, X = casadi.DM(sw), casadi.DM(xn)
    vA = r * dphi * casadi.vertcat(-casadi.sin(phi), casadi.cos(phi))
    T = 0.5 * Jc * dphi ** 2 + 0.5 * slider.mass * dxs ** 2 + _beam_kinetic(casadi, W, X, rhoA, th, dth, vA, u, ud,
                                                                           w, wd, T_form)
    V = _strain_energy(casadi, W, EI, u1, u2, V_form)
    rA = r * casadi.vertcat(casadi.cos(phi), casadi.sin(phi))
    c, s = casadi.cos(th), casadi.sin(th)

    def at(px, py):
        return rA + casadi.vertcat(c * px - s * py, s * px + c * py)

    rB, rM = at(L + w[-1], 0), at(L / 2 + w[N // 2], u[N // 2])
    g = casadi.vertcat(rB[0] - xs, rB[1], phi - omega * t)
    z = casadi.SX.zeros(1)
    names = ("crank_pin.rz", "track.tz", "rod_pin.rz") + tuple(f"rod.eta{i + 1}" for i in range(n))
    return _lagrange_model(casadi, "ritz_sc", y, yd, t, T, V, g, {"rod.r": casadi.vertcat(rA, z, rM, z, rB, z)},
                           names)


def cantilever_fields(n, L):
    """Clamped-free modes (cosh - cos - sigma (sinh - sin), evaluated without cancellation) and derivatives."""
    from scipy.optimize import brentq

    bl = np.array([brentq(lambda z: np.cos(z) * np.cosh(z) + 1, max(0.5, (j - 0.5) * np.pi - 1.0),
                          (j - 0.5) * np.pi + 1.0) for j in range(1, n + 1)])
    beta = bl / L

    def fields(x):
        z, zl = np.outer(np.asarray(x, float), beta), bl[None, :]
        den = 0.5 * (1 - np.exp(-2 * zl)) + np.sin(zl) * np.exp(-zl)             # (sinh + sin)(bL) e^-bL
        sig = (0.5 * (1 + np.exp(-2 * zl)) + np.cos(zl) * np.exp(-zl)) / den     # (cosh + cos)/(sinh + sin)
        ep = ((np.sin(zl) - np.cos(zl)) - np.exp(-zl)) / den * np.exp(z - zl)     # (1 - sig) e^z
        em_ = (1 + sig) * np.exp(-z)
        ch, sh = 0.5 * (ep + em_), 0.5 * (ep - em_)                               # cosh - sig sinh, sinh - sig cosh
        cz, sz = np.cos(z), np.sin(z)
        return ch - cz + sig * sz, beta * (sh + sz + sig * cz), beta ** 2 * (ch + cz - sig * sz)

    return fields


def tip_corrected_fields(n_modes, L):
    """n_modes clamped-free modes plus the static shape of a tip shear force, made mass-orthogonal to them
    (the modes alone converge slowly under the elbow's point load)."""
    modal = cantilever_fields(n_modes, L)

    def static(x):
        s = np.asarray(x, float)[:, None] / L
        return s ** 2 * (3 - s) / 2, (6 * s - 3 * s ** 2) / (2 * L), (6 - 6 * s) / (2 * L ** 2)

    xq = np.linspace(0.0, L, 40001)
    A, S0 = modal(xq)[0], static(xq)[0]
    cq = np.linalg.solve(np.trapezoid(A[:, :, None] * A[:, None, :], xq, axis=0), np.trapezoid(A * S0, xq, axis=0))
    scale = 1.0 / np.sqrt(np.trapezoid((S0[:, 0] - A @ cq) ** 2, xq) / L)

    def fields(x):
        return tuple(np.hstack([m, scale * (s - m @ cq[:, None])]) for m, s in zip(modal(x), static(x)))

    return fields


def ritz_double_pendulum(system, n_modes, T_form, w_form, V_form, N=128):
    """Double pendulum, link 1 clamped in a frame turning with its pin tangent (angle th): n_modes
    cantilever modes plus a tip-shear shape; link 2 rigid (angle be). A tree: no constraints."""
    import casadi

    b = {x.name: x for x in system.bodies}
    link1, link2 = b["link1"], b["link2"]
    L, rhoA, EI = link1.length, link1.section.rhoA, link1.section.EIz
    m2, J2, xc, gy = link2.mass, link2.inertia[2][2], float(link2.com[0]), float(system.gravity[1])
    n = n_modes + 1
    y, yd, t = casadi.SX.sym("y", 2 + n), casadi.SX.sym("yd", 2 + n), casadi.SX.sym("t")
    th, be, q, dth, dbe, dq = y[0], y[1], y[2:], yd[0], yd[1], yd[2:]
    h, xn, sw = _simpson(N, L)
    fields = tip_corrected_fields(n_modes, L)
    P0, P1, P2 = fields(xn)
    Q1 = fields(xn[:-1] + h / 2)[1]
    u, u1, u2, ud, w, wd = _field_terms(casadi, P0, P1, P2, Q1, q, dq, w_form, h)
    W, X = casadi.DM(sw), casadi.DM(xn)
    c, s = casadi.cos(th), casadi.sin(th)

    def at(px, py):
        return c * px - s * py, s * px + c * py

    T = _beam_kinetic(casadi, W, X, rhoA, th, dth, (0, 0), u, ud, w, wd, T_form)
    V = -rhoA * gy * casadi.dot(W, at(X + w, u)[1]) + _strain_energy(casadi, W, EI, u1, u2, V_form)
    rB = casadi.vertcat(*at(L + w[-1], u[-1]))
    rc = rB + xc * casadi.vertcat(casadi.cos(be), casadi.sin(be))
    vc = casadi.jtimes(rc, y, yd)
    T += 0.5 * m2 * casadi.dot(vc, vc) + 0.5 * J2 * dbe ** 2
    V += -m2 * gy * rc[1]
    mx, my = at(L / 2 + w[N // 2], u[N // 2])
    out = casadi.vertcat(0, 0, 0, DELTA * L * c, DELTA * L * s, 0, mx, my, 0, rB, 0)
    names = ("link1.th", "link2.be") + tuple(f"link1.q{i + 1}" for i in range(n))
    return _lagrange_model(casadi, "ritz_dp", y, yd, t, T, V, casadi.SX(0, 1), {"link1.r": out}, names)


def ritz_run(model, system, t_end, n_pts, closed_loop):
    from symflex.simulate import simulate
    from symflex.simulate.from_system import initial_conditions

    if closed_loop:
        kw = initial_conditions(system, model)
        kw["formulation"] = "baumgarte"
    else:
        kw = {"y0": np.zeros(model.ny), "yd0": np.zeros(model.ny)}
    traj = simulate(model, t_end, n_out=N_OUT, reltol=acc.REF_TOL, abstol=acc.REF_TOL * 1e-2, **kw)
    key = next(iter(model.outputs))
    return np.asarray(traj.t), np.asarray(traj.outputs[key]).reshape(len(traj.t), n_pts, 3)[:, :, :2]


# ----------------------------------------------------------------------------------------------- output
def md_table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(x if isinstance(x, str) else f"{x:.3g}" for x in r) + " |")
    print(flush=True)


def diff(a, b):
    return acc._stats(a, b)[0]


def grid_offset(run, t):
    return float(np.max(np.abs(run.t - t))) if len(run.t) == len(t) else float("inf")


def _load(name):
    from symflex.model import load_model

    return load_model(acc.EXAMPLES / f"{name}.toml")


# ------------------------------------------------------------------------------------------ slider crank
def rod_section(state: dict, ritz: bool):
    sc = _load("slider_crank")
    L = sc.body("rod").length
    xs = [0.0, L / 2, L]

    def sf(**kw):
        t, pts, traj = symflex_run(sc, "rod", xs, formulation="baumgarte", **kw)
        return t, acc.slider_crank_measures(t, pts), traj

    t0 = time.perf_counter()
    t, d_exact, traj_exact = sf()
    _, d_first, _ = sf(form="first")
    _, d_lin, _ = sf(stiff=False)

    def ancf(n_el=32, n_steps=SC_STEPS, ea=1.0, settings=None, **opt):
        with exudyn_settings(**(settings or {})), ancf_options(**opt):
            run = em.slider_crank(scale_EA(sc, "rod", ea), n_el, n_steps, N_OUT)
        return acc.slider_crank_measures(t, run=run)      # raises if the samples are off the grid

    ref = ancf()                      # the benchmark's "fine" run
    conv = ancf(64, 4 * SC_STEPS)     # converged ANCF
    chain = acc.slider_crank_measures(t, run=slider_crank_chain(sc, 128, 2 * SC_STEPS))
    state.update(sc=sc, t=t, d_exact=d_exact, d_first=d_first, truth=chain, traj_exact=traj_exact)

    print("## Slider crank: rod mid-point deflection from the chord\n")
    print(f"symflex max |d|: {np.abs(d_exact).max():.4g} m (stiffened, exact form), "
          f"{np.abs(d_lin).max():.4g} m (no stiffening)\n")
    print("### 1. Reproduction (accuracy.py pieces, 8 modes, reltol 1e-10, ANCF 32 el. x 8400 steps)\n")
    md_table(["symflex", "max diff [m]", "max diff / max"],
             [["no stiffening", diff(d_lin, ref), diff(d_lin, ref) / np.abs(d_lin).max()],
              ["stiffening, exact form (default)", diff(d_exact, ref), diff(d_exact, ref) / np.abs(d_exact).max()],
              ["stiffening, first-order form", diff(d_first, ref), diff(d_first, ref) / np.abs(d_exact).max()]])

    print("### 2a. symflex side (stiffened), against ANCF 32 x 8400 (the benchmark), ANCF 64 x 33600 "
          "(converged) and the 128-segment chain x 16800 (inextensible)\n")
    rows = []
    for label, kw in (("exact, 8 modes (default)", {}), ("first-order, 8 modes", {"form": "first"}),
                      ("exact, old initial conditions", {"ic": "old"}),
                      ("first-order, old initial conditions", {"form": "first", "ic": "old"}),
                      ("exact, 4 modes", {"modes": 4}), ("exact, 12 modes", {"modes": 12}),
                      ("first-order, 4 modes", {"form": "first", "modes": 4}),
                      ("first-order, 12 modes", {"form": "first", "modes": 12}),
                      ("exact, reltol 1e-8", {"reltol": 1e-8}), ("exact, reltol 1e-12", {"reltol": 1e-12}),
                      ("exact, GGL formulation", {"formulation": "ggl"})):
        if label.startswith("exact, 8"):
            d = d_exact
        elif label.startswith("first-order, 8"):
            d = d_first
        else:
            kw = dict(kw)
            form = kw.pop("formulation", "baumgarte")
            tt, pts, _ = symflex_run(sc, "rod", xs, formulation=form, **kw)
            d = acc.slider_crank_measures(tt, pts)
        rows.append([label, diff(d, ref), diff(d, conv), diff(d, chain), diff(d, d_exact)])
    md_table(["symflex", "vs ANCF 32x8400", "vs ANCF 64x33600", "vs chain 128", "vs symflex default"], rows)

    print("### 2b. Reference side, against symflex's exact and first-order forms (8 modes)\n")
    rows = []
    variants = [("ANCF 16 el. x 8400", {"n_el": 16}), ("ANCF 32 el. x 8400 (benchmark)", {}),
                ("ANCF 64 el. x 8400", {"n_el": 64}), ("ANCF 32 el. x 4200", {"n_steps": SC_STEPS // 2}),
                ("ANCF 32 el. x 16800", {"n_steps": 2 * SC_STEPS}), ("ANCF 32 el. x 33600", {"n_steps": 4 * SC_STEPS}),
                ("ANCF 64 el. x 33600", None),
                ("ANCF 32 x 33600, EA x 10", {"n_steps": 4 * SC_STEPS, "ea": 10.0}),
                ("ANCF 32 x 33600, EA x 100", {"n_steps": 4 * SC_STEPS, "ea": 100.0}),
                ("ANCF 32 x 8400, useReducedOrderIntegration=1", {"useReducedOrderIntegration": 1}),
                ("ANCF 32 x 8400, useReducedOrderIntegration=2", {"useReducedOrderIntegration": 2}),
                ("ANCF 32 x 8400, exudyn_models settings before the fix", {"settings": OLD_EXUDYN})]
    for label, kw in variants:
        d = conv if kw is None else (ref if not kw else ancf(**kw))
        rows.append([label, diff(d_exact, d), diff(d_first, d), diff(d, conv), diff(d, chain)])
    for nl, ns in ((32, 2 * SC_STEPS), (64, 2 * SC_STEPS), (128, SC_STEPS), (128, 2 * SC_STEPS)):
        d = chain if (nl, ns) == (128, 2 * SC_STEPS) else acc.slider_crank_measures(t, run=slider_crank_chain(sc, nl, ns))
        rows.append([f"chain {nl} segments x {ns}", diff(d_exact, d), diff(d_first, d), diff(d, conv), diff(d, chain)])
    md_table(["reference", "symflex exact - ref", "symflex first-order - ref", "vs ANCF 64x33600", "vs chain 128x16800"],
             rows)

    if ritz:
        print("### 3. Ritz models of the rod built here (8 sine modes in the chord frame; T, w, V as in the "
              "module docstring), against symflex and the chain\n")
        rows = []
        for T_form, w_form, V_form, note in (
                ("first", "quad", "lin", "= symflex first-order form"),
                ("exact", "quad", "lin", "= symflex exact form"),
                ("first+T3", "quad", "lin", "exact form without its quartic T4"),
                ("exact", "quad", "quartic", "exact form + quartic curvature energy"),
                ("first", "quad", "quartic", "first-order form + quartic curvature energy"),
                ("exact", "exact", "exact", "geometrically exact inextensible Ritz")):
            tt, pts = ritz_run(ritz_slider_crank(sc, 8, T_form, w_form, V_form), sc, sc.simulation.t_end, 3, True)
            d = acc.slider_crank_measures(tt, pts)
            rows.append([f"T {T_form}, w {w_form}, V {V_form}", note, diff(d, d_exact), diff(d, d_first),
                         diff(d, chain), diff(d, conv)])
        md_table(["Ritz model", "", "vs symflex exact", "vs symflex first-order", "vs chain 128", "vs ANCF 64x33600"],
                 rows)
    print(f"(rod section: {time.perf_counter() - t0:.0f} s)\n")


# -------------------------------------------------------------------------------------- double pendulum
def pendulum_section(state: dict, ritz: bool):
    dp = _load("double_pendulum")
    L = dp.body("link1").length
    xs = [0.0, DELTA * L, L / 2, L]
    t0 = time.perf_counter()

    def sf(keep=False, **kw):
        t, pts, traj = symflex_run(dp, "link1", xs, **kw)
        if keep:
            state["dp_pts"], state["dp_traj"] = pts, traj
        return t, acc.pendulum_measures(t, pts, delta=DELTA * L)

    t, S_exact = sf(keep=True)
    _, S_first = sf(form="first")
    _, S_lin = sf(stiff=False)

    def ancf(n_el=32, n_steps=DP_STEPS, ea=1.0, settings=None, check=True, **opt):
        with exudyn_settings(**(settings or {})), ancf_options(**opt):
            run = em.double_pendulum(scale_EA(dp, "link1", ea), n_el, n_steps, N_OUT)
        if check:
            return acc.pendulum_measures(t, run=run), grid_offset(run, t)   # raises off the grid
        with interpolating_on():
            return acc.pendulum_measures(t, run=run), grid_offset(run, t)

    (ref, _), (conv, _) = ancf(), ancf(64, 4 * DP_STEPS)
    chain = acc.pendulum_measures(t, run=double_pendulum_chain(dp, 128, DP_STEPS))
    state.update(dp=dp, t_dp=t, S_exact=S_exact)

    def three(a, b):
        return " / ".join(f"{diff(x, y):.3g}" for x, y in zip(a, b))

    print("## Double pendulum: link 1 tip position / tip deflection from the pin tangent / mid-point deflection "
          "from the chord (max diff [m])\n")
    print(f"symflex max |d_tip|, |d_mid|: {np.abs(S_exact[1]).max():.4g}, {np.abs(S_exact[2]).max():.4g} m "
          f"(stiffened, exact form)\n")
    print("### 1. Reproduction (8 modes, reltol 1e-10, ANCF 32 el. x 8000 steps)\n")
    (old, off) = ancf(settings=OLD_EXUDYN, check=False)
    md_table(["symflex", "ANCF run", "tip / d_tip / d_mid"],
             [["no stiffening", "after the fix", three(S_lin, ref)],
              ["exact form (default)", "after the fix", three(S_exact, ref)],
              ["first-order form", "after the fix", three(S_first, ref)],
              ["no stiffening", f"before the fix (sensor times {off:.2e} s off the grid)", three(S_lin, old)],
              ["exact form (default)", "before the fix", three(S_exact, old)],
              ["first-order form", "before the fix", three(S_first, old)]])

    print("### 2a. symflex side (stiffened): tip / d_tip / d_mid against ANCF 32 x 8000, ANCF 64 x 32000 and "
          "the 128-segment chain x 8000\n")
    rows = []
    for label, kw in (("exact, 8 modes (default)", None), ("first-order, 8 modes", None),
                      ("exact, old initial conditions", {"ic": "old"}),
                      ("exact, 4 modes", {"modes": 4}), ("exact, 12 modes", {"modes": 12}),
                      ("exact, 16 modes", {"modes": 16}),
                      ("first-order, 4 modes", {"form": "first", "modes": 4}),
                      ("first-order, 12 modes", {"form": "first", "modes": 12}),
                      ("first-order, 16 modes", {"form": "first", "modes": 16}),
                      ("first-order, 20 modes", {"form": "first", "modes": 20}),
                      ("exact, reltol 1e-8", {"reltol": 1e-8}), ("exact, reltol 1e-12", {"reltol": 1e-12})):
        S = S_exact if label.startswith("exact, 8") else S_first if label.startswith("first-order, 8") else sf(**kw)[1]
        rows.append([label, three(S, ref), three(S, conv), three(S, chain), three(S, S_exact)])
    md_table(["symflex", "vs ANCF 32x8000", "vs ANCF 64x32000", "vs chain 128", "vs symflex default"], rows)

    print("### 2b. Reference side: tip / d_tip / d_mid of symflex (exact, first-order) minus the reference\n")
    rows = []
    variants = [("ANCF 16 el. x 8000", {"n_el": 16}), ("ANCF 32 el. x 8000 (benchmark)", {}),
                ("ANCF 64 el. x 8000", {"n_el": 64}), ("ANCF 32 el. x 4000", {"n_steps": DP_STEPS // 2}),
                ("ANCF 32 el. x 16000", {"n_steps": 2 * DP_STEPS}), ("ANCF 32 el. x 32000", {"n_steps": 4 * DP_STEPS}),
                ("ANCF 64 el. x 32000", None),
                ("ANCF 32 x 8000, EA x 0.1", {"ea": 0.1}), ("ANCF 32 x 8000, EA x 0.3", {"ea": 0.3}),
                ("ANCF 32 x 8000, useReducedOrderIntegration=1", {"useReducedOrderIntegration": 1}),
                ("ANCF 32 x 8000, useReducedOrderIntegration=2", {"useReducedOrderIntegration": 2})]
    for label, kw in variants:
        E = conv if kw is None else (ref if not kw else ancf(**kw)[0])
        rows.append([label, three(S_exact, E), three(S_first, E), three(E, conv)])
    for nl in (32, 64):
        E = acc.pendulum_measures(t, run=double_pendulum_chain(dp, nl, DP_STEPS))
        rows.append([f"chain {nl} segments x 8000", three(S_exact, E), three(S_first, E), three(E, conv)])
    rows.append(["chain 128 segments x 8000", three(S_exact, chain), three(S_first, chain), three(chain, conv)])
    md_table(["reference", "symflex exact - ref", "symflex first-order - ref", "vs ANCF 64x32000"], rows)
    print("(EA x 10 stalls Newton; the chain's d_tip uses its first segment as the tangent, an O(l) error.)\n")

    if ritz:
        print("### 3. Ritz models of link 1 built here (frame turning with the pin tangent: 6 cantilever modes + "
              "a tip-shear shape), tip / d_tip / d_mid\n")
        rows = []
        for T_form, w_form, V_form in (("exact", "exact", "exact"), ("exact", "quad", "lin"),
                                       ("exact", "quad", "quartic"), ("first", "quad", "lin")):
            label = f"T {T_form}, w {w_form}, V {V_form}"
            try:
                tt, pts = ritz_run(ritz_double_pendulum(dp, 6, T_form, w_form, V_form), dp, dp.simulation.t_end, 4,
                                   False)
            except Exception as exc:  # noqa: BLE001 - report and go on
                rows.append([label, f"fails: {str(exc).splitlines()[0][:120]}", "", ""])
                continue
            O = acc.pendulum_measures(tt, pts, delta=DELTA * L)
            rows.append([label, three(O, conv), three(O, chain), three(O, S_exact)])
        md_table(["Ritz model", "vs ANCF 64x32000", "vs chain 128", "vs symflex exact"], rows)
    print(f"(pendulum section: {time.perf_counter() - t0:.0f} s)\n")


# ----------------------------------------------------------------------------------------------- bounds
def max_slope(system, body, traj):
    """Largest bending slope u_y' of ``body`` in its floating frame over the run (8 modes, stiffened)."""
    from symflex.flex.invariants import beam_fields
    from symflex.pipeline import flexible_invariants
    from symflex.build import with_modes

    inv = flexible_invariants(acc.with_stiffening(with_modes(system, 8), body))[body]
    slopes = beam_fields(inv.modesets, np.linspace(0, system.body(body).length, 65))[1][2].T   # Psi_z = u_y'
    names = list(traj.coordinate_names)
    idx = [names.index(f"{body}.eta{i + 1}") for i in range(slopes.shape[1])]
    Y = np.asarray(traj.y)
    eta = Y[:, idx] if Y.shape[0] == len(traj.t) else Y[idx].T
    return float(np.abs(eta @ slopes.T).max())


def bounds_section(state: dict):
    sc = state.get("sc") or _load("slider_crank")
    rod = sc.body("rod")
    L, EI, EA = rod.length, rod.section.EIz, rod.section.EA
    if "d_exact" not in state:
        t, pts, traj = symflex_run(sc, "rod", [0.0, L / 2, L], formulation="baumgarte")
        state.update(t=t, d_exact=acc.slider_crank_measures(t, pts), traj_exact=traj)
    t, d, traj = state["t"], state["d_exact"], state["traj_exact"]
    pts = np.asarray(traj.outputs["rod.r"]).reshape(len(traj.t), 3, 3)[:, :, :2]
    N = acc.rod_axial_force(sc, t, pts)
    b = {x.name: x for x in sc.bodies}
    omega = float(dict(sc.parameters)["Omega"])
    r = float(np.linalg.norm(np.subtract(b["crank"].point("B"), b["crank"].point("A"))))
    N_est = (b["slider"].mass + 0.5 * rod.section.rhoA * L) * omega ** 2 * r
    Nmax = float(np.abs(N).max())
    PE = np.pi ** 2 * EI / L ** 2
    wmax = float(np.abs(d).max())
    umax = max_slope(sc, "rod", traj)
    print("## Bounds of the small-deformation theory, slider crank rod (8 modes, stiffened, exact form)\n")
    md_table(["quantity", "value"], [
        ["axial force N: max over x, t (rigid-body loads of symflex's motion) [N]", Nmax],
        ["axial force N at the mid-point: max over t [N]", float(np.abs(N[:, N.shape[1] // 2]).max())],
        ["axial force N averaged over the rod: max over t [N]", float(np.abs(N.mean(axis=1)).max())],
        ["axial force N: the benchmark's estimate (m_slider + m_rod/2) Omega^2 r [N]", N_est],
        ["Euler load P_E = pi^2 EI / L^2 [N]", PE],
        ["N / P_E (stiffening: relative change of the bending stiffness)", Nmax / PE],
        ["w_max: max mid-point deflection [m]", wmax],
        ["(w/L)^2", (wmax / L) ** 2],
        ["(w/L)^2 w_max: the benchmark's geometric bound [m]", wmax * (wmax / L) ** 2],
        ["u'_max: largest slope in the chord frame", umax],
        ["u'_max^2 w_max: bound with the slope, the small parameter of the dropped terms [m]", umax ** 2 * wmax],
        ["N L / EA: axial stretch of the rod (ANCF has it, symflex's rod not) [m]", Nmax * L / EA],
        ["(N / EA) w_max: the stretch's relative size times the deflection [m]", Nmax / EA * wmax],
    ])
    if "dp_pts" not in state:
        return
    dp, pts, t = state["dp"], state["dp_pts"], state["t_dp"]
    b = {x.name: x for x in dp.bodies}
    link1, link2 = b["link1"], b["link2"]
    L, EA = link1.length, link1.section.EA
    g = float(np.linalg.norm(dp.gravity))
    A = pts[:, 0]
    ang = np.unwrap(np.arctan2(pts[:, 3, 1] - A[:, 1], pts[:, 3, 0] - A[:, 0]))
    wdot = np.gradient(ang, t)                       # as accuracy.run: centrifugal + weight, rigid estimate
    Np = float(np.max((0.5 * link1.section.rhoA * L + link2.mass) * wdot ** 2 * L
                      + (link1.section.rhoA * L + link2.mass) * g))
    PE = np.pi ** 2 * link1.section.EIz / L ** 2
    umax = max_slope(dp, "link1", state["dp_traj"])
    rows = []
    for name, d in (("tip deflection from the pin tangent", state["S_exact"][1]),
                    ("mid-point deflection from the chord", state["S_exact"][2])):
        w = float(np.abs(d).max())
        rows.append([name, w, w * (w / L) ** 2, umax ** 2 * w])
    print("Double pendulum link 1 (8 modes, stiffened, exact form): N (accuracy.run's rigid estimate) "
          f"= {Np:.4g} N, P_E = {PE:.4g} N, N/P_E = {Np / PE:.3g}, N L / EA = {Np * L / EA:.3g} m, "
          f"(N/EA) w_tip = {Np / EA * float(np.abs(state['S_exact'][1]).max()):.3g} m, largest slope in the "
          f"floating frame u'_max = {umax:.3g}\n")
    md_table(["deflection", "w_max [m]", "(w/L)^2 w_max [m]", "u'_max^2 w_max [m]"], rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=("rod", "pendulum", "bounds"), default=None)
    parser.add_argument("--no-ritz", action="store_true", help="skip the Ritz models built here (about 6 min)")
    args = parser.parse_args(argv)
    parts = args.only or ("rod", "pendulum", "bounds")
    state: dict = {}
    start = time.perf_counter()
    if "rod" in parts:
        rod_section(state, not args.no_ritz)
    if "pendulum" in parts:
        pendulum_section(state, not args.no_ritz)
    if "bounds" in parts:
        bounds_section(state)
    print(f"(total {time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
