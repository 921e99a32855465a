r"""Per-body templates of the recursive assembly (``Assembly.RECURSIVE``).

Instead of the system's ``M`` and ``h`` as sympy expressions, the derivation
gives, for every body :math:`b` of the spanning tree, small sympy expressions
in *local* symbols: the body's local coordinates
:math:`x_b = (\eta_p, q_j, \eta_b)` (the tree parent's modes, whose joint node
carries the joint, the joint's coordinates, the body's own modes), their
speeds :math:`\dot x_b`, the parent frame's velocity :math:`V_p = (v_p,
\omega_p)`, bias acceleration :math:`\beta_p = (a_p, \alpha_p)` (the
accelerations at :math:`\ddot y = 0`) and gravity :math:`g_p`, all in parent
components, and the parameters of the body and of the parent's joint node.
With the pose of the body frame relative to the parent frame,
:math:`R, \rho` (the edge's frame steps, :mod:`symflex.eom.frames`, run from
a fixed parent frame: :math:`\omega_{rel} = J_\omega\dot x`,
:math:`v_{rel} = J_v\dot x`, biases :math:`\alpha_l, a_l`),

.. math::

    V_b = X_b \begin{pmatrix} V_p \\ \dot\eta_p\end{pmatrix} + S_b \begin{pmatrix}\dot q_j \\ \dot\eta_b\end{pmatrix},
    \qquad
    X_b = \begin{pmatrix} R^T & -R^T\tilde\rho & R^T J_v^{\eta_p} \\ 0 & R^T & R^T J_\omega^{\eta_p}\end{pmatrix},
    \quad S_b = \begin{pmatrix} R^T J_v^{q,\eta_b} \\ R^T J_\omega^{q,\eta_b}\end{pmatrix},

    \alpha_b = R^T(\alpha_p + \alpha_l + \omega_p\times J_\omega\dot x), \qquad
    a_b = R^T(a_p + \alpha_p\times\rho + \omega_p\times(\omega_p\times\rho)
          + 2\,\omega_p\times J_v\dot x + a_l), \qquad g_b = R^T g_p,

and the body's floating-frame terms (:func:`symflex.eom.bodyterms.body_terms`)
:math:`M_b`, :math:`f_b = f_{grav} - f_{inertia}` at :math:`(a_b, \alpha_b,
\omega_b)`, and its potential :math:`-m\,g\cdot r_b - g_b\cdot F z +
\tfrac12\eta^TK_e\eta` with :math:`g\cdot r_b = g\cdot r_p + g_p\cdot\rho`.
The numeric layer (:mod:`symflex.numeric.recursive`) turns
each distinct template into one CasADi function and assembles ``M`` and ``h``
from their calls by composite inertias (O(N) calls for N bodies).

Bodies whose templates are equal (same structure of invariants, joint kind
and frames; canonical symbols ``B_*`` for the body, ``P_*`` for the parent's
node) share one template: a chain of equal links is one function called N
times.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy

from symflex.eom.bodyterms import BodySymbols, InertiaOrder, body_terms
from symflex.eom.frames import FrameState, inverse_steps, skew
from symflex.eom.parameters import ParameterTable, _clean
from symflex.eom.steps import StepBuilder
from symflex.errors import ModelError
from symflex.model import Ground, System
from symflex.topology import Topology

Matrix = sympy.Matrix

#: Outputs of a template's position part (functions of x and the parameters) and speed part.
POSITION_OUTPUTS = ("R", "rho", "X", "S", "Mb", "gb", "gr", "pot")
VELOCITY_OUTPUTS = ("V", "beta", "fb")


@dataclass(frozen=True)
class BodyTemplate:
    r"""The local equations of one body (module docstring), in canonical symbols.

    Attributes
    ----------
    n_parent, n_q, n : int
        Modes of the tree parent, coordinates of the joint, modes of the body.
    x, xd : tuple of Symbol
        Local coordinates and speeds ``(eta_p, q_j, eta_b)``.
    Vp, bp, gp : tuple of Symbol
        Parent frame velocity ``(v, omega)``, bias acceleration ``(a, alpha)``
        and gravity, parent components.
    grp : Symbol
        :math:`g\cdot r_p`, gravity dotted with the parent frame's origin (world).
    params : tuple of Symbol
        The template's parameters: the body's (``B_*``), then the parent node's (``P_*``).
    position, velocity : dict of str to Matrix
        :data:`POSITION_OUTPUTS` and :data:`VELOCITY_OUTPUTS`.
    """

    n_parent: int
    n_q: int
    n: int
    x: tuple
    xd: tuple
    Vp: tuple
    bp: tuple
    gp: tuple
    grp: sympy.Symbol
    params: tuple
    position: dict
    velocity: dict

    @property
    def key(self) -> tuple:
        """Equal keys: the same function (sympy's structural equality of the outputs)."""
        out = [sympy.ImmutableMatrix(self.position[k]) for k in POSITION_OUTPUTS]
        out += [sympy.ImmutableMatrix(self.velocity[k]) for k in VELOCITY_OUTPUTS]
        return (self.n_parent, self.n_q, self.n, self.params, tuple(out))


@dataclass(frozen=True)
class BodyCall:
    """Where one body's template takes its inputs in the system's ``y``, ``p``.

    Attributes
    ----------
    body : str
    parent : str or None
        Tree parent (None: the ground).
    template : int
        Index into :attr:`RecursiveEquations.templates`.
    coords : tuple of int
        Indices in ``y`` of the local coordinates ``(eta_p, q_j, eta_b)``.
    joint_coords, own : tuple of int
        Indices in ``y`` of the joint's coordinates and of the body's modes.
    params : tuple of int
        Indices in ``p`` of the template's parameters.
    """

    body: str
    parent: str | None
    template: int
    coords: tuple
    joint_coords: tuple
    own: tuple
    params: tuple


@dataclass(frozen=True)
class RecursiveEquations:
    """The templates and their calls, in tree order (parents first).

    ``gravity``: per world component, the index of its parameter in ``p``
    (int) or its value (float: zero, or a baked number).
    """

    templates: tuple
    calls: tuple
    gravity: tuple


class _EdgeSteps(StepBuilder):
    """The frame steps of one tree edge in local coordinates (``ny`` = the local count)."""

    def __init__(self, system: System, symbols: dict, eta_slices: dict, q_index: dict, ny: int):
        self.system, self.symbols, self.eta_slices, self.q_index, self.ny = system, symbols, eta_slices, q_index, ny
        self.stiff, self.calls = {}, {}


def _symbols(prefix: str, count: int) -> tuple:
    return tuple(sympy.Symbol(f"{prefix}{i}", real=True) for i in range(count))


def _node_symbols(sym: BodySymbols, point: str) -> list:
    """The parameter symbols of a body's node (``c``, ``Phi``, ``Psi``), in order."""
    c, Phi, Psi = sym.nodes[point]
    return [e for m in (c, Phi, Psi) for e in m if isinstance(e, sympy.Symbol)]


def body_template(system: System, tree_edge, data: dict, bake: bool, order: InertiaOrder) -> BodyTemplate:
    """The template of the body ``tree_edge.child`` (module docstring).

    Parameters
    ----------
    tree_edge
        The :class:`~symflex.topology.Topology` tree edge that leads to the body.
    data : dict of str to BodyData
    bake : bool
        Numbers instead of parameter symbols (then bodies share no template).
    order : InertiaOrder
    """
    joint = system.joint(tree_edge.joint)
    parent, child = tree_edge.parent, tree_edge.child
    own_table, parent_table = ParameterTable(bake=bake), ParameterTable(bake=bake)
    symbols = {child: BodySymbols.build("B", data[child], own_table)}
    n = symbols[child].n
    n_p = 0
    if not isinstance(system.body(parent), Ground):
        symbols[parent] = BodySymbols.build("P", data[parent], parent_table)
        n_p = symbols[parent].n
    n_q = joint.kind.dof
    nl = n_p + n_q + n
    eta_slices = {}
    if n_p:
        eta_slices[parent] = slice(0, n_p)
    if n:
        eta_slices[child] = slice(n_p + n_q, nl)
    edge = _EdgeSteps(system, symbols, eta_slices, {joint.name: n_p}, nl)
    x, xd = _symbols("x", nl), _symbols("xd", nl)
    xv, xdv = Matrix(x) if nl else sympy.zeros(0, 1), Matrix(xd) if nl else sympy.zeros(0, 1)
    motion = edge.motion_steps(joint)
    parent_side = edge.node_steps(joint.parent, joint.parent_point, joint.frame(on_child=False))
    child_side = edge.node_steps(joint.child, joint.child_point, joint.frame(on_child=True))
    steps = (child_side + inverse_steps(motion) + inverse_steps(parent_side)) if tree_edge.reversed \
        else parent_side + motion + inverse_steps(child_side)
    st = FrameState.ground(nl).run(steps, xv, xdv)
    R, rho = st.A, st.r
    Rt = R.T
    Vp, bp, gp = _symbols("Vp", 6), _symbols("bp", 6), _symbols("gp", 3)
    v_p, w_p = Matrix(Vp[:3]), Matrix(Vp[3:])
    a_p, al_p = Matrix(bp[:3]), Matrix(bp[3:])
    g_p = Matrix(gp)
    w_rel, v_rel = st.Jw * xdv, st.Jv * xdv
    omega = Rt * (w_p + w_rel)
    velocity = Rt * (v_p + w_p.cross(rho) + v_rel)
    alpha = Rt * (al_p + st.alpha_b + w_p.cross(w_rel))
    accel = Rt * (a_p + al_p.cross(rho) + w_p.cross(w_p.cross(rho)) + 2 * w_p.cross(v_rel) + st.a_b)
    g_b = Rt * g_p
    X = sympy.zeros(6, 6 + n_p)
    X[0:3, 0:3] = Rt
    X[0:3, 3:6] = -Rt * skew(rho)
    X[3:6, 3:6] = Rt
    if n_p:
        X[0:3, 6:] = Rt * st.Jv[:, :n_p]
        X[3:6, 6:] = Rt * st.Jw[:, :n_p]
    S = Matrix.vstack(Rt * st.Jv[:, n_p:], Rt * st.Jw[:, n_p:]) if n_q + n else sympy.zeros(6, 0)
    sym = symbols[child]
    eta, etad = xv[n_p + n_q:, :], xdv[n_p + n_q:, :]
    terms = body_terms(sym, eta, etad, accel, alpha, omega, order)
    z = Matrix([1] + list(eta))
    Fz = sym.F * z
    f_grav = Matrix.vstack(sym.mass * g_b, Fz.cross(g_b), sym.F[:, 1:].T * g_b)
    grp = sympy.Symbol("grp", real=True)
    g_r = grp + (g_p.T * rho)[0]
    potential = -sym.mass * g_r - (g_b.T * Fz)[0]
    if n:
        potential += (eta.T * sym.Ke * eta)[0] / 2
    params = tuple(own_table.symbols)
    if parent in symbols:
        params += tuple(_node_symbols(symbols[parent], joint.parent_point if not tree_edge.reversed
                                      else joint.child_point))
    position = {"R": R, "rho": rho, "X": X, "S": S, "Mb": terms.M, "gb": g_b, "gr": Matrix([g_r]),
                "pot": Matrix([potential])}
    velocity_out = {"V": Matrix.vstack(velocity, omega), "beta": Matrix.vstack(accel, alpha),
                    "fb": f_grav - terms.f}
    return BodyTemplate(n_p, n_q, n, x, xd, Vp, bp, gp, grp, params, position, velocity_out)


def unsupported(system: System, topology: Topology) -> list[str]:
    """What of ``system`` the recursive assembly does not cover (empty: it covers all)."""
    reasons = []
    if topology.cut_joints:
        reasons.append("closed loops (cut joints)")
    if system.drivers:
        reasons.append("drivers")
    if system.springs:
        reasons.append("springs and dampers")
    if system.forces:
        reasons.append("applied forces")
    if system.inputs:
        reasons.append("inputs")
    if system.output_points:
        reasons.append("named output points")
    for body in system.flexible_bodies:
        if getattr(body.modes, "stiffening", False):
            reasons.append(f"geometric stiffening ({body.name})")
    return reasons


def recursive_equations(system: System, topology: Topology, data: dict, table_symbols: dict, bake: bool,
                        order: InertiaOrder, y_index: dict, q_index: dict, gravity: tuple) -> RecursiveEquations:
    r"""The templates of all bodies, shared where equal, and the calls that wire them to ``y`` and ``p``.

    Parameters
    ----------
    table_symbols : dict of str to int
        Index in the system's ``p`` of every parameter, by name (the system
        table, whose names are the body's name for ``B``/``P``).
    y_index : dict of str to list of int
        Indices in ``y`` of every body's modes.
    q_index : dict of str to int
        First index in ``y`` of every tree joint's coordinates.
    gravity : tuple
        See :class:`RecursiveEquations`.
    """
    templates: list[BodyTemplate] = []
    by_key: dict[tuple, int] = {}
    calls = []
    ground = system.ground.name
    for tree_edge in topology.tree:
        body, parent = tree_edge.child, tree_edge.parent
        template = body_template(system, tree_edge, data, bake, order)
        key = template.key
        if key not in by_key:
            by_key[key] = len(templates)
            templates.append(template)
        joint = system.joint(tree_edge.joint)
        jq = tuple(range(q_index[joint.name], q_index[joint.name] + joint.kind.dof))
        own = tuple(y_index.get(body, ()))
        parent_eta = tuple(y_index.get(parent, ())) if parent != ground else ()
        params = []
        for s in template.params:
            prefix, rest = str(s).split("_", 1)
            owner = body if prefix == "B" else parent
            name = _clean(f"{owner.replace('.', '_')}_{rest}")
            if name not in table_symbols:
                raise ModelError(f"parameter {name} of the template of {body!r} is not in the system's table",
                                 item=f"bodies.{body}", fix="report this: the two tables must agree")
            params.append(table_symbols[name])
        calls.append(BodyCall(body, None if parent == ground else parent, by_key[key], parent_eta + jq + own, jq,
                              own, tuple(params)))
    return RecursiveEquations(tuple(templates), tuple(calls), tuple(gravity))


__all__ = ["BodyCall", "BodyTemplate", "POSITION_OUTPUTS", "RecursiveEquations", "VELOCITY_OUTPUTS",
           "body_template", "recursive_equations", "unsupported"]
