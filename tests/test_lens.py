"""Lens distortion: agreement with OpenCV's model, the round trip over the whole image, no
distortion as the identity, the checks, and the image warp (dots land where the model says,
depths are never blended)."""

import cv2
import numpy as np
import pytest
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from cameras.lens import (ImageDistortion, check_distortion, distort_normalized,
                          distortion_maps, undistort_pixels)
from ibvs.camera import PinholeCamera

CAMERA = PinholeCamera(640, 480, 600.0, 600.0, 319.5, 239.5)
BARREL = [-0.2, 0.0, 0.0, 0.0]
FULL = [-0.2, 0.05, 1e-3, -1e-3, 0.01]
LIGHT, DARK = 230, 20


def image_grid(camera: PinholeCamera, step: float = 8.0) -> np.ndarray:
    """Pixels (N, 2) covering the whole image, its outer edges included."""
    u = np.append(np.arange(-0.5, camera.width - 0.5, step), camera.width - 0.5)
    v = np.append(np.arange(-0.5, camera.height - 0.5, step), camera.height - 0.5)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])


@pytest.mark.parametrize("coefficients", [BARREL, FULL, [-0.3, 0, 0, 0], [0.3, 0, 0, 0]])
def test_round_trip_over_the_whole_image_and_opencv_agrees(coefficients):
    uv = image_grid(CAMERA)
    xy = undistort_pixels(uv, CAMERA, coefficients)
    uv_back = CAMERA.normalized_to_pixel(distort_normalized(xy, coefficients))
    assert np.abs(uv_back - uv).max() < 1e-6
    projected, _ = cv2.projectPoints(np.column_stack([xy, np.ones(len(xy))]), np.zeros(3),
                                     np.zeros(3), CAMERA.K, np.asarray(coefficients, float))
    assert np.abs(projected.reshape(-1, 2) - uv_back).max() < 1e-9


def test_round_trip_with_skew():
    # OpenCV's undistortion ignores skew: the pixels must reach it through the camera's K^-1.
    camera = PinholeCamera(640, 480, 600.0, 620.0, 330.0, 230.0, skew=8.0)
    uv = image_grid(camera)
    xy = undistort_pixels(uv, camera, FULL)
    assert np.abs(camera.normalized_to_pixel(distort_normalized(xy, FULL)) - uv).max() < 1e-6


@pytest.mark.parametrize("coefficients", [[], [0.0] * 4, [0.0] * 5])
def test_no_distortion_is_the_identity(coefficients):
    uv = image_grid(CAMERA, step=3.7)
    assert np.array_equal(undistort_pixels(uv, CAMERA, coefficients),
                          CAMERA.pixel_to_normalized(uv))
    xy = CAMERA.pixel_to_normalized(uv)
    assert np.array_equal(distort_normalized(xy, coefficients), xy)
    map_x, map_y = distortion_maps(CAMERA, coefficients)
    assert map_x.shape == map_y.shape == (480, 640) and map_x.dtype == np.float32
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    assert np.abs(map_x - u).max() < 1e-4 and np.abs(map_y - v).max() < 1e-4


def test_check_distortion():
    assert check_distortion([0.1, 0.2, 0.3, 0.4]).tolist() == [
        0.1, 0.2, 0.3, 0.4, 0.0]
    assert check_distortion([]).tolist() == [0.0] * 5
    with pytest.raises(ValueError, match=r"^distortion: must have 0, 4 or 5 .*got 3"):
        check_distortion([0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^distortion: must be finite"):
        check_distortion([0.1, np.nan, 0.0, 0.0])


def test_a_model_that_folds_over_inside_the_image_is_refused_at_build_time_only():
    # k1 = -0.8: r (1 - 0.8 r^2) peaks at r_d = 0.43, short of the corner's 0.67.
    with pytest.raises(ValueError, match="no inverse at pixel"):
        distortion_maps(CAMERA, [-0.8, 0.0, 0.0, 0.0])
    # A measurement never raises: the corner has no inverse, the centre has.
    xy = undistort_pixels([[0.0, 0.0], [319.5, 239.5]], CAMERA, [-0.8, 0.0, 0.0, 0.0])
    assert np.all(np.isnan(xy[0])) and np.allclose(xy[1], 0.0)


def disc_image(center, radius: float = 5.0, samples: int = 8, camera=CAMERA) -> ImageRgba8U:
    """A dark disc centred at the pixel ``center`` on a light background, antialiased by
    ``samples`` x ``samples`` supersampling of each pixel."""
    offsets = (np.arange(samples) + 0.5) / samples - 0.5
    u = (np.arange(camera.width)[:, None] + offsets).ravel()
    v = (np.arange(camera.height)[:, None] + offsets).ravel()
    inside = (u[None, :] - center[0]) ** 2 + (v[:, None] - center[1]) ** 2 <= radius ** 2
    coverage = inside.reshape(camera.height, samples, camera.width, samples).mean(axis=(1, 3))
    image = ImageRgba8U(camera.width, camera.height)
    image.mutable_data[:, :, :3] = np.rint(LIGHT - (LIGHT - DARK) * coverage)[:, :, None]
    image.mutable_data[:, :, 3] = 255
    return image


def dark_centroid(image: ImageRgba8U) -> np.ndarray:
    """The darkness-weighted centroid (u, v) of the image, in pixels."""
    weight = LIGHT - image.data[:, :, 0].astype(float)
    v, u = np.indices(weight.shape)
    return np.array([(weight * u).sum(), (weight * v).sum()]) / weight.sum()


def warp(system: ImageDistortion, image):
    context = system.CreateDefaultContext()
    system.get_input_port().FixValue(context, image)
    return system.get_output_port().Eval(context)


@pytest.mark.slow
def test_color_image_dots_land_where_the_model_puts_them():
    system = ImageDistortion(CAMERA, BARREL, "color")
    m = system.margin
    assert system.ideal_camera.width == CAMERA.width + 2 * m and m > 30
    # The last two are past the pinhole image's corner, in what the barrel lens sees.
    for p in ([319.5, 239.5], [40.0, 35.0], [600.3, 30.7], [45.2, 444.6], [598.0, 447.0],
              [200.0, 120.0], [-20.0, -15.0], [655.0, 490.0]):
        ideal = disc_image(np.add(p, m), camera=system.ideal_camera)
        assert np.linalg.norm(dark_centroid(ideal) - np.add(p, m)) < 0.02  # the measurement
        centroid = dark_centroid(warp(system, ideal))
        seen = CAMERA.normalized_to_pixel(undistort_pixels(centroid, CAMERA, BARREL))[0]
        assert np.linalg.norm(seen - p) < 0.3, (p, seen)


def test_depth_image_is_never_blended():
    system = ImageDistortion(CAMERA, BARREL, "depth")
    m = system.margin
    ideal = ImageDepth32F(system.ideal_camera.width, system.ideal_camera.height)
    ideal.mutable_data[:] = 2.0
    # Rows v 30..89, columns u 20..99 of CAMERA, near a corner.
    ideal.mutable_data[30 + m:90 + m, 20 + m:100 + m] = 1.0
    depth = warp(system, ideal).data[:, :, 0]
    assert set(np.unique(depth)) == {1.0, 2.0}
    map_x, map_y = distortion_maps(CAMERA, BARREL)
    in_patch = (map_x >= 20.5) & (map_x <= 98.5) & (map_y >= 30.5) & (map_y <= 88.5)
    off_patch = (map_x < 18.5) | (map_x > 100.5) | (map_y < 28.5) | (map_y > 90.5)
    assert in_patch.sum() > 2000
    assert np.all(depth[in_patch] == 1.0) and np.all(depth[off_patch] == 2.0)


def test_image_distortion_checks_its_kind_and_input_size():
    with pytest.raises(ValueError, match="kind: must be one of color, depth"):
        ImageDistortion(CAMERA, BARREL, "gray")
    system = ImageDistortion(CAMERA, [], "color")
    with pytest.raises(ValueError, match="input image is 320 x 240"):
        warp(system, ImageRgba8U(320, 240))
