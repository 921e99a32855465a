"""Shared pieces of the study tests: Simeon's slider crank as a new user writes it, and stand-in runs.

The stand-in runs (:func:`fake_run`, :func:`slow_run`) give each variant a
deterministic modal history on the variant's real mode shapes, so the
command's planning, caching, evaluation and reports can be tested in
milliseconds; the physics of the studies is tested on real runs elsewhere.
"""

from __future__ import annotations

import numpy as np

from symflex.studies.runner import RunResult, variant_modeset

#: Simeon's flexible slider crank: crank 0.15 m driven at 150 rad/s, steel rod 0.30 m with an
#: 8 mm x 8 mm section (E = 2e11 Pa, rho = 7870 kg/m^3: rod mass 0.151104 kg), slider of half the
#: rod's mass 0.075552 kg, bending only, no gravity, undeformed start, 0.1 s.
SIMEON_CRANK = """
# Simeon's slider crank with a flexible steel connecting rod
name = "crank"

[parameters]
Omega = 150.0

[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }

[[bodies]]
name = "crank"
type = "rigid"
mass = 0.1
com = [0.075, 0.0, 0.0]
inertia = [0.0, 2.0e-4, 2.0e-4]
points = { A = [0.0, 0.0, 0.0], B = [0.15, 0.0, 0.0] }

[[bodies]]
name = "rod"
type = "beam"
length = 0.30
E = 2.0e11
rho = 7870.0
A = 6.4e-5
Iz = 3.4133333333333335e-10   # 0.008^4 / 12
points = { A = 0.0, B = 0.30 }
[bodies.modes]
bending_y = 2

[[bodies]]
name = "slider"
type = "rigid"
mass = 0.075552
points = { P = [0.0, 0.0, 0.0] }

[[joints]]
name = "crank_pin"
kind = "revolute"
parent = "ground.O"
child = "crank.A"

[[joints]]
name = "rod_pin"
kind = "revolute"
parent = "crank.B"
child = "rod.A"

[[joints]]
name = "piston_pin"
kind = "revolute"
parent = "rod.B"
child = "slider.P"

[[joints]]
name = "track"
kind = "prismatic"
parent = "ground.O"
child = "slider.P"
axis = [1.0, 0.0, 0.0]
axis2 = [0.0, 1.0, 0.0]

[[drivers]]
name = "motor"
joint = "crank_pin"
motion = "Omega*t"

[simulation]
t_end = 0.1
n_out = 1001
"""

#: The rod's section: EI = E Iz, rhoA = rho A.
ROD_EI = 2.0e11 * 3.4133333333333335e-10
ROD_RHOA = 7870.0 * 6.4e-5
ROD_L = 0.30

RIGID_PENDULUM = """
name = "pendulum"
gravity = [0.0, -9.81, 0.0]
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }
[[bodies]]
name = "bob"
mass = 2.0
points = { A = [0.0, 0.0, 0.0] }
[[joints]]
name = "pin"
kind = "revolute"
parent = "ground.O"
child = "bob.A"
"""


def write_crank(folder, text: str = SIMEON_CRANK, name: str = "crank.toml"):
    path = folder / name
    path.write_text(text)
    return path


def _history(spec, decay: float) -> RunResult:
    v = spec.variant
    t = np.linspace(0.0, spec.scenario.t_end, spec.scenario.n_out)
    k = np.arange(1, v.n + 1, dtype=float)
    # every set but the rule's converges to its own limit (scale): errors against the reference stay
    scale = 1.0 if v.bc in ("pinned-pinned", "pinned-free") else 1.0 + 0.1 * len(v.bc)
    wave = np.sin(2 * np.pi * t / t[-1]) * (1.1 if v.stiffening else 1.0)
    eta = 1e-3 * scale * np.outer(wave, k ** -decay)
    ms = variant_modeset(spec.system, v)
    length = next(b.length for b in spec.system.flexible_bodies if b.name == v.body)
    return RunResult(v, t, np.zeros((t.size, 3)), np.tile(np.eye(3), (t.size, 1, 1)), eta,
                     np.asarray(ms.omega, float), float(length), {"derive": 0.01, "simulate": 0.02})


def fake_run(spec) -> RunResult:
    """A stand-in run whose modal amplitudes fall like n^-4: the reference converges."""
    return _history(spec, 4.0)


def slow_run(spec) -> RunResult:
    """A stand-in run whose modal amplitudes fall like n^-0.5: a 12-mode reference is not converged."""
    return _history(spec, 0.5)


#: Variants executed by :func:`counted_run` (in this process: serial backend).
CALLS: list = []


def counted_run(spec) -> RunResult:
    CALLS.append((spec.system.name, spec.variant))
    return fake_run(spec)
