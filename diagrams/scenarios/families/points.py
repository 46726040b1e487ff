"""``features: points``: the target points' images (ViSP's vpFeaturePoint), with the IBVS law
or a pose-based one."""

from cameras.feature_extractor import FeatureExtractor
from diagrams.scenarios.families.base import Family
from ibvs.ibvs_law import IbvsLaw
from ibvs.pose_laws import POSE_LAWS, PoseBasedLaw


class Points(Family):
    name = "points"
    batch_covered = True
    point_task = True

    def check(self, scenario) -> None:
        return None  # every law, both targets

    def make_law(self, scenario, settings, s_desired, Z_desired, points, camera, believed,
                 texture):
        if settings.law not in POSE_LAWS:
            return IbvsLaw(settings, s_desired, Z_desired)
        X_DT = scenario.camera_pose_desired.GetDeterministicValue().inverse()
        return PoseBasedLaw(settings, s_desired, Z_desired, X_DT.rotation().matrix(),
                            X_DT.translation(), points.mean(axis=0))

    def on_task_error(self, tolerance_px: float) -> bool:
        return False

    def extractor(self, resolved, camera):
        scenario = resolved.scenario
        return FeatureExtractor(
            camera.camera, resolved.law.s_desired, resolved.period, scenario.extractor,
            scenario.target_board.relative_dot_areas(resolved.num_points), resolved.believed,
            resolved.believed_distortion, resolved.depth_estimation)


POINTS = Points()
