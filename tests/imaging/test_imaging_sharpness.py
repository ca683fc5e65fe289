"""Edge strength on synthetic images: scale, thresholds, monotonic fall with blur, normalization."""

import numpy as np
import pytest

from arssp_hil.imaging.motion_blur import Psf, convolve, psf_from_trajectory
from arssp_hil.imaging.sharpness import edge_strength, normalize_max, otsu_threshold, sobel_magnitude


def disc_image(size=192, n=40, seed=3):
    """Overlapping flat discs of random grey levels: edges in every direction, like a scene."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size]
    img = np.full((size, size), 0.5)
    for _ in range(n):
        cx, cy, r = rng.uniform(0, size, 2).tolist() + [rng.uniform(5, 35)]
        img[(xx - cx) ** 2 + (yy - cy) ** 2 < r * r] = rng.random()
    return img


def gaussian_blur(img, sigma_px):
    half = int(np.ceil(4 * sigma_px))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_px) ** 2)
    k /= k.sum()
    return convolve(img, Psf(np.outer(k, k), (half, half)))


def linear_motion_blur(img, length_px, angle_deg):
    t = np.linspace(0.0, 0.02, 21)
    a = np.deg2rad(angle_deg)
    s = length_px * t / 0.02
    return convolve(img, psf_from_trajectory(t, s * np.cos(a), s * np.sin(a), 0.0, 0.02))


def test_sobel_is_scaled_to_luminance_per_pixel():
    ramp = np.tile(np.arange(20) * 0.01, (10, 1))
    g = sobel_magnitude(ramp)
    assert g.shape == (8, 18)
    np.testing.assert_allclose(g, 0.01, rtol=1e-12)
    np.testing.assert_allclose(sobel_magnitude(ramp.T), 0.01, rtol=1e-12)


def test_step_edge_strength_is_half_its_contrast():
    img = np.zeros((40, 40))
    img[:, 20:] = 0.6
    e = edge_strength(img)
    assert e.value == pytest.approx(0.3)
    assert 0.0 <= e.threshold < 0.3
    assert e.edge_fraction == pytest.approx(2 / 38)


def test_flat_image_has_no_edges():
    e = edge_strength(np.full((16, 16), 0.4))
    assert (e.value, e.edge_fraction) == (0.0, 0.0)


def test_given_threshold_selects_edge_points():
    img = np.zeros((40, 40))
    img[:, 10:] = 0.2          # G = 0.1 across this edge
    img[:, 30:] = 1.0          # G = 0.4 across this one
    assert edge_strength(img, threshold=0.05).value == pytest.approx(0.25)
    assert edge_strength(img, threshold=0.2).value == pytest.approx(0.4)
    assert edge_strength(img, threshold=0.5).value == 0.0


def test_otsu_splits_two_populations():
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.normal(0.1, 0.02, 5000), rng.normal(0.6, 0.05, 500)])
    assert 0.2 < otsu_threshold(values) < 0.5


@pytest.mark.parametrize("threshold", [None, 0.02])
def test_edge_strength_falls_with_gaussian_blur_width(threshold):
    img = disc_image()
    values = [edge_strength(img, threshold).value]
    values += [edge_strength(gaussian_blur(img, s), threshold).value for s in (0.5, 1, 1.5, 2, 3, 4)]
    assert np.all(np.diff(values) < 0), values


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 90.0])
def test_edge_strength_falls_with_motion_blur_length(angle_deg):
    img = disc_image()
    values = [edge_strength(linear_motion_blur(img, n, angle_deg)).value for n in (0, 1, 2, 3, 4, 6, 8, 12)]
    assert np.all(np.diff(values) < 0), values


def test_normalization_divides_by_the_largest():
    np.testing.assert_allclose(normalize_max([0.1, 0.4, 0.2]), [0.25, 1.0, 0.5])
    np.testing.assert_array_equal(normalize_max([0.0, 0.0]), [0.0, 0.0])
