"""Error measures of the studies on analytic fields."""

import numpy as np
import pytest

from symflex.errors import StudyError
from symflex.studies.metrics import (CommonFrame, TimeRule, axis_rule, common_frame_deformation, distance_V,
                                     field_integral, material_points, time_weights)

L, A0, W = 0.8, 0.01, 7.0


def rotz(th):
    c, s = np.cos(th), np.sin(th)
    R = np.zeros(th.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def test_simpson_exact_for_cubics_trapezoid_not():
    t = np.linspace(0.0, 2.0, 11)
    f = t ** 3 - t
    assert time_weights(t, TimeRule.SIMPSON) @ f == pytest.approx(2.0, abs=1e-13)
    assert abs(time_weights(t, TimeRule.TRAPEZOID) @ f - 2.0) > 1e-3


def test_simpson_odd_interval_count_still_converges():
    t = np.linspace(0.0, np.pi, 402)  # 401 intervals: last one by the trapezoid rule
    assert time_weights(t) @ np.sin(t) == pytest.approx(2.0, rel=1e-6)


def test_simpson_rejects_nonuniform_grid():
    with pytest.raises(StudyError):
        time_weights(np.array([0.0, 0.1, 0.3, 0.4]), TimeRule.SIMPSON)


def test_V_of_two_known_fields():
    # f_a - f_b = (0, A0 sin(pi x / L) sin(W t), 0) on t in [0, pi/W]:
    # V = A0 (2 L / pi) (2 / W).
    t = np.linspace(0.0, np.pi / W, 801)
    x, wx = axis_rule(L, 4, 8)
    base = np.zeros((t.size, x.size, 3))
    base[:, :, 0] = x
    fb = base + 0.3
    fa = fb.copy()
    fa[:, :, 1] += A0 * np.sin(np.pi * x / L)[None, :] * np.sin(W * t)[:, None]
    V = distance_V(fa, fb, time_weights(t), wx)
    assert V == pytest.approx(A0 * 2 * L / np.pi * 2 / W, rel=1e-6)
    assert field_integral(fa - fb, time_weights(t), wx) == V
    with pytest.raises(StudyError):
        distance_V(fa, fb[:, :-1], time_weights(t), wx)


def moving_beam(u_fn, t, x):
    """Absolute points of a beam with deformation u(x, t) in a frame rotating and translating."""
    th = 0.7 * t + 0.3 * np.sin(3 * t)
    R0 = np.stack([0.2 * t, -0.1 * t ** 2, np.zeros_like(t)], axis=1)
    eta = np.ones((t.size, 1))
    A = rotz(th)

    def pts(xx):
        Phi = np.zeros((xx.size, 3, 1))
        return material_points(R0, A, xx, Phi, eta)[:, :, :] + np.einsum("tij,tkj->tki", A, u_fn(xx, t))
    return pts(x), pts(np.array([0.0]))[:, 0], pts(np.array([L]))[:, 0]


def test_chord_frame_recovers_deformation_of_moving_beam():
    t = np.linspace(0.0, 1.0, 21)
    x, wx = axis_rule(L, 4, 8)

    def u(xx, tt):
        out = np.zeros((tt.size, xx.size, 3))
        out[:, :, 1] = A0 * np.sin(np.pi * xx / L)[None, :] * np.cos(5 * tt)[:, None]
        return out

    pts, first, last = moving_beam(u, t, x)
    d = common_frame_deformation(pts, x, first, last, CommonFrame.CHORD)
    assert np.max(np.abs(d - u(x, t))) < 1e-14


def test_mean_frame_removes_rigid_rotation_about_the_pin():
    t = np.linspace(0.0, 1.0, 11)
    x, wx = axis_rule(L, 4, 8)

    def tilt(xx, tt):  # a small extra rigid rotation about x = 0 is no deformation
        out = np.zeros((tt.size, xx.size, 3))
        out[:, :, 1] = 0.05 * xx[None, :] * (1 + tt[:, None])
        out[:, :, 0] = (np.sqrt(1 - (0.05 * (1 + tt[:, None])) ** 2) - 1) * xx[None, :]
        return out

    pts, first, last = moving_beam(tilt, t, x)
    d = common_frame_deformation(pts, x, first, last, CommonFrame.PINNED_MEAN, weights=wx)
    assert np.max(np.abs(d)) < 1e-14
    # the chord frame differs only where the end point moves off the chord: here it does not
    d_chord = common_frame_deformation(pts, x, first, last, CommonFrame.CHORD)
    assert np.max(np.abs(d_chord)) < 1e-14


def test_nonplanar_motion_rejected_for_common_frame():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(3, 5, 3))
    with pytest.raises(StudyError, match="plane"):
        common_frame_deformation(pts, np.linspace(0, 1, 5), pts[:, 0], pts[:, -1], CommonFrame.CHORD)


def test_tangent_frame_recovers_a_cantilever_deformation():
    # u_y = a (x/L)^2 cos(3t) has u(0) = u'(0) = 0: in the tangent frame at x = 0 it is the deformation
    t = np.linspace(0.0, 1.0, 11)
    x, wx = axis_rule(L, 4, 8)

    def u(xx, tt):
        out = np.zeros((tt.size, xx.size, 3))
        out[:, :, 1] = A0 * (xx[None, :] / L) ** 2 * np.cos(3 * tt)[:, None]
        return out

    pts, first, last = moving_beam(u, t, x)
    # the tangent at the root is the moving frame's x axis (u'(0) = 0)
    A = rotz(0.7 * t + 0.3 * np.sin(3 * t))   # the frame of moving_beam
    d = common_frame_deformation(pts, x, first, last, CommonFrame.TANGENT, tangent=A[:, :, 0])
    assert np.max(np.abs(d - u(x, t))) < 1e-14
    # the chord frame sees the same shape minus its chord line: not the cantilever deformation
    chord = common_frame_deformation(pts, x, first, last, CommonFrame.CHORD)
    assert np.max(np.abs(chord - u(x, t))) > 0.5 * A0


def test_mean_frame_removes_a_rigid_motion_and_keeps_a_mean_free_shape():
    # w(x) = a cos(2 pi x / L) has zero mean and zero first moment about the centre (Buckens):
    # shifted and tilted rigidly, the mean frame gives back w itself
    t = np.linspace(0.0, 1.0, 11)
    x, wx = axis_rule(L, 4, 8)

    def shape(xx, tt):
        out = np.zeros((tt.size, xx.size, 3))
        out[:, :, 1] = A0 * np.cos(2 * np.pi * xx / L)[None, :] * np.sin(2 * tt)[:, None]
        return out

    pts, first, last = moving_beam(shape, t, x)
    d = common_frame_deformation(pts, x, first, last, CommonFrame.MEAN, weights=wx)
    assert np.max(np.abs(d - shape(x, t))) < 1e-12
    shifted = pts + np.array([0.02, -0.01, 0.0])
    d2 = common_frame_deformation(shifted, x, first, last, CommonFrame.MEAN, weights=wx)
    assert np.max(np.abs(d2 - shape(x, t))) < 1e-12
    # the pinned mean axis about x = 0 does not remove a translation of the whole beam
    d3 = common_frame_deformation(shifted, x, first, last, CommonFrame.PINNED_MEAN, weights=wx)
    assert np.max(np.abs(d3 - shape(x, t))) > 1e-3


def test_frame_origin_at_an_inner_point():
    # a chord between x0 = L/4 and x1 = 3L/4 of a shape vanishing there: the deformation is the shape
    t = np.linspace(0.0, 1.0, 11)
    x, wx = axis_rule(L, 4, 8)
    x0, x1 = L / 4, 3 * L / 4

    def u(xx, tt):
        out = np.zeros((tt.size, xx.size, 3))
        out[:, :, 1] = A0 * np.sin(2 * np.pi * (xx[None, :] - x0) / L) * np.cos(4 * tt)[:, None]
        return out

    pts, _, _ = moving_beam(u, t, x)
    at = moving_beam(u, t, np.array([x0, x1]))[0]
    d = common_frame_deformation(pts, x, at[:, 0], at[:, 1], CommonFrame.CHORD, origin_x=x0)
    assert np.max(np.abs(d - u(x, t))) < 1e-14
