"""FeatureExtractor on drawn images (no rendering): correspondence, faults, depth, settings."""

import cv2
import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from conftest import ExtractorFrames
from ibvs.camera import PinholeCamera
from cameras.dot_detection import PointStatus
from cameras.feature_extractor import ExtractorSettings, ExtractorStatus, FeatureExtractor
from ibvs.interaction import interaction_matrix

CAMERA = PinholeCamera(640, 480, 600.0, 600.0, 319.5, 239.5)
SQUARE_PX = np.array([[239.5, 159.5], [399.5, 159.5], [399.5, 319.5], [239.5, 319.5]])
RADII = np.array([18.0, 12.0, 12.0, 12.0])  # dot 0 is the marker
PERIOD = 1.0 / 30.0


def draw(px, radii=RADII, size=(640, 480), background=255):
    """A white RGBA image with black discs at sub-pixel centres ``px`` (no anti-aliasing)."""
    w, h = size
    rgb = np.full((h, w, 3), background, np.uint8)
    for (u, v), r in zip(px, radii):
        cv2.circle(rgb, (int(round(u * 256)), int(round(v * 256))), int(round(r * 256)),
                   (0, 0, 0), -1, cv2.LINE_8, shift=8)
    return to_image(rgb)


def to_image(rgb):
    h, w = rgb.shape[:2]
    image = ImageRgba8U(w, h)
    image.mutable_data[:, :, :3] = rgb
    image.mutable_data[:, :, 3] = 255
    return image


def rotate(px, angle_deg, centre=(319.5, 239.5)):
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    d = np.asarray(px) - centre
    return np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]]) + centre


class Runner(ExtractorFrames):
    """A dot extractor; ``frame(image)`` runs one periodic update."""

    def __init__(self, reference_px=SQUARE_PX, radii=RADII, **settings):
        settings.setdefault("depth_source", "constant")
        super().__init__(FeatureExtractor(
            CAMERA, CAMERA.pixel_to_normalized(reference_px).reshape(-1), PERIOD,
            ExtractorSettings(**settings), (radii / radii.min()) ** 2))

    def frame(self, image, depth=None, estimate=None):
        images = {"color_image": image, "depth_image": depth, "depth_estimate": estimate}
        return super().frame({name: value for name, value in images.items()
                              if value is not None})

    @property
    def visible(self):
        return self.out("visible").astype(bool).tolist()


def test_before_the_first_frame_nothing_is_visible():
    run = Runner()
    assert run.status == ExtractorStatus.NO_IMAGE
    assert run.visible == [False] * 4
    assert run.system.stats(run.context)["frames_rendered"] == 0


def test_outputs_of_a_clean_frame():
    px = SQUARE_PX + [[3.3, -2.7]]
    run = Runner().frame(draw(px))
    assert run.status == ExtractorStatus.OK
    assert run.visible == [True] * 4
    assert np.abs(run.px - px).max() < 0.15
    s = run.out("features")
    np.testing.assert_allclose(s, CAMERA.pixel_to_normalized(run.px).reshape(-1))
    np.testing.assert_allclose(run.out("depths"), 0.75)
    np.testing.assert_allclose(run.out("interaction_matrix").reshape(8, 6),
                               interaction_matrix(s, np.full(4, 0.75)))
    assert run.out("point_status").tolist() == [PointStatus.TRACKED] * 4
    assert run.system.stats(run.context)["frames_rendered"] == 1


@pytest.mark.parametrize("angle", [170.0, -170.0, 180.0, 95.0])
def test_initial_correspondence_survives_a_large_rotation(angle):
    px = rotate(SQUARE_PX, angle)
    run = Runner().frame(draw(px))
    assert run.status == ExtractorStatus.OK
    np.testing.assert_allclose(run.px, px, atol=0.15)


def test_tracking_follows_a_rotation_to_170_degrees():
    run = Runner()
    for angle in np.arange(0.0, 171.0, 10.0):
        px = rotate(SQUARE_PX * 0.9 + [32, 24], angle)
        run.frame(draw(px))
        assert run.status == ExtractorStatus.OK, angle
        np.testing.assert_allclose(run.px, px, atol=0.15)


def test_without_the_marker_a_half_turn_is_ambiguous():
    """The marker is what makes the 170 degree case work: with equal dots the nearest
    rotation (-10 degrees) wins, a wrong correspondence."""
    radii = np.full(4, 12.0)
    px = rotate(SQUARE_PX, 170.0)
    run = Runner(radii=radii).frame(draw(px, radii))
    assert np.abs(run.px - px).max() > 100


def test_dots_leaving_the_image_and_coming_back():
    run = Runner()
    step = np.array([10.0, 0.0])  # the target slides right; dots 1 and 2 leave first
    for k in range(23):
        run.frame(draw(SQUARE_PX + k * step))
        assert run.status == ExtractorStatus.OK, k
    run.frame(draw(SQUARE_PX + 23 * step))  # cut by the border
    assert run.status == ExtractorStatus.OUT_OF_VIEW
    assert run.visible == [True, False, False, True]
    for k in range(24, 31):  # gone
        run.frame(draw(SQUARE_PX + k * step))
    assert run.status == ExtractorStatus.OUT_OF_VIEW
    assert run.visible == [True, False, False, True]
    np.testing.assert_allclose(run.px, SQUARE_PX + 30 * step, atol=0.3)  # predicted
    for k in range(29, 21, -1):  # back
        run.frame(draw(SQUARE_PX + k * step))
    assert run.status == ExtractorStatus.OK
    np.testing.assert_allclose(run.px, SQUARE_PX + 22 * step, atol=0.15)


def test_an_occluded_dot():
    run = Runner().frame(draw(SQUARE_PX))
    image = draw(SQUARE_PX)
    image.mutable_data[300:340, 380:420, :3] = 200  # a light object over dot 2
    run.frame(image)
    assert run.status == ExtractorStatus.OCCLUDED
    assert run.visible == [True, True, False, True]
    np.testing.assert_allclose(run.px[2], SQUARE_PX[2], atol=0.5)  # predicted where it was


def test_a_half_occluded_dot_is_not_trusted():
    run = Runner().frame(draw(SQUARE_PX))
    image = draw(SQUARE_PX)
    image.mutable_data[300:319, 380:420, :3] = 255  # hides the top half of dot 2
    run.frame(image)
    assert run.status == ExtractorStatus.OCCLUDED
    assert run.visible == [True, True, False, True]


def test_merged_dots():
    reference = SQUARE_PX.copy()
    reference[3] = reference[2] + [-34.0, 0.0]  # dots 2 and 3 close to each other
    run = Runner(reference_px=reference).frame(draw(reference))
    assert run.status == ExtractorStatus.OK
    moved = reference.copy()
    moved[2, 0] -= 6.0
    moved[3, 0] += 6.0  # 22 px apart, radius 12: one blob
    run.frame(draw(moved))
    assert run.status == ExtractorStatus.MERGED
    assert run.visible == [True, True, False, False]


def test_a_spurious_blob_is_ignored():
    run = Runner().frame(draw(SQUARE_PX))
    px = np.vstack([SQUARE_PX, [[320.0, 240.0]]])
    run.frame(draw(px, np.append(RADII, 12.0)))
    assert run.status == ExtractorStatus.SPURIOUS
    assert run.visible == [True] * 4
    np.testing.assert_allclose(run.px, SQUARE_PX, atol=0.15)


def test_a_spurious_blob_at_acquisition():
    px = np.vstack([SQUARE_PX, [[320.0, 240.0], [100.0, 400.0]]])
    run = Runner().frame(draw(px, np.append(RADII, [12.0, 15.0])))
    assert run.status == ExtractorStatus.SPURIOUS
    np.testing.assert_allclose(run.px, SQUARE_PX, atol=0.15)


def test_an_edge_is_not_a_dot():
    image = draw(SQUARE_PX)
    image.mutable_data[100:380, 318:321, :3] = 0  # a dark line, like a board's side face
    run = Runner().frame(image)
    assert run.status == ExtractorStatus.OK
    np.testing.assert_allclose(run.px, SQUARE_PX, atol=0.15)


def test_a_blank_image_then_recovery():
    run = Runner().frame(draw(SQUARE_PX))
    run.frame(draw(np.zeros((0, 2)), []))
    assert run.status == ExtractorStatus.NO_FEATURES
    assert run.visible == [False] * 4
    assert np.all(np.isfinite(run.out("features")))
    run.frame(draw(rotate(SQUARE_PX, 90.0)))  # re-acquired from scratch
    assert run.status == ExtractorStatus.OK
    np.testing.assert_allclose(run.px, rotate(SQUARE_PX, 90.0), atol=0.15)


def test_an_image_too_poor_to_acquire():
    run = Runner().frame(draw(SQUARE_PX[:1], RADII[:1]))
    assert run.status == ExtractorStatus.LOST
    assert run.visible == [False] * 4


def test_noise_keeps_centroids_close():
    rng = np.random.default_rng(0)
    px = SQUARE_PX + [[1.25, 0.6]]
    clean = draw(px).data[:, :, :3].astype(float)
    noisy = np.clip(clean + rng.normal(0, 20, clean.shape), 0, 255).astype(np.uint8)
    run = Runner().frame(to_image(noisy))
    assert run.status in (ExtractorStatus.OK, ExtractorStatus.SPURIOUS)
    assert np.abs(run.px - px).max() < 0.3


@pytest.mark.slow
def test_garbage_images_never_raise():
    rng = np.random.default_rng(1)
    run = Runner()
    for _ in range(5):
        run.frame(to_image(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)))
        assert run.status in set(ExtractorStatus)
        assert np.all(np.isfinite(run.out("features")))
        assert np.all(run.out("depths") > 0)


def test_depth_from_the_depth_image_is_the_median_over_the_blob():
    run = Runner(depth_source="depth_image")
    depth = ImageDepth32F(640, 480)
    Z = 0.6 + 0.001 * np.arange(480)[:, None] * np.ones((1, 640))  # a tilted plane
    depth.mutable_data[:, :, 0] = Z
    depth.mutable_data[150:170, 230:250, 0] = np.inf  # some pixels of dot 0 have no depth
    run.frame(draw(SQUARE_PX), depth=depth)
    np.testing.assert_allclose(run.out("depths"), 0.6 + 0.001 * SQUARE_PX[:, 1], atol=1e-3)


def test_depth_from_an_estimate_input():
    run = Runner(depth_source="input")
    run.frame(draw(SQUARE_PX), estimate=[0.5, 0.6, -1.0, np.nan])
    np.testing.assert_allclose(run.out("depths"), [0.5, 0.6, 0.75, 0.75])  # invalid: kept


def test_settings_from_yaml():
    settings = yaml_load_typed(schema=ExtractorSettings, data="""
        threshold: 80
        min_area_px: 20
        depth_source: input
        """)
    assert (settings.threshold, settings.min_area_px, settings.depth_source) == (80, 20, "input")
    assert Runner(depth_source="input").system.HasInputPort("depth_estimate")


@pytest.mark.parametrize("field, value", [
    ("depth_source", "stereo"), ("threshold", 0.0), ("min_area_px", 0), ("gate_px", -1.0),
    ("area_ratio", 1.0), ("constant_depth", 0.0), ("max_area_fraction", 2.0),
    ("max_elongation", 0.5)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}: "):
        Runner(**{field: value})


def test_bad_construction_names_the_argument():
    with pytest.raises(ValueError, match="^period: "):
        FeatureExtractor(CAMERA, np.zeros(8), 0.0)
    with pytest.raises(ValueError, match="^desired_features: "):
        FeatureExtractor(CAMERA, np.zeros(7), PERIOD)
    with pytest.raises(ValueError, match="^desired_features: "):
        FeatureExtractor(CAMERA, [0.1, 0.1, 0.1, 0.1], PERIOD)  # twice the same point
    with pytest.raises(ValueError, match="^relative_areas: "):
        FeatureExtractor(CAMERA, CAMERA.pixel_to_normalized(SQUARE_PX).reshape(-1), PERIOD,
                         relative_areas=[1.0, 1.0])


def test_acquisition_in_steep_perspective_where_near_dots_outgrow_the_marker():
    """Example 7.2's initial view (45 degree tilt at close range): the near dots' blobs are
    larger than the marker's, so only the homography's local scale tells the marker apart."""
    from cameras.dot_detection import acquire_in_perspective
    reference = np.array([[450.0, 390.0], [450.0, 90.0], [190.0, 90.0], [190.0, 390.0]])
    relative_areas = np.array([1.0, 2.25, 1.0, 1.0])  # dot 1, a far one, is the marker
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.35, 60.0], [0.0, -0.0016, 1.0]])  # a steep tilt
    ref_h = np.column_stack([reference, np.ones(4)]) @ H.T
    image = ref_h[:, :2] / ref_h[:, 2:]
    local_scale = np.abs(np.linalg.det(H) / ref_h[:, 2] ** 3)
    areas = 200.0 * relative_areas * local_scale
    assert areas[0] > areas[1]  # a near plain dot looks larger than the marker
    for shuffle in ([0, 1, 2, 3], [2, 0, 3, 1], [3, 2, 1, 0]):
        found = acquire_in_perspective(image[shuffle], areas[shuffle], reference,
                                       relative_areas)
        np.testing.assert_array_equal(np.asarray(shuffle)[found], [0, 1, 2, 3])
    # With equal dots the shifts cannot be told apart: no answer rather than a guess.
    assert acquire_in_perspective(image, 200.0 * local_scale, reference, np.ones(4)) is None
