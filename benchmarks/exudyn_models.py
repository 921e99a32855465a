r"""Exudyn models of the two examples with nonlinear ANCF beam elements.

The flexible body of each example (the slider crank's rod, the double
pendulum's first link) is meshed with ``n_el`` Exudyn ``ObjectANCFCable2D``
elements: planar, geometrically exact Euler-Bernoulli cables with nodal
coordinates :math:`(r_x, r_y, r'_x, r'_y)` (``NodePoint2DSlope1``), the
strain energy

.. math::

    U = \frac12 \int_0^L \left( EA\,\varepsilon^2 + EI\,\kappa^2 \right) dx,
    \qquad \varepsilon = |r'| - 1, \qquad
    \kappa = \frac{r'_x r''_y - r'_y r''_x}{|r'|^2}

(finite rotations and the axial stretch; no shear, no rotary inertia of the
section, mass :math:`\rho A` on the centre line) and a consistent mass
matrix. Rigid bodies are ``ObjectRigidBody2D``, pins ``ObjectJointRevolute2D``,
the slider's track a ``CoordinateConstraint`` on the slider's :math:`y`, and
the crank drive a velocity-level ``ObjectConnectorCoordinate``
:math:`\dot\varphi_{crank} - \Omega = 0` (the angle then is
:math:`\Omega t` from :math:`\varphi(0) = 0`).

Both models start as symflex's do: undeformed, the double pendulum at rest,
the slider crank with the rigid-body speeds of the loop at :math:`\varphi = 0`
(crank :math:`\Omega`, rod :math:`-\Omega r/L`, slider at rest) and no elastic
speed. Integration: Exudyn's implicit generalised-:math:`\alpha` with
``n_steps`` constant steps (spectral radius 1: no numerical damping). Exudyn's
adaptive step reduction is off: a step whose Newton iteration fails raises
instead of being cut, which would move every later sensor time off the
output grid (the sensor times fall on it only with constant steps and
``n_steps`` a multiple of ``n_out - 1``).

The data are read from the same ``System`` (TOML) as symflex's, so the
physical parameters match by construction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass
class ExudynRun:
    """Sampled output of one Exudyn run.

    Attributes
    ----------
    t : (n_out,) times
    points : dict name -> (n_out, 2) absolute positions of the tracked points
    slope0 : (n_out, 2) or None, the cable's slope vector at its first node
    wall_s : solve time (assembly excluded)
    n_el, n_steps : mesh and step count
    solve_cpu_s : CPU time of this process in the solve (assembly excluded; the whole call
        also builds the model in Python)
    """

    t: np.ndarray
    points: dict
    slope0: np.ndarray | None
    wall_s: float
    n_el: int
    n_steps: int
    solve_cpu_s: float | None = None


def _bodies(system):
    return {b.name: b for b in system.bodies}


def _settings(exu, t_end, n_steps, n_out, sparse):
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.endTime = t_end
    ti.numberOfSteps = int(n_steps)
    ti.verboseMode = 0
    ti.generalizedAlpha.spectralRadius = 1.0
    ti.generalizedAlpha.computeInitialAccelerations = True
    # Newton on the increments: 1e-8 relative stalls at round-off with EA = 7e7 (the
    # double pendulum starts at rest, so the reference residual is small), and so does 1e-7
    # on the pendulum's 32-element mesh at 8000 steps (t = 0.01): Exudyn's adaptive step then
    # cut the step and every later sensor sample lay 1.5e-5 s off the output grid. 1e-6 converges
    # on every mesh (16, 32, 64 elements) and moves the other runs of the simulation and accuracy
    # parts by < 1e-6 m (< 6e-8 m from 1000 steps on; docs/benchmark_notes.md).
    ti.newton.relativeTolerance = 1e-6
    ti.newton.absoluteTolerance = 1e-10
    ti.adaptiveStep = False
    s.parallel.numberOfThreads = 1      # Exudyn's default, stated: the benchmarks compare one thread each
    s.solutionSettings.writeSolutionToFile = False
    s.solutionSettings.sensorsWritePeriod = t_end / (n_out - 1)
    s.displayStatistics = False
    s.displayComputationTime = False
    if sparse:
        s.linearSolverType = exu.LinearSolverType.EigenSparse
    return s


def _cable(mbs, ii, beam, origin, n_el, velocity=None):
    """Nodes and elements of a straight cable along +x from ``origin``.

    ``velocity(s) -> (v_x, v_y, dslope_x, dslope_y)`` gives the initial
    nodal speeds at arc length ``s`` (default: at rest).
    """
    sec = beam.section
    le = beam.length / n_el
    nodes, elems = [], []
    for i in range(n_el + 1):
        s = i * le
        v = [0.0, 0.0, 0.0, 0.0] if velocity is None else list(velocity(s))
        nodes.append(mbs.AddNode(ii.NodePoint2DSlope1(referenceCoordinates=[origin[0] + s, origin[1], 1.0, 0.0],
                                                      initialVelocities=v)))
    for i in range(n_el):
        elems.append(mbs.AddObject(ii.ObjectANCFCable2D(
            physicsLength=le, physicsMassPerLength=sec.rhoA, physicsBendingStiffness=sec.EIz,
            physicsAxialStiffness=sec.EA, nodeNumbers=[nodes[i], nodes[i + 1]])))
    return nodes, elems


def _sensor_positions(mbs, exu, ii, nodes):
    return {k: mbs.AddSensor(ii.SensorNode(nodeNumber=n, storeInternal=True,
                                           outputVariableType=exu.OutputVariableType.Position))
            for k, n in nodes.items()}


def _solve(mbs, exu, settings):
    """Assemble, then solve: the solve's (wall, CPU) seconds."""
    mbs.Assemble()
    t0, c0 = time.perf_counter(), time.process_time()
    mbs.SolveDynamic(settings)
    return time.perf_counter() - t0, time.process_time() - c0


def slider_crank(system, n_el: int, n_steps: int, n_out: int = 201, t_end: float | None = None) -> ExudynRun:
    """The slider crank of ``examples/slider_crank.toml`` with an ANCF rod.

    Tracked points: ``"A"`` (rod at the crank pin), ``"mid"`` (rod at
    :math:`L/2`, ``n_el`` even), ``"B"`` (rod at the slider).
    """
    import exudyn as exu
    import exudyn.itemInterface as ii

    if n_el % 2:
        raise ValueError("n_el must be even (the rod's mid-point is a node)")
    b = _bodies(system)
    crank, rod, slider = b["crank"], b["rod"], b["slider"]
    omega = float(dict(system.parameters)["Omega"])
    r = float(np.linalg.norm(np.subtract(crank.point("B"), crank.point("A"))))
    xc = float(crank.com[0])
    L = rod.length
    t_end = system.simulation.t_end if t_end is None else t_end

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ii.ObjectGround())
    ngc = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_gc = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=ngc, coordinate=0))
    m_g0 = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))

    # Crank: node at its centre of mass, driven at Omega from phi(0) = 0.
    n_c = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[xc, 0.0, 0.0],
                                         initialVelocities=[0.0, xc * omega, omega]))
    o_c = mbs.AddObject(ii.ObjectRigidBody2D(physicsMass=crank.mass, physicsInertia=crank.inertia[2][2],
                                             nodeNumber=n_c))
    m_cA = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_c, localPosition=[-xc, 0.0, 0.0]))
    m_cB = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_c, localPosition=[r - xc, 0.0, 0.0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_g0, m_cA]))
    m_crot = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_c, coordinate=2))
    mbs.AddObject(ii.ObjectConnectorCoordinate(markerNumbers=[m_gc, m_crot], velocityLevel=True, offset=omega))

    # Rod: rigid-body speed field of the loop at phi = 0 (rod angle rate -Omega r / L).
    w_rod = -omega * r / L
    nodes, _ = _cable(mbs, ii, rod, (r, 0.0), n_el,
                      velocity=lambda s: (0.0, omega * r + w_rod * s, 0.0, w_rod))
    m_rA = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=nodes[0]))
    m_rB = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=nodes[-1]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_cB, m_rA]))

    # Slider: a point mass on the rod's end, y = 0 on the track.
    n_s = mbs.AddNode(ii.NodePoint2D(referenceCoordinates=[r + L, 0.0]))
    mbs.AddObject(ii.ObjectMassPoint2D(physicsMass=slider.mass, nodeNumber=n_s))
    m_s = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=n_s))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_rB, m_s]))
    m_sy = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_s, coordinate=1))
    mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[m_gc, m_sy]))

    sensors = _sensor_positions(mbs, exu, ii, {"A": nodes[0], "mid": nodes[n_el // 2], "B": nodes[-1]})
    wall, cpu = _solve(mbs, exu, _settings(exu, t_end, n_steps, n_out, sparse=n_el > 16))
    data = {k: mbs.GetSensorStoredData(s) for k, s in sensors.items()}
    t = data["A"][:, 0]
    return ExudynRun(t, {k: d[:, 1:3] for k, d in data.items()}, None, wall, n_el, n_steps, cpu)


def double_pendulum(system, n_el: int, n_steps: int, n_out: int = 201, t_end: float | None = None) -> ExudynRun:
    """The double pendulum of ``examples/double_pendulum.toml`` with an ANCF first link.

    Tracked points: ``"A"`` (the pin), ``"mid"`` (:math:`L/2`), ``"B"`` (the
    tip, at the elbow); ``slope0`` is the cable's tangent at the pin.
    """
    import exudyn as exu
    import exudyn.itemInterface as ii

    if n_el % 2:
        raise ValueError("n_el must be even (the link's mid-point is a node)")
    b = _bodies(system)
    link1, link2 = b["link1"], b["link2"]
    gvec = [float(system.gravity[0]), float(system.gravity[1]), 0.0]
    L = link1.length
    xc = float(link2.com[0])
    t_end = system.simulation.t_end if t_end is None else t_end

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    ground = mbs.AddObject(ii.ObjectGround())
    m_g0 = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    nodes, elems = _cable(mbs, ii, link1, (0.0, 0.0), n_el)
    for e in elems:
        mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=e)),
                                            loadVector=gvec))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_g0, mbs.AddMarker(ii.MarkerNodePosition(
        nodeNumber=nodes[0]))]))
    n_2 = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[L + xc, 0.0, 0.0]))
    o_2 = mbs.AddObject(ii.ObjectRigidBody2D(physicsMass=link2.mass, physicsInertia=link2.inertia[2][2],
                                             nodeNumber=n_2))
    mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=o_2)),
                                        loadVector=gvec))
    m_2A = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_2, localPosition=[-xc, 0.0, 0.0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[mbs.AddMarker(ii.MarkerNodePosition(
        nodeNumber=nodes[-1])), m_2A]))

    sensors = _sensor_positions(mbs, exu, ii, {"A": nodes[0], "mid": nodes[n_el // 2], "B": nodes[-1]})
    s_slope = mbs.AddSensor(ii.SensorNode(nodeNumber=nodes[0], storeInternal=True,
                                          outputVariableType=exu.OutputVariableType.Coordinates))
    wall, cpu = _solve(mbs, exu, _settings(exu, t_end, n_steps, n_out, sparse=n_el > 16))
    data = {k: mbs.GetSensorStoredData(s) for k, s in sensors.items()}
    coords = mbs.GetSensorStoredData(s_slope)
    slope0 = coords[:, 3:5] + np.array([1.0, 0.0])  # Coordinates are displacements from the reference (1, 0)
    t = data["A"][:, 0]
    return ExudynRun(t, {k: d[:, 1:3] for k, d in data.items()}, slope0, wall, n_el, n_steps, cpu)
