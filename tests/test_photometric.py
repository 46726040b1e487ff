"""features: photometric: the built-in texture, the exact image of a textured plane, the
luminance interaction matrix against finite differences, the normal-equation solve against
the SVD, closed loops on the free camera and the arm, and bad input."""

import math

import cv2
import numpy as np
import pytest
from scipy.linalg import expm

from cameras.photometric_camera import PhotometricConfig, downsampled, plane_image
from cameras.textures import load_texture, value_noise
from diagrams import load_scenario, run_scenario
from ibvs.camera import PinholeCamera
from ibvs.ibvs_law import IbvsSettings, pseudo_inverse_solve
from ibvs.photometric import PhotometricLaw, gradients, interior, luminance_interaction, \
    normal_solve

PLATE = np.array([[-0.3, -0.225, 0], [0.3, -0.225, 0], [0.3, 0.225, 0], [-0.3, 0.225, 0]])
CAMERA = PinholeCamera(640, 480, 600.0, 600.0, 319.5, 239.5)
FREE_CAMERA = """
features: photometric
target_points: [[-0.3, -0.225, 0], [0.3, -0.225, 0], [0.3, 0.225, 0], [-0.3, 0.225, 0]]
camera: {fx: 600.0, fy: 600.0}
camera_pose_desired: {translation: [0, 0, -0.45]}
camera_pose_initial: {translation: [0.03, -0.02, -0.5], rotation: !Rpy {deg: [4.0, -3.0, 8.0]}}
controller: {gain: 10.0, tolerance: 1.0}
max_time: 20.0
"""


def twist_hat(v):
    w = v[3:]
    return np.array([[0, -w[2], w[1], v[0]], [w[2], 0, -w[0], v[1]], [-w[1], w[0], 0, v[2]],
                     [0, 0, 0, 0]])


def seen_from(X_CT, texture, camera=CAMERA, plate=PLATE):
    return plane_image(texture, (X_CT[:3, :3] @ plate.T).T + X_CT[:3, 3], camera)


def test_the_built_in_texture_is_the_one_the_visp_peer_used():
    # The PGM the ViSP case-K program read (tests/peers/visp/gen_texture.py), md5 from its
    # RESULTS: the same bytes, generated here by numpy.
    import hashlib
    texture = value_noise()
    pgm = b"P5\n256 256\n255\n" + texture.tobytes()
    assert hashlib.md5(pgm).hexdigest() == "1d870d01db501c8414c2d2632b1f65ac"
    assert (texture.min(), texture.max()) == (10, 245)


def test_a_texture_file_loads_and_bad_ones_are_refused(tmp_path):
    smooth = cv2.GaussianBlur(value_noise(), (0, 0), 3)
    cv2.imwrite(str(tmp_path / "smooth.png"), smooth)
    np.testing.assert_array_equal(load_texture("smooth.png", tmp_path), smooth)
    cv2.imwrite(str(tmp_path / "flat.png"), np.full((64, 64), 128, np.uint8))
    cv2.imwrite(str(tmp_path / "tiny.png"), value_noise()[:8, :8])
    for name, message in (("missing.png", "not a file"), ("flat.png", "no texture"),
                          ("tiny.png", "at least 16 x 16")):
        with pytest.raises(ValueError, match=f"texture: .*{message}"):
            load_texture(name, tmp_path)


def test_the_exact_image_maps_the_texture_corners_onto_the_plate_corners():
    # A texture whose corner pixels are marked: each lands at its corner's projection.
    texture = np.zeros((50, 80))
    texture[0, 0], texture[0, -1], texture[-1, -1], texture[-1, 0] = 50, 100, 150, 200
    camera = PinholeCamera(400, 300, 300.0, 300.0, 199.5, 149.5)
    plate = np.array([[-0.2, -0.1, 0], [0.2, -0.1, 0], [0.2, 0.1, 0], [-0.2, 0.1, 0]])
    X_CT = np.eye(4)
    X_CT[:3, 3] = [0.013, -0.007, 0.8]  # corners off the pixel grid: bilinear shares
    image = seen_from(X_CT, texture, camera, plate)
    for corner, value in zip(plate, (50, 100, 150, 200)):
        u, v = camera.normalized_to_pixel((corner[:2] + X_CT[:2, 3]) / 0.8).reshape(-1)
        window = image[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3]
        assert 0.2 * value < window.max() <= value
    assert image[0, 0] == 0.0  # the background


def test_downsampling_averages_blocks_and_shifts_the_principal_point():
    image = np.arange(48.0).reshape(6, 8)
    np.testing.assert_allclose(downsampled(image, 2)[0, 0], np.mean([0, 1, 8, 9]))
    seen = PhotometricConfig(downsample=4).image_camera(CAMERA)
    assert (seen.width, seen.height, seen.fx) == (160, 120, 150.0)
    # pixels 0..3 average to the block 0, centred at u = 1.5: (1.5 - cx) / fx stays x
    assert math.isclose((0 - seen.cx) / seen.fx, (1.5 - CAMERA.cx) / CAMERA.fx)


def test_the_derivative_filter_is_exact_on_a_slow_ramp_and_a_quadratic():
    v, u = np.mgrid[0:40, 0:50].astype(float)
    du, dv = gradients(0.3 * u * u - 2.0 * v + 0.01 * u * v, 3)
    u0, v0 = u[3:-3, 3:-3], v[3:-3, 3:-3]
    np.testing.assert_allclose(du, 0.6 * u0 + 0.01 * v0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dv, -2.0 + 0.01 * u0, rtol=1e-12, atol=1e-12)


def test_the_interaction_matrix_predicts_the_image_change_of_each_camera_motion():
    # A smooth texture on a fronto-parallel plate at the constant depth: L_I dv is the
    # image's change for each twist component. The exact image interpolates the texture
    # bilinearly (kinks at its texels): the differences step over a few texels (3e-3 m or rad).
    texture = cv2.GaussianBlur(value_noise().astype(float), (0, 0), 8)
    X_CT = np.eye(4)
    X_CT[2, 3] = 0.45
    border = 5
    rows, columns = np.mgrid[border:CAMERA.height - border, border:CAMERA.width - border]
    x = ((columns - CAMERA.cx) / CAMERA.fx).ravel()
    y = ((rows - CAMERA.cy) / CAMERA.fy).ravel()
    L = luminance_interaction(seen_from(X_CT, texture), x, y, CAMERA.fx, CAMERA.fy, 0.45,
                              border)
    h = 3e-3
    for i in range(6):
        v = np.zeros(6)
        v[i] = h
        change = (interior(seen_from(expm(-twist_hat(v)) @ X_CT, texture), border)
                  - interior(seen_from(expm(twist_hat(v)) @ X_CT, texture), border)
                  ).ravel() / (2 * h)
        assert np.linalg.norm(change - L[:, i]) < 0.02 * np.linalg.norm(change), i


def test_the_normal_equations_give_the_svd_pseudo_inverse():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(500, 6)) * [1, 3, 10, 30, 100, 300]
    b = rng.normal(size=500)
    for damping in (0.0, 30.0):
        direction, sigma, rank = normal_solve(A.T @ A, A.T @ b, 1e-9, damping)
        expected, expected_sigma, expected_rank = pseudo_inverse_solve(A, b, 1e-9, damping)
        np.testing.assert_allclose(direction, expected, rtol=1e-9)
        np.testing.assert_allclose(sigma, expected_sigma, rtol=1e-9)
        assert rank == expected_rank == 6
    rank_5 = A.copy()
    rank_5[:, 5] = rank_5[:, 4]
    direction, _, rank = normal_solve(rank_5.T @ rank_5, rank_5.T @ b, 1e-6)
    np.testing.assert_allclose(direction, np.linalg.pinv(rank_5, rcond=1e-6) @ b, rtol=1e-8)
    assert rank == 5
    H, g = A.T @ A, A.T @ b
    lm, _, _ = normal_solve(H, g, 1e-9, mu=0.01)
    np.testing.assert_allclose((H + 0.01 * np.diag(np.diag(H))) @ lm, g, rtol=1e-9)


def test_the_law_is_still_at_the_desired_image_and_reports_no_image_as_not_enough():
    image = seen_from(np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.45], [0, 0, 0, 1]]),
                      value_noise().astype(float))
    law = PhotometricLaw(IbvsSettings(gain=2.0), PLATE[:, :2].ravel() / 0.45,
                         np.full(4, 0.45), image, (600.0, 600.0, 319.5, 239.5), 5)
    step = law.step(image.ravel(), np.ones(1), np.ones(1, bool))
    assert step.status == "ok" and np.all(step.twist == 0) and law.error_size == 630 * 470
    assert law.step(image.ravel(), np.ones(1), np.zeros(1, bool)).status == \
        "not_enough_features"
    noisy = image.ravel().copy()
    noisy[240 * 640 + 320] = np.nan  # a pixel servoed on
    assert law.step(noisy, np.ones(1)).status == "invalid_depth"


@pytest.mark.parametrize("interaction", ["current", "mean"])
def test_the_free_camera_converges_on_the_image(interaction):
    result = run_scenario(load_scenario("free-camera", {"controller.interaction": interaction},
                                        FREE_CAMERA))
    metrics = result.metrics
    assert metrics["status"] == "converged"
    assert metrics["final_error_norm"] < 1.0 and metrics["final_error_px"] is None
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 0.01
    assert result.series["error_norm"][0] > 5000  # it started far in grey levels


def test_visp_photometric_builtin_converges():
    # ViSP's photometricVisualServoing geometry with its desired L and LM law (constant mu).
    metrics = run_scenario("visp-photometric").metrics
    assert metrics["status"] == "converged" and metrics["final_error_norm"] < 1.0
    assert metrics["final_position_error_m"] < 2e-4
    assert metrics["final_rotation_error_deg"] < 0.01


# The main job's arm and camera (640 x 480, f 600 px, downsampled 4 times) 6 degrees about the
# optical axis from the goal, before a 0.6 x 0.45 m textured plate.
ARM = """
features: photometric
target_points: [[-0.3, -0.225, 0], [0.3, -0.225, 0], [0.3, 0.225, 0], [-0.3, 0.225, 0]]
q0_deg: [4.2, -79.1, 67.9, -78.8, -90.0, 100.3]
controller: {gain: 10.0, tolerance: 1.0}
max_time: 6.0
"""


def test_the_arm_converges_on_the_image():
    result = run_scenario(load_scenario("eye-in-hand", {"camera.kind": "synthetic"}, ARM))
    metrics = result.metrics
    assert metrics["status"] == "converged"
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 0.01


def test_a_blur_widens_the_convergence_domain():
    # The arm 2.9 cm and 4.6 deg from the goal: without a blur no setting converged (gain 2
    # or 10, current or mean L, downsampled 1, 2 or 4 times; measured once, 10 s each); with a
    # Gaussian blur of 4 downsampled pixels on both images it converges.
    metrics = run_scenario(load_scenario("eye-in-hand", {
        "camera.kind": "synthetic", "q0_deg": [6.0, -81.0, 70.0, -78.0, -88.0, 100.0],
        "photometric.blur_px": 4.0}, ARM)).metrics
    assert metrics["status"] == "converged"
    assert metrics["final_position_error_m"] < 1e-4
    assert metrics["final_rotation_error_deg"] < 0.01


@pytest.mark.slow
def test_the_arm_converges_on_the_rendered_image():
    # The rendered image (8 bits, the renderer's texture filtering and light) is compared
    # with the desired one rendered alike: a floor of some 30 grey levels of |e| (0.2 per
    # pixel) remains, so the run stops at 100.
    metrics = run_scenario(load_scenario("eye-in-hand", {"controller.tolerance": 100.0},
                                         ARM)).metrics
    assert metrics["status"] == "converged" and metrics["camera_kind"] == "rendered"
    assert metrics["final_position_error_m"] < 2e-3
    assert metrics["final_rotation_error_deg"] < 0.2
    assert metrics["frames_rendered"] == metrics["iterations"] + 1


@pytest.mark.slow
def test_visp_photometric_converges_on_the_rendered_camera():
    metrics = run_scenario(load_scenario("visp-photometric", {
        "camera.kind": "rendered", "photometric.rendered_tolerance": 50.0})).metrics
    assert metrics["status"] == "converged"
    assert metrics["final_position_error_m"] < 5e-4
    assert metrics["final_rotation_error_deg"] < 0.03


@pytest.mark.parametrize("camera, given, stop", [
    ("synthetic", {}, 1.0),  # the built-in's controller.tolerance
    ("rendered", {}, 0.4 * (300 * 220) ** 0.5),  # above the floor, as ViSP's |e|^2 <= 10^4
    ("rendered", {"controller.tolerance": 200.0}, 200.0),
    ("rendered", {"photometric.rendered_tolerance": 50.0}, 50.0)])
def test_the_photometric_stop_on_each_camera_is_above_its_floor(camera, given, stop):
    """visp-photometric stops at |e| < 1 on the exact image; the rendered one, whose floor is
    some 0.2 grey levels per pixel, at twice that over its 300 x 220 pixels servoed on (the
    image less its border of 10) unless told otherwise."""
    resolved = load_scenario("visp-photometric", {"camera.kind": camera, **given}).resolve()
    assert resolved.convergence.tolerance == pytest.approx(stop, rel=1e-12)


@pytest.mark.parametrize("change, message", [
    ({"camera.distortion": [0.1, 0, 0, 0, 0]}, "features: photometric needs camera.distortion"),
    ({"camera.latency": 0.04}, "features: photometric needs camera.latency 0"),
    ({"extractor.depth_source": "estimated"}, "features: photometric needs extractor.depth"),
    ({"desired_features_px": [[1, 1], [2, 1], [2, 2], [1, 2]]},
     "features: photometric needs desired_features_px empty"),
    ({"controller.law": "pbvs"}, "features: photometric needs controller.law ibvs"),
    ({"controller.smooth_start": 2.0}, "features: photometric needs controller.smooth_start"),
    ({"target_points": [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0]]}, "target_points: .*4 corners"),
    ({"target_points": [[0, 0, 0], [0.1, 0, 0], [0.12, 0.1, 0], [0, 0.1, 0]]},
     "target_points: .*right angles"),
    ({"photometric.texture": "nowhere.png"}, "photometric.texture: .*not a file"),
    ({"photometric.downsample": 7}, "photometric.downsample: must divide"),
    ({"photometric.downsample": 0}, "photometric.downsample: must be a whole number"),
    ({"photometric.border": 2}, "photometric.border: must be a whole number >= 3"),
    ({"photometric.mu": -1.0}, "photometric.mu: must be"),
    ({"photometric.rendered_tolerance": -1.0}, "photometric.rendered_tolerance: must be"),
    ({"photometric.blur_px": -2.0}, "photometric.blur_px: must be"),
    ({"photometric.blur_px": 1.0e6}, r"photometric.blur_px: must be at most \d+ px \(the "
     r"downsampled image's shorter side\)"),
    ({"camera.width": 64, "camera.height": 48, "camera.fx": 60.0, "camera.fy": 60.0,
      "camera.cx": 31.5, "camera.cy": 23.5}, "photometric.downsample: leaves an image too small"),
])
def test_bad_photometric_input_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        load_scenario("free-camera", change, FREE_CAMERA).validate()


def test_the_tolerance_is_in_grey_levels():
    scenario = load_scenario("free-camera", {"controller.tolerance": 250.0}, FREE_CAMERA)
    assert scenario.resolve().convergence.tolerance == 250.0


def test_a_plate_that_leaves_the_view_ends_the_run_with_a_status():
    # Started with most of the plate out of view and a gain that throws the camera: the
    # background fills the image; the run ends on its rules, every record finite.
    result = run_scenario(load_scenario("free-camera", {
        "camera_pose_initial.translation": [0.45, 0.3, -0.6], "controller.gain": 30.0,
        "max_time": 3.0}, FREE_CAMERA))
    assert result.metrics["status"] in ("max_time", "stalled", "diverged")
    assert np.all(np.isfinite(result.series["error_norm"]))
    assert result.metrics["final_position_error_m"] > 0.05


def test_the_rendered_board_is_the_exact_image_of_a_tilted_rectangle_off_the_origin():
    # A rectangle turned and tilted, away from its frame's origin (the board's frame must
    # follow the points, unmirrored): the renderer's image and the exact one agree.
    from cameras.config import CameraConfig
    from cameras.photometric_camera import rendered_image
    from pydrake.math import RigidTransform, RollPitchYaw

    X = RigidTransform(RollPitchYaw(0.3, -0.2, 0.7), [0.1, -0.05, 0.3])
    points = X.multiply(PLATE.T).T
    X_TC = X @ RigidTransform(RollPitchYaw(0.05, 0.1, -0.2), [0.02, 0.01, -0.5])
    config = CameraConfig(kind="rendered", fx=600.0, fy=600.0)
    texture = value_noise().astype(float)
    rendered = rendered_image(config, texture, points, X_TC)
    exact = plane_image(texture, X_TC.inverse().multiply(points.T).T, config.model())
    inside = exact > 0
    assert inside.mean() > 0.8
    correlation = np.corrcoef(rendered[inside], exact[inside])[0, 1]
    assert correlation > 0.97, correlation
    assert abs(rendered[inside].mean() - exact[inside].mean()) < 8
