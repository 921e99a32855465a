r"""Part 4: symflex's converged examples against Exudyn's nonlinear ANCF beams.

symflex (floating frame, Ritz field linear in the modal coordinates, ``n``
modes by the BC rule; converged in time at ``reltol = 1e-10``) and Exudyn
(:mod:`exudyn_models`: ``ObjectANCFCable2D``, geometrically exact, two
meshes, generalised-:math:`\alpha` at two step sizes) integrate the same
model data from the same start. Compared over the output grid:

* slider crank: the rod's mid-point deflection transverse to the chord
  through its joint points :math:`A, B`,

  .. math::

      d(t) = \frac{(r_B - r_A) \times (r_M - r_A)}{|r_B - r_A|} ;

* double pendulum: the tip of link 1 (absolute position), its deflection
  from the tangent line at the pin, :math:`d_{tip} = t_0 \times (r_B - r_A)
  / |t_0|` (:math:`t_0`: the centre line's tangent at the pin), and the
  mid-point deflection from the chord as above.

Each difference is reported as max and RMS over the grid with the
estimates of what the small-deformation theory neglects:

* geometric nonlinearity of the Ritz field: relative :math:`(w/L)^2`,
  i.e. absolute :math:`w_{max} (w_{max}/L)^2`;
* the axial force's effect on the bending stiffness (geometric stiffening,
  absent unless ``stiffening=True``): relative :math:`|N| / P_E` with the
  Euler load :math:`P_E = \pi^2 EI / L^2` and :math:`N` the largest axial
  force from the rigid-body loads of symflex's motion (slider crank:
  :func:`rod_axial_force`, the slider's inertia and track force and the rod's
  distributed inertia; pendulum: centrifugal and gravity load of the link and
  the outer body, an estimate);
* axial compliance (ANCF has :math:`EA`, the bending-only Ritz body none):
  :math:`|N| L / EA` along the chord.

Neither code has shear or rotary inertia of the section (the ANCF cable is
Euler-Bernoulli with its mass on the centre line, symflex's examples give
no :math:`\rho I`), so those effects do not enter the difference.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import exudyn_models

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
REF_TOL = 1e-10


def with_stiffening(system, body: str):
    """``system`` with ``stiffening=True`` in the ModeRequest of ``body``."""
    bodies = tuple(dataclasses.replace(b, modes=dataclasses.replace(b.modes, stiffening=True)) if b.name == body
                   else b for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


def symflex_points(system, body: str, xs, n_out: int, formulation: str | None = None):
    """symflex's absolute positions of the material points ``xs`` of ``body``: (t, (n_t, len(xs), 2))."""
    from symflex.eom import derive
    from symflex.numeric.model import casadi_model
    from symflex.pipeline import flexible_invariants
    from symflex.simulate import simulate
    from symflex.simulate.from_system import initial_conditions

    inv = flexible_invariants(system)
    eom = derive(system, inv)
    cm = casadi_model(eom, samples={body: inv[body].shape_samples(np.asarray(xs, float))})
    kwargs = initial_conditions(system, cm)
    if formulation:
        kwargs["formulation"] = formulation
    traj = simulate(cm, system.simulation.t_end, n_out=n_out, reltol=REF_TOL, abstol=REF_TOL * 1e-2, **kwargs)
    pts = np.asarray(traj.outputs[f"{body}.r"]).reshape(len(traj.t), len(xs), 3)[:, :, :2]
    return np.asarray(traj.t), pts


def rod_axial_force(sc, t, pts):
    r"""Axial force :math:`N(x, t)` of the rod from the rigid-body loads of symflex's motion.

    With :math:`e` the chord direction, :math:`a(x)` the rigid acceleration (linear between the
    end points' accelerations), the slider's track force normal to the track and the pin's shear
    from the rod's moment balance about A, :math:`N(x) = F_B\cdot e - \rho A\int_x^L a\cdot e`.
    """
    b = {x.name: x for x in sc.bodies}
    rod, slider = b["rod"], b["slider"]
    L, rhoA = rod.length, rod.section.rhoA
    A, B = pts[:, 0], pts[:, 2]
    aA, aB = (np.gradient(np.gradient(P, t, axis=0), t, axis=0) for P in (A, B))
    e = (B - A) / np.linalg.norm(B - A, axis=1)[:, None]
    nrm = np.column_stack([-e[:, 1], e[:, 0]])

    def dot(u, v):
        return np.sum(u * v, axis=1)

    S_B = rhoA * L * (dot(aA, nrm) / 6 + dot(aB, nrm) / 3)      # shear at B (moment balance about A)
    N_B = (-slider.mass * aB[:, 0] - S_B * nrm[:, 0]) / e[:, 0]  # slider: m a_x = -(N_B e_x + S_B n_x)
    xs = np.linspace(0, L, 33)
    # int_x^L a.e = (L - x) aA.e + (aB - aA).e (L^2 - x^2) / (2 L)
    N = N_B[:, None] - rhoA * ((L - xs)[None] * dot(aA, e)[:, None]
                               + dot(aB - aA, e)[:, None] * (L ** 2 - xs ** 2)[None] / (2 * L))
    return N


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def chord_deflection(rA, rM, rB):
    r""":math:`d = (r_B - r_A) \times (r_M - r_A) / |r_B - r_A|`."""
    c = rB - rA
    return _cross(c, rM - rA) / np.linalg.norm(c, axis=-1)


def tangent_deflection(rA, t0, rB):
    r""":math:`d = t_0 \times (r_B - r_A) / |t_0|`."""
    return _cross(t0, rB - rA) / np.linalg.norm(t0, axis=-1)


def _on(t, run, key):
    """Exudyn's samples of ``key`` at symflex's output times ``t``, which they must fall on.

    Exudyn writes its sensors every ``t_end / (n_out - 1)`` of simulated time, on the grid only
    with constant steps and a step count that is a multiple of ``n_out - 1``; a time shift would
    otherwise enter the difference (interpolating between samples 1/200 of the run apart does not
    remove it).
    """
    t = np.asarray(t)
    if len(run.t) != len(t) or np.max(np.abs(run.t - t)) > 1e-9 * max(float(t[-1]), 1.0):
        off = np.max(np.abs(run.t - t)) if len(run.t) == len(t) else float("nan")
        raise ValueError(f"Exudyn run ({run.n_el} el., {run.n_steps} steps): {len(run.t)} sensor samples, "
                         f"up to {off:.3g} s off the {len(t)}-point output grid")
    arr = run.points[key] if key != "slope0" else run.slope0
    return np.asarray(arr)[:, :2]


def _stats(a, b):
    d = np.asarray(a) - np.asarray(b)
    if d.ndim > 1:
        d = np.linalg.norm(d, axis=-1)
    return float(np.max(np.abs(d))), float(np.sqrt(np.mean(d ** 2)))


def _euler_load(beam):
    return np.pi ** 2 * beam.section.EIz / beam.length ** 2


def slider_crank_measures(t, pts=None, run=None):
    """Rod mid-point chord deflection from symflex points (A, mid, B) or an Exudyn run."""
    if run is not None:
        return chord_deflection(_on(t, run, "A"), _on(t, run, "mid"), _on(t, run, "B"))
    return chord_deflection(pts[:, 0], pts[:, 1], pts[:, 2])


def pendulum_measures(t, pts=None, run=None, delta=None):
    """(tip position, tip deflection from the pin tangent, mid-point chord deflection)."""
    if run is not None:
        A, M, B, t0 = _on(t, run, "A"), _on(t, run, "mid"), _on(t, run, "B"), _on(t, run, "slope0")
    else:
        A, Ad, M, B = pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3]
        t0 = (Ad - A) / delta     # curvature is zero at the pin (no moment): O(delta^2) error
    return B, tangent_deflection(A, t0, B), chord_deflection(A, M, B)


def _exudyn_convergence(fn, system, meshes, steps, n_out):
    """Runs on (coarse mesh, fine steps), (fine mesh, fine steps), (fine mesh, half the steps)."""
    return {"coarse": fn(system, meshes[0], steps, n_out), "fine": fn(system, meshes[1], steps, n_out),
            "fine_half_steps": fn(system, meshes[1], steps // 2, n_out)}


def run(quick: bool, modes: int | None = None) -> dict:
    """The accuracy rows of both examples (see the module docstring)."""
    from symflex.model import load_model
    from symflex.build import with_modes

    modes = modes or (6 if quick else 8)
    # 16 vs 32 ANCF elements agree to 1.2e-6 m (32 vs 64, which runs since the Newton tolerance of
    # exudyn_models is 1e-6: 2.1e-7 m) except the pendulum's tip deflection from the pin tangent,
    # 3.1e-5 m (5.6e-6 m); below the differences measured (benchmarks/accuracy_study.py).
    meshes = (16, 32)
    n_out = 201
    rows, exudyn_info = [], {}

    # --- slider crank -------------------------------------------------------------------------
    sc = load_model(EXAMPLES / "slider_crank.toml")
    rod = sc.body("rod")
    L = rod.length
    ex = _exudyn_convergence(exudyn_models.slider_crank, sc, meshes, 4000 if quick else 8400, n_out)
    for stiff in (False, True):
        system = with_modes(sc, modes)
        if stiff:
            system = with_stiffening(system, "rod")
        t, pts = symflex_points(system, "rod", [0.0, L / 2, L], n_out, formulation="baumgarte")
        # Axial force of the rod: its largest value over x and t from the rigid-body loads of this
        # motion (:func:`rod_axial_force`; the earlier estimate, slider plus half the rod at the crank
        # pin's acceleration, 217 N, was half of the actual 431 N peak).
        N = float(np.abs(rod_axial_force(sc, t, pts)).max())
        d_sf = slider_crank_measures(t, pts)
        d_ex = slider_crank_measures(t, run=ex["fine"])
        wmax = float(np.max(np.abs(d_sf)))
        mx, rms = _stats(d_sf, d_ex)
        rows.append({
            "model": "slider_crank", "quantity": "rod mid-point deflection from the chord", "modes": modes,
            "stiffening": stiff, "exudyn_elements": meshes[1], "symflex_max": wmax,
            "max_diff": mx, "rms_diff": rms, "rel_max_diff": mx / wmax,
            "exudyn_mesh_diff": _stats(d_ex, slider_crank_measures(t, run=ex["coarse"]))[0],
            "exudyn_step_diff": _stats(d_ex, slider_crank_measures(t, run=ex["fine_half_steps"]))[0],
            "bound_geometric": wmax * (wmax / L) ** 2,
            "bound_axial_force_rel": N / _euler_load(rod), "bound_axial_force": wmax * N / _euler_load(rod),
            "axial_stretch": N * L / rod.section.EA,
        })
    exudyn_info["slider_crank"] = {k: {"n_el": v.n_el, "n_steps": v.n_steps, "wall_s": v.wall_s}
                                   for k, v in ex.items()}

    # --- double pendulum ----------------------------------------------------------------------
    dp = load_model(EXAMPLES / "double_pendulum.toml")
    b = {x.name: x for x in dp.bodies}
    link1, link2 = b["link1"], b["link2"]
    L = link1.length
    g = float(np.linalg.norm(dp.gravity))
    ex = _exudyn_convergence(exudyn_models.double_pendulum, dp, meshes, 4000 if quick else 8000, n_out)
    delta = 1e-4 * L
    for stiff in (False, True):
        system = with_modes(dp, modes)
        if stiff:
            system = with_stiffening(system, "link1")
        t, pts = symflex_points(system, "link1", [0.0, delta, L / 2, L], n_out)
        tip_sf, dt_sf, dm_sf = pendulum_measures(t, pts, delta=delta)
        tip_ex, dt_ex, dm_ex = pendulum_measures(t, run=ex["fine"])
        _, dt_c, dm_c = pendulum_measures(t, run=ex["coarse"])
        tip_h, dt_h, dm_h = pendulum_measures(t, run=ex["fine_half_steps"])
        # Axial force of link 1, rigid estimate from the symflex motion: centrifugal load of the
        # link (half its mass at its speed) and of link 2 at the tip, plus their weight.
        A = pts[:, 0]
        ang = np.unwrap(np.arctan2(pts[:, 3, 1] - A[:, 1], pts[:, 3, 0] - A[:, 0]))
        wdot = np.gradient(ang, t)
        N = float(np.max((0.5 * link1.section.rhoA * L + link2.mass) * wdot ** 2 * L
                         + (link1.section.rhoA * L + link2.mass) * g))
        pe = _euler_load(link1)
        for quantity, a, bb, c, hh in (("link1 tip position", tip_sf, tip_ex, None, tip_h),
                                       ("link1 tip deflection from the pin tangent", dt_sf, dt_ex, dt_c, dt_h),
                                       ("link1 mid-point deflection from the chord", dm_sf, dm_ex, dm_c, dm_h)):
            wmax = float(np.max(np.abs(dt_sf if c is None else a)))
            mx, rms = _stats(a, bb)
            rows.append({
                "model": "double_pendulum", "quantity": quantity, "modes": modes, "stiffening": stiff,
                "exudyn_elements": meshes[1], "symflex_max": float(np.max(np.abs(a))) if c is not None else None,
                "max_diff": mx, "rms_diff": rms, "rel_max_diff": mx / wmax,
                "exudyn_mesh_diff": _stats(bb, pendulum_measures(t, run=ex["coarse"])[0])[0] if c is None
                else _stats(bb, c)[0],
                "exudyn_step_diff": _stats(bb, hh)[0],
                "bound_geometric": wmax * (wmax / L) ** 2,
                "bound_axial_force_rel": N / pe, "bound_axial_force": wmax * N / pe,
                "axial_stretch": N * L / link1.section.EA,
            })
    exudyn_info["double_pendulum"] = {k: {"n_el": v.n_el, "n_steps": v.n_steps, "wall_s": v.wall_s}
                                      for k, v in ex.items()}
    return {"rows": rows, "exudyn": exudyn_info, "symflex_reltol": REF_TOL}
