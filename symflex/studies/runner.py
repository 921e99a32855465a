r"""The study runner: variants of a model, simulated in parallel, cached on disk.

A *run* is one model variant (one flexible body's mode set: boundary conditions
x number of modes; optional geometric stiffening; optional model-parameter
values) simulated in one scenario. Every finished run is written to the cache
folder as one ``.npz`` file named by the SHA-256 of the model, the variant and
the scenario, by a temporary name renamed into place, so an interrupted study
run again recomputes only what is missing.

What a run keeps is the floating frame of the body and its modal coordinates,

.. math:: r(x,t) = r_R(t) + A(t)\,(c(x) + \Phi(x)\,\eta(t)),

so the material points can be evaluated afterwards at any quadrature nodes
without a new derivation (:meth:`RunResult.points`).
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import functools
import hashlib
import json
import os
import pickle
import queue
import signal
import sys
import time
import warnings
import zipfile
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

import casadi

from symflex.atomic import atomic_open
from symflex.boundary import BoundaryWarning, choose
from symflex.build import build
from symflex.eom import Assembly, DeriveOptions
from symflex.eom.derive import Registration, registration
from symflex.errors import CacheWarning, SimulationError, StudyError
from symflex.flex.enums import parse_bc_pair
from symflex.flex.invariants import beam_fields
from symflex.flex.modes import ModeSet, modes_for_bc
from symflex.flex.stiffening import foreshortening_G_many
from symflex.flex.structure import _hrz_masses
from symflex.model import DeformationKind, FEBody, FlexibleBeam, ModeMethod, System
from symflex.model.elements import FE_COMPONENTS
from symflex.numeric import SympyToCasadi
from symflex.numeric.model import casadi_model
from symflex.pipeline import (RITZ_BEAM_ELEMENTS, anchor_of, beam_body_data, fe_modes, flexible_invariants,
                              section_of)
from symflex.simulate import initial_conditions, run_model
from symflex.studies.metrics import material_points
from symflex.studies.sets import fe_points, parse_fe_set
from symflex.topology import analyse

#: Part of every run's key: bump it whenever what a run computes or stores changes
#: (initial values, formulation defaults, stored arrays), so that runs cached by an
#: older version are never reused. 2: initial values by
#: :func:`symflex.simulate.from_system.initial_conditions` (modal coordinates and
#: speeds held at zero, only the rigid ones corrected onto the constraints).
CACHE_VERSION = 2

# Modules whose code does not change what a run computes or stores (evaluation,
# report, plots, command line): left out of the code fingerprint.
_NOT_IN_FINGERPRINT = ("studies/comparison.py", "studies/report.py", "studies/plots.py", "studies/heckmann2010.py",
                       "studies/plan.py", "studies/sets.py", "commands/", "cli.py")


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the source of the symflex modules a run depends on.

    Part of every run key, so a change of the derivation, the mode shapes or
    the integrator (not only a bump of :data:`CACHE_VERSION`) makes the study
    compute its runs again instead of reusing results of the old code.
    """
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel.startswith(_NOT_IN_FINGERPRINT):
            continue
        digest.update(rel.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


class Backend(enum.Enum):
    """Where runs execute."""

    SERIAL = "serial"
    PROCESSES = "processes"
    DASK = "dask"


#: The mode method of a Craig-Bampton variant (and the suffix of its set's name).
CRAIG_BAMPTON = "craig-bampton"


@dataclass(frozen=True)
class Variant:
    """One model variant.

    Parameters
    ----------
    body : str
        The flexible body whose mode set is chosen.
    bc : str
        End conditions ``"<at x=0>-<at x=L>"`` of its bending modes, e.g. ``"pinned-free"``.
    n : int
        Number of elastic bending modes (``DeformationKind.BENDING_Y``).
    stiffening : bool
        Geometric-stiffening terms on (``ModeRequest.stiffening``).
    parameters : tuple of (name, value)
        Model parameters (``System.parameters``) replaced for this run.
    static_points : tuple of str
        Empty: the ``n`` eigenmodes of ``bc``. Else the ``eigen+static`` set of ``bc`` on FE beam
        elements: static (attachment) modes of unit loads at these points (:func:`static_loads`)
        and eigenmodes for the rest, so that ``n`` counts every modal coordinate,
        :math:`n = n_{eigen} + n_{static}`.
    method : str
        ``""``: as above; ``"craig-bampton"`` (FE bodies): the set's conditions with fixed-interface
        modes and the constraint modes of the interface points with a joint, ``n`` counting both.
    """

    body: str
    bc: str
    n: int
    stiffening: bool = False
    parameters: tuple[tuple[str, float], ...] = ()
    static_points: tuple[str, ...] = ()
    method: str = ""

    @property
    def set_name(self) -> str:
        """The mode set's name in a study: ``bc``, ``bc+static`` with static modes, ``bc+craig-bampton``."""
        if self.method == CRAIG_BAMPTON:
            return f"{self.bc}+{CRAIG_BAMPTON}"
        return f"{self.bc}+static" if self.static_points else self.bc

    @property
    def label(self) -> str:
        extra = "".join(f", {k}={v:g}" for k, v in self.parameters)
        return f"{self.set_name} n={self.n}{', stiffened' if self.stiffening else ''}{extra}"


@dataclass(frozen=True)
class Scenario:
    """How each variant is simulated (arguments of :func:`symflex.simulate.simulate`).

    The initial values come from the model by
    :func:`symflex.simulate.from_system.initial_conditions`: every flexible
    body starts undeformed and at rest and only the rigid coordinates and
    speeds are corrected onto the constraints (with drivers, the drivers set
    the rigid speeds). So every mode set starts from the same motion; a
    minimum-norm correction over all speeds would close a loop partly through
    the modal speeds and start each mode count with a different spurious
    vibration. ``y0`` and ``yd0`` add or replace values of the model's
    ``[initial]`` and ``[initial_speeds]``.
    """

    t_end: float
    n_out: int = 1001
    y0: tuple[tuple[str, float], ...] = ()
    yd0: tuple[tuple[str, float], ...] = ()
    formulation: str = "ggl"
    reltol: float = 1e-8
    abstol: float = 1e-10


@dataclass(frozen=True)
class RunSpec:
    """One run: a model, a variant, a scenario.

    ``shares`` are the variants (this one among them) whose runs may take one
    sympy derivation (:func:`structure_key`, :func:`with_shares`); they change
    how the run's model is derived, not what it computes, and are no part of
    :meth:`key`.
    """

    system: System
    variant: Variant
    scenario: Scenario
    shares: tuple = field(default=(), compare=False, repr=False)

    def share_key(self) -> str:
        """The :func:`structure_key` of a run that shares its derivation, else its own :meth:`key`."""
        return structure_key(self.system, self.variant) if self.shares else self.key()

    def key(self) -> str:
        """SHA-256 of what determines the result (model, variant, scenario, cache version, code).

        The model counts without its ``[study]`` table and where it was read
        from: neither changes a run, so a study whose settings change, or a
        model file that moves, keeps its runs; any change of the model itself
        (a number, a joint, an initial value, its ``[simulation]`` settings)
        gives its runs new keys.
        """
        text = json.dumps([CACHE_VERSION, code_fingerprint(), model_repr(self.system), repr(self.variant),
                           repr(self.scenario)])
        return hashlib.sha256(text.encode()).hexdigest()[:32]


def model_repr(system: System) -> str:
    """``repr`` of the model without its ``[study]`` table and its source (what a run depends on)."""
    parts = [f"{f.name}={getattr(system, f.name)!r}" for f in dataclasses.fields(system)
             if f.name not in ("study", "source")]
    return f"System({', '.join(parts)})"


@dataclass(frozen=True)
class RunResult:
    """What a run leaves: the body's frame, modal coordinates and modal data."""

    variant: Variant
    t: np.ndarray
    R: np.ndarray          # (n_t, 3) frame origin
    A: np.ndarray          # (n_t, 3, 3) frame rotation
    eta: np.ndarray        # (n_t, n)
    omega: np.ndarray      # elastic frequencies of the mode set [rad/s]
    length: float
    seconds: dict = field(default_factory=dict)
    modeset: ModeSet | None = field(default=None, repr=False, compare=False)
    error: str = ""        # why the simulation failed ("" for a finished run)
    anchor: float = 0.0    # axis point the foreshortening is measured from (the root-side joint's)
    derivations: int = 0   # sympy derivations the run made (0: its model's derivation was shared or cached)

    @property
    def omega1(self) -> float:
        return float(self.omega[0]) if self.omega.size else float("nan")

    def points(self, system: System, x: np.ndarray) -> np.ndarray:
        """Absolute positions of the material points at axis positions ``x`` (N,), or of an FE body's
        nodes and masters at their undeformed positions ``x`` (N, 3): (n_t, N, 3)."""
        ms = self.modeset or variant_modeset(system, self.variant)
        x = np.asarray(x, float)
        if x.ndim == 2 and not isinstance(ms, FEShapes):
            x = x[:, 0]        # a beam's samples on its axis
        phi, _ = ms.fields(x)           # (n, 3, N)
        phi = phi.transpose(2, 1, 0)
        pts = material_points(self.R, self.A, x, phi, self.eta)
        if self.variant.stiffening and not isinstance(ms, FEShapes):
            pts += self._foreshortening(ms, x)
        return pts

    def tangent(self, system: System, x0) -> np.ndarray:
        r"""Absolute image of the body's x axis at ``x0`` (a beam's axis position, or an FE point's
        master position (3,)) by the section's linear rotation: (n_t, 3).

        .. math:: r'(x_0) = A\,(e_x + (0,\ \Psi_z\eta,\ -\Psi_y\eta)^T)

        (bending in x-y: :math:`u_y' = \theta_z`; in x-z: :math:`u_z' = -\theta_y`); the
        foreshortening changes its length, not its direction, to this order.
        """
        ms = self.modeset or variant_modeset(system, self.variant)
        at = np.asarray(x0, float).reshape(1, 3) if isinstance(ms, FEShapes) else \
            np.array([float(np.asarray(x0, float).reshape(-1)[0])])
        _, psi = ms.fields(at)       # (n, 3, 1)
        rot = self.eta @ psi[:, :, 0]                    # (n_t, 3) section rotation
        local = np.zeros_like(rot)
        local[:, 0] = 1.0
        local[:, 1] = rot[:, 2]
        local[:, 2] = -rot[:, 1]
        return np.einsum("tij,tj->ti", self.A, local)

    def _foreshortening(self, ms: ModeSet, x: np.ndarray) -> np.ndarray:
        r"""Axial shift of the stiffened model's points, in absolute axes (n_t, N, 3).

        .. math:: u_x(x) = -\tfrac12\,\eta^T G(x)\,\eta, \qquad
                  G(x) = \int_{x_0}^{x} \phi'\phi'^T d\xi

        with the anchor :math:`x_0` of the model (:func:`symflex.flex.stiffening.foreshortening_G`,
        the same field the equations use).
        """
        G = foreshortening_G_many(lambda xs: beam_fields((ms,), xs), self.anchor, x)    # (N, n, n)
        ux = -0.5 * np.einsum("xtl,tl->tx", self.eta @ G, self.eta)
        return ux[:, :, None] * self.A[:, None, :, 0]


def _beam(system: System, name: str) -> FlexibleBeam | FEBody:
    for b in system.elastic_bodies:
        if b.name == name:
            return b
    raise StudyError(f"no flexible body {name!r} in model {system.name!r}", item="variant.body",
                     fix="name one of: " + ", ".join(b.name for b in system.elastic_bodies))


def variant_system(system: System, variant: Variant) -> System:
    """The model with the variant's parameter values and stiffening flag."""
    if variant.parameters:
        known = dict(system.parameters)
        for k, _ in variant.parameters:
            if k not in known:
                raise StudyError(f"unknown model parameter {k!r}", item="variant.parameters",
                                 fix="use one of: " + ", ".join(known) if known else "the model has no parameters")
        known.update(dict(variant.parameters))
        system = dataclasses.replace(system, parameters=tuple(known.items()))
    beam = _beam(system, variant.body)
    if isinstance(beam, FEBody):
        modes = fe_variant_modes(system, beam, variant)
    else:
        modes = dataclasses.replace(beam.modes, counts=((DeformationKind.BENDING_Y, variant.n),),
                                    stiffening=variant.stiffening)
    bodies = []
    for b in system.bodies:
        if b.name == beam.name:
            b = dataclasses.replace(b, modes=modes)
        elif isinstance(b, FlexibleBeam) and b.modes.stiffening != variant.stiffening:
            # the other flexible bodies share the comparison's setting: one consistent model per run
            b = dataclasses.replace(b, modes=dataclasses.replace(b.modes, stiffening=variant.stiffening))
        bodies.append(b)
    return dataclasses.replace(system, bodies=tuple(bodies))


def fe_variant_modes(system: System, body: FEBody, variant: Variant):
    """The FE body's modes of the variant: ``n`` eigenmodes (``eigen+static`` with static points: ``n`` in
    all) with the set's condition at every interface point with a joint as an override.

    The set's name (``"A:held,B:free"``) is read against the joints of ``system``
    (:func:`symflex.studies.sets.parse_fe_set`).
    """
    points = fe_points(system, body, _quiet_choice(system))
    fe_set = parse_fe_set(variant.bc, points, source=system.source, item="variant.bc")
    overrides = dict(body.modes.overrides) | dict(fe_set)
    if variant.method == CRAIG_BAMPTON:
        base = dataclasses.replace(body.modes, count=0, method=ModeMethod.CRAIG_BAMPTON,
                                   overrides=tuple(overrides.items()))
        n_c = fe_constraint_modes(system, body, base)
        return dataclasses.replace(base, count=variant.n - n_c)
    if variant.static_points:
        n_static = len(fe_static_loads(system, body, variant))
        return dataclasses.replace(body.modes, count=variant.n - n_static, method=ModeMethod.EIGEN_STATIC,
                                   overrides=tuple(overrides.items()), static_points=variant.static_points)
    return dataclasses.replace(body.modes, count=variant.n, method=ModeMethod.EIGEN,
                               overrides=tuple(overrides.items()))


def fe_constraint_modes(system: System, body: FEBody, modes) -> int:
    """The number of constraint modes of a Craig-Bampton set (its coordinates without fixed-interface modes)."""
    probe = dataclasses.replace(body, modes=dataclasses.replace(modes, count=0))
    sysp = dataclasses.replace(system, bodies=tuple(probe if b.name == body.name else b for b in system.bodies))
    return int(fe_modes(sysp, probe, _quiet_choice(sysp).body(body.name)).n)


def fe_static_loads(system: System, body: FEBody, variant: Variant) -> list:
    """The unit loads of the variant's static points: the directions the joints there transmit that the
    set leaves free (a load on a held direction does no work), or the three forces without a joint."""
    points = fe_points(system, body, _quiet_choice(system))
    held = dict(parse_fe_set(variant.bc, points, source=system.source, item="variant.bc"))
    bound = _quiet_choice(system).body(body.name)
    present = [0, 1, 5] if bound.planar else list(range(6))   # a planar structure takes in-plane loads only
    loads = []
    for p in variant.static_points:
        cond = bound.at(p)
        rows = [np.asarray(r, float) for r in cond.transmits] or [np.eye(6)[k] for k in range(3)]
        keep = [FE_COMPONENTS.index(c) for c in held.get(p, ())]
        loads += [(p, r) for r in rows if np.abs(r[present]).max() > 1e-12
                  and not any(abs(r[k]) > 1e-12 for k in keep)]
    return loads


def _quiet_choice(system: System):
    """The rule's conditions; a study's overrides contradict the rule on purpose (no warning per run)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundaryWarning)
        return choose(system)


@dataclass(frozen=True)
class FEShapes:
    r"""The mode shapes of an FE variant at the structure's nodes and the masters of its points.

    The counterpart of a beam's :class:`~symflex.flex.modes.ModeSet` for a study: :meth:`fields` at
    undeformed body-frame positions :math:`c` (nodes or masters) gives :math:`\Phi, \Psi` there, and
    ``samples`` are the nodes with their HRZ-lumped masses as weights, scaled to length units,
    :math:`w_i = m_i\,\ell / m` (:math:`\ell` the structure's largest extent), so that on a beam they are
    the trapezoid rule of :math:`\int dx` and V keeps the unit of the beam's.
    """

    positions: np.ndarray      # (N, 3) nodes, then masters
    phi: np.ndarray            # (N, 3, n)
    psi: np.ndarray            # (N, 3, n)
    weights: np.ndarray        # (N,) zero at the masters
    masters: tuple             # ((point, index), ...)
    omega: np.ndarray
    length: float

    @property
    def n(self) -> int:
        return self.phi.shape[2]

    def index(self, c: np.ndarray) -> np.ndarray:
        """Rows of ``positions`` at the points ``c`` (N, 3)."""
        c = np.asarray(c, float).reshape(-1, 3)
        d = np.linalg.norm(self.positions[None, :, :] - c[:, None, :], axis=2)
        k = np.argmin(d, axis=1)
        if np.any(d[np.arange(len(c)), k] > 1e-9 * self.length):
            raise StudyError("a sample point of the FE body is no node and no master", item="samples")
        return k

    def fields(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`\Phi, \Psi` at ``c``: two (n, 3, N) arrays (as :meth:`ModeSet.fields`)."""
        k = self.index(c)
        return self.phi[k].transpose(2, 1, 0), self.psi[k].transpose(2, 1, 0)

    def point(self, name: str) -> np.ndarray:
        return self.positions[dict(self.masters)[name]]

    @property
    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The nodes and their weights (the masters left out)."""
        nodes = self.weights > 0
        return self.positions[nodes], self.weights[nodes]


def fe_shapes(system: System, body: FEBody) -> FEShapes:
    """The :class:`FEShapes` of ``body`` with the modes and conditions ``system`` gives it."""
    sm = fe_modes(system, body, _quiet_choice(system).body(body.name))
    st = sm.structure
    n = sm.n
    rows = st._dof_rows()
    N = len(st.node_ids)
    phi = np.zeros((N, 3, n))
    psi = np.zeros((N, 3, n))
    for c in range(6):
        sel = np.nonzero(st.dof_comp == c)[0]
        (phi if c < 3 else psi)[rows[sel], c % 3] = sm.vectors[sel]
    mass = float(np.sum(st.M @ st.rigid_fields()[:, 0] * st.rigid_fields()[:, 0]))
    w = _hrz_masses(st, mass) * st.length_scale() / mass
    names = list(sm.master_shapes)
    mphi = np.stack([sm.master_shapes[p][0] for p in names]) if names else np.zeros((0, 3, n))
    mpsi = np.stack([sm.master_shapes[p][1] for p in names]) if names else np.zeros((0, 3, n))
    mpos = np.array([sm.masters[p] for p in names]).reshape(-1, 3)
    return FEShapes(np.vstack([st.coords, mpos]), np.concatenate([phi, mphi]), np.concatenate([psi, mpsi]),
                    np.concatenate([w, np.zeros(len(names))]), tuple((p, N + i) for i, p in enumerate(names)),
                    np.asarray(sm.omega, float), st.length_scale())


# Mode sets by (length, section, bc, n, fem, loads): the evaluation of a study asks for each one many
# times (every cached run comes back without its mode set), and analytic roots take a fraction of a second.
_MODESETS: dict[str, ModeSet] = {}


def static_loads(system: System, beam: FlexibleBeam, bc: str, points: Sequence[str]) -> list[tuple[float, int]]:
    """The unit loads ``(x, order)`` of the static modes at ``points`` that the set ``bc`` leaves free.

    At a point with a joint, the bending directions its joints transmit (0: the transverse force,
    1: the moment; :attr:`symflex.boundary.EndCondition.transmits`); at a point without one (a force,
    a spring), the transverse force. A load on a direction the set holds (``w = 0`` at a pinned end,
    ``w' = 0`` at a clamped or sliding one) would do no work: it gives no mode and is left out.
    """
    pair = parse_bc_pair(bc, DeformationKind.BENDING_Y)
    ends = {e.point: e for e in choose(system).body(beam.name).of_kind(DeformationKind.BENDING_Y)}
    where = dict(beam.points)
    loads = []
    for point in points:
        x = float(where[point])
        e = ends.get(point)
        orders = e.transmits if e is not None and e.joint is not None else (0,)
        held = ()
        if abs(x) <= 1e-12 * beam.length:
            held = pair[0].kinematic_derivatives
        elif abs(x - beam.length) <= 1e-12 * beam.length:
            held = pair[1].kinematic_derivatives
        loads += [(x, int(order)) for order in orders if order not in held]
    return loads


def variant_modeset(system: System, variant: Variant) -> ModeSet:
    """The bending mode set of the variant's body (with static modes: ``variant.n`` coordinates in all)."""
    beam = _beam(system, variant.body)
    if isinstance(beam, FEBody):
        sysv = variant_system(system, variant)
        key = repr(("fe", repr(sysv)))
        if key not in _MODESETS:
            ms = fe_shapes(sysv, _beam(sysv, variant.body))
            if ms.n != variant.n:   # a mode another already holds is dropped: the count would lie
                raise StudyError(f"{variant.label}: {ms.n} modal coordinates, not {variant.n} (a static mode "
                                 "depends on the others)", item="variant.static_points",
                                 fix="leave the static set out (static = false)")
            _MODESETS[key] = ms
        return _MODESETS[key]
    section = section_of(beam)
    loads = static_loads(system, beam, variant.bc, variant.static_points) if variant.static_points else []
    key = repr((beam.length, section, variant.bc, variant.n, beam.modes.fem_elements, loads))
    if key in _MODESETS:
        return _MODESETS[key]
    if not variant.static_points:
        ms = modes_for_bc(beam.length, section, variant.bc, variant.n, DeformationKind.BENDING_Y,
                          fem=beam.modes.fem_elements)
    else:
        n_eigen = variant.n - len(loads)
        if n_eigen < 0 or not loads:
            raise StudyError(f"{variant.label}: {len(loads)} static modes at {', '.join(variant.static_points)} "
                             f"do not fit {variant.n} modal coordinates", item="variant.n",
                             fix=f"compare from n = {max(len(loads), 1)}")
        ms = modes_for_bc(beam.length, section, variant.bc, n_eigen, DeformationKind.BENDING_Y,
                          fem=beam.modes.fem_elements or RITZ_BEAM_ELEMENTS, method="eigen+static", loads=loads,
                          nodes_at=beam.breaks)
        if ms.n != variant.n:   # a static mode the eigenmodes already hold is dropped: the count would lie
            raise StudyError(f"{variant.label}: the static modes are not independent of the eigenmodes "
                             f"({ms.n} coordinates, not {variant.n})", item="variant.static_points",
                             fix="leave the static set out (static = false)")
    _MODESETS[key] = ms
    return ms


#: Derivation options of every study run: the composite assembly, whose sympy kinematics give the
#: body's frame (``eom.frames``).
STUDY_OPTIONS = DeriveOptions(assembly=Assembly.COMPOSITE)

#: Sympy derivations made in this process, by structure key (read by the tests).
DERIVATIONS: collections.Counter = collections.Counter()

# Per process: each variant's body data (_DATA) and registrations (_REGISTRATIONS), each structure's
# derivation (_SHARED, by structure key, the parameters kept and their signature) and each variant's
# numeric model (_MODELS). A study asks for a variant's model again when only the scenario differs,
# and for a structure's derivation once per variant of it.
_DATA: dict[str, tuple] = {}
_REGISTRATIONS: dict[tuple, Registration] = {}
_SHARED: dict[tuple, tuple] = {}
_MODELS: dict[str, tuple] = {}


def structure_key(system: System, variant: Variant) -> str:
    """What fixes the sympy equations of a variant but its numbers: the model, the body, ``n``, stiffening.

    The variants of one key differ in their mode sets (boundary conditions,
    static or Craig-Bampton modes) and model-parameter values only, which
    enter the equations as parameters ``p`` (the body invariants are not
    baked); where their structural zeros differ, a shared derivation keeps
    the union of their nonzero entries as parameters (:func:`variant_model`).
    """
    text = repr((model_repr(system), variant.body, variant.n, variant.stiffening, repr(STUDY_OPTIONS)))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def with_shares(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """``specs``, each stiffened one with the stiffened variants of its :func:`structure_key` as ``shares``.

    Only stiffened runs share a derivation across mode sets. A shared
    derivation keeps the union of the sets' nonzero invariants as parameters,
    and its terms of value 0 change the order in which ``M`` and ``h`` are
    summed: the same equations, but round-off that moves the integrator's steps.
    The linear tables are those of the separate derivations to the last
    digits (the study's acceptance test compares them to 1e-6 relative; the
    union moved V by up to 2.3e-6), so a linear run keeps its own zero
    pattern and shares only a derivation of equal parameters (the same
    expressions: a parameter sweep of one set, cached per process).
    """
    groups: dict[str, list[Variant]] = {}
    for s in specs:
        if s.variant.stiffening:
            groups.setdefault(structure_key(s.system, s.variant), []).append(s.variant)
    return [dataclasses.replace(s, shares=tuple(dict.fromkeys(groups[structure_key(s.system, s.variant)])))
            if s.variant.stiffening else s for s in specs]


def variant_data(system: System, variant: Variant) -> tuple:
    """The variant's system, mode set, anchor and the data of every flexible body (cached per process).

    The body's mode set is the variant's, the others' as the rule chooses; the
    foreshortening is measured from the body's root-side joint
    (:func:`symflex.pipeline.anchor_of`).
    """
    key = hashlib.sha256(repr((model_repr(system), variant)).encode()).hexdigest()
    if key in _DATA:
        return _DATA[key]
    sysv = variant_system(system, variant)
    ms = variant_modeset(sysv, variant)
    beam = _beam(sysv, variant.body)
    if isinstance(beam, FEBody):
        # the rule's data of every body, the variant's overrides included (its frame is that of its set)
        anchor = 0.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BoundaryWarning)
            data = flexible_invariants(sysv)
    else:
        anchor = anchor_of(beam, sysv, analyse(sysv))
        data = _other_bodies(sysv, variant.body) | {variant.body: beam_body_data(beam, (ms,), anchor=anchor)}
    _DATA[key] = (sysv, ms, anchor, data)
    return _DATA[key]


def _kept(system: System, variants: Sequence[Variant]) -> frozenset:
    """The parameters of a shared derivation: every parameter some of ``variants`` registers.

    An entry that is a structural zero of one mode set but not of another (a
    mode shape's value at a pinned joint, a first moment that vanishes for free-free modes)
    stays a parameter, of value 0 where it is zero.
    """
    names: set[str] = set()
    for v in variants:
        names.update(_registration(system, v, frozenset()).names)
    return frozenset(names)


def _registration(system: System, variant: Variant, keep: frozenset) -> Registration:
    """The variant's :func:`~symflex.eom.derive.registration` with ``keep`` (cached per process: every
    variant of a group asks for those of all)."""
    key = (hashlib.sha256(repr((model_repr(system), variant)).encode()).hexdigest(), keep)
    if key not in _REGISTRATIONS:
        sysv, _, _, data = variant_data(system, variant)
        _REGISTRATIONS[key] = registration(sysv, data, dataclasses.replace(STUDY_OPTIONS, keep=keep))
    return _REGISTRATIONS[key]


def _signature(reg: Registration) -> tuple:
    """What of a registration fixes the sympy expressions: the parameters and the contraction calls'
    placeholders (their outputs that are structurally zero, the joint nodes)."""
    return (reg.names, tuple((name, call.nodes, tuple((k, str(v)) for k, v in sorted(call.values.items())))
                             for name, call in sorted(reg.calls.items())))


def _same_numbers(a, b) -> bool:
    """Whether two :class:`~symflex.eom.stiffening.FactorNumbers` hold the same factors."""
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


def _runs_dopri5(system: System) -> bool:
    """Whether the study's runs of ``system`` use dopri5 (its ``[simulation] integrator``)."""
    return system.simulation.integrator == "dopri5"


def _derivation(system: System, variant: Variant, keep: frozenset) -> tuple:
    """The sympy derivation of ``variant``'s structure keeping ``keep``, and ``variant``'s registration.

    Cached per process by the structure, ``keep`` and the registration's
    :func:`_signature`: every variant of equal signature takes the same
    expressions. Returns ``(built, frame, shared, own)``: the build, the body's
    frame ``(r, A)`` as a function of ``(y, t, p)``, the registration of the
    data it was derived from and ``variant``'s.
    """
    sysv, _, _, data = variant_data(system, variant)
    options = dataclasses.replace(STUDY_OPTIONS, keep=keep)
    own = _registration(system, variant, keep)
    key = (structure_key(system, variant), keep, _signature(own))
    if key not in _SHARED:
        # the fused dopri5 right-hand side (a second conversion of M and h) only where dopri5 runs
        built = build(sysv, bodies=data, options=options, fused=_runs_dopri5(sysv))
        DERIVATIONS[key[0]] += 1
        eom = built.eom
        if tuple(map(str, eom.p[:len(own.names)])) != own.names:   # the order variant_model's p relies on
            raise RuntimeError(f"{variant.label}: the registered parameters are not the first of p")
        A, r = eom.frames[variant.body]
        conv = SympyToCasadi({"y": list(eom.y), "t": [eom.t], "p": list(eom.p)})
        frame = casadi.Function("frame", [conv.sx["y"], conv.sx["t"], conv.sx["p"]],
                                [conv.convert(r), conv.convert(A)])
        _SHARED[key] = (built, frame, own)
    return (*_SHARED[key], own)


def variant_model(system: System, variant: Variant, shares: Sequence[Variant] = ()):
    """The variant's numeric model, its body-frame function, the body's eta slice, mode set, anchor and ``p``.

    One sympy derivation (:func:`symflex.build.build`, composite assembly)
    serves every variant of ``shares`` (the stiffened variants of one
    :func:`structure_key`, :func:`with_shares`): it keeps as parameters every
    invariant entry that is nonzero for one of them (:func:`_kept`), and each
    variant's ``p`` is its own values of those parameters
    (:func:`symflex.eom.derive.registration`), the springs' (the same model's)
    from the shared derivation. Without ``shares`` a variant's derivation is
    shared only with variants of the same parameters (its expressions exactly).
    A variant whose called contractions hold other factors (constants of the
    generated functions) gets its own conversion of the shared equations;
    variants of equal factors share the numeric model itself, and with it the
    simulation's setup. Data whose contraction outputs differ in their
    structural zeros get a derivation of their own (:func:`_signature`).
    """
    key = hashlib.sha256(repr((model_repr(system), variant, tuple(shares))).encode()).hexdigest()
    if key in _MODELS:
        return _MODELS[key]
    sysv, ms, anchor, data = variant_data(system, variant)
    group = tuple(dict.fromkeys([*shares, variant])) if shares else (variant,)
    keep = _kept(system, group) if len(group) > 1 else frozenset()
    built, frame, shared, reg = _derivation(system, variant, keep)
    eom = built.eom
    p = np.array(eom.p_values, float)
    p[:len(reg.values)] = reg.values       # the registered parameters come first in p, the springs' after them
    cm = built.model
    if any(not _same_numbers(reg.calls[c].numbers, shared.calls[c].numbers) for c in reg.calls):
        calls = {c.name: c for c in reg.calls.values()}
        own = dataclasses.replace(eom, p_values=p, calls=tuple(
            dataclasses.replace(call, numbers=calls[call.name].numbers) for call in eom.calls))
        cm = casadi_model(own, points=sysv.output_points, fused=_runs_dopri5(sysv))
    sl = eom.eta_slices[variant.body]
    _MODELS[key] = (cm, frame, sl, ms, anchor, p)
    return _MODELS[key]


def _other_bodies(system: System, body: str) -> dict:
    """Data of the flexible bodies other than ``body``, by the rule (none for a one-beam study)."""
    others = [b for b in system.elastic_bodies if b.name != body]
    if not others:
        return {}
    return {k: v for k, v in flexible_invariants(system).items() if k != body}


def execute(spec: RunSpec) -> RunResult:
    """Derive (or reuse) the variant's model, simulate it, keep the body's frame and eta."""
    t0 = time.perf_counter()
    before = sum(DERIVATIONS.values())
    cm, frame, sl, ms, anchor, p = variant_model(spec.system, spec.variant, spec.shares)
    t1 = time.perf_counter()
    derived = sum(DERIVATIONS.values()) - before
    sc = spec.scenario
    sysv = variant_data(spec.system, spec.variant)[0]
    try:
        kw = initial_conditions(sysv, cm)
        kw["y0"] = {**kw["y0"], **dict(sc.y0)}
        kw["yd0"] = {**kw["yd0"], **dict(sc.yd0)}
        # the model's [simulation] integrator decides; the formulation is IDAS's only
        formulation = sc.formulation if sysv.simulation.integrator == "idas" else "auto"
        traj, _ = run_model(cm, sysv, t_end=sc.t_end, n_out=sc.n_out, reltol=sc.reltol, abstol=sc.abstol,
                            formulation=formulation, p_values=p, **kw, **_diagnostics_off(sysv))
    except SimulationError as exc:
        # a failed integration is a result of the variant (kept, reported), not a crash of the study
        empty = np.zeros((0, 3))
        return RunResult(spec.variant, np.zeros(0), empty, np.zeros((0, 3, 3)), np.zeros((0, spec.variant.n)),
                         np.asarray(ms.omega, float), _length(spec.system, spec.variant, ms),
                         {"derive": t1 - t0}, ms, error=" ".join(str(exc).split()), anchor=anchor,
                         derivations=derived)
    t2 = time.perf_counter()
    fmap = frame.map(traj.t.size)
    R, A = fmap(traj.y.T, traj.t.reshape(1, -1), np.tile(p.reshape(-1, 1), (1, traj.t.size)))
    R = np.asarray(R).T
    # casadi stores 3x3 blocks column-major side by side: (3, 3 n_t)
    A = np.asarray(A).reshape(3, traj.t.size, 3).transpose(1, 0, 2)
    eta = np.asarray(traj.y)[:, sl]
    return RunResult(spec.variant, np.asarray(traj.t), R, A, eta, np.asarray(ms.omega, float),
                     _length(spec.system, spec.variant, ms),
                     {"derive": t1 - t0, "simulate": t2 - t1}, ms, anchor=anchor, derivations=derived)


def _diagnostics_off(system: System) -> dict:
    """IDAS without the evaluations at the samples a run does not keep (it keeps ``t`` and ``y``):
    ``simulate(..., diagnostics=False)``, the same coordinates."""
    return {"diagnostics": False} if system.simulation.integrator == "idas" else {}


def _length(system: System, variant: Variant, ms) -> float:
    """A beam's length, or an FE structure's largest extent."""
    return float(ms.length) if isinstance(ms, FEShapes) else float(_beam(system, variant.body).length)


class RunCache:
    """One ``<key>.npz`` per finished run in ``folder`` (written atomically)."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.npz"

    def get(self, spec: RunSpec) -> RunResult | None:
        """The cached result of ``spec``, or None when there is none.

        An entry that cannot be read (truncated by a full disk, overwritten,
        arrays of the wrong shapes) is reported with a :class:`CacheWarning`
        and treated as missing: the run is computed again and the entry
        replaced by :meth:`put`.
        """
        path = self.path(spec.key())
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                res = RunResult(spec.variant, z["t"], z["R"], z["A"], z["eta"], z["omega"], float(meta["length"]),
                                dict(meta["seconds"]), error=str(meta.get("error", "")),
                                anchor=float(meta.get("anchor", 0.0)), derivations=int(meta.get("derivations", 0)))
            _check_shapes(res)
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            warnings.warn(f"{path}: unreadable study cache entry ({reason}); computing the run again",
                          CacheWarning, stacklevel=2)
            return None
        return res

    def put(self, spec: RunSpec, res: RunResult) -> None:
        meta = json.dumps({"variant": dataclasses.asdict(res.variant), "length": res.length,
                           "seconds": res.seconds, "error": res.error, "anchor": res.anchor,
                           "derivations": res.derivations})
        with atomic_open(self.path(spec.key()), "wb") as fh:
            np.savez(fh, t=res.t, R=res.R, A=res.A, eta=res.eta, omega=res.omega, meta=np.array(meta))


def _check_shapes(res: RunResult) -> None:
    """Raise ValueError unless the arrays of a cached result fit together: n_t samples, n modes."""
    n_t, n = res.t.shape[0] if res.t.ndim == 1 else -1, res.variant.n
    if (n_t < 0 or res.R.shape != (n_t, 3) or res.A.shape != (n_t, 3, 3) or res.eta.shape != (n_t, n)
            or res.omega.ndim != 1):
        raise ValueError(f"arrays of shapes t {res.t.shape}, R {res.R.shape}, A {res.A.shape}, "
                         f"eta {res.eta.shape} do not fit {n} modes")


class Progress:
    """A plain-text progress bar on a stream (``[#####.....] 5/10 label``)."""

    def __init__(self, total: int, stream=None, width: int = 30):
        self.total, self.done, self.width = total, 0, width
        # by default on a terminal only: in a log or a pipe the bar's carriage returns are noise
        self.stream = (sys.stderr if sys.stderr.isatty() else None) if stream is None else stream
        self.start = time.perf_counter()

    def step(self, label: str = "") -> None:
        self.done += 1
        if not self.stream:
            return
        k = int(self.width * self.done / max(self.total, 1))
        el = time.perf_counter() - self.start
        self.stream.write(f"\r[{'#' * k}{'.' * (self.width - k)}] {self.done}/{self.total} {el:6.1f}s {label[:40]:<40}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


@dataclass
class RunReport:
    """Results by spec key, and how many were computed now and how many came from the cache."""

    results: dict[str, RunResult]
    computed: int
    cached: int
    seconds: float
    computed_keys: frozenset = frozenset()


def run_all(specs: Sequence[RunSpec], cache: RunCache | None = None, *, jobs: int = 1,
            backend: Backend | str = Backend.PROCESSES, progress=None,
            execute_fn: Callable[[RunSpec], RunResult] | None = None, dask_client=None,
            scheduler: str | None = None) -> RunReport:
    """Run every spec not already in ``cache``; store each result as soon as it is finished.

    An interruption (Ctrl-C: ``KeyboardInterrupt``) stops the workers and
    propagates; every result finished before it is in the cache (each entry
    written whole, by a temporary name), so the same call again computes only
    what is missing.

    Parameters
    ----------
    jobs : int
        Worker processes (``PROCESSES``, local ``DASK`` cluster) or ignored (``SERIAL``); ``jobs=1`` runs
        in this process.
    backend : Backend or str
    progress : stream or False
        Where the progress bar goes (default stderr when it is a terminal; ``False`` for none).
    execute_fn : callable, optional
        The run itself (a module-level function for the process backends; default :func:`execute`).
    dask_client : dask.distributed.Client, optional
        For ``Backend.DASK``: the client to submit to.
    scheduler : str, optional
        For ``Backend.DASK`` without a client: the address of a running Dask scheduler
        (default the ``DASK_SCHEDULER_ADDRESS`` environment variable; neither: a local cluster
        with ``jobs`` workers).
    """
    backend = Backend(backend)
    execute_fn = execute if execute_fn is None else execute_fn
    if jobs < 1:
        raise StudyError(f"--jobs {jobs}: need at least one worker", item="jobs", fix="give --jobs 1 or more")
    t_start = time.perf_counter()
    unique: dict[str, RunSpec] = {}
    for s in specs:
        unique.setdefault(s.key(), s)
    results: dict[str, RunResult] = {}
    todo = []
    for key, s in unique.items():
        hit = cache.get(s) if cache else None
        if hit is not None:
            results[key] = hit
        else:
            todo.append((key, s))
    bar = Progress(len(todo), stream=progress if progress is not False else None)
    if progress is False:
        bar.stream = None

    def finish(key: str, res: RunResult) -> None:
        if cache:
            cache.put(unique[key], res)
        results[key] = res
        bar.step(res.variant.label)

    if backend is Backend.SERIAL or (backend is Backend.PROCESSES and jobs == 1) or not todo:
        for group in _groups(todo):
            for key, s in group:
                finish(key, execute_fn(s))
    elif backend is Backend.PROCESSES:
        _run_processes(todo, execute_fn, finish, jobs)
    else:
        _run_dask(todo, execute_fn, finish, jobs, dask_client, scheduler)
    return RunReport(results, len(todo), len(unique) - len(todo), time.perf_counter() - t_start,
                     frozenset(k for k, _ in todo))


def _groups(todo) -> list[list]:
    """The ``(key, spec)`` pairs by :meth:`RunSpec.share_key`, the groups of the largest mode counts first.

    A group's runs share one derivation (:func:`variant_model`) when they run
    one after another in one process: each group is one task of a worker. The
    largest mode counts take longest: started first, the pool ends together.
    """
    groups: dict[str, list] = {}
    for key, s in todo:
        groups.setdefault(s.share_key(), []).append((key, s))
    return sorted(groups.values(), key=lambda g: (-max(s.variant.n for _, s in g), -len(g)))


def _portable(execute_fn, spec: RunSpec) -> RunResult:
    """Run in a worker; the mode set (re-made from the variant on demand) stays behind."""
    return dataclasses.replace(execute_fn(spec), modeset=None)


# The queue a pool worker hands each finished run to (set by _worker_start), so that the main process
# caches and counts every run as soon as it is done, not when its whole group is.
_FINISHED = None


def _worker_start(finished) -> None:
    """A pool worker's start: the queue of its finished runs; Ctrl-C left to the main process."""
    global _FINISHED
    _FINISHED = finished
    _ignore_interrupts()


def _run_group(execute_fn, group) -> int:
    """Run a group's ``(key, spec)`` pairs in this worker, each result put on the queue when it is done."""
    for key, spec in group:
        # pickled here, not by the queue's feeder thread: a result that cannot be pickled fails this task
        # (the main process sees the exception) instead of being lost while the main process waits for it
        _FINISHED.put(pickle.dumps((key, _portable(execute_fn, spec))))
    return len(group)


def _portable_group(execute_fn, group) -> list:
    """Run a group's ``(key, spec)`` pairs in this worker: ``[(key, result), ...]`` (the Dask backend's task)."""
    return [(key, _portable(execute_fn, spec)) for key, spec in group]


def _ignore_interrupts() -> None:
    """Pool workers leave Ctrl-C to the main process, which stops them (no traceback per worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def stop_workers(pool: ProcessPoolExecutor) -> None:
    """End a process pool's running workers now (after Ctrl-C or a failed task), rather than letting
    its shutdown wait for the work already queued."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        proc.terminate()


def _run_processes(todo, execute_fn, finish, jobs: int) -> None:
    import multiprocessing
    # fork: workers start at once and need no importable __main__ (scripts without a main guard)
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    finished = context.Queue()
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_worker_start,
                               initargs=(finished,))
    futures = []
    try:
        futures = [pool.submit(_run_group, execute_fn, group) for group in _groups(todo)]
        for _ in range(len(todo)):
            finish(*_next_finished(finished, futures))
        for fut in futures:
            fut.result()
    except BaseException:
        # Ctrl-C or a failed run: drop what has not started and end the running workers now,
        # rather than letting shutdown wait for every queued run
        for fut in futures:
            fut.cancel()
        stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        finished.close()


def _next_finished(finished, futures) -> tuple:
    """The next ``(key, result)`` of the workers; a failed task (a run's exception, a dead worker) raises."""
    while True:
        try:
            return pickle.loads(finished.get(timeout=0.2))
        except queue.Empty:
            for fut in futures:
                if fut.done() and fut.exception() is not None:
                    raise fut.exception()


def dask_address(scheduler: str | None = None) -> str | None:
    """The scheduler to submit to: ``scheduler``, else ``DASK_SCHEDULER_ADDRESS``, else None (a local cluster)."""
    return scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None


def _run_dask(todo, execute_fn, finish, jobs: int, client, scheduler: str | None = None) -> None:
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError as exc:
        raise StudyError("the Dask backend needs dask[distributed]", item="backend",
                         fix="pip install 'symflex[dask]'") from exc
    own = client is None
    cluster = None
    if own:
        address = dask_address(scheduler)
        if address:
            try:
                client = Client(address, timeout=30)
            except (OSError, TimeoutError, ValueError) as exc:
                raise StudyError(f"cannot reach the Dask scheduler at {address!r} ({' '.join(str(exc).split())})",
                                 item="--scheduler", fix="start it (dask scheduler), check the address, or "
                                 "unset DASK_SCHEDULER_ADDRESS for a local cluster") from None
        else:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True)
            client = Client(cluster)
    futures = {}
    try:
        # one task per group (its runs share a derivation), its results handed back together
        futures = [client.submit(_portable_group, execute_fn, group, pure=False) for group in _groups(todo)]
        for fut in dask_completed(futures):
            for key, res in fut.result():
                finish(key, res)
    except BaseException:
        if futures:
            client.cancel(list(futures))
        raise
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


def specs_for(system: System, variants: Iterable[Variant], scenario: Scenario) -> list[RunSpec]:
    """One spec per variant, those of one :func:`structure_key` sharing their derivation (:func:`with_shares`)."""
    return with_shares([RunSpec(system, v, scenario) for v in variants])
