"""The pinhole camera model: validation, K and K^-1, projection, Drake's CameraInfo."""

import numpy as np
import pytest
from pydrake.systems.sensors import CameraInfo

from ibvs.camera import PinholeCamera


def test_pixel_normalized_round_trip_with_skew():
    camera = PinholeCamera(640, 480, 800.0, 780.0, 300.0, 250.0, skew=3.0)
    np.testing.assert_allclose(camera.K @ camera.K_inv, np.eye(3), atol=1e-12)
    xy = np.random.default_rng(0).uniform(-0.3, 0.3, (20, 2))
    uv = camera.normalized_to_pixel(xy)
    homogeneous = camera.K @ np.column_stack([xy, np.ones(20)]).T
    np.testing.assert_allclose(uv, homogeneous[:2].T, atol=1e-9)
    np.testing.assert_allclose(camera.pixel_to_normalized(uv), xy, atol=1e-12)


def test_projection_of_points():
    camera = PinholeCamera(640, 480, 800.0, 800.0, 319.5, 239.5)
    p_CP = np.array([[0.0, 0.0, 2.0], [0.1, -0.2, 1.0]])
    np.testing.assert_allclose(camera.project(p_CP), [[319.5, 239.5], [399.5, 79.5]])
    assert camera.in_image(camera.project(p_CP)).tolist() == [True, True]
    assert camera.in_image([[-0.6, 10.0], [639.5, 479.5]]).tolist() == [False, True]
    with pytest.raises(ValueError, match="behind the camera"):
        camera.project([[0.0, 0.0, -1.0]])


def test_from_fov_and_camera_info():
    camera = PinholeCamera.from_fov(640, 480, 90.0)
    assert camera.fy == pytest.approx(240.0) and camera.cx == 319.5
    info = CameraInfo(640, 480, 810.0, 805.0, 320.0, 241.0)
    from_info = PinholeCamera.from_camera_info(info)
    np.testing.assert_allclose(from_info.K, info.intrinsic_matrix())


@pytest.mark.parametrize("fields, message", [
    (dict(fx=0.0), "^fx: must be > 0"),
    (dict(fy=-1.0), "^fy: must be > 0"),
    (dict(cx=700.0), r"^cx: must lie inside the image, in \[-0.5, 639.5\]"),
    (dict(cy=-3.0), "^cy: must lie inside the image"),
    (dict(width=0), "^width: must be a positive integer"),
    (dict(fx=float("nan")), "^fx: must be a finite number"),
])
def test_invalid_intrinsics_name_the_field(fields, message):
    values = dict(width=640, height=480, fx=800.0, fy=800.0, cx=319.5, cy=239.5) | fields
    with pytest.raises(ValueError, match=message):
        PinholeCamera(**values)
    with pytest.raises(ValueError, match="fov_y_deg"):
        PinholeCamera.from_fov(640, 480, 180.0)
