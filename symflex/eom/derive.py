r"""Symbolic equations of motion of a flexible multibody system.

The system's coordinates are :math:`y = (q, \eta)`: the joint coordinates of
the spanning-tree joints, then the modal coordinates of the flexible bodies.
Each body's floating frame follows from its tree parent through the parent's
joint node (moving with the deformation, :math:`c + \Phi\eta`, rotation
:math:`\Psi\eta`), the joint motion and the child's own joint node, so a body's
kinematics depends only on the coordinates before it (Heckmann 2010, Proposal I).

The equations are assembled by projecting each body's floating-frame
equations (:mod:`symflex.eom.bodyterms`) with its velocity Jacobian
:math:`L_b = \partial(\bar v, \bar\omega, \dot\eta_b)/\partial\dot y`
(Jourdain's principle):

.. math::

    M(y) = \sum_b L_b^T M_b L_b, \qquad
    h(y, \dot y, t) = -\sum_b L_b^T f_b + Q_g + Q_s + Q_a,

    M \ddot y = h + G^T\lambda, \qquad g(y, t, u) = 0,

with gravity :math:`Q_g`, springs/dampers :math:`Q_s`, applied loads
:math:`Q_a` (forces and the load inputs :math:`u`), cut-joint, driver and
motion-input constraints :math:`g`, :math:`G = \partial g/\partial y`.
The inputs' time derivatives are linear in them,
:math:`\dot u = R u` (:attr:`EquationsOfMotion.input_rates`: a motion
input's position moves with its speed, its speed with its acceleration).

The sums over the bodies are evaluated by composite bodies accumulated from the
leaves (:mod:`symflex.eom.composite`, ``Assembly.COMPOSITE``): the same values
with O(N^2) entries of O(1) size for a chain of N bodies, where the literal sum
of projections (``Assembly.PROJECTION``) costs O(N^3). On large trees
(``Assembly.AUTO``, the default) the system's ``M`` and ``h`` are not built in
sympy at all: ``Assembly.RECURSIVE`` derives one template per distinct body
(:mod:`symflex.eom.recursive`) and the numeric layer assembles them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np
import sympy

from symflex.errors import ModelError
from symflex.eom.composite import BodyBlock, CompositeUnsupported, assemble, step_columns
from symflex.eom.bodyterms import BodySymbols, BodyTerms, InertiaOrder, body_terms
from symflex.eom.latex import document
from symflex.eom.frames import FrameState, inverse_steps, rotation_conditions, skew
from symflex.eom.parameters import ParameterTable
from symflex.eom.recursive import RecursiveEquations, recursive_equations, unsupported
from symflex.eom.steps import StepBuilder
from symflex.eom.stiffening import (ContractionCall, Contractions, StiffeningSymbols, contraction_call,
                                   stiffening_terms)
from symflex.flex.invariants import BodyData
from symflex.model import Ground, InputKind, System
from symflex.model.system import expression
from symflex.pipeline import body_data
from symflex.planar import check_declared_planar
from symflex.topology import Topology, analyse

Matrix = sympy.Matrix


class Assembly(enum.Enum):
    r"""How :math:`M = \sum_b L_b^T M_b L_b` and the projected forces are built.

    ``COMPOSITE`` accumulates composite inertias and forces from the leaves
    (:mod:`symflex.eom.composite`): O(N^2) entries of O(1) size for a chain of
    N bodies. ``PROJECTION`` forms every body's full Jacobian product: O(N^3)
    for a chain; kept as the reference. ``RECURSIVE`` derives per-body
    templates only (:mod:`symflex.eom.recursive`) that the numeric layer calls
    from CasADi (:mod:`symflex.numeric.recursive`): no sympy ``M``, ``h``, and
    C code that grows like N. ``AUTO`` (the default of :class:`DeriveOptions`)
    is ``RECURSIVE`` from :data:`RECURSIVE_FROM_BODIES` tree bodies on where it
    covers the system, ``COMPOSITE`` otherwise (:func:`resolve_assembly`).
    """

    COMPOSITE = "composite"
    PROJECTION = "projection"
    RECURSIVE = "recursive"
    AUTO = "auto"


#: ``Assembly.AUTO`` takes the recursive assembly from this many bodies on (when it covers the
#: system, :func:`symflex.eom.recursive.unsupported`), the composite one below: measured on the
#: chains of ``benchmarks/chain.py`` (docs/benchmark_notes.md, "Past N = 10: the recursive assembly").
RECURSIVE_FROM_BODIES = 4


def resolve_assembly(system: System, topology: Topology, options: "DeriveOptions") -> "DeriveOptions":
    """``options`` with ``Assembly.AUTO`` replaced by the assembly it stands for on ``system``.

    Raises
    ------
    ModelError
        If ``Assembly.RECURSIVE`` is asked for a system it does not cover.
    """
    if options.assembly is Assembly.AUTO:
        large = len(topology.tree) >= RECURSIVE_FROM_BODIES
        chosen = Assembly.RECURSIVE if large and not unsupported(system, topology) else Assembly.COMPOSITE
        return replace(options, assembly=chosen)
    if options.assembly is Assembly.RECURSIVE:
        missing = unsupported(system, topology)
        if missing:
            raise ModelError(f"the recursive assembly does not cover {', '.join(missing)}", source=system.source,
                             item="assembly", fix="use the composite assembly (DeriveOptions(assembly=Assembly.COMPOSITE))")
    return options


@dataclass(frozen=True)
class DeriveOptions:
    """Options of :func:`derive`.

    Parameters
    ----------
    inertia : InertiaOrder
        Exact (default) or truncated eta-dependence of the inertia terms.
    bake : bool
        Numbers in the expressions instead of parameter symbols.
    assembly : Assembly
        Composite-body or per-body projection assembly of ``M`` and the
        inertia, gravity and stiffening parts of ``h`` in sympy (same values),
        or the recursive assembly of per-body templates called from CasADi
        (``RECURSIVE``, :mod:`symflex.eom.recursive`: ``M`` and ``h`` exist
        only as numeric functions, the generated code grows like N); ``AUTO``
        (default) is ``RECURSIVE`` from :data:`RECURSIVE_FROM_BODIES` bodies
        on where it covers the system, ``COMPOSITE`` otherwise.
    contractions : Contractions
        How the exact stiffening form's contractions enter: placeholders of a
        numeric function call (``CALLED``, default; needs the Gram factors) or
        expanded sympy expressions (``EXPANDED``, the reference).
    keep : frozenset of str
        Parameter names that stay parameters where their entry is a structural
        zero (:class:`~symflex.eom.parameters.ParameterTable`): one derivation
        then serves several bodies' data whose nonzero entries are among them
        (a study's mode sets of one count, :mod:`symflex.studies.runner`).
    """

    inertia: InertiaOrder = InertiaOrder.EXACT
    bake: bool = False
    assembly: Assembly = Assembly.AUTO
    contractions: Contractions = Contractions.CALLED
    keep: frozenset = frozenset()


@dataclass(frozen=True)
class EquationsOfMotion:
    r"""The derived equations :math:`M\ddot y = h + G^T\lambda`, :math:`g = 0` as sympy objects.

    Attributes
    ----------
    y, yd : Matrix
        Coordinates and speeds (ny x 1 symbols).
    t : Symbol
    p : tuple of Symbol
        Parameters; ``p_values`` their values.
    M, h, g : Matrix
    kinetic, potential : Expr
        Kinetic energy :math:`\tfrac12\dot y^T M\dot y` and potential energy.
    frames : dict
        Per body: ``(A, r)``, rotation and origin of its floating frame.
    jacobians : dict
        Per body: ``(Jv, Jw)``, velocity Jacobians of the frame origin and of
        the frame rotation in world components, :math:`v = J_v\dot y`,
        :math:`\omega = J_\omega\dot y`.
    stiffening : dict
        Per stiffened beam: its :class:`~symflex.eom.stiffening.StiffeningSymbols`.
    calls : tuple of ContractionCall
        Placeholder symbols in ``M``, ``h`` and ``potential`` that the numeric
        layer evaluates by a function call (``Contractions.CALLED``); empty
        when the expressions are self-contained.
    recursive : RecursiveEquations or None
        With ``Assembly.RECURSIVE``: the per-body templates and their calls
        (:mod:`symflex.eom.recursive`); ``M``, ``h``, ``kinetic``,
        ``potential`` are then ``None`` and ``frames``, ``jacobians`` empty
        (the numeric layer assembles them).
    u : Matrix
        The input symbols (nu x 1, nu >= 0), named ``input_names``.
    input_rates : numpy.ndarray
        ``R`` (nu x nu): :math:`\dot u = R u` (ones from a motion input's
        position to its speed and from its speed to its acceleration).
    """

    system: System
    topology: Topology
    y: Matrix
    yd: Matrix
    t: sympy.Symbol
    p: tuple
    p_values: np.ndarray
    coordinate_names: tuple[str, ...]
    n_q: int
    M: Matrix
    h: Matrix
    g: Matrix
    kinetic: sympy.Expr
    potential: sympy.Expr
    frames: dict
    bodies: dict
    eta_slices: dict
    constraint_names: tuple[str, ...]
    options: DeriveOptions = field(default_factory=DeriveOptions)
    jacobians: dict = field(default_factory=dict)
    stiffening: dict = field(default_factory=dict)
    calls: tuple = ()
    recursive: RecursiveEquations | None = None
    u: Matrix = field(default_factory=lambda: sympy.zeros(0, 1))
    input_names: tuple[str, ...] = ()
    input_rates: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def energy(self) -> sympy.Expr:
        """Total mechanical energy :math:`T + V`."""
        self._sympy_equations("energy")
        return self.kinetic + self.potential

    def _sympy_equations(self, what: str) -> None:
        """Refuse a sympy consumer of a recursive derivation (its ``M``, ``h`` are numeric only)."""
        if self.recursive is not None:
            raise ModelError(f"the recursive assembly has no sympy {what}", source=self.system.source,
                             item="assembly", fix="derive with DeriveOptions(assembly=Assembly.COMPOSITE)")

    @property
    def ny(self) -> int:
        return self.y.shape[0]

    def point_position(self, body: str, point: str) -> Matrix:
        r"""World position of a named body point, moving with the deformation.

        .. math:: r_P = r + A\,(c + \Phi\eta + u_{fs}), \qquad
                  u_{fs} = (-\tfrac12\eta^T G_P\eta, 0, 0)^T \text{ (stiffened beams)}

        with the body frame ``(A, r)``, the node's ``c``, ``Phi`` (parameter
        symbols) and, for a ground point, its fixed position.
        """
        self._sympy_equations("point positions")
        system_body = self.system.body(body)
        if isinstance(system_body, Ground):
            return Matrix(system_body.point(point))
        A, r = self.frames[body]
        c, Phi, _ = self.bodies[body].nodes[point]
        sl = self.eta_slices.get(body)
        d = c
        if sl is not None:
            eta = self.y[sl, :]
            d = c + Phi * eta
            if body in self.stiffening:
                d = d + Matrix([self.stiffening[body].node_shortening(point, eta), 0, 0])
        return r + A * d

    def latex(self) -> str:
        """A LaTeX document of the equations in block form (see :mod:`symflex.eom.latex`)."""
        self._sympy_equations("LaTeX document")
        return document(self)


def derive(system: System, invariants: Mapping[str, BodyData] | None = None,
           options: DeriveOptions = DeriveOptions(), topology: Topology | None = None) -> EquationsOfMotion:
    """Derive the equations of motion of ``system``.

    Parameters
    ----------
    system : System
    invariants : mapping of body name to BodyData, optional
        Data of the flexible bodies. By default they are computed from the
        mode sets the boundary-condition rule chooses
        (:func:`symflex.pipeline.flexible_invariants`); rigid bodies' data
        come from their mass, centre of mass and inertia
        (:func:`symflex.pipeline.rigid_body_data`).
    options : DeriveOptions
    topology : Topology, optional

    Returns
    -------
    EquationsOfMotion

    Examples
    --------
    >>> from symflex.model import load_model
    >>> eom = derive(load_model("examples/double_pendulum.toml"))  # doctest: +SKIP
    >>> eom.M.shape  # doctest: +SKIP
    (5, 5)
    """
    # Symbols of the same names from an earlier derivation would meet the new
    # expressions in sympy's cache: equal but distinct trees, whose comparison
    # is not memoised and grows with the depth of the expressions (a sweep of
    # chains in one process slowed 50x). A fresh cache keeps each derivation
    # to its own objects.
    sympy.core.cache.clear_cache()
    topology = topology or analyse(system)
    check_declared_planar(system, topology)
    bodies = body_data(system, None if invariants is None else dict(invariants), topology)
    options = resolve_assembly(system, topology, options)
    return _Deriver(system, topology, bodies, options).run()


@dataclass(frozen=True)
class Registration:
    r"""The parameters a derivation registers before it builds an expression.

    Attributes
    ----------
    names : tuple of str
        The user parameters, gravity, every body's invariants and the
        stiffening invariants, in the order of ``p`` (the springs', which
        :func:`derive` registers with their terms, follow them in ``p``).
    values : numpy.ndarray
        Their values.
    calls : dict
        Per stiffened beam with called contractions: its
        :class:`~symflex.eom.stiffening.ContractionCall` (the factors as numbers).
    """

    names: tuple
    values: np.ndarray
    calls: dict


def registration(system: System, invariants: Mapping[str, BodyData] | None = None,
                 options: DeriveOptions = DeriveOptions(), topology: Topology | None = None) -> Registration:
    """The parameters :func:`derive` registers for ``system`` and ``invariants``, without deriving.

    Two body data sets with equal :attr:`Registration.names` (and placeholders of equal structure)
    give the same sympy expressions in the same symbols: one derivation serves both, with
    ``p`` of each set's :attr:`Registration.values`.
    """
    topology = topology or analyse(system)
    bodies = body_data(system, None if invariants is None else dict(invariants), topology)
    options = resolve_assembly(system, topology, options)
    d = _Deriver(system, topology, bodies, options)
    return Registration(tuple(str(s) for s in d.table.symbols), d.table.vector, dict(d.calls))


class _Deriver(StepBuilder):
    """One derivation: holds the symbols while the equations are built."""

    def __init__(self, system: System, topology: Topology, bodies: dict[str, BodyData], options: DeriveOptions):
        self.system, self.topology, self.options = system, topology, options
        self.table = ParameterTable(bake=options.bake, keep=options.keep)
        self.t = sympy.Symbol("t", real=True)
        # coordinates: tree joint coordinates, then modal coordinates in tree order
        names: list[str] = []
        self.q_index: dict[str, int] = {}
        for tj in topology.tree:
            joint = system.joint(tj.joint)
            self.q_index[joint.name] = len(names)
            names.extend(joint.coordinate_names)
        self.n_q = len(names)
        self.data: dict[str, BodyData] = {}
        self.eta_slices: dict[str, slice] = {}
        for body_name in topology.order:
            if isinstance(system.body(body_name), Ground):
                continue
            data = bodies.get(body_name)
            if data is None:
                raise ModelError(f"no modal invariants for flexible body {body_name!r}",
                                 source=system.source, item=f"bodies.{body_name}",
                                 fix="compute them with symflex.flex or let derive() use the rule")
            n = np.asarray(data.F).shape[1] - 1
            if n:
                self.eta_slices[body_name] = slice(len(names), len(names) + n)
                names.extend(f"{body_name}.eta{k + 1}" for k in range(n))
            self.data[body_name] = data
        self.names = tuple(names)
        ny = len(names)
        self.y = Matrix([sympy.Symbol(_sym(n), real=True) for n in names]) if ny else sympy.zeros(0, 1)
        self.yd = Matrix([sympy.Symbol("d_" + _sym(n), real=True) for n in names]) if ny else sympy.zeros(0, 1)
        self.ny = ny
        # inputs: symbols u[k] (brackets: no parameter can have such a name), u-dot = R u
        self.input_names = system.input_names
        nu = len(self.input_names)
        self.u = Matrix([sympy.Symbol(f"u[{k}]", real=True) for k in range(nu)]) if nu else sympy.zeros(0, 1)
        self.input_rates = np.zeros((nu, nu))
        self.input_at: dict[str, int] = {}
        for inp in system.inputs:
            self.input_at[inp.name] = k = self.input_names.index(inp.entry_names[0])
            if inp.kind is InputKind.MOTION:
                self.input_rates[k, k + 1] = self.input_rates[k + 1, k + 2] = 1.0
        self.user = {k: self.table.named(k, v) for k, v in system.parameters}
        self.gravity = Matrix([self.table.scalar(f"gravity_{'xyz'[i]}", system.gravity[i]) for i in range(3)])
        self.symbols = {name: BodySymbols.build(_sym(name), d, self.table) for name, d in self.data.items()}
        # geometric stiffening (foreshortening) of the beams that ask for it
        self.stiff: dict[str, StiffeningSymbols] = {}
        for name in self.eta_slices:
            requested = getattr(system.body(name), "modes", None)
            if not getattr(requested, "stiffening", False):
                continue
            data = self.data[name].stiffening
            if data is None:
                raise ModelError(f"flexible body {name!r} asks for stiffening but its invariants have no "
                                 "foreshortening data", source=system.source, item=f"bodies.{name}.modes",
                                 fix="compute them with symflex.pipeline.beam_body_data (stiffening on)")
            self.stiff[name] = StiffeningSymbols.build(
                _sym(name), data, self.table, numeric_factors=options.contractions is Contractions.CALLED)
        # placeholders of the called contractions (they also carry the joint nodes' foreshortening)
        self.calls: dict[str, ContractionCall] = {
            name: contraction_call(sym, _sym(name), self._eta(name), self.yd[self.eta_slices[name], :])
            for name, sym in self.stiff.items() if sym.numbers is not None}

    # ------------------------------------------------------------- kinematics
    def frames(self, plain: bool = False) -> dict[str, FrameState]:
        """Frame states of all bodies; the steps from each tree parent are kept in ``self.edge_steps``.

        ``plain``: the nodes' foreshortening as sympy expressions, not as placeholders of the calls.
        """
        states = {self.system.ground.name: FrameState.ground(self.ny)}
        self.edge_steps: dict[str, list] = {}
        for tj in self.topology.tree:
            joint = self.system.joint(tj.joint)
            motion = self.motion_steps(joint)
            parent_side = self.node_steps(joint.parent, joint.parent_point, joint.frame(on_child=False), plain)
            child_side = self.node_steps(joint.child, joint.child_point, joint.frame(on_child=True), plain)
            if tj.reversed:
                steps = child_side + inverse_steps(motion) + inverse_steps(parent_side)
            else:
                steps = parent_side + motion + inverse_steps(child_side)
            self.edge_steps[tj.child] = steps
            states[tj.child] = states[tj.parent].run(steps, self.y, self.yd)
        return states

    def point(self, states, body: str, point: str):
        """World position and velocity Jacobian of a body point (moving with the deformation)."""
        st = states[body]
        if isinstance(self.system.body(body), Ground):
            return Matrix(self.system.body(body).point(point)), sympy.zeros(3, self.ny)
        c, Phi, _ = self.symbols[body].nodes[point]
        eta = self._eta(body)
        d, D = c + Phi * eta, self._eta_matrix(body, Phi)
        if body in self.stiff:  # node foreshortening along the axis (see stiffening)
            G = self.stiff[body].nodes[point]
            d = d + Matrix([self.stiff[body].node_shortening(point, eta), 0, 0])
            D = D + Matrix.vstack(self._eta_matrix(body, -(G * eta).T), sympy.zeros(2, self.ny))
        rho = st.A * d
        J = st.Jv - skew(rho) * st.Jw + st.A * D
        return st.r + rho, J

    def _eta(self, body: str) -> Matrix:
        sl = self.eta_slices.get(body)
        return self.y[sl, :] if sl is not None else sympy.zeros(0, 1)

    # -------------------------------------------------------------- dynamics
    def run(self) -> EquationsOfMotion:
        if self.options.assembly is Assembly.RECURSIVE:
            return self.run_recursive()
        # the frames handed out (EquationsOfMotion.frames: points, outputs, studies) are plain sympy;
        # the dynamics use the called contractions' placeholders for the nodes' foreshortening
        exported = self.frames(plain=True) if self.calls else None
        states = self.frames()
        ny = self.ny
        M = sympy.zeros(ny, ny)
        h = sympy.zeros(ny, 1)
        potential = sympy.Integer(0)
        frames = {}
        blocks: list[BodyBlock] = []
        ground = self.system.ground.name
        tree_parent = {tj.child: tj.parent for tj in self.topology.tree}
        for name, sym in self.symbols.items():
            st = states[name]
            A = st.A
            eta, etad = self._eta(name), self.yd[self.eta_slices[name], :] if name in self.eta_slices else sympy.zeros(0, 1)
            omega_bar = A.T * (st.Jw * self.yd)
            terms: BodyTerms = body_terms(sym, eta, etad, A.T * st.a_b, A.T * st.alpha_b, omega_bar,
                                          self.options.inertia)
            # gravity, exact first moment: Q_g = L^T (m g, Fz x g, Phibar^T g) in body components
            z = Matrix([1] + list(eta))
            Fz = sym.F * z
            g_bar = A.T * self.gravity
            f_grav = Matrix.vstack(sym.mass * g_bar, Fz.cross(g_bar), sym.F[:, 1:].T * g_bar)
            body_M, body_f = terms.M, f_grav - terms.f
            potential -= (self.gravity.T * (sym.mass * st.r + A * Fz))[0]
            if name in self.stiff:
                values = self.calls[name].values if name in self.calls else None
                fs = stiffening_terms(self.stiff[name], eta, etad, A.T * st.a_b, A.T * st.alpha_b,
                                      omega_bar, g_bar, values)
                body_M = body_M + fs.M
                body_f = body_f + fs.f_gravity - fs.f
                potential += fs.potential
            if sym.n:
                potential += (eta.T * sym.Ke * eta)[0] / 2
            frames[name] = (A, st.r) if exported is None else (exported[name].A, exported[name].r)
            sl = self.eta_slices.get(name, slice(0, 0))
            parent = tree_parent[name]
            blocks.append(BodyBlock(name=name, parent=None if parent == ground else parent, A=A, r=st.r, Jv=st.Jv, Jw=st.Jw,
                                    own=range(sl.start, sl.stop), touched=set().union(
                                        *(step_columns(s) for s in self.edge_steps[name])),
                                    M=body_M, f=body_f))
        M, h_inertia = self._assemble(states, blocks)
        h += h_inertia
        # Both return their generalised forces: sympy's ``h += x`` on an argument
        # rebinds the local name and would leave this ``h`` unchanged.
        Q_springs, spring_potential = self._springs(states)
        h += Q_springs + self._forces(states)
        potential += spring_potential
        g, g_names = self._constraints(states)
        kinetic = _quadratic_form(M, self.yd)
        return EquationsOfMotion(
            system=self.system, topology=self.topology, y=self.y, yd=self.yd, t=self.t,
            p=tuple(self.table.symbols), p_values=self.table.vector, coordinate_names=self.names,
            n_q=self.n_q, M=M, h=h, g=g, kinetic=kinetic, potential=potential, frames=frames,
            bodies=self.symbols, eta_slices=dict(self.eta_slices), constraint_names=g_names,
            options=self.options, jacobians={name: (states[name].Jv, states[name].Jw) for name in frames},
            stiffening=dict(self.stiff), calls=tuple(self.calls.values()), u=self.u,
            input_names=self.input_names, input_rates=self.input_rates)

    def run_recursive(self) -> EquationsOfMotion:
        """The equations as per-body templates (:mod:`symflex.eom.recursive`); no sympy ``M``, ``h``."""
        index = {str(s): i for i, s in enumerate(self.table.symbols)}
        y_index = {b: list(range(sl.start, sl.stop)) for b, sl in self.eta_slices.items()}
        gravity = tuple(index[str(g)] if isinstance(g, sympy.Symbol) else float(g) for g in self.gravity)
        rec = recursive_equations(self.system, self.topology, self.data, index, self.options.bake,
                                  self.options.inertia, y_index, self.q_index, gravity)
        return EquationsOfMotion(
            system=self.system, topology=self.topology, y=self.y, yd=self.yd, t=self.t,
            p=tuple(self.table.symbols), p_values=self.table.vector, coordinate_names=self.names,
            n_q=self.n_q, M=None, h=None, g=sympy.zeros(0, 1), kinetic=None, potential=None, frames={},
            bodies=self.symbols, eta_slices=dict(self.eta_slices), constraint_names=(),
            options=self.options, recursive=rec, u=self.u, input_names=self.input_names,
            input_rates=self.input_rates)

    def _assemble(self, states, blocks: list[BodyBlock]) -> tuple[Matrix, Matrix]:
        r"""``M`` and the projected body forces :math:`\sum_b L_b^T f_b` by the chosen :class:`Assembly`."""
        if self.options.assembly is Assembly.COMPOSITE:
            try:
                return assemble(blocks, self.ny)
            except CompositeUnsupported:
                pass  # a kinematic structure the regions do not cover: the projection is always right
        M = sympy.zeros(self.ny, self.ny)
        Q = sympy.zeros(self.ny, 1)
        for b in blocks:
            L = Matrix.vstack(b.A.T * b.Jv, b.A.T * b.Jw, self._eta_matrix(b.name, sympy.eye(len(b.own))))
            M += L.T * (b.M * L)
            Q += L.T * b.f
        return M, Q

    def _springs(self, states) -> tuple[Matrix, sympy.Expr]:
        r"""Generalised forces and potential energy of the springs and dampers.

        A joint spring acts on its coordinate, :math:`Q_i = -k (y_i - y_0) - d\dot y_i`;
        a point-to-point spring along the unit vector :math:`e` from a to b with
        tension :math:`N = k(\ell - \ell_0) + d\,\dot\ell`,
        :math:`Q = -(J_b - J_a)^T e N`, :math:`V = k(\ell - \ell_0)^2/2`.
        """
        h = sympy.zeros(self.ny, 1)
        potential = sympy.Integer(0)
        for s in self.system.springs:
            k = self.table.scalar(f"spring_{s.name}_k", s.stiffness)
            d = self.table.scalar(f"spring_{s.name}_d", s.damping)
            rest = self.table.scalar(f"spring_{s.name}_rest", s.rest)
            if s.joint is not None:
                if s.joint not in self.q_index:
                    raise ModelError(f"spring on cut joint {s.joint!r}: cut joints have no coordinates",
                                     source=self.system.source, item=f"springs.{s.name}",
                                     fix="put the spring on a tree joint or between two points")
                i = self.q_index[s.joint] + s.coordinate
                h[i] += -k * (self.y[i] - rest) - d * self.yd[i]
                potential += k * (self.y[i] - rest) ** 2 / 2
                continue
            ra, Ja = self.point(states, s.body_a, s.point_a)
            rb, Jb = self.point(states, s.body_b, s.point_b)
            delta = rb - ra
            length = sympy.sqrt((delta.T * delta)[0])
            e = delta / length
            J = Jb - Ja
            rate = (e.T * J * self.yd)[0]
            tension = k * (length - rest) + d * rate
            h -= J.T * (e * tension)
            potential += k * (length - rest) ** 2 / 2
        return h, potential

    def _forces(self, states) -> Matrix:
        r"""Generalised applied forces :math:`Q_a = \sum_f J_f^T F_f` (world components at the point;
        a force on a joint coordinate adds to that coordinate's entry)."""
        h = sympy.zeros(self.ny, 1)
        for f in self.system.forces:
            if f.joint is not None:   # a generalised force on a joint coordinate
                if f.joint not in self.q_index:
                    raise ModelError(f"force on cut joint {f.joint!r}: cut joints have no coordinates",
                                     source=self.system.source, item=f"forces.{f.name}.joint",
                                     fix="put the force on a joint of the spanning tree (symflex bcs shows the tree)")
                h[self.q_index[f.joint] + f.coordinate, 0] += expression(f.components[0], self.user, self.t,
                                                                         f"forces.{f.name}.value")
                continue
            _, J = self.point(states, f.body, f.point)
            F = Matrix([expression(c, self.user, self.t, f"forces.{f.name}.components") for c in f.components])
            h += J.T * F
        return h + self._input_loads(states)

    def _input_loads(self, states) -> Matrix:
        r"""Generalised forces of the load inputs: :math:`Q_i = u_k` on a joint coordinate,
        :math:`J_P^T u` for a force at a point, :math:`J_{\omega,P}^T u` for a torque (world components).

        A torque acts on the section at the point: its angular velocity is the
        body's plus the small rotation rate :math:`A\,\Psi(c)\,\dot\eta` of a flexible body.
        """
        h = sympy.zeros(self.ny, 1)
        for inp in self.system.inputs:
            k = self.input_at[inp.name]
            if inp.kind is InputKind.JOINT:
                h[self._input_coordinate(inp), 0] += self.u[k]
            elif inp.kind in (InputKind.FORCE, InputKind.TORQUE) and not isinstance(
                    self.system.body(inp.body), Ground):   # a load on the ground does no work
                if inp.kind is InputKind.FORCE:
                    _, J = self.point(states, inp.body, inp.point)
                else:
                    st = states[inp.body]
                    J = st.Jw + st.A * self._eta_matrix(inp.body, self.symbols[inp.body].nodes[inp.point][2])
                h += J.T * self.u[k:k + 3, 0]
        return h

    def _input_coordinate(self, inp) -> int:
        """Index in ``y`` of the coordinate a joint or motion input acts on (tree joints only)."""
        if inp.joint not in self.q_index:
            raise ModelError(f"input on cut joint {inp.joint!r}: cut joints have no coordinates",
                             source=self.system.source, item=f"inputs.{inp.name}.joint",
                             fix="put the input on a joint of the spanning tree (symflex bcs shows the tree)")
        return self.q_index[inp.joint] + inp.coordinate

    def _constraints(self, states) -> tuple[Matrix, tuple[str, ...]]:
        rows, names = [], []
        for cut in self.topology.cut_joints:
            joint = self.system.joint(cut)
            parent = states[joint.parent].run(self.node_steps(joint.parent, joint.parent_point,
                                                              joint.frame(on_child=False)), self.y, self.yd)
            child = states[joint.child].run(self.node_steps(joint.child, joint.child_point,
                                                            joint.frame(on_child=True)), self.y, self.yd)
            d = parent.A.T * (child.r - parent.r)
            R = parent.A.T * child.A
            free_t, free_r = joint.kind.free_translations, joint.kind.free_rotations
            candidates = [(f"{cut}.t{'xyz'[a]}", d[a]) for a in range(3) if a not in free_t]
            candidates += [(f"{cut}.{label}", R[i, j]) for label, (i, j) in rotation_conditions(joint, free_r)]
            for label, expr in candidates:
                if expr == 0:
                    continue  # identically met, e.g. out-of-plane conditions of a planar model
                if not expr.free_symbols & set(self.y):
                    raise ModelError(f"cut joint {cut!r} condition {label} cannot be met: it does not depend "
                                     "on the coordinates", source=self.system.source, item=f"joints.{cut}",
                                     fix="check the joint's points and axes")
                rows.append(expr)
                names.append(label)
        for drv in self.system.drivers:
            if drv.joint not in self.q_index:
                raise ModelError(f"driver on cut joint {drv.joint!r}", source=self.system.source,
                                 item=f"drivers.{drv.name}", fix="drive a joint of the spanning tree")
            i = self.q_index[drv.joint] + drv.coordinate
            rows.append(self.y[i] - expression(drv.motion, self.user, self.t, f"drivers.{drv.name}.motion"))
            names.append(f"driver.{drv.name}")
        for inp in self.system.inputs:
            if inp.kind is InputKind.MOTION:
                rows.append(self.y[self._input_coordinate(inp)] - self.u[self.input_at[inp.name]])
                names.append(f"input.{inp.name}")
        return (Matrix(rows) if rows else sympy.zeros(0, 1)), tuple(names)


def _quadratic_form(M: Matrix, v: Matrix) -> sympy.Expr:
    r""":math:`\tfrac12 v^T M v` for symmetric ``M``, term by term.

    Each term is a product of three or more factors, so sympy does not
    distribute a number over the (large) sums of the entries, which
    ``(v.T * M * v)[0] / 2`` would do.
    """
    terms = []
    for i in range(M.shape[0]):
        if M[i, i] != 0:
            terms.append(sympy.Mul(sympy.Rational(1, 2), v[i] ** 2, M[i, i]))
        for j in range(i):
            if M[i, j] != 0:
                terms.append(sympy.Mul(v[i], v[j], M[i, j]))
    return sympy.Add(*terms)


def _sym(name: str) -> str:
    return name.replace(".", "_")
