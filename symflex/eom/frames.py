r"""Recursive kinematics along a chain of elementary frame steps.

A body's floating frame is reached from the ground by a list of *steps*:
constant rotations, rotations about a frame axis by an angle that is linear
in the coordinates ``y``, and translations by a vector that is affine in
``y``. Joint motions and the deformation of a flexible body at a joint node
are all such steps. For each frame the state holds

.. math::

    A,\quad r,\quad \omega = J_\omega \dot y,\quad v = J_v \dot y,\quad
    \dot\omega = J_\omega \ddot y + \alpha_b,\quad \dot v = J_v \ddot y + a_b

in world components. The velocity Jacobians are built column-wise, and the
bias accelerations :math:`\alpha_b, a_b` (the accelerations at
:math:`\ddot y = 0`) by the recursion of each step, so no symbolic
differentiation is needed: the expressions stay small.

Rotation step about the current frame's unit axis :math:`e` by
:math:`a = k^T y`:

.. math::

    A' = A R_e(a),\quad J_\omega' = J_\omega + (A e) k^T,\quad
    \alpha_b' = \alpha_b + \omega \times (A e)\, k^T \dot y .

Translation step by :math:`d = c + D y` (current-frame components),
:math:`\rho = A d`:

.. math::

    r' = r + \rho,\quad J_v' = J_v - \tilde\rho J_\omega + A D,\\
    a_b' = a_b + \alpha_b \times \rho + \omega \times (\omega \times \rho)
          + 2\, \omega \times (A D \dot y).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy

from symflex.errors import ModelError
from symflex.model import Joint

Matrix = sympy.Matrix


def skew(v: Matrix) -> Matrix:
    """Cross-product matrix :math:`\\tilde v` with :math:`\\tilde v w = v \\times w`."""
    return Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def axis_rotation(axis: int, angle: sympy.Expr) -> Matrix:
    """Rotation matrix about the frame axis ``axis`` (0, 1, 2) by ``angle``."""
    if angle == 0:
        return sympy.eye(3)
    c, s = sympy.cos(angle), sympy.sin(angle)
    if axis == 0:
        return Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == 1:
        return Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@dataclass(frozen=True)
class Rotate:
    """Rotate about the current frame's axis ``axis`` by ``k . y``."""

    axis: int
    k: Matrix  # (ny, 1) coefficients of the angle in y

    def inverse(self) -> "Rotate":
        return Rotate(self.axis, -self.k)


@dataclass(frozen=True)
class Translate:
    """Translate by ``c + D y + e_x (y^T H y)/2`` in current-frame components.

    The quadratic axial part (``H``, optional) is the foreshortening of a beam
    node (:mod:`symflex.eom.stiffening`); without it the step is affine.
    ``quadratic``, optional, holds its values ``(H y, y^T H y, yd^T H yd)``
    when they are computed elsewhere (placeholders of a
    :class:`~symflex.eom.stiffening.ContractionCall`); ``H`` then still tells
    which coordinates the step touches.
    """

    c: Matrix  # (3, 1)
    D: Matrix  # (3, ny)
    H: Matrix | None = None  # (ny, ny), symmetric
    quadratic: tuple | None = None  # (Hy (ny, 1), y^T H y, yd^T H yd)

    def inverse(self) -> "Translate":
        quadratic = None if self.quadratic is None else tuple(-v for v in self.quadratic)
        return Translate(-self.c, -self.D, None if self.H is None else -self.H, quadratic)


@dataclass(frozen=True)
class ConstantRotation:
    """Rotate by the constant matrix ``C`` (columns: new axes in current frame)."""

    C: Matrix

    def inverse(self) -> "ConstantRotation":
        return ConstantRotation(self.C.T)


Step = Rotate | Translate | ConstantRotation


def inverse_steps(steps: list[Step]) -> list[Step]:
    """Steps of the inverse motion.

    A translation expressed in the frame *before* a rotation must be undone
    after the rotation is undone, so the order reverses; a ``Translate`` whose
    vector depends on the frame it acts in stays correct because it is applied
    in the same intermediate frame as in the forward chain.
    """
    return [s.inverse() for s in reversed(steps)]


@dataclass(frozen=True)
class FrameState:
    """Pose, velocity Jacobians and bias accelerations of a frame (world components)."""

    A: Matrix
    r: Matrix
    Jw: Matrix
    Jv: Matrix
    alpha_b: Matrix
    a_b: Matrix

    @classmethod
    def ground(cls, ny: int) -> "FrameState":
        z3 = sympy.zeros(3, 1)
        return cls(sympy.eye(3), z3, sympy.zeros(3, ny), sympy.zeros(3, ny), z3, z3)

    def advance(self, step: Step, y: Matrix, yd: Matrix) -> "FrameState":
        """The state after one step (see the module docstring for the recursion)."""
        if isinstance(step, ConstantRotation):
            return FrameState(self.A * step.C, self.r, self.Jw, self.Jv, self.alpha_b, self.a_b)
        omega = self.Jw * yd
        if isinstance(step, Rotate):
            angle = (step.k.T * y)[0]
            if angle == 0:
                return self
            e_world = self.A[:, step.axis]
            rate = (step.k.T * yd)[0]
            return FrameState(self.A * axis_rotation(step.axis, angle), self.r,
                              self.Jw + e_world * step.k.T, self.Jv,
                              self.alpha_b + omega.cross(e_world) * rate, self.a_b)
        d = step.c + step.D * y
        D = step.D
        quad_bias = None
        if step.H is not None:
            # d_x += y^T H y / 2: Jacobian row (H y)^T, and d'' gains yd^T H yd along x
            if step.quadratic is not None:
                Hy, yHy, ydHyd = step.quadratic
            else:
                Hy = step.H * y
                yHy, ydHyd = (y.T * Hy)[0], (yd.T * step.H * yd)[0]
            d = d + Matrix([yHy / 2, 0, 0])
            D = D + Matrix.vstack(Hy.T, sympy.zeros(2, D.shape[1]))
            quad_bias = self.A[:, 0] * ydHyd
        rho = self.A * d
        if all(v == 0 for v in rho):
            return self
        AD = self.A * D
        rel_vel = AD * yd
        a_b = self.a_b + self.alpha_b.cross(rho) + omega.cross(omega.cross(rho)) + 2 * omega.cross(rel_vel)
        if quad_bias is not None:
            a_b = a_b + quad_bias
        return FrameState(self.A, self.r + rho, self.Jw, self.Jv - skew(rho) * self.Jw + AD,
                          self.alpha_b, a_b)

    def run(self, steps: list[Step], y: Matrix, yd: Matrix) -> "FrameState":
        """Apply ``steps`` in order."""
        state = self
        for step in steps:
            state = state.advance(step, y, yd)
        return state


def rotation_conditions(joint: Joint, free: frozenset[int]):
    """Entries of the relative rotation that vanish when the joint's rotations are met.

    Near the identity :math:`R \\approx I + \\tilde\\theta`: ``R[1,2] = -theta_x``,
    ``R[2,0] = -theta_y``, ``R[0,1] = -theta_z``.
    """
    if not free:
        return [("rx", (1, 2)), ("ry", (2, 0)), ("rz", (0, 1))]
    if free == {2}:
        return [("rx", (1, 2)), ("ry", (0, 2))]
    if free == {0, 2}:
        return [("ry", (2, 0))]
    if free == {0, 1, 2}:
        return []
    raise ModelError(f"cut joint of kind {joint.kind.value} is not supported as a loop closure",
                     item=f"joints.{joint.name}", fix="choose another joint to cut (reorder the joints)")
