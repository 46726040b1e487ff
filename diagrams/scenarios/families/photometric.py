"""``features: photometric``: the intensities of the image of a textured rectangle whose
corners are the target points (ibvs.photometric): an image each period through a pinhole,
compared with the image at ``camera_pose_desired``, stopping on its error in grey levels."""

import numpy as np

from cameras.feature_extractor import ExtractorSettings
from cameras.photometric_camera import (PhotometricExtractor, SyntheticImageCamera,
                                        add_photometric_board, check_rectangle, plane_image,
                                        rendered_image)
from cameras.rendering import connect_to_extractor
from cameras.textures import load_texture
from diagrams.scenarios.families.base import Family
from ibvs.photometric import PhotometricLaw
from ibvs.validation import FieldError, fields_of, shown

# What features photometric needs of other settings (`Photometric.check`).
NEEDS = {
    "camera.distortion": "zero (the exact image is a pinhole's)",
    "controller.intrinsics.distortion": "zero (the exact image is a pinhole's)",
    "camera.latency": "0", "controller.period": "> 0 (an image per period)",
    "controller.smooth_start": "0 (its offset would be an image)",
    "desired_features_px": "empty (the desired image is the one at camera_pose_desired)",
    "extractor.depth_source": "depth_image, the default (every pixel has the constant depth "
                              "controller.constant_depth)"}


class Photometric(Family):
    name = "photometric"
    over_lcm = False
    image_task = True

    def check(self, scenario) -> None:
        super().check(scenario)
        controller, camera = scenario.controller, scenario.camera
        intrinsics_distortion = controller.intrinsics.distortion
        for name, value, allowed in (
                ("camera.distortion", list(camera.distortion), not any(camera.distortion)),
                ("controller.intrinsics.distortion", intrinsics_distortion,
                 not intrinsics_distortion or not any(intrinsics_distortion)),
                ("camera.latency", camera.latency, camera.latency == 0),
                ("controller.period", controller.period, controller.period > 0),
                ("controller.smooth_start", controller.smooth_start,
                 controller.smooth_start == 0),
                ("desired_features_px", scenario.desired_features_px,
                 not scenario.desired_features_px),
                ("extractor.depth_source", scenario.extractor.depth_source,
                 scenario.extractor.depth_source == ExtractorSettings.depth_source)):
            if not allowed:
                raise FieldError("features", f"photometric needs {name} {NEEDS[name]} "
                                 f"(got {shown(value)})")
        check_rectangle(np.asarray(scenario.target_points, dtype=float))

    def texture(self, scenario):
        with fields_of("photometric"):
            return load_texture(scenario.photometric.texture)

    def make_law(self, scenario, settings, s_desired, Z_desired, points, camera, believed,
                 texture):
        """The image at camera_pose_desired (the texture's exact image through the true
        camera, or the rendered camera's), downsampled and blurred as the camera's are, read
        with the believed camera."""
        settings.validate()
        with fields_of("photometric"):
            config = scenario.photometric
            config.validate(camera)
            X_TC = scenario.camera_pose_desired.GetDeterministicValue()
            if scenario.camera.kind == "rendered":
                image = rendered_image(scenario.camera, texture, points, X_TC)
            else:
                image = plane_image(texture, X_TC.inverse().multiply(points.T).T, camera)
            seen = config.image_camera(believed)
            return PhotometricLaw(settings, s_desired, Z_desired, config.servoed(image),
                                  (seen.fx, seen.fy, seen.cx, seen.cy), int(config.border),
                                  config.mu)

    def tolerances(self, scenario, law, tolerance: float, tolerance_px: float
                   ) -> tuple[float, float]:
        """On its error in grey levels (on the rendered camera, above the floor its 8-bit
        image leaves)."""
        if scenario.camera.kind == "rendered":
            tolerance = scenario.photometric.rendered_tolerance_of(
                tolerance, law.intensities_desired.size)
        return tolerance, 0.0

    def judged(self, seen: int, recorded: bool) -> bool:
        return recorded  # the image's error, whatever corners are seen

    def add_target(self, plant, resolved, X_PT, parent) -> None:
        add_photometric_board(plant, resolved.texture, resolved.target_points, X_PT,
                              parent=parent)

    def image_source(self, builder, resolved, X_WC_port, p_WP, rendered):
        """The image itself, exact from the synthetic camera or the ``rendered`` camera's,
        downsampled (not logged; its error norm is)."""
        config = resolved.scenario.photometric
        if rendered is None:
            source = builder.AddNamedSystem("synthetic_image_camera", SyntheticImageCamera(
                resolved.texture, p_WP, resolved.camera, config))
            builder.Connect(X_WC_port, source.GetInputPort("X_WC"))
            return source, None
        source = builder.AddNamedSystem("feature_extractor", PhotometricExtractor(
            rendered.camera, resolved.period, config))
        connect_to_extractor(builder, rendered, source)
        return source, source


PHOTOMETRIC = Photometric()
