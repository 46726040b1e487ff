"""Camera calibration simulated end to end: the scenario's rendered camera (its true
intrinsics and lens) views a chessboard from seeded poses that cover the image and vary the
tilt, OpenCV finds and refines the corners, and ``cv2.calibrateCamera`` estimates K and the
distortion, which are written as OpenCV and ROS files beside what the estimate misses.

The board is a free body of a MultibodyPlant (SceneGraph renders it with RenderEngineVtk); the
camera is the one the runs use (``cameras.rendering.add_rendered_camera``: its lens and noise
too), fixed at the world's origin; each view sets the board's pose X_CB and renders.

A scenario's ``controller.intrinsics.calibration`` believes such a calibration: it is made
once for its settings and kept in ``$XDG_CACHE_HOME/ibvs/calibrations`` (`calibration_folder`).
The command line's calibrate-camera adds its figures (`diagrams.studies.calibration`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
import tempfile
from dataclasses import asdict, replace
from pathlib import Path

import cv2
import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from cameras.calibration_files import Intrinsics, write_camera_info, write_opencv_yaml
from cameras.charuco import CharucoBoard
from cameras.chessboard import Chessboard
from cameras.config import BelievedIntrinsics, CameraConfig, SimulatedCalibration
from cameras.lens import check_distortion
from cameras.rendering import add_rendered_camera, with_noise
from ibvs.files import cache_dir, writing_cache
from ibvs.validation import FieldError, fields_of, require_count

LOGGER = logging.getLogger("ibvs")
MIN_VIEWS = 3  # cv2.calibrateCamera's least for K and the distortion
MAX_VIEWS = 200  # a sanity bound: each view is rendered and searched (about 0.2 s)
MAX_TILT_DEG = 30.0
MAX_ROLL_DEG = 30.0
EDGE_MARGIN_PX = 12  # every corner this far inside the image
SUPERSAMPLING = 3  # rendered pixels per image pixel, along each side
FILES = ("camera.yaml", "camera_info.yaml", "calibration.json")  # what `calibrate` writes
CACHE_VERSION = 1  # raised when what `calibrate` computes changes
Board = Chessboard | CharucoBoard
BOARDS = {"chessboard": Chessboard(), "charuco": CharucoBoard()}


def believed_intrinsics(intrinsics: BelievedIntrinsics, config: CameraConfig
                        ) -> BelievedIntrinsics:
    """``intrinsics`` (``controller.intrinsics``) with its ``calibration`` made (in the cache)
    and given as its ``file``; refuses a calibration given with a file or any value."""
    if intrinsics.calibration is None:
        return intrinsics
    others = intrinsics.values_given() + (["file"] if intrinsics.file else [])
    if others:
        raise FieldError("calibration", f"give a calibration or {', '.join(others)}, not both")
    with fields_of("calibration"):
        folder = calibration_folder(config, intrinsics.calibration)
    return replace(intrinsics, file=str(folder / "camera.yaml"), calibration=None)


def calibration_folder(config: CameraConfig, calibration: SimulatedCalibration) -> Path:
    """The folder of `calibrate`'s files for the camera of ``config`` calibrated as
    ``calibration`` says, in the cache (calibrated there the first time; processes that race
    keep the first folder written)."""
    calibration.validate(MIN_VIEWS, MAX_VIEWS, tuple(BOARDS))
    board = BOARDS[calibration.board]
    camera = replace(config, kind="rendered", bounded_image=True, latency=0.0,
                     noise_stddev=float(calibration.noise_stddev),
                     noise_seed=int(calibration.seed))
    key = json.dumps({"version": CACHE_VERSION, "opencv": cv2.__version__,
                      "camera": asdict(camera), "views": int(calibration.views),
                      "board": board.describe()}, sort_keys=True)
    root = cache_dir("calibrations")
    folder = root / hashlib.sha256(key.encode()).hexdigest()[:16]
    if (folder / "calibration.json").exists():
        return folder
    with writing_cache(root):
        root.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(dir=root, prefix=".partial-"))
    LOGGER.info("ibvs-sim: calibrating the camera from %d rendered views (once: kept in %s)",
                calibration.views, root)
    try:
        try:
            calibrate(camera, int(calibration.views), partial, int(calibration.seed), board)
        except FieldError as error:  # calibrate-camera's option is this field
            raise FieldError(error.field.removeprefix("--"), error.problem) from None
        os.replace(partial, folder)
    except OSError:  # another process wrote the folder first
        if not (folder / "calibration.json").exists():
            raise
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return folder


def true_intrinsics(config: CameraConfig) -> Intrinsics:
    """The camera's own K and lens (what calibration should find)."""
    camera = config.model()
    K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0, 0, 1]])
    return Intrinsics(K, check_distortion(config.distortion, "camera.distortion"),
                      (camera.width, camera.height))


def view_poses(truth: Intrinsics, board: Board, count: int, seed: int
               ) -> list[RigidTransform]:
    """``count`` board poses X_CB (seeded) that put every inner corner at least
    EDGE_MARGIN_PX inside the image through the true lens, the board's face towards the
    camera: its centre at a pixel drawn over the whole image, its distance such that it spans
    0.45 to 0.8 of the image's width, tilted up to MAX_TILT_DEG about its x and y
    axes and turned up to MAX_ROLL_DEG about its normal."""
    rng = np.random.default_rng(seed)
    lo, hi = board.extent()
    width_m = float(hi[0] - lo[0])
    centre_B = np.array([*(lo + hi) / 2, 0.0])
    (width, height), K = truth.size, truth.K
    poses = []
    for _ in range(200 * count):
        if len(poses) == count:
            break
        u, v = rng.uniform([0, 0], [width, height])
        distance = K[0, 0] * width_m / (rng.uniform(0.45, 0.8) * width)
        rx, ry = np.radians(rng.uniform(-MAX_TILT_DEG, MAX_TILT_DEG, 2))
        rz = math.radians(rng.uniform(-MAX_ROLL_DEG, MAX_ROLL_DEG))
        R_CB = RollPitchYaw(rx, ry, rz).ToRotationMatrix()
        ray = np.linalg.solve(K, [u, v, 1.0])
        p_CB = distance * ray / np.linalg.norm(ray) - R_CB.matrix() @ centre_B
        X_CB = RigidTransform(R_CB, p_CB)
        if shows_board(truth, board, X_CB):
            poses.append(X_CB)
    return poses


def shows_board(truth: Intrinsics, board: Board, X_CB: RigidTransform) -> bool:
    """Whether the true camera sees the board at X_CB whole: every inner corner in front of
    it and at least EDGE_MARGIN_PX inside the image through its lens, and the board's face
    towards it (z_B pointing away)."""
    R, p = X_CB.rotation().matrix(), X_CB.translation()
    corners = board.object_points()
    if not (np.all(corners @ R[2] + p[2] > 0) and (R @ [0, 0, 1]) @ p > 0):
        return False
    pixels, _ = cv2.projectPoints(corners, cv2.Rodrigues(R)[0], p, truth.K, truth.distortion)
    pixels = pixels.reshape(-1, 2)
    return bool(np.all((pixels >= EDGE_MARGIN_PX)
                       & (pixels <= np.array(truth.size) - 1 - EDGE_MARGIN_PX)))


def render_views(config: CameraConfig, board: Board, poses,
                 supersampling: int = SUPERSAMPLING, rendered=None) -> list[np.ndarray]:
    """The rendered camera's RGB images (rows, cols, 3) of the board at each pose X_CB, each
    pixel the mean of ``supersampling`` x ``supersampling`` rendered ones (as a sensor's pixel
    integrates the light over its area; the renderer itself does not anti-alias, and its
    staircase edges would cost the corners a fifth of a pixel), then the camera's noise
    (`sensor_image`). ``rendered()``, when given, is called after each view (progress)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    (model,) = Parser(plant).AddModelsFromString(board.sdf(), "sdf")
    body = plant.GetBodyByName("board", model)
    plant.Finalize()
    camera = add_rendered_camera(builder, scene_graph, supersampled(config, supersampling),
                                 scene_graph.world_frame_id(), RigidTransform(), 1.0, False)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    def image_at(view: int, X_CB):
        plant.SetFreeBodyPose(plant_context, body, X_CB)
        image = sensor_image(camera, context, config, view, supersampling)
        if rendered is not None:
            rendered()
        return image

    return [image_at(view, X_CB) for view, X_CB in enumerate(poses)]


def supersampled(config: CameraConfig, n: int) -> CameraConfig:
    """The rendered camera of ``config`` with n x n pixels for each of its own (the same
    field of view: K scaled about the pixel grid's corner), without noise (a pixel's is added
    to the mean of its n x n)."""
    camera = config.model()
    return replace(config, kind="rendered", fov_y_deg=0.0, noise_stddev=0.0,
                   width=n * camera.width,
                   height=n * camera.height, fx=n * camera.fx, fy=n * camera.fy,
                   cx=n * camera.cx + (n - 1) / 2, cy=n * camera.cy + (n - 1) / 2)


def sensor_image(camera, context, config: CameraConfig, view: int, n: int) -> np.ndarray:
    """The RGB image of view ``view`` that the camera of ``config`` takes, from its
    supersampled rendered ``camera`` in the diagram's ``context``: each n x n block of pixels
    averaged into one, then the camera's noise on each pixel (``noise_stddev``, drawn from
    ``[noise_seed, view]``)."""
    port = camera.color_image
    image = port.Eval(port.get_system().GetMyContextFromRoot(context)).data[:, :, :3]
    image = cv2.resize(image, None, fx=1 / n, fy=1 / n, interpolation=cv2.INTER_AREA)
    if config.noise_stddev == 0:
        return image
    return with_noise(image, config.noise_stddev,
                      np.random.default_rng([config.noise_seed, view]))


def calibrate(config: CameraConfig, views: int, out: Path, seed: int = 0,
              board: Board = Chessboard(), rendered=None) -> tuple[dict, list[np.ndarray]]:
    """Renders ``views`` views, calibrates, writes FILES into ``out``; returns the report
    (what calibration.json holds) and the corners found in each view used (pixels). Too few
    views, or too few in which the board is found, raise a FieldError naming ``--views``."""
    board.validate()
    require_count("--views", views, MIN_VIEWS, MAX_VIEWS)
    truth = true_intrinsics(config)
    poses = view_poses(truth, board, views, seed)
    if len(poses) < views:
        raise FieldError("--views", f"only {len(poses)} board poses fit in a "
                         f"{truth.size[0]} x {truth.size[1]} image (asked {views})")
    images = render_views(config, board, poses, rendered=rendered)
    found = [board.find_corners(image) for image in images]
    used = [i for i, corners in enumerate(found) if corners is not None]
    if len(used) < MIN_VIEWS:
        raise FieldError("--views", f"the board was found in {len(used)} of {views} views; "
                         f"calibration needs {MIN_VIEWS}")
    objects = [found[i][0].astype(np.float32) for i in used]
    pixels = [found[i][1].astype(np.float32) for i in used]
    # k3 fixed at 0, as ROS's camera_calibration does by default: a lens of ordinary field.
    rms, K, distortion, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        objects, pixels, truth.size, None, None, flags=cv2.CALIB_FIX_K3)
    estimate = Intrinsics(K, distortion.ravel()[:5], truth.size)
    out.mkdir(parents=True, exist_ok=True)
    write_opencv_yaml(out / "camera.yaml", estimate)
    write_camera_info(out / "camera_info.yaml", estimate)
    report = {
        "rms_reprojection_error_px": float(rms),
        "per_view_error_px": {str(i): float(e) for i, e in zip(used, per_view.ravel())},
        "views": views, "views_used": used,
        "views_rejected": {str(i): "board not found" for i in range(views) if i not in used},
        "seed": seed, "board": board.describe(),
        "estimate_vs_truth": estimate_vs_truth(estimate, truth),
    }
    (out / "calibration.json").write_text(json.dumps(report, indent=2) + "\n")
    return report, pixels


def estimate_vs_truth(estimate: Intrinsics, truth: Intrinsics) -> dict:
    """Each parameter's estimate, true value and error: relative (%) for fx, fy and the
    radial k1, k2, in pixels for cx, cy, absolute for the tangential p1, p2 and for k3."""
    names = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}
    values = {name: (float(estimate.K[ij]), float(truth.K[ij])) for name, ij in names.items()}
    values.update({name: (float(estimate.distortion[i]), float(truth.distortion[i]))
                   for i, name in enumerate(("k1", "k2", "p1", "p2", "k3"))})
    report = {}
    for name, (found, true) in values.items():
        entry = {"estimate": found, "true": true}
        if name in ("fx", "fy", "k1", "k2") and true != 0:
            entry["error_percent"] = 100 * (found - true) / abs(true)
        else:
            entry["error" + ("_px" if name in ("cx", "cy") else "")] = found - true
        report[name] = entry
    return report
