r"""From the derived sympy equations to the numeric CasADi model.

One memoised converter turns ``M``, ``h``, ``g`` and the energy into CasADi SX
expressions sharing their common subexpressions; the named
``casadi.Function`` objects of :func:`model_functions` are what the C export
writes and what users call:

==================  =========================  ==============
function            inputs                     outputs
==================  =========================  ==============
``<name>_M``        ``y, t, u, p``             ``M``
``<name>_h``        ``y, yd, t, u, p``         ``h``
``<name>_g``        ``y, t, u, p``             ``g``
``<name>_G``        ``y, t, u, p``             ``G`` (= dg/dy)
``<name>_energy``   ``y, yd, t, u, p``         ``E``
``<name>_points``   ``y, yd, t, u, p``         ``r`` (material points)
``<name>_outputs``  ``y, yd, t, u, p``         one per named output
==================  =========================  ==============

``u`` is the input vector (``nu >= 0`` entries, :attr:`CasadiModel.input_names`):
every function takes it right after ``t``, also when ``nu = 0`` (an empty
input). ``<name>_outputs`` exists when the model has named outputs (points,
coordinates, speeds, modal coordinates; reaction loads are the multipliers
``lam``, see :attr:`CasadiModel.reactions`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import casadi
import numpy as np
import sympy

from symflex.errors import ModelError
from symflex.eom.derive import EquationsOfMotion
from symflex.numeric.contractions import (contraction_functions, define_calls, define_fused_calls,
                                         define_residual_calls, low_rank_mass_product)
from symflex.numeric.recursive import recursive_functions
from symflex.numeric.sympy_to_casadi import SympyToCasadi, make_function


@dataclass(frozen=True)
class CasadiModel:
    """Equations of motion of a multibody system as CasADi SX expressions.

    .. math::

        M(y, t, u, p)\\,\\ddot y = h(y, \\dot y, t, u, p) + G^T \\lambda, \\qquad
        g(y, t, u, p) = 0, \\qquad G = \\frac{\\partial g}{\\partial y}, \\qquad \\dot u = R u

    Parameters
    ----------
    name : str
        Model name; used to name the generated CasADi functions, so it should
        be a valid C identifier.
    y : casadi.SX
        ``(ny, 1)`` purely symbolic generalised coordinates, joint coordinates
        ``q`` first, then the modal coordinates ``eta``.
    yd : casadi.SX
        ``(ny, 1)`` purely symbolic generalised speeds.
    t : casadi.SX
        Scalar time symbol.
    p : casadi.SX
        ``(np, 1)`` purely symbolic parameters (may be empty).
    p_values : numpy.ndarray
        Default values of ``p``.
    M : casadi.SX
        ``(ny, ny)`` symmetric positive definite mass matrix of ``y, t, p``.
    h : casadi.SX
        ``(ny, 1)`` right-hand side of ``y, yd, t, p``.
    g : casadi.SX
        ``(ng, 1)`` constraints of ``y, t, p`` (cut joints, drivers); ``ng`` may
        be 0 (use ``casadi.SX(0, 1)``).
    energy : casadi.SX
        Scalar total mechanical energy (kinetic plus potential).
    coordinate_names : tuple of str
        One name per entry of ``y``.
    outputs : Mapping[str, casadi.SX]
        Extra post-processing expressions of ``y, yd, t, p`` (e.g. absolute
        positions of material points), each a column; sampled into the
        trajectory.
    nonconservative : tuple of str, optional
        The items whose forces in ``h`` do work that ``energy`` does not
        contain (dampers, applied forces; see
        :meth:`symflex.model.System.nonconservative_items`). Empty: ``energy``
        changes only by the work of the constraint reactions, and the
        trajectory's energy balance applies.
    constraint_names : tuple of str, optional
        One name per entry of ``g`` (e.g. ``"coupler_rocker.tx"``), used in
        error messages; empty when not known.
    functions : Mapping[str, casadi.Function], optional
        The functions ``M``, ``h``, ``energy`` and ``kinetic`` already built
        (the recursive assembly, :mod:`symflex.numeric.recursive`: MX
        functions calling per-body templates); then ``M``, ``h``, ``energy``
        are SX calls of them and :func:`model_functions` exports ``M``, ``h``,
        ``energy``.
    u : casadi.SX, optional
        ``(nu, 1)`` purely symbolic inputs (default: none, ``(0, 1)``).
    input_names : tuple of str
        One name per entry of ``u``.
    input_rates : numpy.ndarray, optional
        ``R`` (nu x nu, default zero): the time derivative of the inputs,
        :math:`\\dot u = R u`, which the constraints' time derivatives use
        (:mod:`symflex.simulate.constraints`): a motion input's position
        moves with its speed and the speed with its acceleration.
    input_start : numpy.ndarray, optional
        The value of ``u`` when no host sets it (default zero).
    input_units : tuple of str
        The unit of every entry of ``u`` (empty: not known).
    parameter_names : tuple of str
        One name per entry of ``p`` (``gravity_y``, ``link2_m``, a user
        parameter's own name, ...): the name -> index map of tunable
        parameters (:func:`parameter_index`); empty when not known.
    reactions : mapping of str to tuple of int
        Reaction-load outputs: an item (cut joint, driver, motion input) ->
        its rows of ``g``, whose multipliers ``lam`` are its reaction loads.
    a, res : casadi.SX, optional
        A symbol ``(ny, 1)`` of accelerations and the dynamics residual :math:`M(y) a - h`
        in a form cheaper than ``mtimes(M, a) - h`` (stiffened beams: one call of the
        contractions per body, the low-rank block applied to the vector,
        :func:`symflex.numeric.contractions.low_rank_mass_product`); the DAE uses it.
        ``None``: ``mtimes(M, a) - h``.
    fused_mh : (casadi.SX, casadi.SX), optional
        ``(M, h)`` again, with every stiffened body's contractions from one call of
        ``<body>_fs_mh`` (:func:`symflex.numeric.contractions.define_fused_calls`:
        :math:`\\beta` computed once for both instead of once per function): the same values
        to round-off, for where ``M`` and ``h`` are formed at the same state (the dopri5
        right-hand side, :func:`symflex.simulate.explicit.explicit_functions`). This ``M``
        holds a call that takes ``yd``: no function of ``y`` alone can be built of it, so
        nothing that needs ``M`` alone uses it.
        ``None``: use ``M`` and ``h``.
    """

    name: str
    y: casadi.SX
    yd: casadi.SX
    t: casadi.SX
    p: casadi.SX
    p_values: np.ndarray
    M: casadi.SX
    h: casadi.SX
    g: casadi.SX
    energy: casadi.SX
    coordinate_names: tuple[str, ...]
    outputs: Mapping[str, casadi.SX] = field(default_factory=dict)
    constraint_names: tuple[str, ...] = ()
    nonconservative: tuple[str, ...] = ()
    functions: Mapping[str, casadi.Function] = field(default_factory=dict)
    u: casadi.SX | None = None
    input_names: tuple[str, ...] = ()
    input_rates: np.ndarray | None = None
    input_start: np.ndarray | None = None
    input_units: tuple[str, ...] = ()
    parameter_names: tuple[str, ...] = ()
    reactions: Mapping[str, tuple[int, ...]] = field(default_factory=dict)

    a: casadi.SX | None = None
    res: casadi.SX | None = None
    fused_mh: tuple[casadi.SX, casadi.SX] | None = None

    def __post_init__(self):
        # A model built without inputs has the empty input: every function still takes u after t.
        if self.u is None:
            object.__setattr__(self, "u", casadi.SX(0, 1))
        nu = int(casadi.SX(self.u).numel())
        if self.input_rates is None:
            object.__setattr__(self, "input_rates", np.zeros((nu, nu)))
        if self.input_start is None:
            object.__setattr__(self, "input_start", np.zeros(nu))

    @property
    def nu(self) -> int:
        """Number of inputs (0 for a model without inputs)."""
        return int(self.u.numel())

    @property
    def ny(self) -> int:
        """Number of generalised coordinates."""
        return int(self.y.numel())

    @property
    def ng(self) -> int:
        """Number of constraints (0 for an ODE model)."""
        return int(self.g.numel())

    @property
    def np(self) -> int:
        """Number of parameters."""
        return int(self.p.numel())

    def mass_and_forces(self) -> tuple[casadi.SX, casadi.SX]:
        """``(M, h)`` for where both are formed at one state ``(y, yd)``: :attr:`fused_mh` where the model
        has it (one call of the contractions per stiffened body), else ``(M, h)``."""
        return self.fused_mh or (self.M, self.h)


def _column(expr: casadi.SX) -> casadi.SX:
    """``expr`` as a column; an empty matrix of any shape becomes ``(0, 1)``."""
    expr = casadi.SX(expr)
    if expr.numel() == 0:
        return casadi.SX(0, 1)
    return casadi.vec(expr)


def validate_model(model: CasadiModel) -> CasadiModel:
    """Check shapes, symbols and dependencies of ``model``.

    Parameters
    ----------
    model : CasadiModel
        The model to check.

    Returns
    -------
    CasadiModel
        ``model`` with ``p``, ``g`` and the outputs normalised to columns and
        ``p_values`` to a float vector (a new object; the input is untouched).

    Raises
    ------
    ModelError
        If a shape is wrong, a symbol is not purely symbolic, an expression uses
        a symbol outside ``y, yd, t, p``, or ``M`` or ``g`` depend on ``yd``.
    """
    where = f"CasadiModel '{model.name}'"

    def fail(item: str, message: str, fix: str) -> ModelError:
        return ModelError(message, item=f"{where}.{item}", fix=fix)

    y, yd, t = casadi.SX(model.y), casadi.SX(model.yd), casadi.SX(model.t)
    p = _column(model.p)
    u = _column(model.u)
    nu = u.numel()
    ny = y.numel()
    if ny == 0 or y.shape != (ny, 1):
        raise fail("y", f"must be a non-empty column, got shape {y.shape}", "use casadi.SX.sym('y', ny)")
    if yd.shape != (ny, 1):
        raise fail("yd", f"must have shape ({ny}, 1), got {yd.shape}", "one speed per coordinate")
    if t.shape != (1, 1):
        raise fail("t", f"must be a scalar, got shape {t.shape}", "use casadi.SX.sym('t')")
    for item, sym in (("y", y), ("yd", yd), ("t", t), ("u", u), ("p", p)):
        if sym.numel() and not sym.is_valid_input():
            raise fail(item, "must be purely symbolic", "build it with casadi.SX.sym")
    p_values = np.asarray(model.p_values, dtype=float).reshape(-1)
    if p_values.size != p.numel():
        raise fail("p_values", f"has {p_values.size} entries for {p.numel()} parameters", "give one value per parameter")
    M = casadi.SX(model.M)
    if M.shape != (ny, ny):
        raise fail("M", f"must have shape ({ny}, {ny}), got {M.shape}", "one row and column per coordinate")
    h = casadi.SX(model.h)
    if h.shape != (ny, 1):
        raise fail("h", f"must have shape ({ny}, 1), got {h.shape}", "one entry per coordinate")
    g = _column(model.g)
    energy = casadi.SX(model.energy)
    if energy.shape != (1, 1):
        raise fail("energy", f"must be a scalar, got shape {energy.shape}", "sum kinetic and potential energy")
    names = tuple(model.coordinate_names)
    if len(names) != ny or len(set(names)) != ny:
        raise fail("coordinate_names", f"needs {ny} distinct names, got {names!r}", "one unique name per coordinate")
    outputs = {str(k): _column(v) for k, v in dict(model.outputs).items()}
    constraint_names = tuple(model.constraint_names)
    if constraint_names and len(constraint_names) != g.numel():
        raise fail("constraint_names", f"has {len(constraint_names)} names for {g.numel()} constraints",
                   "one name per constraint, or none")

    input_names = tuple(model.input_names) or tuple(f"u{k}" for k in range(nu))
    if len(input_names) != nu or len(set(input_names)) != nu:
        raise fail("input_names", f"needs {nu} distinct names, got {input_names!r}", "one unique name per input")
    rates = np.asarray(model.input_rates, dtype=float)
    start = np.asarray(model.input_start, dtype=float).reshape(-1)
    if rates.shape != (nu, nu) or start.size != nu:
        raise fail("input_rates", f"needs shape ({nu}, {nu}) and {nu} start values, got {rates.shape}, "
                                  f"{start.size}", "one row, column and start value per input")
    parameter_names = tuple(model.parameter_names)
    if parameter_names and len(parameter_names) != p.numel():
        raise fail("parameter_names", f"has {len(parameter_names)} names for {p.numel()} parameters",
                   "one name per parameter, or none")
    reactions = {str(k): tuple(int(i) for i in v) for k, v in dict(model.reactions).items()}
    if any(not 0 <= i < g.numel() for v in reactions.values() for i in v):
        raise fail("reactions", f"names rows outside the {g.numel()} constraints", "use rows of g")

    # Free symbols would make every casadi.Function construction fail later
    # with a message far from the cause; report them here by name.
    exprs = {"M": M, "h": h, "g": g, "energy": energy, **{f"outputs[{k!r}]": v for k, v in outputs.items()}}
    for item, expr in exprs.items():
        f = casadi.Function("check", [y, yd, t, u, p], [expr], {"allow_free": True})
        if f.has_free():
            free = ", ".join(str(s) for s in f.free_sx())
            raise fail(item, f"uses symbols outside y, yd, t, u, p: {free}",
                       "add them to p (with values) or substitute them")
    if casadi.depends_on(M, yd):
        raise fail("M", "depends on the speeds yd", "the mass matrix may depend on y, t, u and p only")
    if g.numel() and casadi.depends_on(g, yd):
        raise fail("g", "depends on the speeds yd", "only holonomic constraints g(y, t, p) are supported")
    a, res = model.a, model.res
    if (a is None) != (res is None):
        raise fail("res", "a and res come together", "give both or neither")
    if a is not None:
        a, res = casadi.SX(a), casadi.SX(res)
        if a.shape != (ny, 1) or not a.is_valid_input() or res.shape != (ny, 1):
            raise fail("res", f"a must be a symbolic ({ny}, 1) column and res of that shape",
                       "build a with casadi.SX.sym")
    fused_mh = model.fused_mh
    if fused_mh is not None:
        fused_mh = (casadi.SX(fused_mh[0]), casadi.SX(fused_mh[1]))
        if fused_mh[0].shape != M.shape or fused_mh[1].shape != h.shape:
            raise fail("fused_mh", f"must have the shapes of M and h, got {fused_mh[0].shape}, {fused_mh[1].shape}",
                       "give (M, h) as the model's own, or None")

    return CasadiModel(
        name=model.name, y=y, yd=yd, t=t, p=p, p_values=p_values, M=M, h=h, g=g,
        energy=energy, coordinate_names=names, outputs=outputs,
        constraint_names=constraint_names, nonconservative=tuple(str(k) for k in model.nonconservative),
        functions=dict(model.functions),
        u=u, input_names=input_names, input_rates=rates, input_start=start,
        input_units=tuple(model.input_units), parameter_names=parameter_names, reactions=reactions,
        a=a, res=res, fused_mh=fused_mh,
    )


def parameter_index(model: CasadiModel) -> dict[str, int]:
    """The tunable parameters by name: ``{name: index in p}`` (:attr:`CasadiModel.parameter_names`)."""
    return {n: i for i, n in enumerate(model.parameter_names)}


def parameter_vector(model: CasadiModel, values: Mapping[str, float] | None = None) -> np.ndarray:
    """``model.p_values`` with the named entries replaced: :math:`p_{i(n)} = v_n`.

    Raises
    ------
    ModelError
        For a name that is not a parameter of the model (the fix lists a few).
    """
    p = np.array(model.p_values, dtype=float).reshape(-1)
    index = parameter_index(model)
    for name, value in dict(values or {}).items():
        if name not in index:
            raise ModelError(f"no parameter named {name!r}", item="parameters",
                             fix=f"use one of the {len(index)} names of p, e.g. {', '.join(list(index)[:5])}")
        p[index[name]] = float(value)
    return p


def _deformation(sample: tuple, eta: sympy.Matrix) -> list:
    """Deformation vectors at the sampled points: :math:`\\Phi\\eta` plus the foreshortening.

    ``sample`` is ``(x, Phi)`` or, for a stiffened beam, ``(x, Phi, G)``; the
    foreshortening adds :math:`-\\tfrac12\\eta^T G\\eta` along the axis.
    """
    x, Phi = sample[0], np.asarray(sample[1], float)
    G = np.asarray(sample[2], float) if len(sample) > 2 else None
    out = []
    for i in range(len(np.atleast_1d(x))):
        u = sympy.Matrix(Phi[i].tolist()) * eta if eta.shape[0] else sympy.zeros(3, 1)
        if G is not None and eta.shape[0]:
            u[0] += -(eta.T * sympy.Matrix(G[i].tolist()) * eta)[0] / 2
        out.append(u)
    return out


def material_points(eom: EquationsOfMotion, samples: Mapping[str, tuple]) -> dict:
    r"""Absolute positions of sampled material points of flexible bodies (sympy).

    .. math:: r(x) = r_R + A\,(c(x) + u(x)), \qquad u = \Phi(x)\,\eta\ (+\ \text{foreshortening})

    Parameters
    ----------
    samples : mapping body -> (x (N,), Phi (N, 3, n)[, G (N, n, n)])
        Undeformed positions along the beam axis, the shape matrices there
        and, for stiffened beams, the foreshortening matrices.

    Returns
    -------
    dict body -> Matrix (3N x 1), stacked point by point.
    """
    out = {}
    for body, sample in samples.items():
        A, r = eom.frames[body]
        eta = eom.y[eom.eta_slices[body], :]
        rows = [r + A * (sympy.Matrix([float(xi), 0, 0]) + u)
                for xi, u in zip(np.atleast_1d(sample[0]), _deformation(sample, eta))]
        out[body] = sympy.Matrix.vstack(*rows)
    return out


def casadi_model(eom: EquationsOfMotion, name: str | None = None,
                 samples: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                 points: Sequence[str] = (), inline_calls: bool = False, fused: bool = True) -> CasadiModel:
    r"""Convert the equations to a :class:`~symflex.numeric.model.CasadiModel`.

    Parameters
    ----------
    eom : EquationsOfMotion
    name : str, optional
        A C identifier; default the system's name.
    samples : mapping, optional
        Material points to sample (see :func:`material_points`); each body's
        absolute point positions become output ``"<body>.r"`` and the
        deformation in its floating frame output ``"<body>.u"``.
    points : sequence of str
        Named points ``"body.point"`` (:meth:`EquationsOfMotion.point_position`):
        outputs ``"<body>.<point>.position"`` and ``"<body>.<point>.velocity"``,
        :math:`v_P = \partial r_P/\partial y\,\dot y + \partial r_P/\partial t`
        (world components).
    inline_calls : bool
        Expand the stiffening contractions of ``eom.calls`` into the scalar
        graph instead of calling their function
        (:func:`symflex.numeric.contractions.define_calls`; for comparison).
    fused : bool
        Also convert ``M`` and ``h`` with one contraction call per stiffened body
        (:attr:`CasadiModel.fused_mh`, the cheaper dopri5 right-hand side). A second
        conversion of ``M`` and ``h``: callers that never run dopri5 (the studies on
        IDAS) pass ``False``, and everything falls back to ``M`` and ``h``.

    Notes
    -----
    The system's other outputs (``[outputs] coordinates, speeds, modal``) are
    outputs ``"y.<name>"``, ``"yd.<name>"`` and ``"<body>.eta"``; its
    ``reactions`` the map :attr:`CasadiModel.reactions` to rows of ``g``.
    """
    if eom.recursive is not None:
        return _recursive_model(eom, name, samples, points)
    conv = SympyToCasadi({"y": list(eom.y), "yd": list(eom.yd), "t": [eom.t], "u": list(eom.u),
                          "p": list(eom.p)})
    # the contraction functions of every call, built once for the three conversions below
    functions = [contraction_functions(call) for call in eom.calls]
    define_calls(conv, eom.calls, inline=inline_calls, functions=functions)
    outputs = {}
    for key in points:
        body, point = eom.system.point_of(key, item="--points")
        r = conv.convert(eom.point_position(body, point))
        y, yd, t = conv.sx["y"], conv.sx["yd"], conv.sx["t"]
        outputs[f"{key}.position"] = r
        outputs[f"{key}.velocity"] = casadi.jtimes(r, y, yd) + casadi.jacobian(r, t)
    outputs.update(_state_outputs(eom, conv.sx["y"], conv.sx["yd"]))
    if samples:
        for body, expr in material_points(eom, samples).items():
            outputs[f"{body}.r"] = conv.convert(expr)
        for body, sample in samples.items():
            eta = eom.y[eom.eta_slices[body], :]
            outputs[f"{body}.u"] = conv.convert(sympy.Matrix.vstack(*_deformation(sample, eta)))
    M = conv.convert(eom.M)
    yd = conv.sx["yd"]
    # T = 1/2 yd^T M yd on the converted M (shared nodes), not the sympy kinetic
    # energy: that is one long sum with almost nothing shared, and compiling it
    # cost gcc more than M itself (10-link chain: 30 s of 41 s).
    energy = 0.5 * casadi.dot(yd, casadi.mtimes(M, yd)) + conv.convert(eom.potential)
    system = eom.system
    h = conv.convert(eom.h)
    g = conv.convert(eom.g) if eom.g.shape[0] else casadi.SX(0, 1)
    a, res = _residual(eom, conv, inline_calls, functions) if eom.calls else (None, None)
    fused_mh = _fused_mass_and_forces(eom, conv, inline_calls, functions) if eom.calls and fused else None
    return CasadiModel(
        name=name or system.name,
        y=conv.sx["y"], yd=yd, t=conv.sx["t"], p=conv.sx["p"],
        p_values=np.asarray(eom.p_values, float),
        M=M, h=h, g=g,
        energy=energy,
        coordinate_names=eom.coordinate_names,
        outputs=outputs,
        constraint_names=tuple(eom.constraint_names),
        nonconservative=system.nonconservative_items(),
        u=conv.sx["u"], input_names=tuple(eom.input_names), input_rates=np.asarray(eom.input_rates, float),
        input_start=np.array([v for i in system.inputs for v in i.start], dtype=float),
        input_units=system.input_units(), parameter_names=tuple(str(s) for s in eom.p),
        reactions=_reaction_rows(eom),
        a=a, res=res, fused_mh=fused_mh,
    )


def _recursive_model(eom: EquationsOfMotion, name: str | None, samples, points) -> CasadiModel:
    """The model of a recursive derivation: SX calls of the functions of :mod:`symflex.numeric.recursive`."""
    name = name or eom.system.name
    if samples or points:
        raise ModelError("the recursive assembly has no sampled or named point outputs", source=eom.system.source,
                         item="assembly", fix="derive with DeriveOptions(assembly=Assembly.COMPOSITE)")
    fns = recursive_functions(eom.recursive, name, eom.ny, len(eom.p))
    y, yd = casadi.SX.sym("y", eom.ny), casadi.SX.sym("yd", eom.ny)
    # The recursive assembly covers no inputs (symflex.eom.recursive.unsupported): u is empty, but every
    # function still takes it after t, as on every model.
    t, u, p = casadi.SX.sym("t"), casadi.SX(0, 1), casadi.SX.sym("p", len(eom.p))

    def call(key, *args):
        return fns[key].call(list(args), False, True)[0]

    return CasadiModel(
        name=name, y=y, yd=yd, t=t, p=p, p_values=np.asarray(eom.p_values, float),
        M=call("M", y, t, u, p), h=call("h", y, yd, t, u, p), g=casadi.SX(0, 1),
        energy=call("energy", y, yd, t, u, p), coordinate_names=eom.coordinate_names, constraint_names=(),
        outputs=_state_outputs(eom, y, yd), nonconservative=eom.system.nonconservative_items(),
        u=u, parameter_names=tuple(str(s) for s in eom.p),
        functions={k: fns[k] for k in ("M", "h", "energy", "kinetic")})


def kinetic_energy(model: CasadiModel) -> casadi.SX:
    r""":math:`T = \tfrac12\dot y^T M\dot y` of ``model`` as SX: a call of its ``kinetic`` function where it
    has one (the recursive assembly: the product written out would be :math:`n_y^2` scalar operations)."""
    if "kinetic" in model.functions:
        return model.functions["kinetic"].call([model.y, model.yd, model.t, model.u, model.p], False, True)[0]
    return 0.5 * casadi.mtimes([model.yd.T, model.M, model.yd])
def _chosen(chosen, every: Sequence[str]) -> Sequence[str]:
    """``every`` for ``True``, else the chosen names."""
    return every if chosen is True else chosen


def _state_outputs(eom: EquationsOfMotion, y: casadi.SX, yd: casadi.SX) -> dict[str, casadi.SX]:
    """Outputs ``y.<name>``, ``yd.<name>`` (``[outputs] coordinates, speeds``) and ``<body>.eta`` (``modal``)."""
    system, names = eom.system, eom.coordinate_names
    out = {}
    for prefix, chosen, vector in (("y", system.output_coordinates, y), ("yd", system.output_speeds, yd)):
        for name in _chosen(chosen, names):
            if name not in names:
                raise ModelError(f"no coordinate named {name!r} in the equations", source=system.source,
                                 item=f"outputs.{'coordinates' if prefix == 'y' else 'speeds'}",
                                 fix=f"use one of: {', '.join(names)}")
            out[f"{prefix}.{name}"] = vector[names.index(name)]
    for body in _chosen(system.output_modal, [b.name for b in system.elastic_bodies]):
        sl = eom.eta_slices.get(body)
        if sl is None:
            if system.output_modal is True:
                continue   # a beam with no modes left (treated as rigid)
            raise ModelError(f"body {body!r} has no modal coordinates (no modes)", source=system.source,
                             item="outputs.modal", fix="give the body modes, or leave it out of modal")
        out[f"{body}.eta"] = y[sl.start:sl.stop]
    return out


def _reaction_rows(eom: EquationsOfMotion) -> dict[str, tuple[int, ...]]:
    """Rows of ``g`` of each ``[outputs] reactions`` item: a cut joint's conditions, a driver's or motion input's row."""
    system = eom.system
    names = list(eom.constraint_names)
    out = {}
    for item in system.output_reactions:
        rows = tuple(i for i, n in enumerate(names) if n.rpartition(".")[0] == item and not n.startswith(
            ("driver.", "input."))) or tuple(i for i, n in enumerate(names) if n in (f"driver.{item}", f"input.{item}"))
        if not rows:
            tree = item in {j.name for j in system.joints}
            raise ModelError(f"{item!r} has no multipliers: "
                             + ("it is a joint of the spanning tree (its load is not a constraint)" if tree
                                else "its constraints vanish identically"),
                             source=system.source, item="outputs.reactions",
                             fix="name a cut joint (symflex bcs shows which joints close loops), a driver or a "
                                 "motion input")
        out[item] = rows
    return out


def _residual(eom: EquationsOfMotion, conv: SympyToCasadi, inline: bool, functions=None):
    r"""The DAE's dynamics residual :math:`M a - h` of a model with stiffened beams, in low-rank form.

    A second conversion of ``M`` and ``h`` in which every body's contractions come from one call
    of ``<body>_fs_res`` (:func:`~symflex.numeric.contractions.define_residual_calls`) and
    :math:`F a` replaces :math:`F` (:func:`~symflex.numeric.contractions.low_rank_mass_product`);
    expressed in ``conv``'s symbols. ``(None, None)`` when ``M`` is not of that form.
    """
    groups = {"y": list(eom.y), "yd": list(eom.yd), "t": [eom.t], "u": list(eom.u), "p": list(eom.p)}
    second = SympyToCasadi(groups)
    a = casadi.SX.sym("ydd", len(eom.y))
    masses = define_residual_calls(second, eom.calls, a, list(eom.y), inline=inline, functions=functions)
    Ma = low_rank_mass_product(second, eom.M, list(eom.y), a, masses)
    if Ma is None:
        return None, None
    res = Ma - second.convert(eom.h)
    if casadi.depends_on(res, casadi.vertcat(*[m.symbols for m in masses])):
        return None, None
    names = list(groups)
    return a, casadi.substitute(res, casadi.vertcat(*[second.sx[k] for k in names]),
                                casadi.vertcat(*[conv.sx[k] for k in names]))


def _fused_mass_and_forces(eom: EquationsOfMotion, conv: SympyToCasadi, inline: bool, functions=None):
    r"""``(M, h)`` of a model with stiffened beams, every body's contractions from one call of ``<body>_fs_mh``.

    A further conversion of ``M`` and ``h`` (:func:`~symflex.numeric.contractions.define_fused_calls`)
    in ``conv``'s symbols: the values of ``conv``'s ``M``, ``h``, with :math:`\beta` computed
    once per body and state instead of once in each of ``fs_pos``, ``fs_vel`` and ``fs_F``
    (:attr:`CasadiModel.fused_mh`).
    """
    groups = {"y": list(eom.y), "yd": list(eom.yd), "t": [eom.t], "u": list(eom.u), "p": list(eom.p)}
    fused = SympyToCasadi(groups, sx=conv.sx)        # conv's symbols: no substitution afterwards
    define_fused_calls(fused, eom.calls, inline=inline, functions=functions)
    return fused.convert(eom.M), fused.convert(eom.h)


def _energy_function(model: CasadiModel, M_fn: casadi.Function) -> casadi.Function:
    r"""``E = 1/2 yd^T M(y) yd + V(y)`` calling the mass-matrix function.

    Written in MX around a call of ``M_fn``, so the generated C evaluates the
    mass matrix through the ``<name>_M`` function instead of a second inlined
    copy of its expression graph (which doubled gcc's work on large models).
    :math:`V` is the energy at zero speeds.
    """
    V = casadi.substitute(model.energy, model.yd, casadi.SX.zeros(model.yd.shape))
    V_fn = casadi.Function(f"{model.name}_potential", [model.y, model.t, model.u, model.p], [V],
                           ["y", "t", "u", "p"], ["V"])
    y, yd = casadi.MX.sym("y", model.y.shape), casadi.MX.sym("yd", model.yd.shape)
    t, u, p = (casadi.MX.sym(n, s.shape) for n, s in (("t", model.t), ("u", model.u), ("p", model.p)))
    E = 0.5 * casadi.dot(yd, casadi.mtimes(M_fn(y, t, u, p), yd)) + V_fn(y, t, u, p)
    return casadi.Function(f"{model.name}_energy", [y, yd, t, u, p], [E], ["y", "yd", "t", "u", "p"], ["E"])


def named_outputs(model: CasadiModel) -> list[str]:
    """The outputs of ``<name>_outputs``: every output but the sampled fields ``<body>.r`` and ``<body>.u``."""
    return [k for k in model.outputs if not k.endswith((".r", ".u")) or k.count(".") > 1]


def model_functions(model: CasadiModel) -> list[casadi.Function]:
    """The named functions of the table in the module docstring."""
    y, yd, t, u, p = model.y, model.yd, model.t, model.u, model.p
    name = model.name
    if model.functions:
        return [model.functions[k] for k in ("M", "h", "energy")] + _constraint_and_point_functions(model)
    ytup = [("y", y), ("t", t), ("u", u), ("p", p)]
    full = [("y", y), ("yd", yd), ("t", t), ("u", u), ("p", p)]
    M_fn = make_function(f"{name}_M", ytup, [("M", model.M)])
    fns = [
        M_fn,
        make_function(f"{name}_h", full, [("h", model.h)]),
        _energy_function(model, M_fn),
    ]
    return fns + _constraint_and_point_functions(model)


def _constraint_and_point_functions(model: CasadiModel) -> list[casadi.Function]:
    """``<name>_g``, ``<name>_G`` (closed loops, drivers) and ``<name>_points`` (sampled points), where present."""
    y, yd, t, u, p = model.y, model.yd, model.t, model.u, model.p
    name = model.name
    ytup = [("y", y), ("t", t), ("u", u), ("p", p)]
    full = [("y", y), ("yd", yd), ("t", t), ("u", u), ("p", p)]
    fns = []
    if model.g.numel():
        fns.append(make_function(f"{name}_g", ytup, [("g", model.g)]))
        fns.append(make_function(f"{name}_G", ytup, [("G", casadi.jacobian(model.g, y))]))
    if model.outputs:
        stacked = casadi.vertcat(*[model.outputs[k] for k in sorted(model.outputs) if k.endswith(".r")
                                   and k.count(".") == 1])
        if stacked.numel():
            fns.append(make_function(f"{name}_points", full, [("r", stacked)]))
        named = named_outputs(model)
        if named:
            fns.append(casadi.Function(f"{name}_outputs", [y, yd, t, u, p],
                                       [casadi.densify(model.outputs[k]) for k in named],
                                       ["y", "yd", "t", "u", "p"], named))
    return fns
