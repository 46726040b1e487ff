"""The built IBVS loop (free camera or arm): what a run records of it at each controller sample,
its statuses and metrics, and the builders' shared parts (the target scene, the rendered camera
with its extractor).

Each record pairs what the controller used with the truth at the instant it was measured. The
controller's own outputs (twist, error norms, smallest singular value, convergence) are read,
never recomputed: the law runs once per sample. Drake's simulator calls the monitor at the end
of each step, before the discrete updates of its end time: at sample k a sampled controller
(or the rendered camera's extractor) still holds its results for sample k - 1. So with
``period > 0`` the truth is kept one sample and recorded with them (and nothing is recorded,
nor judged, before the first sample's results exist).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph

from cameras.feature_extractor import FeatureExtractor
from cameras.rendering import RenderedCamera, add_rendered_camera, connect_to_extractor
from cameras.synthetic import SyntheticPointCamera
from cameras.targets import add_target_board
from diagrams.run.loop import Loop, Observation
from diagrams.scenarios.ibvs import IbvsScenario
from diagrams.systems.ibvs_controller import IbvsController
from ibvs.camera import PinholeCamera
from ibvs.ibvs_law import MIN_POINTS, IbvsLaw

MEASUREMENT_PORTS = ("features", "depths", "visible")
CONTROLLER_RECORDS = {"twist": "camera_twist", "error_norms": "error_norms",
                      "min_singular_value": "min_singular_value", "converged": "converged"}


class IbvsLoop(Loop):
    """A built IBVS diagram. Subclasses say where the camera is and may add records, a status
    and metrics of their own."""

    def __init__(self, scenario: IbvsScenario, diagram, build_time_s: float, hooks,
                 camera_model: PinholeCamera, law: IbvsLaw, controller: IbvsController,
                 point_camera: SyntheticPointCamera, extractor: FeatureExtractor | None):
        super().__init__(scenario, diagram, build_time_s, hooks)
        self.camera_model = camera_model
        self.law = law
        self.controller = controller
        self.point_camera = point_camera  # exact projection: the truth, whatever the camera
        self.extractor = extractor  # the rendered camera's; None when synthetic
        self.sample_period = scenario.controller.period
        self.lost_grace_time = scenario.lost_grace_time
        self.stall_rule = (scenario.stall_time, scenario.stall_tolerance)
        self.depth_limit = scenario.divergence_depth_factor * float(np.max(law.Z_desired))
        self.lagged = self.sample_period > 0
        self.pending_truth = None

    def camera_pose(self, root_context) -> RigidTransform:
        """X_WC now."""
        raise NotImplementedError

    def extra_truth(self, root_context) -> dict:
        """Truth the loop adds to each record (joint state, torques)."""
        return {}

    def extra_records(self, truth: dict, s, Z, visible) -> dict:
        """What the loop derives from a record's truth and measurement together."""
        return {}

    def extra_status(self, truth: dict) -> tuple[bool, str | None]:
        """(diverged, a status of the loop's own) from a record's truth."""
        return False, None

    def extra_metrics(self, arrays: dict) -> dict:
        return {}

    def observe(self, root_context) -> Observation | None:
        X_WC = self.camera_pose(root_context)
        truth = {"t": root_context.get_time(),
                 "p_CP": self.point_camera.projection.points_in_camera(X_WC),
                 "camera_position": X_WC.translation(),
                 "camera_rotation": X_WC.rotation().matrix(), **self.extra_truth(root_context)}
        if self.lagged:
            truth, self.pending_truth = self.pending_truth, truth
            if truth is None:  # no results for a sample yet
                return None
        if self.extractor is None:
            s, Z, visible = self.point_camera.camera.observe(
                truth["p_CP"], self.scenario.camera.bounded_image)
        else:
            context = self.extractor.GetMyContextFromRoot(root_context)
            s, Z, visible = (self.extractor.GetOutputPort(name).Eval(context)
                             for name in MEASUREMENT_PORTS)
            visible = visible > 0.5
        context = self.controller.GetMyContextFromRoot(root_context)
        out = {key: self.controller.GetOutputPort(name).Eval(context)
               for key, name in CONTROLLER_RECORDS.items()}
        error_norm, error_px = out["error_norms"]
        records = {**truth, "features": s, "visible": visible, "twist": out["twist"],
                   "error_norm": error_norm, "error_px_norm": error_px,
                   "min_singular_value": out["min_singular_value"][0],
                   **self.extra_records(truth, s, Z, visible)}
        depths = truth["p_CP"][:, 2]
        diverged, status = self.extra_status(truth)
        diverged = diverged or not (np.all(np.isfinite(truth["p_CP"]))
                                    and np.all(np.isfinite(out["twist"]))) \
            or depths.max() > self.depth_limit
        return Observation(truth["t"], records, diverged=diverged,
                           seen=np.count_nonzero(visible) >= MIN_POINTS,
                           converged=out["converged"][0] > 0.5, error_norm=error_norm,
                           status=status)

    def series(self, arrays: dict, root_context) -> dict:
        """The image points also in pixels, the desired image and the camera (for figures)."""
        n = self.law.num_points
        camera = self.camera_model
        empty = {"t": np.zeros(0), "p_CP": np.zeros((0, n, 3)),
                 "features": np.zeros((0, 2 * n)), "visible": np.zeros((0, n), bool)}
        extra = {name: value for name, value in empty.items() if name not in arrays}
        features = arrays.get("features", empty["features"])
        return {**extra,
                "features_px": camera.normalized_to_pixel(
                    features.reshape(-1, 2)).reshape(-1, n, 2),
                "desired_features": self.law.s_desired,
                "desired_features_px": camera.normalized_to_pixel(self.law.s_desired),
                "camera_K": camera.K,
                "image_size": np.array([camera.width, camera.height]),
                "bounded_image": np.array(self.scenario.camera.bounded_image)}

    def metrics(self, run, root_context, arrays: dict) -> dict:
        scenario = self.scenario
        period = scenario.controller.period
        recorded = len(arrays["t"]) > 0
        final = {key: float(arrays[key][-1]) if recorded else None
                 for key in ("error_norm", "error_px_norm")}
        X_WC = None  # where the camera was at the last record: the final values' instant
        if recorded:
            X_WC = RigidTransform(RotationMatrix(arrays["camera_rotation"][-1]),
                                  arrays["camera_position"][-1])
        sv = arrays.get("min_singular_value", np.zeros(0))
        metrics = {
            "iterations": (int(round(run.end_time / period))
                           if run.status == "converged" and period > 0 else None),
            "final_error_norm": final["error_norm"],
            "final_error_px": final["error_px_norm"],
            "max_depth": float(np.max(arrays["p_CP"][..., 2])) if recorded else None,
            "min_singular_value": float(np.nanmin(sv)) if np.any(np.isfinite(sv)) else None,
            "camera_pose_final": None if X_WC is None else {
                "translation": X_WC.translation(),
                "rpy_deg": np.degrees(X_WC.rotation().ToRollPitchYaw().vector()),
            },
            "controller": {"interaction": scenario.controller.interaction,
                           "period": period, "gain": scenario.controller.gain},
            "camera_kind": scenario.camera.kind,
        }
        if recorded:
            metrics.update(self.extra_metrics(arrays))
        if self.extractor is not None:
            metrics.update(self.extractor.stats(self.extractor.GetMyContextFromRoot(root_context)))
            metrics["detection_error_px"] = detection_error_px(self.camera_model, arrays)
        return metrics


def detection_error_px(camera: PinholeCamera, arrays: dict) -> float | None:
    """RMS distance between the extractor's centroids of the points it saw and the exact
    projection of the dot centres when each frame was taken (the records pair them)."""
    p_CP, visible = arrays["p_CP"], arrays["visible"].astype(bool)
    seen = visible & (p_CP[..., 2] > 0)
    if not np.any(seen):
        return None
    exact = camera.normalized_to_pixel(p_CP[seen][:, :2] / p_CP[seen][:, 2:])
    distances = np.linalg.norm(arrays["features_px"][seen] - exact, axis=1)
    return float(np.sqrt(np.mean(distances ** 2)))


def target_scene(builder, scenario: IbvsScenario, X_WT: RigidTransform, time_step: float = 0.0):
    """A plant and SceneGraph holding the scenario's target board at X_WT (not finalized)."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    add_target_board(plant, scenario.target_board, scenario.target_points, X_WT)
    return plant, scene_graph


def add_camera_and_extractor(builder, scene_graph, scenario: IbvsScenario, s_desired,
                             parent_frame_id, X_PC: RigidTransform = RigidTransform()
                             ) -> FeatureExtractor:
    """The rendered camera at X_PC on the SceneGraph frame ``parent_frame_id`` and the extractor
    reading its images at the controller's period."""
    camera = add_rendered_camera(builder, scene_graph, scenario.camera, parent_frame_id, X_PC,
                                 scenario.controller.period,
                                 depth=scenario.extractor.depth_source == "depth_image")
    return add_extractor(builder, scenario, s_desired, camera)


def add_extractor(builder, scenario: IbvsScenario, s_desired, camera: RenderedCamera
                  ) -> FeatureExtractor:
    """The extractor reading the images of ``camera`` at the controller's period."""
    extractor = builder.AddNamedSystem("feature_extractor", FeatureExtractor(
        camera.camera, s_desired, scenario.controller.period, scenario.extractor,
        scenario.target_board.relative_dot_areas(len(scenario.target_points))))
    connect_to_extractor(builder, camera, extractor)
    return extractor


def add_ibvs_controller(builder, scenario: IbvsScenario, camera_model, law, measured,
                        num_joints: int = 0) -> IbvsController:
    """The IBVS controller reading the features, depths and visible mask of ``measured``. The
    extractor samples the image at each period and holds its outputs, so with a rendered camera
    the law is evaluated on them directly (no second sampler, no added frame of delay); the
    synthetic camera is sampled by the controller itself."""
    rendered = scenario.camera.kind == "rendered"
    controller = builder.AddNamedSystem("ibvs_controller", IbvsController(
        law, 0.0 if rendered else scenario.controller.period, num_joints,
        scenario.convergence(camera_model, law.s_desired)))
    for name in MEASUREMENT_PORTS:
        builder.Connect(measured.GetOutputPort(name), controller.GetInputPort(name))
    return controller
