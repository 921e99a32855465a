"""Helpers of the tests/test_elements_*.py files: model text, exact pendulum, linearisation, body poses.

Nothing here calls symflex's kinematics: the pose of a body is read from the
derived frames and differentiated here, the linearisation is CasADi's
derivative of the generated ``M`` and ``h``.
"""

from __future__ import annotations

import tomllib

import casadi
import numpy as np
import sympy
from scipy.special import ellipj, ellipkinc

from symflex.model.modelfile import system_from_dict
from symflex.numeric.model import casadi_model


def model(text: str):
    """A System from model-file text (the model-file path, as a user writes it)."""
    return system_from_dict(tomllib.loads(text), source="test.toml")


def pendulum_exact(t, theta0: float, rate0: float, omega_n: float):
    r"""Exact angle and rate of :math:`\ddot\theta = -\omega_n^2 \sin\theta` from :math:`(\theta_0, \dot\theta_0)`.

    .. math::

        \sin(\theta/2) = k\,\mathrm{sn}(u_0 - \omega_n t \mid k^2), \qquad
        \dot\theta = -2 k \omega_n\,\mathrm{cn}(u_0 - \omega_n t \mid k^2),

    :math:`k^2 = \sin^2(\theta_0/2) + \dot\theta_0^2 / (4\omega_n^2)` (energy),
    :math:`u_0` the argument whose ``sn`` and ``cn`` give the start.
    """
    k = np.sqrt(np.sin(theta0 / 2) ** 2 + rate0 ** 2 / (4 * omega_n ** 2))
    m = k * k
    u0 = ellipkinc(np.arctan2(np.sin(theta0 / 2) / k, -rate0 / (2 * k * omega_n)), m)
    sn, cn, _, _ = ellipj(u0 - omega_n * np.asarray(t), m)
    return 2 * np.arcsin(k * sn), -2 * k * omega_n * cn


def linearised(eom, model=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M``, ``K = -dh/dy`` and ``D = -dh/dyd`` of the generated model at ``y = yd = 0``, ``t = 0``."""
    cm = model or casadi_model(eom)
    fM = casadi.Function("M", [cm.y, cm.t, cm.p], [cm.M])
    fK = casadi.Function("K", [cm.y, cm.yd, cm.t, cm.p], [-casadi.jacobian(cm.h, cm.y), -casadi.jacobian(cm.h, cm.yd)])
    z = np.zeros(cm.ny)
    K, D = fK(z, z, 0.0, cm.p_values)
    return np.array(fM(z, 0.0, cm.p_values)), np.array(K), np.array(D)


def frequencies(M: np.ndarray, K: np.ndarray, rel_floor: float = 1e-6) -> np.ndarray:
    """Sorted circular frequencies of :math:`M\\ddot y + K y = 0` above ``rel_floor`` times the largest.

    The rigid (zero) frequencies, round-off of zeros, are dropped; the
    eigenvalues must be real and none clearly negative (stable at rest).
    """
    lam = np.linalg.eigvals(np.linalg.solve(M, K))
    scale = max(np.abs(lam).max(initial=0.0), 1e-300)
    assert np.abs(lam.imag).max(initial=0.0) < 1e-9 * scale
    w2 = np.sort(lam.real)
    assert w2.min(initial=0.0) > -1e-9 * scale
    return np.sqrt(w2[w2 > rel_floor ** 2 * scale])


def vee(S: np.ndarray) -> np.ndarray:
    """The vector of a skew matrix, :math:`\\tilde w \\mapsto w`."""
    return np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2


class Pose:
    """Orientation ``A(y)``, origin ``r(y)`` and their rates of a body, from the derived frames.

    :math:`\\dot A = \\sum_i \\partial A / \\partial y_i\\,\\dot y_i`,
    :math:`\\tilde\\omega = \\dot A A^T` (world), :math:`A^T \\dot A` (body).
    """

    def __init__(self, eom, body: str):
        A, r = eom.frames[body]
        y, p = list(eom.y), list(eom.p)
        self.p = np.asarray(eom.p_values, float)
        self._A = sympy.lambdify([y, p], A, "numpy")
        self._r = sympy.lambdify([y, p], r, "numpy")
        self._dA = [sympy.lambdify([y, p], A.diff(s), "numpy") for s in y]
        self._dr = [sympy.lambdify([y, p], r.diff(s), "numpy") for s in y]

    def A(self, y):
        return np.asarray(self._A(y, self.p), float)

    def r(self, y):
        return np.asarray(self._r(y, self.p), float).ravel()

    def point(self, y, c):
        """World position of the body point ``c`` (body frame)."""
        return self.r(y) + self.A(y) @ np.asarray(c, float)

    def A_dot(self, y, yd):
        return sum(np.asarray(f(y, self.p), float) * v for f, v in zip(self._dA, yd))

    def r_dot(self, y, yd):
        return sum(np.asarray(f(y, self.p), float).ravel() * v for f, v in zip(self._dr, yd))

    def omega_world(self, y, yd):
        return vee(self.A_dot(y, yd) @ self.A(y).T)

    def omega_body(self, y, yd):
        return vee(self.A(y).T @ self.A_dot(y, yd))
