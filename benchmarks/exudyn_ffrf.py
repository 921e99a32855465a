r"""Both examples in Exudyn's ``ObjectFFRFreducedOrder`` with symflex's own modes.

Exudyn's reduced floating-frame body takes its data from an
``exudyn.FEM.FEMinterface`` (mesh nodes with translational coordinates, the
mass and stiffness matrices, a mode basis). Here that interface is filled
with a *lumped stand-in mesh* of the flexible body (the double pendulum's
``link1``, the slider crank's ``rod``) that carries symflex's mode set
exactly:

* axis stations :math:`x_i` at the Gauss-Legendre points of :math:`[0, L]`
  with masses :math:`m_i = \rho A\, w_i` (exact for the mass moments of the
  smooth mode shapes, so the stand-in's modal mass matrix equals symflex's
  :math:`\int \rho A\, \Phi^T \Phi\, dx` to round-off), plus massless
  stations at :math:`x = 0` and :math:`x = L` (the joints) and at the
  points to track (the rod's :math:`x = L/2`);
* every station doubled at :math:`z = \pm\delta` (half the mass each): Exudyn's
  body is spatial and needs a regular inertia tensor; the offsets add only to
  :math:`I_{xx}, I_{yy}`, which the planar constraints below make irrelevant;
* mode basis :math:`\Psi` = symflex's translational field
  :math:`\Phi(x_i)` (``BodyData.shape_samples``), the same at both copies;
* lumped mass matrix :math:`M = \mathrm{diag}(m_i)\otimes I_3` and the
  stiffness that gives symflex's modal stiffness,

  .. math::

      K = M \Psi\, \mathrm{diag}(\omega^2)\, \Psi^T M, \qquad
      \Psi^T K \Psi = \bar M\,\mathrm{diag}(\omega^2)\,\bar M, \quad
      \bar M = \Psi^T M \Psi \;(= I \text{ for mass-normalised modes}).

The floating frame is Exudyn's rigid-body node (Euler parameters) at
:math:`x = 0` with its axes along the undeformed body, as symflex's frame:
the double pendulum's pinned-free modes vanish at :math:`x = 0`, so the
frame is tangent to the link at the pin; the slider crank's pinned-pinned
modes vanish at both ends, so the frame is the rod's chord. The motion is kept in the
:math:`xy` plane by ``CoordinateConstraint`` s on the node's :math:`z` and
the Euler parameters :math:`e_1, e_2`. The pins are ``ObjectJointRevolute2D``
on ``MarkerSuperElementPosition`` s at the massless end stations.
Integration: generalised-:math:`\alpha` (spectral radius 1) at constant
steps, as in :mod:`exudyn_models`.

Double pendulum (:func:`double_pendulum`): ``link2``
is an ``ObjectRigidBody2D`` with ``LoadMassProportional`` gravity; gravity
on ``link1`` is the nodal load :math:`m_j g` (a ``LoadForceVector`` of
:math:`(\sum m_j) g` on the mass-weighted ``MarkerSuperElementPosition`` of
all nodes): ``LoadMassProportional`` on the reduced-order body gave a tip
0.56 mm off symflex's, the nodal load 6 um (as if the modal part of the
load were not rotated with the frame).

Slider crank (:func:`slider_crank`): crank, drive and slider as in
:func:`exudyn_models.slider_crank`; the rod's frame node starts with the
loop's rigid-body speeds at :math:`\varphi = 0`. It converges to symflex's
reference (``reltol = 1e-11``) at second order, the rod mid-point within
1.0e-6 m at 6400 steps and 4.2e-9 m at 102400; the Richardson extrapolation
of the last two is 1.2e-10 m from symflex's (the mid-point's elastic
deflection from the chord reaches 5.9 mm).

No geometric stiffening, no rotary inertia of the section, undamped: the same
reduced model as symflex's flexible body with the examples' settings.
"""

from __future__ import annotations

import numpy as np

from exudyn_models import ExudynRun, _bodies, _settings, _solve

Z_OFFSET = 1e-3  # m: the +-z copies of the axis stations (inertia regularity only)


def stand_in_mesh(inertia, length: float, rhoA: float, n_gauss: int, marks=()):
    r"""Stations, lumped masses and the mode basis of the stand-in mesh.

    ``marks``: further massless stations (points to join or to track, such as
    the slider crank rod's mid-point), appended after ``x = L``.

    Returns
    -------
    x : (n_gauss + 2 + len(marks),) axis stations: ``x[0] = 0``, the Gauss
        points, ``x[n_gauss + 1] = L``, then ``marks``; all but the Gauss
        points massless
    m : lumped masses :math:`\rho A w_i` (0 at the massless stations)
    Phi : (x.size, 3, n) symflex's translational field at the stations
    """
    g, w = np.polynomial.legendre.leggauss(int(n_gauss))
    xg = 0.5 * length * (g + 1.0)
    marks = np.asarray(marks, float).reshape(-1)
    x = np.concatenate([[0.0], xg, [length], marks])
    m = np.concatenate([[0.0], rhoA * 0.5 * length * w, [0.0], np.zeros(marks.size)])
    _, Phi = inertia.shape_samples(x)[:2]
    return x, m, Phi


def fem_interface(x, m, Phi, omega):
    r"""An ``exudyn.FEM.FEMinterface`` of the doubled stations.

    Node :math:`2i` is at :math:`(x_i, 0, -\delta)`, node :math:`2i+1` at
    :math:`(x_i, 0, +\delta)`, each with mass :math:`m_i/2` and the mode rows
    :math:`\Phi(x_i)`; :math:`K = M\Psi\,\mathrm{diag}(\omega^2)\Psi^T M`.
    """
    from exudyn.FEM import FEMinterface
    from scipy.sparse import csr_matrix

    ns, n = x.size, Phi.shape[2]
    pos = np.zeros((2 * ns, 3))
    pos[0::2, 0] = pos[1::2, 0] = x
    pos[0::2, 2], pos[1::2, 2] = -Z_OFFSET, Z_OFFSET
    mnode = np.repeat(0.5 * m, 2)
    Mdiag = np.repeat(mnode, 3)
    Psi = np.repeat(Phi, 2, axis=0).reshape(6 * ns, n)     # rows: node-major, then x, y, z
    MPsi = Mdiag[:, None] * Psi
    K = MPsi @ np.diag(np.asarray(omega, float) ** 2) @ MPsi.T
    fem = FEMinterface()
    fem.nodes = {"Position": pos}
    fem.massMatrix = csr_matrix(np.diag(Mdiag))
    fem.stiffnessMatrix = csr_matrix(K)
    fem.modeBasis = {"matrix": Psi, "type": "NormalModes"}
    fem.surface = []
    fem.postProcessingModes = {}
    return fem, Psi


def planar_ffrf_body(mbs, exu, ii, fem, position, velocity=(0.0, 0.0), angular_velocity=0.0):
    r"""An ``ObjectFFRFreducedOrder`` of ``fem`` held in the :math:`xy` plane.

    The frame node (Euler parameters) starts at ``position`` with the axes of
    the mesh, the frame origin's speed ``velocity`` and the angular speed
    ``angular_velocity`` about :math:`z`, so the mesh nodes start with the
    rigid-body field :math:`v_i = v_0 + \omega\, e_z \times x_i` and no
    elastic speed (Exudyn's modal coordinates start at 0 with rate 0).
    ``CoordinateConstraint`` s on the node's :math:`z` and :math:`e_1, e_2`
    (coordinates 2, 4, 5) keep the frame in the plane.

    Returns
    -------
    o_ffrf, n_rb : the object and its rigid-body node
    station : ``station(i) -> marker`` at axis station ``i`` (the mean of its
        two :math:`z` copies: the point on the axis)
    m_gc : a ground coordinate marker (for further coordinate constraints)
    """
    from exudyn.FEM import ObjectFFRFreducedOrderInterface

    cms = ObjectFFRFreducedOrderInterface(fem)
    # gravity=[0,0,0]: LoadMassProportional on this object did not load the modal coordinates in the rotated
    # frame (double pendulum tip 5.6e-4 m off symflex's; nodal gravity: 6e-6 m), so gravity goes on the nodes.
    obj = cms.AddObjectFFRFreducedOrderWithUserFunctions(
        exu, mbs, positionRef=[float(position[0]), float(position[1]), 0.0],
        initialVelocity=[float(velocity[0]), float(velocity[1]), 0.0],
        initialAngularVelocity=[0.0, 0.0, float(angular_velocity)], gravity=[0.0, 0.0, 0.0])
    n_rb, o_ffrf = obj["nRigidBody"], obj["oFFRFreducedOrder"]
    ngc = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_gc = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=ngc, coordinate=0))
    for c in (2, 4, 5):
        m_c = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_rb, coordinate=c))
        mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[m_gc, m_c]))

    def station(i):
        return mbs.AddMarker(ii.MarkerSuperElementPosition(bodyNumber=o_ffrf, meshNodeNumbers=[2 * i, 2 * i + 1],
                                                           weightingFactors=[0.5, 0.5]))

    return o_ffrf, n_rb, station, m_gc


def double_pendulum(system, inertia, n_steps: int, n_out: int = 201, t_end: float | None = None,
                    n_gauss: int = 40) -> ExudynRun:
    """The double pendulum with ``link1`` as ``ObjectFFRFreducedOrder`` carrying symflex's modes.

    ``inertia``: symflex's ``BodyData`` of ``link1`` (its mode set and
    :math:`\\omega`). Tracked points: ``"A"`` (the pin), ``"B"`` (the tip).
    ``n_el`` of the result is the station count.
    """
    import exudyn as exu
    import exudyn.itemInterface as ii

    b = _bodies(system)
    link1, link2 = b["link1"], b["link2"]
    gvec = [float(system.gravity[0]), float(system.gravity[1]), 0.0]
    L = link1.length
    xc = float(link2.com[0])
    t_end = system.simulation.t_end if t_end is None else t_end

    x, m, Phi = stand_in_mesh(inertia, L, link1.section.rhoA, n_gauss)
    fem, _ = fem_interface(x, m, Phi, inertia.omega)

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    o_ffrf, _, station, _ = planar_ffrf_body(mbs, exu, ii, fem, (0.0, 0.0))
    # Nodal gravity m_j g: a force (sum m_j) g on the mass-weighted mean of all mesh nodes is distributed
    # to node j with the weight m_j / sum m_j (MarkerSuperElementPosition's virtual work).
    mnode = np.repeat(0.5 * m, 2)
    m_all = mbs.AddMarker(ii.MarkerSuperElementPosition(bodyNumber=o_ffrf, meshNodeNumbers=list(range(mnode.size)),
                                                        weightingFactors=list(mnode / mnode.sum())))
    mbs.AddLoad(ii.LoadForceVector(markerNumber=m_all, loadVector=list(np.asarray(gvec) * mnode.sum())))

    ground = mbs.AddObject(ii.ObjectGround())
    last = n_gauss + 1                                   # the massless station at x = L
    m_pin, m_tip = station(0), station(last)
    m_g0 = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_g0, m_pin]))

    n_2 = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[L + xc, 0.0, 0.0]))
    o_2 = mbs.AddObject(ii.ObjectRigidBody2D(mass=link2.mass, inertia=link2.inertia[2][2],
                                             nodeNumber=n_2))
    mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=o_2)),
                                        loadVector=gvec))
    m_2A = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_2, localPosition=[-xc, 0.0, 0.0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_tip, m_2A]))

    sensors = {k: mbs.AddSensor(ii.SensorMarker(markerNumber=mk, storeInternal=True,
                                                outputVariableType=exu.OutputVariableType.Position))
               for k, mk in (("A", m_pin), ("B", m_tip))}
    wall, cpu = _solve(mbs, exu, _settings(exu, t_end, n_steps, n_out, sparse=False))
    data = {k: mbs.GetSensorStoredData(s) for k, s in sensors.items()}
    t = data["A"][:, 0]
    return ExudynRun(t, {k: d[:, 1:3] for k, d in data.items()}, None, wall, x.size, n_steps, cpu)


def slider_crank(system, inertia, n_steps: int, n_out: int = 201, t_end: float | None = None,
                 n_gauss: int = 40) -> ExudynRun:
    r"""The slider crank with the rod as ``ObjectFFRFreducedOrder`` carrying symflex's modes.

    ``inertia``: symflex's ``BodyData`` of ``rod`` (3 ``bending_y`` modes
    that symflex's rule makes pinned-pinned: :math:`\Phi(0) = \Phi(L) = 0`).
    The modes vanish at both ends, so the floating frame is the chord: its
    origin at the crank pin ``A`` (station 0), its :math:`x` axis through the
    piston pin ``B`` (the massless station at :math:`x = L`), as symflex's.
    The crank (``ObjectRigidBody2D``, node at its centre of mass), the drive
    :math:`\dot\varphi_{crank} - \Omega = 0` (velocity-level
    ``ObjectConnectorCoordinate``), the slider (a point mass with
    :math:`y = 0` by a ``CoordinateConstraint``) and the pins are those of
    :func:`exudyn_models.slider_crank`.

    Initial state as symflex's benchmark (``initial_conditions``: modal
    coordinates and speeds held at 0, the rigid ones made consistent with the
    driver): :math:`\varphi = 0`, the loop straight along :math:`+x`, crank
    speed :math:`\Omega`, rod angular speed :math:`\omega_{rod} = -\Omega r/L`,
    so the frame origin moves at :math:`(0, \Omega r)` and the rod's points at
    :math:`v_y(x) = \Omega r + \omega_{rod} x` (:math:`v_y(L) = 0`: the slider
    at rest), no elastic speed.

    Tracked points: ``"A"`` (:math:`x = 0`), ``"mid"`` (:math:`x = L/2`, a
    massless station), ``"B"`` (:math:`x = L`). ``n_el`` of the result is the
    station count.
    """
    import exudyn as exu
    import exudyn.itemInterface as ii

    b = _bodies(system)
    crank, rod, slider = b["crank"], b["rod"], b["slider"]
    omega = float(dict(system.parameters)["Omega"])
    r = float(np.linalg.norm(np.subtract(crank.point("B"), crank.point("A"))))
    xc = float(crank.com[0])
    L = rod.length
    t_end = system.simulation.t_end if t_end is None else t_end

    x, m, Phi = stand_in_mesh(inertia, L, rod.section.rhoA, n_gauss, marks=(0.5 * L,))
    i_A, i_B, i_mid = 0, n_gauss + 1, n_gauss + 2
    fem, _ = fem_interface(x, m, Phi, inertia.omega)

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    w_rod = -omega * r / L
    _, _, station, m_gc = planar_ffrf_body(mbs, exu, ii, fem, (r, 0.0), velocity=(0.0, omega * r),
                                           angular_velocity=w_rod)
    m_A, m_mid, m_B = station(i_A), station(i_mid), station(i_B)

    ground = mbs.AddObject(ii.ObjectGround())
    m_g0 = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    # Crank: node at its centre of mass, driven at Omega from phi(0) = 0.
    n_c = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[xc, 0.0, 0.0],
                                         initialVelocities=[0.0, xc * omega, omega]))
    o_c = mbs.AddObject(ii.ObjectRigidBody2D(mass=crank.mass, inertia=crank.inertia[2][2],
                                             nodeNumber=n_c))
    m_cA = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_c, localPosition=[-xc, 0.0, 0.0]))
    m_cB = mbs.AddMarker(ii.MarkerBodyPosition(bodyNumber=o_c, localPosition=[r - xc, 0.0, 0.0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_g0, m_cA]))
    m_crot = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_c, coordinate=2))
    mbs.AddObject(ii.ObjectConnectorCoordinate(markerNumbers=[m_gc, m_crot], velocityLevel=True, offset=omega))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_cB, m_A]))

    # Slider: a point mass on the rod's end, y = 0 on the track.
    n_s = mbs.AddNode(ii.NodePoint2D(referenceCoordinates=[r + L, 0.0]))
    mbs.AddObject(ii.ObjectMassPoint2D(mass=slider.mass, nodeNumber=n_s))
    m_s = mbs.AddMarker(ii.MarkerNodePosition(nodeNumber=n_s))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_B, m_s]))
    m_sy = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=n_s, coordinate=1))
    mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[m_gc, m_sy]))

    sensors = {k: mbs.AddSensor(ii.SensorMarker(markerNumber=mk, storeInternal=True,
                                                outputVariableType=exu.OutputVariableType.Position))
               for k, mk in (("A", m_A), ("mid", m_mid), ("B", m_B))}
    wall, cpu = _solve(mbs, exu, _settings(exu, t_end, n_steps, n_out, sparse=False))
    data = {k: mbs.GetSensorStoredData(s) for k, s in sensors.items()}
    t = data["A"][:, 0]
    return ExudynRun(t, {k: d[:, 1:3] for k, d in data.items()}, None, wall, x.size, n_steps, cpu)
