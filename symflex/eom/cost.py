r"""What a derivation will cost, estimated before it starts.

The symbolic equations grow with the square of the modes of a flexible body:
with the exact kinetic energy of the Ritz field every entry of the mass matrix
that couples the body's rigid motion carries the second mass moments
:math:`P` with :math:`(n_b + 1)^2` products of modal coordinates, so the
operation count of :math:`M` (CasADi ``n_nodes``) and the time to derive and
convert it grow like :math:`\sum_b n_b^2` (:math:`n_b`: all elastic modes of
body :math:`b`). :func:`estimate_derivation` predicts

.. math::

    t \approx t_0 + c_y\,n_y + c_m \sum_b n_b^2, \qquad
    \text{nodes}(M) \approx k_2 \sum_b n_b^2 + k_1 \sum_b n_b + k_y\,n_y + k_0, \qquad
    \text{memory} \approx m_0 + m_n\,\text{nodes}(M),

with constants measured on the examples (:data:`COST`), and
:func:`check_derivation` refuses a derivation above :data:`DERIVE_LIMIT_S`
(the command line's ``--force`` overrides it). Without it, ``symflex derive
double_pendulum.toml --modes 500`` seemed to hang: by this model it would
take about 7 minutes (and the analytic modes that high are of little use, see
:func:`check_derivation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symflex.errors import ModelError
from symflex.model import FlexibleBeam, System
from symflex.model.system import with_modes
from symflex.pipeline import section_of
from symflex.topology import analyse
from symflex.units import format_bytes

__all__ = ["COST", "DERIVE_LIMIT_S", "DerivationEstimate", "estimate_derivation", "check_derivation"]

#: Measured on this project's 2-core machine (CPU seconds of flexible_invariants + derive +
#: casadi_model, peak RSS; ``--modes N`` on the example models), as N: (n_y, seconds, nodes of M):
#:
#: - double_pendulum (one beam):   10: (12, 0.73 s, 1148);  20: (22, 1.19 s, 2938);  40: (42, 2.31 s, 8918);
#:   80: (82, 6.12 s, 30478; 158 MB);  120: (122, 12.56 s, 64838; 165 MB);  200: (202, 35.3 s, 171958; 271 MB)
#: - slider_crank (one beam, one loop): 10: (13, 0.83 s, 1652);  20: (23, 1.37 s, 4747);
#:   40: (43, 3.70 s, 15737);  60: (63, 6.46 s, 33127);  80: (83, 9.48 s, 56917; 184 MB);
#:   160: (163, 38.5 s, 216077; 329 MB)
#: - spatial_beam (one beam, two bending kinds: n_b = 2N): 5: (12, 0.78 s, 1709);  10: (22, 1.30 s, 5154);
#:   20: (42, 2.97 s, 17669);  40: (82, 9.09 s, 65199; 171 MB)
#: - two_loop (two beams of N modes): 5: (15, 1.06 s, 1566);  10: (25, 1.22 s, 3446);  20: (45, 2.36 s, 9581)
#: - branched_tree, four_bar at N = 10: nodes 4128, 1652
#:
#: The time per node of M is 1.3-2.7e-4 s on all of them and nodes(M) ~ (4-10) n_b^2 + (60-70) n_b
#: for large n_b; the time grows like 0.85e-3 n_b^2 s (double pendulum) to 1.5e-3 n_b^2 s (slider
#: crank). The constants below put the estimates above every measurement, the time by at most
#: 2.3x (double pendulum, 80 modes; 1.2x on the slider crank at 160), the nodes by at most 2.5x.
COST = {
    "t0_s": 0.5,             # loading, mode shapes and invariants of small sets
    "per_coordinate_s": 0.05,
    "per_mode_squared_s": 1.5e-3,
    "nodes_per_mode_squared": 10.0,
    "nodes_per_mode": 100.0,
    "nodes_per_coordinate": 10.0,
    "nodes_base": 300.0,
    "base_bytes": 130e6,
    "bytes_per_node": 1.0e3,
}

#: Largest estimated derivation time (CPU seconds) the command line starts without ``--force``:
#: about 270 modes on one beam (the studies use at most 16).
DERIVE_LIMIT_S = 120.0


@dataclass(frozen=True)
class DerivationEstimate:
    """The predicted size and cost of deriving a system (see the module docstring).

    Attributes
    ----------
    ny : int
        Coordinates: tree-joint coordinates and elastic modes.
    modes : dict
        Elastic modes per flexible body.
    seconds : float
        Estimated CPU seconds of invariants, derivation and conversion.
    nodes_M : int
        Estimated operation count of the mass matrix (CasADi ``n_nodes``).
    memory_bytes : float
        Estimated peak memory of the derivation.
    """

    ny: int
    modes: dict
    seconds: float
    nodes_M: int
    memory_bytes: float


def estimate_derivation(system: System) -> DerivationEstimate:
    r"""Predict the size and cost of :func:`symflex.eom.derive` on ``system`` without deriving.

    .. math::

        t = t_0 + c_y\,n_y + c_m \sum_b n_b^2, \qquad
        \text{nodes}(M) = k_2 \sum_b n_b^2 + k_1 \sum_b n_b + k_y\,n_y + k_0

    with the constants of :data:`COST`.
    """
    topo = analyse(system)
    n_q = sum(system.joint(tj.joint).kind.dof for tj in topo.tree)
    modes = {b.name: int(sum(n for _, n in b.modes.counts)) for b in system.bodies if isinstance(b, FlexibleBeam)}
    ny = n_q + sum(modes.values())
    squares = float(sum(n * n for n in modes.values()))
    seconds = COST["t0_s"] + COST["per_coordinate_s"] * ny + COST["per_mode_squared_s"] * squares
    nodes = int(COST["nodes_per_mode_squared"] * squares + COST["nodes_per_mode"] * sum(modes.values())
                + COST["nodes_per_coordinate"] * ny + COST["nodes_base"])
    return DerivationEstimate(ny=ny, modes=modes, seconds=seconds, nodes_M=nodes,
                              memory_bytes=COST["base_bytes"] + COST["bytes_per_node"] * nodes)


def _largest_modes(system: System, limit_s: float) -> int:
    """The most modes per requested kind (the ``--modes`` value) whose estimate stays within ``limit_s``."""
    def with_n(n: int) -> System:
        return with_modes(system, n)

    lo, hi = 0, 1
    while hi < 100000 and estimate_derivation(with_n(hi)).seconds <= limit_s:
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if estimate_derivation(with_n(mid)).seconds <= limit_s else (lo, mid)
    return lo


def _highest_frequency(system: System) -> tuple[str, int, str, float] | None:
    r"""``(body, n, kind, omega)`` of the fastest requested mode, by the roots' asymptote :math:`\beta_k \approx k\pi`.

    .. math:: \omega_n \approx (n\pi/L)^2 \sqrt{EI/\rho A} \ \text{(bending)}, \qquad
              \omega_n \approx (n\pi/L) \sqrt{EA/\rho A} \ \text{(axial; torsion: } GJ/\rho I_p)
    """
    best = None
    for b in system.flexible_bodies:
        section = section_of(b)
        for kind, n in b.modes.counts:
            stiffness, inertia = section.stiffness_inertia(kind)
            if not n or not (stiffness and inertia and stiffness > 0 and inertia > 0):
                continue
            wave = n * np.pi / b.length
            w = (wave ** 2 if kind.is_bending else wave) * np.sqrt(stiffness / inertia)
            if best is None or w > best[3]:
                best = (b.name, int(n), kind.value, float(w))
    return best


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min" if seconds < 7200 \
        else f"{seconds / 3600:.1f} h"


def check_derivation(system: System, limit_s: float | None = None, *, item: str = "modes",
                     override: str = "--force") -> DerivationEstimate:
    r""":func:`estimate_derivation`, raising :class:`ModelError` when it exceeds ``limit_s``
    (default :data:`DERIVE_LIMIT_S`).

    The message says how long and how large the derivation would be, the
    largest mode count within the limit and the frequency of the highest
    requested mode. Analytic modes that high are of little use: their roots
    stay accurate (relative error 3e-16 at 500 modes, see
    :func:`symflex.flex.analytic.solve_beta`), but the absolute error of
    :math:`\beta_k` grows like :math:`\varepsilon\beta_k`, so the shapes' end
    conditions and orthogonality hold only to ~5e-14 at 500 modes; the
    highest frequency (~1e7 rad/s for 500 modes of the double pendulum's link)
    makes the model stiff; and half-waves of L/500 are far outside
    Euler-Bernoulli theory (shear and rotary inertia).
    """
    limit_s = DERIVE_LIMIT_S if limit_s is None else float(limit_s)
    est = estimate_derivation(system)
    if est.seconds <= limit_s:
        return est
    fits = _largest_modes(system, limit_s)
    fix = f"use at most {fits} modes per beam kind, or pass {override} to derive anyway"
    if fits == 0 and estimate_derivation(with_modes(system, 0)).seconds > limit_s:
        fix = f"pass {override} to derive anyway (even without modes the estimate is above the limit)"
    top = _highest_frequency(system)
    omega = f"; its highest mode ({top[1]} {top[2]} modes of {top[0]!r}) would be at ~{top[3]:.1e} rad/s" if top else ""
    raise ModelError(
        f"deriving {est.ny} coordinates ({', '.join(f'{n} modes of {b!r}' for b, n in est.modes.items())}) would "
        f"take about {_duration(est.seconds)} and build an M of ~{est.nodes_M:.2g} operations "
        f"(~{format_bytes(est.memory_bytes)}), above the limit of {_duration(limit_s)}{omega}",
        source=system.source, item=item,
        fix=fix)
