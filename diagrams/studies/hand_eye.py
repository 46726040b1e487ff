"""Hand-eye calibration simulated end to end: the scenario's arm moves to seeded postures
around its initial one, its camera on the flange looking at a chessboard fixed in the world
(eye-in-hand), or the board on its flange in the view of the camera fixed in the world
(eye-to-hand); each board pose comes from PnP (``cv2.solvePnP``) on the corners OpenCV finds,
with the intrinsics the controller believes; each flange pose from the arm's forward kinematics
at the joint angles the encoders read (with optional noise); ``cv2.calibrateHandEye`` estimates
by each of its methods the camera's pose in the flange frame X_FC (eye-in-hand) or, given the
inverse flange poses, in the world X_WC (eye-to-hand).

Two plants share the arm: one with the board welded where the camera sees it at the initial
posture (it renders, the scenario's rendered camera with its lens), one of the arm alone (its
kinematics).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from cameras.calibration import (SUPERSAMPLING, Board, sensor_image, shows_board, supersampled,
                                  true_intrinsics)
from cameras.calibration_files import write_hand_eye
from cameras.chessboard import Chessboard
from cameras.rendering import add_rendered_camera
from diagrams.plants.robots import add_robot, arm_positions
from diagrams.scenarios.eye_in_hand import EyeInHandScenario, initial_posture
from ibvs.validation import FieldError, require_count, require_non_negative

METHODS = {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK,
           "horaud": cv2.CALIB_HAND_EYE_HORAUD, "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
           "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}
MIN_POSES = 3  # calibrateHandEye's least: two motions
MAX_POSES = 100  # a sanity bound: each posture is solved for, rendered and searched
JOINT_SPREAD_RAD = 0.3  # each arm joint drawn within this of its initial angle
BOARD_SPAN = 0.6  # of the image's width, at the initial posture
FILES = ("hand_eye.yaml", "calibration.json")


def calibrate_hand_eye(scenario: EyeInHandScenario, poses: int, out: Path, seed: int = 0,
                       method: str = "tsai", joint_noise_deg: float = 0.0,
                       board: Board = Chessboard(), rendered=None) -> dict:
    """Calibrates X_FC (eye-to-hand: X_WC) from ``poses`` postures, writes FILES into ``out``
    (the estimate of ``method``); returns the report (calibration.json's). ``rendered()``,
    when given, is called after each posture's image is rendered."""
    if method not in METHODS:
        raise FieldError("--method", f"must be one of {', '.join(METHODS)} (got {method})")
    require_count("--poses", poses, MIN_POSES, MAX_POSES)
    require_non_negative("--joint-noise-deg", joint_noise_deg)
    resolved = scenario.resolve()
    kinematics = MultibodyPlant(0.0)
    arm = add_robot(kinematics, resolved.robot, resolved.X_FC)
    kinematics.Finalize()
    _, q0 = initial_posture(resolved, kinematics, arm)
    camera = scenario.camera.model()
    context = kinematics.CreateDefaultContext()

    def flange_pose(q) -> RigidTransform:
        kinematics.SetPositions(context, q)
        return arm.flange.CalcPoseInWorld(context)

    lo, hi = board.extent()
    if resolved.eye_to_hand:  # the board's centre at the target's origin, on the flange
        X_FB = resolved.X_FT @ RigidTransform([*(-(lo + hi) / 2), 0.0])

        def board_in_camera(q) -> RigidTransform:
            return resolved.X_WC.InvertAndCompose(flange_pose(q) @ X_FB)
        board_pose, truth = X_FB, resolved.X_WC
    else:
        X_WB = flange_pose(q0) @ resolved.X_FC @ board_in_view(board, camera)

        def board_in_camera(q) -> RigidTransform:
            return (flange_pose(q) @ resolved.X_FC).InvertAndCompose(X_WB)
        board_pose, truth = X_WB, resolved.X_FC
    postures = draw_postures(kinematics, arm, q0, board_in_camera, board, scenario, poses,
                             seed)
    if len(postures) < poses:
        raise FieldError("--poses", f"only {len(postures)} postures within "
                         f"{JOINT_SPREAD_RAD} rad of the initial one see the whole board "
                         f"(asked {poses})")
    images = render_postures(scenario, resolved, board, board_pose, postures, rendered)
    believed = resolved.believed
    K = np.array([[believed.fx, 0, believed.cx], [0, believed.fy, believed.cy], [0, 0, 1]])
    distortion = np.asarray(resolved.believed_distortion, dtype=float)
    rng = np.random.default_rng(seed + 1)
    motions, used, rejected = {"R_WF": [], "p_WF": [], "R_CB": [], "p_CB": []}, [], {}
    for k, (q, image) in enumerate(zip(postures, images)):
        corners = board.find_corners(image)
        if corners is None:
            rejected[str(k)] = "board not found"
            continue
        found, rvec, tvec = cv2.solvePnP(*corners, K, distortion)
        if not found:
            rejected[str(k)] = "no PnP solution"
            continue
        read = q + np.where(arm_positions(kinematics, arm),
                            rng.normal(0.0, math.radians(joint_noise_deg), len(q)), 0.0)
        kinematics.SetPositions(context, read)
        X_WF = arm.flange.CalcPoseInWorld(context)
        if resolved.eye_to_hand:  # OpenCV's eye-to-hand form: the base in the flange's frame
            X_WF = X_WF.inverse()
        motions["R_WF"].append(X_WF.rotation().matrix())
        motions["p_WF"].append(X_WF.translation())
        motions["R_CB"].append(cv2.Rodrigues(rvec)[0])
        motions["p_CB"].append(tvec.ravel())
        used.append(k)
    if len(used) < MIN_POSES:
        raise FieldError("--poses", f"the board was found in {len(used)} of {poses} "
                         f"postures; hand-eye calibration needs {MIN_POSES}")
    require_two_rotation_axes(motions["R_WF"])
    estimates = {}
    for name, flag in METHODS.items():
        R, t = cv2.calibrateHandEye(motions["R_WF"], motions["p_WF"], motions["R_CB"],
                                    motions["p_CB"], method=flag)
        X = RigidTransform(RotationMatrix(orthonormal(R)), t.ravel())
        error = truth.InvertAndCompose(X)
        estimates[name] = {
            "R": X.rotation().matrix().tolist(), "t": X.translation().tolist(),
            "translation_error_mm": 1e3 * float(np.linalg.norm(error.translation())),
            "rotation_error_deg": math.degrees(error.rotation().ToAngleAxis().angle())}
    out.mkdir(parents=True, exist_ok=True)
    write_hand_eye(out / "hand_eye.yaml", estimates[method]["R"], estimates[method]["t"])
    report = {"poses": poses, "poses_used": used, "poses_rejected": rejected, "seed": seed,
              "method": method, "joint_noise_deg": joint_noise_deg,
              "estimated": "X_WC" if resolved.eye_to_hand else "X_FC",
              "truth": {"R": truth.rotation().matrix().tolist(),
                        "t": truth.translation().tolist()},
              "methods": estimates}
    (out / "calibration.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def board_in_view(board: Board, camera) -> RigidTransform:
    """X_CB: the board facing the camera on its optical axis, spanning BOARD_SPAN of the
    image's width."""
    lo, hi = board.extent()
    distance = camera.fx * float(hi[0] - lo[0]) / (BOARD_SPAN * camera.width)
    return RigidTransform([*(-(lo + hi) / 2), distance])


def draw_postures(kinematics, arm, q0, board_in_camera, board, scenario, count: int,
                  seed: int) -> list[np.ndarray]:
    """Up to ``count`` postures (seeded), each arm joint within JOINT_SPREAD_RAD of q0 and
    its limits, in which the true camera sees the whole board (``shows_board``;
    ``board_in_camera(q)``: X_CB)."""
    rng = np.random.default_rng(seed)
    moving = arm_positions(kinematics, arm)
    lower, upper = kinematics.GetPositionLowerLimits(), kinematics.GetPositionUpperLimits()
    truth = true_intrinsics(scenario.camera)
    postures = []
    for _ in range(200 * count):
        if len(postures) == count:
            break
        q = np.clip(q0 + np.where(moving, rng.uniform(-JOINT_SPREAD_RAD, JOINT_SPREAD_RAD,
                                                      len(q0)), 0.0), lower, upper)
        if shows_board(truth, board, board_in_camera(q)):
            postures.append(q)
    return postures


def render_postures(scenario, resolved, board: Board, board_pose: RigidTransform,
                    postures, rendered=None) -> list[np.ndarray]:
    """The rendered camera's images in each posture: the arm (its meshes) and the board,
    welded at ``board_pose`` to the world (eye-in-hand: X_WB) or to the flange (X_FB)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    arm = add_robot(plant, resolved.robot, resolved.X_FC)
    (model,) = Parser(plant).AddModelsFromString(board.sdf(), "sdf")
    plant.WeldFrames(arm.flange if resolved.eye_to_hand else plant.world_frame(),
                     plant.GetFrameByName("board", model), board_pose)
    plant.Finalize()
    if resolved.eye_to_hand:
        parent, X_PC = scene_graph.world_frame_id(), resolved.X_WC
    else:
        parent = plant.GetBodyFrameIdOrThrow(arm.tool.body().index())
        X_PC = arm.tool.GetFixedPoseInBodyFrame()
    camera = add_rendered_camera(builder, scene_graph,
                                 supersampled(scenario.camera, SUPERSAMPLING), parent, X_PC,
                                 1.0, False)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    def image_at(view: int, q):
        plant.SetPositions(plant_context, q)
        image = sensor_image(camera, context, scenario.camera, view, SUPERSAMPLING)
        if rendered is not None:
            rendered()
        return image

    return [image_at(view, q) for view, q in enumerate(postures)]


def require_two_rotation_axes(R_WF: list[np.ndarray]) -> None:
    """Refuses flange motions that turn about fewer than two axes (the hand-eye rotation is
    then not determined), naming ``--poses``."""
    axes = []
    for R0, R1 in zip(R_WF, R_WF[1:]):
        rotation = RotationMatrix(orthonormal(R0.T @ R1)).ToAngleAxis()
        if rotation.angle() > math.radians(1.0):
            axes.append(rotation.axis())
    if len(axes) < 2 or np.linalg.svd(np.array(axes), compute_uv=False)[1] < 0.1:
        raise FieldError("--poses", "the flange's motions between postures turn about fewer "
                         "than two axes; the hand-eye rotation needs two")


def orthonormal(R: np.ndarray) -> np.ndarray:
    """The rotation nearest R (OpenCV's estimates are orthonormal to about 1e-15)."""
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt
