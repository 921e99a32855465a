r"""Error measures between two solutions of one flexible body.

Heckmann (2010) compares two solutions ``a`` and ``b`` of a flexible body by

.. math::

    V = \int_{t_0}^{t_1}\!\int_0^L \lVert f_a(x,t) - f_b(x,t)\rVert\,dx\,dt ,

where :math:`f` is either the absolute position of the material point
:math:`r(x,t) = r_R + A\,(c(x) + \Phi(x)\eta)` (frame-independent), or its
deformation measured in one *common* frame built from the absolute positions
alone (the chord through the body's two joints, or a mean axis about a pin), so
that both solutions are measured in the same frame and not each in its own
floating frame. The integral in :math:`x` is a composite Gauss rule, the one in
:math:`t` a composite trapezoid or Simpson rule on the common output grid; the
study checks both by refinement (:func:`quadrature_check`).

The relative error of a solution against a reference is
:math:`V / \int\!\int \lVert u_{ref}\rVert\,dx\,dt`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from symflex.errors import StudyError
from symflex.flex.analytic import gauss_panels


class TimeRule(enum.Enum):
    """Quadrature rule in time on the output grid."""

    TRAPEZOID = "trapezoid"
    SIMPSON = "simpson"


class CommonFrame(enum.Enum):
    """How the common frame of a body is built from its absolute points.

    The origin is the point at the frame's axis position :math:`x_0` (a joint's
    point), except for ``MEAN``.
    """

    CHORD = "chord"              # x axis through the point at x_1 (a body on a loop: its two joints)
    PINNED_MEAN = "pinned-mean"  # x axis the mass-weighted best fit line through the origin (a pinned root)
    TANGENT = "tangent"          # x axis the tangent of the axis at the origin (a clamped root)
    MEAN = "mean"                # origin and x axis the mass-weighted best fit line (Buckens: a free body)


def axis_rule(length: float, panels: int = 4, points: int = 8) -> tuple[np.ndarray, np.ndarray]:
    r"""Composite Gauss-Legendre nodes and weights on :math:`[0, L]` (see :func:`gauss_panels`)."""
    return gauss_panels(length, panels, points)


def time_weights(t: np.ndarray, rule: TimeRule = TimeRule.SIMPSON) -> np.ndarray:
    r"""Weights :math:`w_k` with :math:`\int f\,dt \approx \sum_k w_k f(t_k)`.

    Trapezoid: :math:`w = \tfrac12(\Delta t_{k-1} + \Delta t_k)`. Simpson (composite,
    on pairs of intervals of a uniform grid; an even number of intervals is
    required, otherwise the last interval gets the trapezoid rule):
    :math:`\tfrac{h}{3}(1, 4, 2, 4, \dots, 4, 1)`.
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise StudyError("time grid must be strictly increasing with 2 or more points", item="t")
    dt = np.diff(t)
    if rule is TimeRule.TRAPEZOID or t.size < 3:
        w = np.zeros_like(t)
        w[:-1] += 0.5 * dt
        w[1:] += 0.5 * dt
        return w
    if not np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
        raise StudyError("Simpson's rule needs a uniform time grid", item="t",
                         fix="use TimeRule.TRAPEZOID or a uniform output grid")
    n_int = t.size - 1
    even = n_int - (n_int % 2)
    h = dt[0]
    w = np.zeros_like(t)
    w[0:even + 1:2] += 2.0 * h / 3.0
    w[1:even:2] += 4.0 * h / 3.0
    w[0] -= h / 3.0
    w[even] -= h / 3.0
    if even < n_int:  # one interval left over
        w[even] += 0.5 * h
        w[even + 1] += 0.5 * h
    return w


def body_positions(x: np.ndarray) -> np.ndarray:
    """Undeformed body-frame positions :math:`c` of samples: ``(N,)`` axis positions of a beam become
    :math:`c = (x, 0, 0)`; ``(N, 3)`` positions (an FE body's nodes) are returned as they are."""
    x = np.asarray(x, float)
    if x.ndim == 2:
        return x
    c = np.zeros((np.size(x), 3))
    c[:, 0] = np.reshape(x, -1)
    return c


def material_points(R: np.ndarray, A: np.ndarray, x: np.ndarray, Phi: np.ndarray, eta: np.ndarray) -> np.ndarray:
    r"""Absolute positions :math:`r = r_R + A\,(c + \Phi\eta)`, array (n_t, N, 3).

    Parameters
    ----------
    R : (n_t, 3) frame origins; A : (n_t, 3, 3) frame rotations;
    x : (N,) axis positions, or (N, 3) undeformed positions :math:`c` (:func:`body_positions`);
    Phi : (N, 3, n) shapes there; eta : (n_t, n).
    """
    c = body_positions(x)
    local = c[None, :, :] + np.einsum("kin,tn->tki", Phi, eta)
    return R[:, None, :] + np.einsum("tij,tkj->tki", A, local)


def _is_planar(points: np.ndarray) -> bool:
    """Whether the points (any shape (..., 3)) lie in one plane."""
    spread = points.reshape(-1, 3) - points.reshape(-1, 3).mean(axis=0)
    s = np.linalg.svd(spread, compute_uv=False)
    return bool(s[-1] <= 1e-9 * max(s[0], 1e-300))


def _best_fit_deformation(rel: np.ndarray, xi: np.ndarray, weights: np.ndarray) -> np.ndarray:
    r"""Deformation in the best-fit frame of a body that does not move in a plane (an FE space frame).

    The rotation :math:`Q(t)` about the origin minimises :math:`\sum_k w_k \lVert p_k - Q\,\xi_k\rVert^2`
    (the Buckens condition of the rotation, as the planar ``PINNED_MEAN`` and ``MEAN`` frames): with
    :math:`H = \sum_k w_k\,p_k \xi_k^T = U S V^T`, :math:`Q = U\,\mathrm{diag}(1, 1, \det U V^T)\,V^T`
    (Kabsch); then :math:`d = Q^T p - \xi`.
    """
    if weights is None:
        raise StudyError("the mean frame needs quadrature weights", item="weights")
    H = np.einsum("k,tki,kj->tij", weights, rel, xi)
    U, _, Vt = np.linalg.svd(H)
    D = np.ones((H.shape[0], 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    Q = np.einsum("tij,tj,tjk->tik", U, D, Vt)
    return np.einsum("tji,tkj->tki", Q, rel) - xi[None, :, :]


def _plane_normal(points: np.ndarray) -> np.ndarray:
    """Unit normal of the plane the points move in (global z for planar motion in x-y)."""
    spread = points.reshape(-1, 3) - points.reshape(-1, 3).mean(axis=0)
    _, s, vt = np.linalg.svd(spread, full_matrices=False)
    if s[-1] > 1e-9 * max(s[0], 1e-300):
        raise StudyError("the body does not move in a plane; a common frame needs planar motion",
                         item="common frame", fix="compare absolute positions only")
    n = vt[-1]
    return n if n[2] >= 0 else -n


def common_frame_deformation(points: np.ndarray, x: np.ndarray, first: np.ndarray, last: np.ndarray,
                             frame: CommonFrame, weights: np.ndarray | None = None,
                             normal: np.ndarray | None = None, origin_x=0.0,
                             tangent: np.ndarray | None = None, second_x=None) -> np.ndarray:
    r"""Deformation of sampled points in one frame built from absolute positions.

    .. math:: d(x,t) = E(t)^T\,(r(x,t) - o(t)) - (c(x) - c_o)

    with :math:`c` the undeformed body-frame positions (a beam: :math:`c = (x, 0, 0)`, an FE body: its
    nodes), :math:`E = [e_1, e_2, e_3]` the image of the body axes, :math:`e_3` the plane normal and

    * ``CHORD``: :math:`o = r(x_0)`, :math:`e_1` along :math:`r(x_1) - r(x_0)` turned back by the
      undeformed chord's angle :math:`\beta` to the body's x axis (a beam: :math:`\beta = 0`);
    * ``PINNED_MEAN``: :math:`o = r(x_0)`, :math:`E` the rotation about :math:`o` that minimises
      :math:`\int \lVert d\rVert^2 dm` (the Buckens condition for the rotation about a pin; in the plane
      :math:`\tan\theta = \sum w\,(\xi_x p_b - \xi_y p_a) / \sum w\,(\xi_x p_a + \xi_y p_b)`,
      :math:`\xi = c - c_o`, :math:`p = r - o`, :math:`a, b` fixed in-plane axes);
    * ``TANGENT``: :math:`o = r(x_0)`, :math:`e_1` along the given tangent of the axis there;
    * ``MEAN``: :math:`o` the weighted mean of the points, :math:`c_o` that of
      :math:`c`, :math:`E` as for ``PINNED_MEAN`` about :math:`o` (Buckens'
      mean axis: :math:`\int d\,dm = 0` and no mean rotation).

    Parameters
    ----------
    points : (n_t, N, 3) absolute positions at ``x``
    x : (N,) axis positions, or (N, 3) undeformed body-frame positions
    first, last : (n_t, 3) absolute positions of the points at :math:`x_0` and :math:`x_1`
    weights : (N,) quadrature weights (``PINNED_MEAN``, ``MEAN``)
    origin_x : float or (3,)
        :math:`x_0` (or :math:`c_o`), the undeformed position of ``first``.
    tangent : (n_t, 3), optional
        Absolute image of the body's x axis at :math:`x_0` (``TANGENT``).
    second_x : float or (3,), optional
        The undeformed position of ``last`` (``CHORD``; default on the body's x axis).
    """
    c = body_positions(x)
    c_o = _position(origin_x)
    if frame is CommonFrame.MEAN:
        if weights is None:
            raise StudyError("the mean frame needs quadrature weights", item="weights")
        w = weights / weights.sum()
        first = np.einsum("k,tki->ti", w, points)
        c_o = w @ c
    rel = points - first[:, None, :]
    xi = c - c_o
    if normal is None and frame in (CommonFrame.PINNED_MEAN, CommonFrame.MEAN) and not _is_planar(
            np.concatenate([points, first[:, None], last[:, None]], axis=1)):
        return _best_fit_deformation(rel, xi, weights)
    normal = _plane_normal(np.concatenate([points, first[:, None], last[:, None]], axis=1)) \
        if normal is None else np.asarray(normal, float)
    if frame is CommonFrame.CHORD:
        chord = last - first
        d0 = (_position(second_x) - c_o) if second_x is not None else np.array([1.0, 0.0, 0.0])
        beta = np.arctan2(d0[1], d0[0])     # the undeformed chord's angle to the body's x axis
        e1 = np.cos(beta) * chord - np.sin(beta) * np.cross(normal[None, :], chord)
    elif frame is CommonFrame.TANGENT:
        if tangent is None:
            raise StudyError("the tangent frame needs the tangent at its origin", item="tangent")
        e1 = np.asarray(tangent, float)
    elif frame in (CommonFrame.PINNED_MEAN, CommonFrame.MEAN):
        if weights is None:
            raise StudyError("the mean frame needs quadrature weights", item="weights")
        # in-plane basis fixed in space: any direction perpendicular to the normal
        a = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(normal, a)
        pa, pb = rel @ a, rel @ b                                # (n_t, N)
        theta = np.arctan2((weights * (xi[:, 0] * pb - xi[:, 1] * pa)).sum(axis=1),
                           (weights * (xi[:, 0] * pa + xi[:, 1] * pb)).sum(axis=1))
        e1 = np.cos(theta)[:, None] * a + np.sin(theta)[:, None] * b
    else:  # pragma: no cover - enum exhausted
        raise StudyError(f"unknown common frame {frame!r}", item="frame")
    e1 = e1 - (e1 @ normal)[:, None] * normal
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(normal[None, :], e1)
    E = np.stack([e1, e2, np.broadcast_to(normal, e1.shape)], axis=2)   # columns e1 e2 e3
    return np.einsum("tij,tki->tkj", E, rel) - xi[None, :, :]


def _position(x) -> np.ndarray:
    """An axis position (float) as the body-frame point (x, 0, 0), or a point (3,) as it is."""
    return np.array([float(x), 0.0, 0.0]) if np.ndim(x) == 0 else np.asarray(x, float).reshape(3)


def field_integral(values: np.ndarray, wt: np.ndarray, wx: np.ndarray) -> float:
    r""":math:`\int\int \lVert f\rVert\,dx\,dt \approx \sum_k\sum_i w_{t,k} w_{x,i}\lVert f_{ki}\rVert`."""
    return float(wt @ np.linalg.norm(values, axis=2) @ wx)


def distance_V(fa: np.ndarray, fb: np.ndarray, wt: np.ndarray, wx: np.ndarray) -> float:
    r"""Heckmann's (2010) :math:`V = \int\int \lVert f_a - f_b\rVert\,dx\,dt` by the given weights."""
    if fa.shape != fb.shape:
        raise StudyError(f"fields of shapes {fa.shape} and {fb.shape} cannot be compared",
                         item="V", fix="sample both solutions on the same grids")
    return field_integral(fa - fb, wt, wx)


@dataclass(frozen=True)
class QuadratureCheck:
    """V of one pair by the base rule and by refined rules (relative changes)."""

    V: float
    rel_change_time: float     # Simpson vs trapezoid on the same grid
    rel_change_half: float     # base rule on every second time point vs all points
    rel_change_axis: float     # axis panels doubled


def quadrature_check(field_fn, t: np.ndarray, length: float, panels: int = 4, points: int = 8,
                     samples: tuple[np.ndarray, np.ndarray] | None = None) -> QuadratureCheck:
    """Convergence of V in t and x for one pair.

    ``field_fn(x) -> (fa, fb)`` evaluates both solutions at axis points ``x``
    on the grid ``t``. With ``samples`` (fixed points and weights: an FE body's
    nodes, which no finer rule refines) ``field_fn`` gets those points and the
    axis change is NaN.
    """
    x, wx = axis_rule(length, panels, points) if samples is None else samples
    fa, fb = field_fn(x)
    base = distance_V(fa, fb, time_weights(t, TimeRule.SIMPSON), wx)
    trap = distance_V(fa, fb, time_weights(t, TimeRule.TRAPEZOID), wx)
    half = distance_V(fa[::2], fb[::2], time_weights(t[::2], TimeRule.SIMPSON), wx)
    scale = max(abs(base), 1e-300)
    if samples is not None:
        return QuadratureCheck(base, abs(trap - base) / scale, abs(half - base) / scale, float("nan"))
    x2, wx2 = axis_rule(length, 2 * panels, points)
    ga, gb = field_fn(x2)
    fine = distance_V(ga, gb, time_weights(t, TimeRule.SIMPSON), wx2)
    return QuadratureCheck(base, abs(trap - base) / scale, abs(half - base) / scale, abs(fine - base) / scale)
