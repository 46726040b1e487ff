"""Camera calibration files, written and read: OpenCV's FileStorage YAML (``image_width``,
``image_height``, ``camera_matrix``, ``distortion_coefficients``, as OpenCV's own calibration
samples write it) and ROS's camera_info YAML (the plumb_bob model, as ROS's camera_calibration
writes it), told apart by their content, not their names; and the hand-eye mount X_FC as a
FileStorage ``hand_eye.yaml`` (``R`` 3 x 3, ``t`` 3 x 1)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import yaml

from ibvs.files import read_text_file
from ibvs.validation import FieldError


class Intrinsics(NamedTuple):
    """A calibrated camera: K (3 x 3), the OpenCV distortion (k1, k2, p1, p2, k3) and the
    image size (width, height) in pixels."""

    K: np.ndarray
    distortion: np.ndarray
    size: tuple[int, int]


def write_opencv_yaml(path: Path, intrinsics: Intrinsics) -> None:
    """``path`` in OpenCV's FileStorage format, readable by ``cv2.FileStorage``."""
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        storage.write("image_width", int(intrinsics.size[0]))
        storage.write("image_height", int(intrinsics.size[1]))
        storage.write("camera_matrix", np.asarray(intrinsics.K, dtype=float))
        storage.write("distortion_coefficients",
                      np.asarray(intrinsics.distortion, dtype=float).reshape(1, -1))
    finally:
        storage.release()


def write_camera_info(path: Path, intrinsics: Intrinsics, name: str = "camera") -> None:
    """``path`` in ROS's camera_info YAML (plumb_bob; no rectification: R = I, P = [K | 0])."""
    K = np.asarray(intrinsics.K, dtype=float)
    P = np.hstack([K, np.zeros((3, 1))])

    def matrix(values, rows, cols):
        return {"rows": rows, "cols": cols, "data": [float(v) for v in np.ravel(values)]}

    text = yaml.safe_dump({
        "image_width": int(intrinsics.size[0]), "image_height": int(intrinsics.size[1]),
        "camera_name": name, "camera_matrix": matrix(K, 3, 3),
        "distortion_model": "plumb_bob",
        "distortion_coefficients": matrix(intrinsics.distortion, 1, 5),
        "rectification_matrix": matrix(np.eye(3), 3, 3),
        "projection_matrix": matrix(P, 3, 4)}, sort_keys=False)
    Path(path).write_text(text)


def read_intrinsics(path: Path, field: str) -> Intrinsics:
    """The intrinsics in ``path``, an OpenCV FileStorage or a ROS camera_info YAML file; a file
    that cannot be read or lacks a key raises a FieldError naming ``field``, the file and the
    key."""
    path = Path(path)
    text = read_text_file(path, field)
    if text.lstrip().startswith("%YAML"):  # OpenCV's FileStorage
        return _read_opencv(text, path, field)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise FieldError(field, f"{path} is not YAML ({' '.join(str(error).split())[:80]})"
                         ) from None
    if not isinstance(data, dict):
        raise FieldError(field, f"{path} is neither an OpenCV FileStorage nor a ROS "
                         "camera_info file")
    values = {}
    for key, shape in (("camera_matrix", (3, 3)), ("distortion_coefficients", None)):
        entry = data.get(key)
        if not isinstance(entry, dict) or "data" not in entry:
            raise FieldError(field, f"{path} lacks {key}.data")
        values[key] = _array(entry["data"], shape, path, key, field)
    for key in ("image_width", "image_height"):
        if not isinstance(data.get(key), int):
            raise FieldError(field, f"{path} lacks {key} (an integer)")
    model = data.get("distortion_model", "plumb_bob")
    if model != "plumb_bob":
        raise FieldError(field, f"{path}: distortion_model must be plumb_bob (got {model})")
    return Intrinsics(values["camera_matrix"],
                      _five(values["distortion_coefficients"], path, field),
                      (data["image_width"], data["image_height"]))


def write_hand_eye(path: Path, R: np.ndarray, t: np.ndarray) -> None:
    """``path``: the camera's pose in the flange frame (rotation ``R``, translation ``t``)."""
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        storage.write("R", np.asarray(R, dtype=float).reshape(3, 3))
        storage.write("t", np.asarray(t, dtype=float).reshape(3, 1))
    finally:
        storage.release()


def read_hand_eye(path: Path, field: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of a ``hand_eye.yaml``; a file that cannot be read, lacks a key or whose R is
    not a rotation raises a FieldError naming ``field``, the file and the key."""
    path = Path(path)

    def read(node):
        return (_array(node("R").mat(), (3, 3), path, "R", field),
                _array(node("t").mat(), (3, 1), path, "t", field).ravel())

    R, t = _read_storage(read_text_file(path, field), path, field, read)
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        raise FieldError(field, f"{path}: R must be a rotation matrix")
    return R, t


def _read_storage(text: str, path: Path, field: str, read):
    """``read(node)`` on the OpenCV FileStorage ``text`` of the file ``path``, where
    ``node(key)`` is the key's node (a missing key raises a FieldError naming ``field``, the
    file and the key). OpenCV's own errors on a damaged file (a SystemError when truncated or
    mis-indented, a cv2.error when a node is not what is read from it) are a FieldError."""
    def node(key):
        entry = storage.getNode(key)
        if entry.empty():
            raise FieldError(field, f"{path} lacks {key}")
        return entry

    storage = None
    try:
        storage = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        return read(node)
    except (cv2.error, SystemError):
        raise FieldError(field, f"{path} is not an OpenCV FileStorage file") from None
    finally:
        if storage is not None:
            storage.release()


def _read_opencv(text: str, path: Path, field: str) -> Intrinsics:
    def read(node):
        K = _array(node("camera_matrix").mat(), (3, 3), path, "camera_matrix", field)
        distortion = _array(node("distortion_coefficients").mat(), None, path,
                            "distortion_coefficients", field)
        return Intrinsics(K, _five(distortion, path, field),
                          (int(node("image_width").real()), int(node("image_height").real())))

    return _read_storage(text, path, field, read)


def _array(values, shape, path: Path, key: str, field: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise FieldError(field, f"{path}: {key} must be numbers") from None
    if shape is not None:
        if array.size != shape[0] * shape[1]:
            raise FieldError(field, f"{path}: {key} must have {shape[0] * shape[1]} values "
                             f"(got {array.size})")
        array = array.reshape(shape)
    if not np.all(np.isfinite(array)):
        raise FieldError(field, f"{path}: {key} must be finite")
    return array


# OpenCV's distortion models by their number of coefficients. The camera model here is
# k1 k2 p1 p2 k3: a file of a larger model is read when its further coefficients are zero.
OPENCV_MODELS = {0: "none", 4: "k1 k2 p1 p2", 5: "k1 k2 p1 p2 k3", 8: "rational",
                 12: "rational with thin prism", 14: "rational with thin prism and tilt"}


def _five(distortion: np.ndarray, path: Path, field: str) -> np.ndarray:
    """(k1, k2, p1, p2, k3) of a file's coefficients: a count OpenCV does not write, or a
    model the camera here cannot represent (a coefficient past the fifth not zero), is refused
    naming ``field``, the file and the model."""
    values = distortion.ravel()
    if values.size not in OPENCV_MODELS:
        raise FieldError(field, f"{path}: distortion_coefficients must have 4, 5, 8, 12 or 14 "
                         f"values, as OpenCV's models have (got {values.size})")
    if np.any(values[5:]):
        raise FieldError(field, f"{path}: {values.size} distortion coefficients, OpenCV's "
                         f"{OPENCV_MODELS[values.size]} model: the camera model here is k1 k2 "
                         "p1 p2 k3 (those past the fifth must be 0)")
    values = values[:5]
    return np.concatenate([values, np.zeros(5 - values.size)])
