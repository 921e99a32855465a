r"""Part 5: symflex's converged examples against Exudyn's nonlinear ANCF beams.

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
from _env import cell as _g  # the reports' table cells

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
REF_TOL = 1e-10


def with_stiffening(system, body: str):
    """``system`` with ``stiffening=True`` in the ModeRequest of ``body``."""
    bodies = tuple(dataclasses.replace(b, modes=dataclasses.replace(b.modes, stiffening=True)) if b.name == body
                   else b for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


def symflex_points(system, body: str, samples: int, n_out: int, *, modes: int | None = None,
                   formulation: str = "auto"):
    """symflex's run of ``system`` (IDAS at :data:`REF_TOL`) sampled at ``samples`` points of ``body``.

    Returns
    -------
    (Built, t (n_t,), points (n_t, samples, 2), deformation (n_t, samples, 3), eta (n_t, n))
        Absolute positions in the plane, and the deformation ``u`` in the
        body's frame (output ``"<body>.u"``), at ``x = 0, L/(samples-1), ..., L``.
    """
    from symflex.build import build
    from symflex.simulate import run_model

    built = build(system, modes=modes, samples=samples)
    traj, _ = run_model(built.model, built.system, n_out=n_out, reltol=REF_TOL, abstol=REF_TOL * 1e-2,
                        integrator="idas", formulation=formulation)
    n_t = len(traj.t)
    pts = np.asarray(traj.outputs[f"{body}.r"]).reshape(n_t, samples, 3)[:, :, :2]
    u = np.asarray(traj.outputs[f"{body}.u"]).reshape(n_t, samples, 3)
    eta = np.asarray(traj.y)[:, built.eom.eta_slices[body]]
    return built, np.asarray(traj.t), pts, u, eta


def pin_tangent_deflection(data, length: float, u, eta):
    r"""The tip's deflection from the centre line's tangent at the pin, in the body's frame.

    With the slope :math:`s = \Psi_z(0)\,\eta` at the pin (the rotation shape
    of the joint node ``A``) and, for a stiffened beam, the foreshortening's
    axial strain there, :math:`-\tfrac12 s^2` (:math:`G'(0) = \Psi_z\Psi_z^T`
    at the anchor), the tangent is :math:`t_0 = (1 - \tfrac12 s^2, s)` (without
    stiffening :math:`(1, s)`: the linear field) and

    .. math:: d = t_0 \times (L e_x + u(L) - u(0)) / |t_0| ;

    a cross product of two vectors in the frame, so the frame's rotation
    drops out.
    """
    s = eta @ np.asarray(data.nodes["A"].Psi[2], float)
    t0 = np.column_stack([1.0 - 0.5 * s ** 2 if data.stiffening is not None else np.ones_like(s), s])
    chord = np.column_stack([length + u[:, -1, 0] - u[:, 0, 0], u[:, -1, 1] - u[:, 0, 1]])
    return _cross(t0, chord) / np.linalg.norm(t0, axis=1)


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


def pendulum_measures(t, run):
    """(tip position, tip deflection from the pin tangent, mid-point chord deflection) of an Exudyn run."""
    A, M, B, t0 = _on(t, run, "A"), _on(t, run, "mid"), _on(t, run, "B"), _on(t, run, "slope0")
    return B, tangent_deflection(A, t0, B), chord_deflection(A, M, B)


def _exudyn_convergence(fn, system, meshes, steps, n_out):
    """Runs on (coarse mesh, fine steps), (fine mesh, fine steps), (fine mesh, half the steps)."""
    return {"coarse": fn(system, meshes[0], steps, n_out), "fine": fn(system, meshes[1], steps, n_out),
            "fine_half_steps": fn(system, meshes[1], steps // 2, n_out)}


def _row(model, quantity, modes, stiff, elements, symflex_max, diff, mesh_diff, step_diff, wmax, length, N, P_E, EA):
    mx, rms = diff
    return {"model": model, "quantity": quantity, "modes": modes, "stiffening": stiff, "exudyn_elements": elements,
            "symflex_max": symflex_max, "max_diff": mx, "rms_diff": rms, "rel_max_diff": mx / wmax,
            "exudyn_mesh_diff": mesh_diff, "exudyn_step_diff": step_diff,
            "bound_geometric": wmax * (wmax / length) ** 2, "bound_axial_force_rel": N / P_E,
            "bound_axial_force": wmax * N / P_E, "axial_stretch": N * length / EA}


# ANCF meshes (coarse, fine): 16 and 32 elements agree to 1.2e-6 m (32 and 64: 2.1e-7 m) except on the
# pendulum's tip deflection from the pin tangent, 3.1e-5 m (5.6e-6 m); below the differences measured.
MESHES = (16, 32)
N_OUT = 201


def slider_crank_rows(modes: int, quick: bool) -> tuple[list[dict], dict]:
    """The rod's mid-point deflection from the chord, without and with stiffening, against ANCF."""
    from symflex.model import load_model

    sc = load_model(EXAMPLES / "slider_crank.toml")
    rod = sc.body("rod")
    L = rod.length
    ex = _exudyn_convergence(exudyn_models.slider_crank, sc, MESHES, 4000 if quick else 8400, N_OUT)
    rows = []
    for stiff in (False, True):
        system = with_stiffening(sc, "rod") if stiff else sc
        built, t, pts, _, _ = symflex_points(system, "rod", 3, N_OUT, modes=modes, formulation="baumgarte")
        # The rod's largest axial force over x and t from the rigid-body loads of this motion.
        N = float(np.abs(rod_axial_force(sc, t, pts)).max())
        d_sf = slider_crank_measures(t, pts)
        d_ex = slider_crank_measures(t, run=ex["fine"])
        wmax = float(np.max(np.abs(d_sf)))
        rows.append(_row("slider_crank", "rod mid-point deflection from the chord", modes, stiff, MESHES[1], wmax,
                         _stats(d_sf, d_ex), _stats(d_ex, slider_crank_measures(t, run=ex["coarse"]))[0],
                         _stats(d_ex, slider_crank_measures(t, run=ex["fine_half_steps"]))[0], wmax, L, N,
                         _euler_load(rod), rod.section.EA))
    return rows, {k: {"n_el": v.n_el, "n_steps": v.n_steps, "wall_s": v.wall_s} for k, v in ex.items()}


def double_pendulum_rows(modes: int, quick: bool) -> tuple[list[dict], dict]:
    """Link 1's tip position, tip deflection from the pin tangent and mid-point deflection against ANCF."""
    from symflex.model import load_model

    dp = load_model(EXAMPLES / "double_pendulum.toml")
    link1, link2 = dp.body("link1"), dp.body("link2")
    L = link1.length
    g = float(np.linalg.norm(dp.gravity))
    ex = _exudyn_convergence(exudyn_models.double_pendulum, dp, MESHES, 4000 if quick else 8000, N_OUT)
    rows = []
    for stiff in (False, True):
        system = with_stiffening(dp, "link1") if stiff else dp
        built, t, pts, u, eta = symflex_points(system, "link1", 3, N_OUT, modes=modes)
        A, mid, tip = pts[:, 0], pts[:, 1], pts[:, 2]
        sf = (tip, pin_tangent_deflection(built.bodies["link1"], L, u, eta), chord_deflection(A, mid, tip))
        fine, coarse, half = (pendulum_measures(t, ex[k]) for k in ("fine", "coarse", "fine_half_steps"))
        # Axial force of link 1, a rigid estimate from the symflex motion: centrifugal load of the
        # link (half its mass at its speed) and of link 2 at the tip, plus their weight.
        wdot = np.gradient(np.unwrap(np.arctan2(tip[:, 1] - A[:, 1], tip[:, 0] - A[:, 0])), t)
        N = float(np.max((0.5 * link1.section.rhoA * L + link2.mass) * wdot ** 2 * L
                         + (link1.section.rhoA * L + link2.mass) * g))
        d_tip_max = float(np.max(np.abs(sf[1])))
        for k, quantity in enumerate(("link1 tip position", "link1 tip deflection from the pin tangent",
                                      "link1 mid-point deflection from the chord")):
            # The tip position's relative difference is taken against the tip's deflection.
            own_max = None if k == 0 else float(np.max(np.abs(sf[k])))
            rows.append(_row("double_pendulum", quantity, modes, stiff, MESHES[1], own_max, _stats(sf[k], fine[k]),
                             _stats(fine[k], coarse[k])[0], _stats(fine[k], half[k])[0], own_max or d_tip_max, L,
                             N, _euler_load(link1), link1.section.EA))
    return rows, {k: {"n_el": v.n_el, "n_steps": v.n_steps, "wall_s": v.wall_s} for k, v in ex.items()}


def run(quick: bool, modes: int | None = None) -> dict:
    """The accuracy rows of both examples (see the module docstring); skipped without Exudyn."""
    from simulation import exudyn_missing

    reason = exudyn_missing()
    if reason:
        return {"skipped": reason}
    modes = modes or (6 if quick else 8)
    sc_rows, sc_runs = slider_crank_rows(modes, quick)
    dp_rows, dp_runs = double_pendulum_rows(modes, quick)
    return {"rows": sc_rows + dp_rows, "exudyn": {"slider_crank": sc_runs, "double_pendulum": dp_runs},
            "symflex_reltol": REF_TOL}



def markdown(rows: list[dict]) -> list[str]:
    """The accuracy table: differences to ANCF with the ANCF's own mesh and step differences."""
    out = ["| model | quantity | modes | stiffening | symflex max [m] | max diff [m] | max diff / max "
           "| ANCF mesh diff [m] | ANCF step diff [m] | N/P_E |", "|" + "---|" * 10]
    for a in rows:
        out.append(f"| {a['model']} | {a['quantity']} | {a['modes']} | {a['stiffening']} | {_g(a['symflex_max'])} | "
                   f"{_g(a['max_diff'])} | {_g(a['rel_max_diff'])} | {_g(a['exudyn_mesh_diff'])} | "
                   f"{_g(a['exudyn_step_diff'])} | {_g(a['bound_axial_force_rel'])} |")
    return out
