r"""The frame steps of a tree edge (shared by the system derivation and the per-body templates).

A body's floating frame follows from its tree parent's by the steps of
:mod:`symflex.eom.frames`: the parent's joint node (``c + Phi eta``, the
small rotation ``Psi eta`` as a z-y-x sequence, the joint frame), the joint
motion and the inverse of the child's joint node. :class:`StepBuilder` makes
them from the attributes of its user: ``system``, ``symbols`` (body name to
:class:`~symflex.eom.bodyterms.BodySymbols`), ``eta_slices``, ``q_index``,
``ny``, ``stiff`` and ``calls`` (the stiffened beams and their called
contractions); the coordinates they index are the system's ``y``
(:mod:`symflex.eom.derive`) or a body's local ``x`` (:mod:`symflex.eom.recursive`).
"""

from __future__ import annotations

import numpy as np
import sympy

from symflex.eom.frames import ConstantRotation, Rotate, Translate
from symflex.model import Ground, Joint, Motion

Matrix = sympy.Matrix


class StepBuilder:
    """The step builders of the module docstring (a mixin)."""

    # ------------------------------------------------------------- kinematics
    def _eta_matrix(self, body: str, rows: Matrix) -> Matrix:
        """Place a (r x n) shape matrix of a body into r x ny columns."""
        out = sympy.zeros(rows.shape[0], self.ny)
        sl = self.eta_slices.get(body)
        if sl is not None and rows.shape[1]:
            out[:, sl] = rows
        return out

    def node_steps(self, body: str, point: str, joint_frame: np.ndarray, plain: bool = False) -> list:
        """Steps from a body's floating frame to the joint frame at one of its points."""
        if isinstance(self.system.body(body), Ground):
            c = Matrix(self.system.body(body).point(point))
            return [Translate(c, sympy.zeros(3, self.ny)), ConstantRotation(Matrix(joint_frame))]
        c, Phi, Psi = self.symbols[body].nodes[point]
        steps = [self._node_translate(body, point, c, Phi, plain)]
        if Psi.shape[1]:
            for axis in (2, 1, 0):  # small rotation as a z-y-x sequence: first order I + (Psi eta)~
                steps.append(Rotate(axis, self._eta_matrix(body, Psi[axis, :]).T))
        steps.append(ConstantRotation(Matrix(joint_frame)))
        return steps

    def _node_quadratic(self, body: str, point: str) -> Matrix | None:
        r"""``H`` of the node's foreshortening :math:`u_x = y^T H y / 2 = -\eta^T G(x_p)\eta / 2`."""
        if body not in self.stiff:
            return None
        H = sympy.zeros(self.ny, self.ny)
        sl = self.eta_slices[body]
        H[sl, sl] = -self.stiff[body].nodes[point]
        return H

    def _node_translate(self, body: str, point: str, c: Matrix, Phi: Matrix, plain: bool = False) -> Translate:
        """The node step of a body point: ``c + Phi eta`` and, stiffened, the foreshortening (module doc).

        With a called contraction the foreshortening's values are its placeholders,
        unless ``plain`` (the exported frames, self-contained sympy).
        """
        H = self._node_quadratic(body, point)
        values = self.calls[body].node_values(point) if body in self.calls and not plain else None
        if values is None:
            return Translate(c, self._eta_matrix(body, Phi), H)
        Gp_eta, Gp_ee, Gp_dd = values
        Hy = sympy.zeros(self.ny, 1)
        Hy[self.eta_slices[body], :] = -Gp_eta
        return Translate(c, self._eta_matrix(body, Phi), H, (Hy, -Gp_ee, -Gp_dd))

    def motion_steps(self, joint: Joint) -> list:
        """Joint motion: translations along the joint axes, then rotations in kind order."""
        if joint.name not in self.q_index:
            return []
        i0 = self.q_index[joint.name]
        translations, rotations = [], []
        for offset, coord in enumerate(joint.kind.coordinates):
            if coord.motion is Motion.TRANSLATION:
                D = sympy.zeros(3, self.ny)
                D[coord.axis, i0 + offset] = 1
                translations.append(Translate(sympy.zeros(3, 1), D))
            else:
                k = sympy.zeros(self.ny, 1)
                k[i0 + offset] = 1
                rotations.append(Rotate(coord.axis, k))
        return translations + rotations
