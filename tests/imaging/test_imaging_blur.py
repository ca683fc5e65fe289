"""Motion blur from a boresight trajectory: known kernels from known motions, and the convolution."""

import numpy as np
import pytest

from arssp_hil.imaging.motion_blur import (
    Psf, convolve, displacement_px, psf_from_trajectory, window_spread_px,
)

F_M, PITCH_M = 0.1, 5.5e-6          # the sim profile's camera


def test_displacement_is_focal_length_times_angle_over_pitch():
    dx, dy = displacement_px(np.array([0.0, 1e-4]), np.array([2e-4, 0.0]), F_M, PITCH_M)
    np.testing.assert_allclose(dx, [0.1 * np.tan(2e-4) / 5.5e-6, 0.0])
    np.testing.assert_allclose(dy, [0.0, 0.1 * np.tan(1e-4) / 5.5e-6])
    assert dy[1] == pytest.approx(1.818, abs=1e-3)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_constant_rate_gives_a_uniform_line_kernel(axis):
    # 8 px of image motion in 20 ms: the boresight turns by atan(8 p / f) at a constant rate.
    t = np.arange(0.0, 0.0205, 0.001)
    angle = np.arctan(8 * PITCH_M / F_M) * t / 0.02
    zero = np.zeros_like(t)
    x_rad, y_rad = (zero, angle) if axis == "x" else (angle, zero)   # about camera y moves along x
    dx, dy = displacement_px(x_rad, y_rad, F_M, PITCH_M)
    psf = psf_from_trajectory(t, dx, dy, 0.0, 0.02)
    k = psf.kernel if axis == "x" else psf.kernel.T
    assert psf.kernel.sum() == pytest.approx(1.0)
    line = k[k.sum(axis=1).argmax()]
    assert k.sum() - line.sum() < 1e-12                      # all weight in one row
    expected = np.r_[1 / 16, np.full(7, 1 / 8), 1 / 16]     # box of 8 px, bilinear ends
    np.testing.assert_allclose(line[np.flatnonzero(line > 1e-9)], expected, atol=2e-3)
    assert psf.extent_px == pytest.approx(8.0, abs=0.05)
    assert psf.rms_px == pytest.approx(8 / np.sqrt(12), abs=0.02)


def test_circular_motion_kernel_is_a_ring():
    t = np.linspace(0.0, 0.02, 201)
    r_px = 6.0
    dx, dy = r_px * np.cos(2 * np.pi * t / 0.02), r_px * np.sin(2 * np.pi * t / 0.02)
    psf = psf_from_trajectory(t, dx, dy, 0.0, 0.02)
    rows, cols = np.nonzero(psf.kernel > 1e-9)
    radius = np.hypot(rows - psf.origin[0], cols - psf.origin[1])
    assert radius.min() > r_px - 1.5 and radius.max() < r_px + 1.5
    assert psf.rms_px == pytest.approx(r_px, rel=1e-3)


def test_kernel_is_centred_on_the_mean_position():
    t = np.linspace(0.0, 0.03, 31)
    dx, dy = 40.0 + 300.0 * t**2, -3.0 + 100.0 * t          # offset + accelerating motion
    psf = psf_from_trajectory(t, dx, dy, 0.005, 0.02)
    rows, cols = np.indices(psf.kernel.shape)
    assert np.sum(psf.kernel * (rows - psf.origin[0])) == pytest.approx(0.0, abs=1e-9)
    assert np.sum(psf.kernel * (cols - psf.origin[1])) == pytest.approx(0.0, abs=1e-9)


def test_no_motion_leaves_the_image_unchanged():
    t = np.linspace(0.0, 0.05, 51)
    img = np.random.default_rng(1).random((30, 40))
    psf = psf_from_trajectory(t, np.full_like(t, 2.3), np.full_like(t, -7.0), 0.01, 0.02)
    np.testing.assert_allclose(convolve(img, psf), img, atol=1e-12)


def test_convolution_spreads_a_point_over_the_kernel():
    kernel = np.zeros((3, 5))
    kernel[0, 4], kernel[2, 0], kernel[1, 2] = 0.5, 0.3, 0.2
    img = np.zeros((20, 20))
    img[10, 10] = 1.0
    out = convolve(img, Psf(kernel, origin=(1, 2)))
    assert out[9, 12] == pytest.approx(0.5)     # kernel[0, 4]: displacement (-1, +2)
    assert out[11, 8] == pytest.approx(0.3)     # kernel[2, 0]: displacement (+1, -2)
    assert out[10, 10] == pytest.approx(0.2)
    assert out.sum() == pytest.approx(1.0)


def test_worst_window_is_where_the_motion_is():
    t = np.arange(0.0, 1.0, 0.001)
    dx = np.where((t >= 0.6) & (t < 0.62), 5.0 * np.sin(2 * np.pi * 100 * t), 0.0)
    starts, spread = window_spread_px(t, dx, np.zeros_like(t), 0.02)
    assert starts[-1] == pytest.approx(0.979)      # the last window ending at the last sample
    assert 0.59 <= starts[spread.argmax()] <= 0.61
    assert spread[:500].max() < 1e-9
