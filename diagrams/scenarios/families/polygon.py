"""What the two families of a filled polygon share (lines, moments): the polygon as the
target, its checks, and its extractor."""

import numpy as np

from cameras.polygon_extractor import DEPTH_SOURCES, PolygonExtractor
from diagrams.scenarios.families.base import Family
from ibvs.lines import check_polygon
from ibvs.validation import FieldError


class PolygonFamily(Family):
    polygon_target = True

    def check(self, scenario) -> None:
        super().check(scenario)
        depth_source = scenario.extractor.depth_source
        if scenario.camera.kind == "rendered" and depth_source not in DEPTH_SOURCES:
            raise FieldError("extractor.depth_source", f"must be one of "
                             f"{', '.join(DEPTH_SOURCES)} with features {self.name} on the "
                             f"rendered camera (got {depth_source})")
        check_polygon(np.asarray(scenario.target_points, dtype=float))

    def extractor(self, resolved, camera):
        return PolygonExtractor(camera.camera, resolved.law.s_desired, resolved.period,
                                resolved.scenario.extractor, resolved.believed,
                                resolved.believed_distortion)
