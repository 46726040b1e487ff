"""Lens distortion, OpenCV's model with coefficients (k1, k2, p1, p2, k3): distorting ideal
normalized points, undistorting measured pixels, and warping an ideal pinhole image into the
image the lens would give (Drake's renderer draws pinhole images only).

Distortion acts on normalized coordinates, so a distorted pixel is ``K [x_d, y_d, 1]`` with
``(x_d, y_d) = distort_normalized((x, y))``. No coefficients, or all zero, is no distortion.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from ibvs.camera import PinholeCamera
from ibvs.validation import FieldError, require_choice

DISTORTION_SIZES = (0, 4, 5)
IMAGE_KINDS = ("color", "depth")

# OpenCV iterates until the reprojection error, here in normalized units (it is handed an
# identity K), is below eps: 1e-14 is below 1e-10 px for focal lengths up to 10^4 px.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
# A point whose undistortion does not reproduce its pixel this closely has no inverse: the
# model folds over there (r_d stops growing with r), which no real lens does inside its image.
ROUND_TRIP_TOLERANCE_PX = 1e-6


def check_distortion(coefficients, name: str = "distortion") -> np.ndarray:
    """The coefficients as 5 floats (k1, k2, p1, p2, k3), zeros padded; raises a FieldError
    naming ``name`` for a length other than 0, 4 or 5, or a value that is not finite."""
    values = np.asarray(coefficients, dtype=float).ravel()
    if values.size not in DISTORTION_SIZES:
        *sizes, last = DISTORTION_SIZES
        raise FieldError(name, f"must have {', '.join(map(str, sizes))} or {last} "
                         f"coefficients (k1, k2, p1, p2[, k3]) (got {values.size})")
    if not np.isfinite(values).all():
        raise FieldError(name, f"must be finite numbers (got {values.tolist()})")
    return np.concatenate([values, np.zeros(5 - values.size)])


def distort_normalized(xy, coefficients) -> np.ndarray:
    """Ideal normalized points (N, 2) -> where the lens puts them, distorted normalized
    points (N, 2)."""
    k1, k2, p1, p2, k3 = check_distortion(coefficients)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    two_xy = 2.0 * x * y
    return np.column_stack([x * radial + p1 * two_xy + p2 * (r2 + 2.0 * x * x),
                            y * radial + p1 * (r2 + 2.0 * y * y) + p2 * two_xy])


def undistort_pixels(uv, camera: PinholeCamera, coefficients) -> np.ndarray:
    """Distorted pixels (N, 2) of ``camera`` -> ideal normalized points (N, 2), the inverse of
    `distort_normalized` then K; NaN where the model has no inverse (it folds over there), so
    that a measurement never raises at run time."""
    coefficients = check_distortion(coefficients)
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    xy_d = camera.pixel_to_normalized(uv)
    if not coefficients.any():
        return xy_d
    # OpenCV's undistortion ignores K's skew, so the camera's own K^-1 comes first.
    xy = cv2.undistortPoints(xy_d.reshape(-1, 1, 2), np.eye(3), coefficients, R=None, P=None,
                             criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
    error_px = np.linalg.norm(
        camera.normalized_to_pixel(distort_normalized(xy, coefficients)) - uv, axis=1)
    xy[~(error_px <= ROUND_TRIP_TOLERANCE_PX)] = np.nan
    return xy


def distortion_maps(camera: PinholeCamera, coefficients) -> tuple[np.ndarray, np.ndarray]:
    """The ``cv2.remap`` maps (map_x, map_y), float32 (H, W), that turn an ideal pinhole image
    of ``camera`` into the distorted one: for each distorted pixel, the ideal pixel that the
    lens images there (shared: do not write to them)."""
    return _distortion_maps(camera, tuple(check_distortion(coefficients)))


@functools.lru_cache(maxsize=8)  # the color and the depth image share them
def _distortion_maps(camera: PinholeCamera, coefficients: tuple
                     ) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(camera.width, dtype=float),
                       np.arange(camera.height, dtype=float))
    uv = np.column_stack([u.ravel(), v.ravel()])
    ideal = camera.normalized_to_pixel(undistort_pixels(uv, camera, coefficients))
    folded = np.flatnonzero(~np.isfinite(ideal[:, 0]))
    if folded.size:
        raise FieldError("distortion", f"has no inverse at pixel {uv[folded[0]].tolist()}: the "
                         f"model folds over inside the image (got {list(coefficients)})")
    shape = (camera.height, camera.width)
    return (ideal[:, 0].reshape(shape).astype(np.float32),
            ideal[:, 1].reshape(shape).astype(np.float32))


class ImageDistortion(LeafSystem):
    """Turns an ideal pinhole image into the image of ``camera`` through a lens with
    ``coefficients``. ``kind`` "color" (ImageRgba8U) interpolates bilinearly; "depth"
    (ImageDepth32F) takes the nearest pixel, so depths are never blended across an edge.

    A barrel lens sees past the pinhole image's border, so the input is the pinhole image of
    ``ideal_camera``: ``camera`` with a border of ``margin`` pixels on every side, as far as
    the lens sees (the renderer draws that one).

    .. pydrake_system::

        name: ImageDistortion
        input_ports:
        - image
        output_ports:
        - image
    """

    def __init__(self, camera: PinholeCamera, coefficients, kind: str):
        super().__init__()
        require_choice("kind", kind, IMAGE_KINDS)
        image_type = ImageRgba8U if kind == "color" else ImageDepth32F
        self._interpolation = cv2.INTER_LINEAR if kind == "color" else cv2.INTER_NEAREST
        map_x, map_y = distortion_maps(camera, coefficients)
        beyond = max(-map_x.min(), -map_y.min(), map_x.max() - (camera.width - 1),
                     map_y.max() - (camera.height - 1), 0.0)
        self.margin = math.ceil(beyond) + 1 if beyond > 0 else 0  # +1: bilinear neighbours
        m = self.margin
        self.ideal_camera = PinholeCamera(camera.width + 2 * m, camera.height + 2 * m,
                                          camera.fx, camera.fy, camera.cx + m, camera.cy + m,
                                          camera.skew)
        self._maps = (map_x + m, map_y + m)
        self._size = (self.ideal_camera.width, self.ideal_camera.height)
        self.DeclareAbstractInputPort("image", AbstractValue.Make(image_type(*self._size)))
        model = AbstractValue.Make(image_type(camera.width, camera.height))
        self.DeclareAbstractOutputPort("image", lambda: model.Clone(), self._calc,
                                       {self.all_input_ports_ticket()})

    def _calc(self, context, output):
        ideal = self.get_input_port().Eval(context)
        if (ideal.width(), ideal.height()) != self._size:
            raise FieldError("ImageDistortion", f"the input image is {ideal.width()} x "
                             f"{ideal.height()}, the ideal camera's {self._size[0]} x "
                             f"{self._size[1]}")
        image = output.get_mutable_value()
        image.mutable_data[...] = cv2.remap(
            ideal.data, *self._maps, self._interpolation,
            borderMode=cv2.BORDER_REPLICATE).reshape(image.data.shape)


def read_through_lens(xy, camera: PinholeCamera, coefficients, believed: PinholeCamera,
                      believed_coefficients) -> tuple[np.ndarray, np.ndarray]:
    """What a controller reads of ideal normalized points ``xy`` (N, 2) seen by ``camera``
    with a lens of ``coefficients``, when it believes the camera is ``believed`` with
    ``believed_coefficients``: (the distorted pixels (N, 2), the features it computes from
    them (N, 2), NaN where its lens model has no inverse)."""
    px = camera.normalized_to_pixel(distort_normalized(xy, coefficients))
    return px, undistort_pixels(px, believed, believed_coefficients)
