r"""The recursive assembly: ``M``, ``h`` and the energy from calls of per-body template functions.

Each distinct template of :mod:`symflex.eom.recursive` becomes two CasADi SX
functions, ``<name>_b<k>_pos(x, gp, grp, pb)`` (pose, :math:`X_b`,
:math:`S_b`, :math:`M_b`, gravity, potential) and ``<name>_b<k>_vel(x, xd,
Vp, bp, gp, pb)`` (velocity, bias acceleration, :math:`f_b`); the system's
functions are MX functions that call them once per body and combine the
results with small matrix products (composite inertias, Featherstone's CRBA
and RNEA generalised to the floating frame's modal speeds). With the full
body velocity :math:`w_b = (V_b, \dot\eta_b) = L_b\dot y`,
:math:`u_b = (\dot q_j, \dot\eta_b)` and
:math:`S'_b = \begin{pmatrix} S_b \\ (0\ I)\end{pmatrix}`,

.. math::

    L_b = \begin{pmatrix} X_b L_p \\ 0\end{pmatrix} + S'_b E_{u_b}, \qquad
    I^c_b = M_b + \sum_{c} X_c^T I^c_{c,VV} X_c, \qquad
    F_b = f_b + \sum_c X_c^T F_{c,V},

    M_{u_b u_b} = S_b'^T I^c_b S'_b, \qquad
    M_{u_b,\,\mathrm{anc}(b)} = S_b'^T I^c_{b,:V}\,X_b L_p, \qquad
    h_{u_b} = S_b'^T F_b,

(:math:`E_{u_b}` selects :math:`u_b` from :math:`\dot y`; the upper blocks of
``M`` by symmetry), and :math:`V = \sum_b V_b`. Every step is one MX
instruction on matrices of at most :math:`(6 + n_b) \times n_y` entries, so
the generated C of a chain of N bodies is N calls of the template plus O(N)
small matrix products, and its cost per evaluation is O(N^2) like the entries
of ``M``. The numeric model (:class:`~symflex.numeric.model.CasadiModel`) carries
these functions (``functions``); its SX fields ``M``, ``h``, ``energy`` are
calls of them (SX call nodes), so the simulation layer uses them unchanged.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from symflex.eom.recursive import POSITION_OUTPUTS, VELOCITY_OUTPUTS, BodyTemplate, RecursiveEquations
from symflex.numeric.sympy_to_casadi import SympyToCasadi, make_function

__all__ = ["template_functions", "recursive_functions"]

#: Outputs kept sparse (their literal zeros are structure: the products skip them).
_SPARSE = {"X", "S", "Mb"}


def template_functions(template: BodyTemplate, name: str) -> tuple[ca.Function, ca.Function]:
    """The SX functions ``<name>_pos`` and ``<name>_vel`` of one template (module docstring)."""
    conv = SympyToCasadi({"x": template.x, "xd": template.xd, "Vp": template.Vp, "bp": template.bp,
                          "gp": template.gp, "grp": [template.grp], "pb": template.params})
    sx = conv.sx
    pos = [(k, conv.convert(template.position[k], structural_zeros=k in _SPARSE)) for k in POSITION_OUTPUTS]
    vel = [(k, conv.convert(template.velocity[k])) for k in VELOCITY_OUTPUTS]
    f_pos = make_function(f"{name}_pos", [("x", sx["x"]), ("gp", sx["gp"]), ("grp", sx["grp"]), ("pb", sx["pb"])],
                          pos)
    f_vel = make_function(f"{name}_vel", [("x", sx["x"]), ("xd", sx["xd"]), ("Vp", sx["Vp"]), ("bp", sx["bp"]),
                                          ("gp", sx["gp"]), ("pb", sx["pb"])], vel)
    return f_pos, f_vel


def _gather(vector: ca.MX, index) -> ca.MX:
    """``vector[index]`` as a column (empty for no index)."""
    return vector[list(index)] if len(index) else ca.MX(0, 1)


def _selector(index, ny: int) -> ca.DM:
    """The constant ``len(index) x ny`` matrix that picks ``index`` of a vector of ``ny``."""
    k = len(index)
    return ca.DM(ca.Sparsity.triplet(k, ny, list(range(k)), list(index)), 1.0)


class _Assembly:
    """The position and velocity passes of one system (module docstring), in MX."""

    def __init__(self, rec: RecursiveEquations, name: str, ny: int, n_p: int):
        self.rec, self.ny = rec, ny
        self.functions = [template_functions(t, f"{name}_b{k}") for k, t in enumerate(rec.templates)]
        self.y, self.yd = ca.MX.sym("y", ny), ca.MX.sym("yd", ny)
        self.t, self.p = ca.MX.sym("t"), ca.MX.sym("p", n_p)
        self.children: dict[str, list[int]] = {}
        for k, c in enumerate(rec.calls):
            if c.parent is not None:
                self.children.setdefault(c.parent, []).append(k)
        self.index = {c.body: k for k, c in enumerate(rec.calls)}
        g = [self.p[v] if isinstance(v, int) else ca.MX(float(v)) for v in rec.gravity]
        self.gravity = ca.vertcat(*g)
        self._position()

    def _position(self) -> None:
        """Per body: the outputs of its position template and the top rows of ``L_b`` (dense, 6 x ny).

        Dense rows share one sparsity pattern in the C (a sparse ``L_b`` has one per depth: O(N^2)
        static data); the selections ``E`` are sparse constants of O(ny) each.
        """
        y, p, ny = self.y, self.p, self.ny
        self.pos, self.top, self.Sfull = [], [], []
        for c in self.rec.calls:
            f_pos = self.functions[c.template][0]
            parent = None if c.parent is None else self.index[c.parent]
            gp = self.gravity if parent is None else self.pos[parent]["gb"]
            grp = ca.MX(0.0) if parent is None else self.pos[parent]["gr"]
            out = dict(zip(POSITION_OUTPUTS, f_pos.call([_gather(y, c.coords), gp, grp, _gather(p, c.params)],
                                                        False, True)))
            self.pos.append(out)
            u = c.joint_coords + c.own
            n, nq = len(c.own), len(c.joint_coords)
            top = ca.mtimes(out["S"], _selector(u, ny)) if u else ca.MX(6, ny)
            if parent is not None:
                top = top + self._times_L(out["X"], parent)
            self.top.append(ca.densify(top))
            lower = ca.DM(ca.Sparsity.triplet(n, nq + n, list(range(n)), list(range(nq, nq + n))), 1.0)
            self.Sfull.append(ca.vertcat(out["S"], lower) if n else out["S"])

    def _times_L(self, A: ca.MX, k: int) -> ca.MX:
        """``A L_k`` for ``A`` of 6 + n_k columns: ``A[:, :6] top_k + A[:, 6:] E_own``."""
        c = self.rec.calls[k]
        out = ca.mtimes(A[:, :6], self.top[k])
        if c.own:
            out = out + ca.mtimes(A[:, 6:], _selector(c.own, self.ny))
        return out

    def _stacked(self, blocks: list) -> ca.MX:
        """Rows per body ``(q_j, eta_b)`` -> the order of ``y``: every body's q rows, then every body's eta rows."""
        calls = self.rec.calls
        rows = [i for c in calls for i in c.joint_coords] + [i for c in calls for i in c.own]
        q = [b[:len(c.joint_coords), :] for b, c in zip(blocks, calls) if c.joint_coords]
        e = [b[len(c.joint_coords):, :] for b, c in zip(blocks, calls) if c.own]
        out = ca.vertcat(*q, *e)
        if rows != list(range(self.ny)):   # y is ordered so that this does not happen; kept correct anyway
            out = out[[int(k) for k in np.argsort(rows)], :]
        return out

    def mass_matrix(self) -> ca.MX:
        r"""``M = O + O^T``, :math:`O_{u_b} = S_b'^T I^c_b (L_b - \tfrac12 S'_b E_{u_b})` (half the diagonal block)."""
        calls = self.rec.calls
        Ic: list = [None] * len(calls)
        rows = [None] * len(calls)
        for k in reversed(range(len(calls))):
            I = self.pos[k]["Mb"]
            for c in self.children.get(calls[k].body, []):
                X = self.pos[c]["X"]
                I = I + ca.mtimes([X.T, Ic[c][:6, :6], X])
            Ic[k] = I
            S = self.Sfull[k]
            SI = ca.mtimes(S.T, I)
            u = calls[k].joint_coords + calls[k].own
            O = self._times_L(SI, k) if u else ca.MX(0, self.ny)
            if u:
                O = O - ca.mtimes(0.5 * ca.mtimes(SI, S), _selector(u, self.ny))
            rows[k] = O
        O = ca.densify(self._stacked(rows))
        return O + O.T

    def forces(self) -> ca.MX:
        """``h``: velocities and bias accelerations from the root, projected forces from the leaves."""
        y, yd, p = self.y, self.yd, self.p
        calls = self.rec.calls
        V, beta, fb = [], [], []
        for k, c in enumerate(calls):
            f_vel = self.functions[c.template][1]
            parent = None if c.parent is None else self.index[c.parent]
            gp = self.gravity if parent is None else self.pos[parent]["gb"]
            Vp = ca.MX(6, 1) if parent is None else V[parent]
            bp = ca.MX(6, 1) if parent is None else beta[parent]
            out = dict(zip(VELOCITY_OUTPUTS, f_vel.call([_gather(y, c.coords), _gather(yd, c.coords), Vp, bp, gp,
                                                         _gather(p, c.params)], False, True)))
            V.append(out["V"])
            beta.append(out["beta"])
            fb.append(out["fb"])
        F: list = [None] * len(calls)
        hu = [None] * len(calls)
        for k in reversed(range(len(calls))):
            f = fb[k]
            for c in self.children.get(calls[k].body, []):
                f = f + ca.mtimes(self.pos[c]["X"].T, F[c][:6])
            F[k] = f
            hu[k] = ca.mtimes(self.Sfull[k].T, f)
        return ca.densify(self._stacked(hu))

    def potential(self) -> ca.MX:
        """:math:`V = \\sum_b V_b` (gravity and elastic energy)."""
        return sum((out["pot"] for out in self.pos), ca.MX(0.0))


def recursive_functions(rec: RecursiveEquations, name: str, ny: int, n_p: int) -> dict[str, ca.Function]:
    r"""The MX functions ``<name>_M(y, t, u, p)``, ``<name>_h(y, yd, t, u, p)``, ``<name>_potential(y, t, u, p)``,
    ``<name>_energy(y, yd, t, u, p)`` and ``<name>_kinetic(y, yd, t, u, p)`` of the module docstring
    (:math:`T = \tfrac12\dot y^T M\dot y` calling ``<name>_M``, :math:`E = T + V`). ``u`` is empty: the
    recursive assembly covers no inputs, but every generated function takes them after ``t``."""
    a = _Assembly(rec, name, ny, n_p)
    y, yd, t, p = a.y, a.yd, a.t, a.p
    u = ca.MX.sym("u", 0, 1)
    yargs, yn = [y, t, u, p], ["y", "t", "u", "p"]
    full, fn = [y, yd, t, u, p], ["y", "yd", "t", "u", "p"]
    M_fn = ca.Function(f"{name}_M", yargs, [a.mass_matrix()], yn, ["M"])
    h_fn = ca.Function(f"{name}_h", full, [a.forces()], fn, ["h"])
    V_fn = ca.Function(f"{name}_potential", yargs, [a.potential()], yn, ["V"])
    # never_inline: an MX function called on MX is otherwise expanded in place (a second copy of M in the C)
    M, V = M_fn.call(yargs, False, True)[0], V_fn.call(yargs, False, True)[0]
    T = 0.5 * ca.dot(yd, ca.mtimes(M, yd))
    E_fn = ca.Function(f"{name}_energy", full, [T + V], fn, ["E"])
    T_fn = ca.Function(f"{name}_kinetic", full, [T], fn, ["T"])
    return {"M": M_fn, "h": h_fn, "potential": V_fn, "energy": E_fn, "kinetic": T_fn}
