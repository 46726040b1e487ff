"""What a photometric task sees: a textured rectangle's image, exact (the synthetic camera) or
from the rendered camera (the rectangle printed on a board), grey and downsampled, with the
settings that shape it.

The rectangle is the target's four points in order: the texture's first row runs from
point 0 to point 1, its first column from point 0 to point 3, and the texture's pixel
centres at its corners sit on the points (ViSP's ``vpImageSimulator`` convention, so that its
images can be compared). The exact image samples the texture bilinearly at each pixel's ray
through the rectangle's plane, in double precision: OpenCV's ``warpPerspective`` (and
``remap``) round the sampling position to 1/32 pixel, which would leave a run a floor of
quantized error near the goal.
"""

import hashlib
import math
import time
from dataclasses import dataclass, replace

import cv2
import numpy as np
from ibvs.jit import njit
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from cameras.config import CameraConfig
from cameras.feature_extractor import FrameTimes, to_gray
from cameras.held_state import HeldState
from cameras.rendering import add_rendered_camera
from cameras.textured_face import face_folder, printed_board_sdf
from cameras.textures import BUILT_IN
from ibvs.camera import PinholeCamera
from ibvs.photometric import MIN_BORDER
from ibvs.validation import FieldError, require_at_most, require_non_negative

RECTANGLE_TOLERANCE = 1e-9  # relative: the four points' departure from a rectangle
BACKGROUND = 0.0  # grey level where no texture is seen
# The RMS difference per pixel, in grey levels, between the rendered image at the goal and the
# desired one rendered alike (8 bits, the renderer's texture filtering): measured 0.2.
RENDERED_FLOOR_RMS = 0.2


@dataclass
class PhotometricConfig:
    """The ``photometric:`` section (``features: photometric``): the ``texture`` printed on
    the target's rectangle (``value-noise``, the built-in, or an image file), the image's
    ``downsample`` factor (block averages of downsample x downsample pixels), the standard
    deviation ``blur_px`` of a Gaussian blur of the downsampled image (0: none; a blur widens
    the task's convergence domain), the ``border`` of the downsampled image left out (pixels)
    and ``mu`` > 0 for the Levenberg-Marquardt-like law (0: the pseudo-inverse).
    ``rendered_tolerance``: the |e| (grey levels) that a run on the rendered camera stops at;
    0 = ``controller.tolerance``, or, when that is below it, twice the floor of |e| that the
    renderer's 8-bit, filtered image leaves at the goal (`rendered_tolerance_of`)."""

    texture: str = BUILT_IN
    downsample: int = 4
    blur_px: float = 0.0
    border: int = 5
    mu: float = 0.0
    rendered_tolerance: float = 0.0

    def validate(self, camera: PinholeCamera) -> None:
        """Each setting but the texture (`cameras.textures.load_texture` checks it as it
        loads it) in its own terms, the downsampling against the camera's image."""
        if int(self.downsample) != self.downsample or self.downsample < 1:
            raise FieldError("downsample", f"must be a whole number >= 1 (got "
                             f"{self.downsample})")
        if camera.width % self.downsample or camera.height % self.downsample:
            raise FieldError("downsample", f"must divide the camera's {camera.width} x "
                             f"{camera.height} image (got {self.downsample})")
        if int(self.border) != self.border or self.border < MIN_BORDER:
            raise FieldError("border", f"must be a whole number >= {MIN_BORDER} (the "
                             f"gradient's reach, in downsampled pixels; got {self.border})")
        require_non_negative("mu", self.mu)
        require_non_negative("rendered_tolerance", self.rendered_tolerance)
        require_non_negative("blur_px", self.blur_px)
        # Wider than the downsampled image, a blur leaves a flat image with no gradient to
        # servo on (and OpenCV's kernel grows with it: 1e6 took 15 GB).
        require_at_most("blur_px", self.blur_px,
                        min(camera.width, camera.height) // int(self.downsample),
                        " px (the downsampled image's shorter side)")

    def rendered_tolerance_of(self, tolerance: float, pixels: int) -> float:
        """The |e| a run on the rendered camera stops at, for the scenario's ``tolerance`` and
        the number of ``pixels`` servoed on: ``rendered_tolerance`` when given, else the
        larger of ``tolerance`` and 0.4 grey levels RMS per pixel (the floor is some 0.2)."""
        if self.rendered_tolerance > 0:
            return float(self.rendered_tolerance)
        return max(float(tolerance), RENDERED_FLOOR_RMS * 2 * math.sqrt(pixels))

    def servoed(self, image: np.ndarray) -> np.ndarray:
        """The image the task servos on: a camera's ``image`` (grey levels) downsampled, then
        blurred."""
        small = downsampled(image, int(self.downsample))
        return cv2.GaussianBlur(small, (0, 0), self.blur_px) if self.blur_px > 0 else small

    def image_camera(self, camera: PinholeCamera) -> PinholeCamera:
        """The intrinsics of the downsampled image: a block's centre is its pixels' mean."""
        d = int(self.downsample)
        return PinholeCamera(camera.width // d, camera.height // d, camera.fx / d,
                             camera.fy / d, (camera.cx - (d - 1) / 2) / d,
                             (camera.cy - (d - 1) / 2) / d, camera.skew / d)


def check_rectangle(points: np.ndarray) -> None:
    """The four target points of a photometric task are a rectangle's corners, in order."""
    if points.shape != (4, 3):
        raise FieldError("target_points", "features photometric needs the 4 corners of the "
                         f"textured rectangle, in order (got {len(points)} points)")
    side_u, side_v = points[1] - points[0], points[3] - points[0]
    scale = max(np.linalg.norm(side_u), np.linalg.norm(side_v))
    if (scale == 0 or abs(side_u @ side_v) > RECTANGLE_TOLERANCE * scale ** 2
            or np.linalg.norm(points[2] - points[1] - side_v) > RECTANGLE_TOLERANCE * scale
            or min(np.linalg.norm(side_u), np.linalg.norm(side_v)) <= RECTANGLE_TOLERANCE
            * scale):
        raise FieldError("target_points", "features photometric needs the 4 corners of the "
                         "textured rectangle in order, each side at right angles to the next "
                         f"(got {np.round(points, 6).tolist()})")


def texture_homography(texture_shape: tuple[int, int], p_CQ: np.ndarray,
                       camera: PinholeCamera) -> np.ndarray:
    """H (3 x 3): the texture's pixel (column, row, 1) to the camera's homogeneous pixel,
    for the rectangle's corners p_CQ (4, 3) in the camera frame."""
    rows, columns = texture_shape
    along_row = (p_CQ[1] - p_CQ[0]) / (columns - 1)
    along_column = (p_CQ[3] - p_CQ[0]) / (rows - 1)
    return camera.K @ np.column_stack([along_row, along_column, p_CQ[0]])


@njit(cache=True)
def _sample_plane(texture, H_inverse, width, height, background):
    image = np.full((height, width), background)
    rows, columns = texture.shape
    for v in range(height):
        for u in range(width):
            c = H_inverse[0, 0] * u + H_inverse[0, 1] * v + H_inverse[0, 2]
            r = H_inverse[1, 0] * u + H_inverse[1, 1] * v + H_inverse[1, 2]
            w = H_inverse[2, 0] * u + H_inverse[2, 1] * v + H_inverse[2, 2]
            if w <= 0:  # the ray meets the plane behind the camera
                continue
            c, r = c / w, r / w
            if not (0.0 <= c <= columns - 1 and 0.0 <= r <= rows - 1):
                continue
            c0, r0 = min(int(c), columns - 2), min(int(r), rows - 2)
            fc, fr = c - c0, r - r0
            image[v, u] = ((texture[r0, c0] * (1 - fc) + texture[r0, c0 + 1] * fc) * (1 - fr)
                           + (texture[r0 + 1, c0] * (1 - fc) + texture[r0 + 1, c0 + 1] * fc)
                           * fr)
    return image


def plane_image(texture: np.ndarray, p_CQ: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """The exact image (height, width; grey levels) of the rectangle with corners p_CQ (4, 3)
    in the camera frame carrying ``texture``; BACKGROUND where it is not seen."""
    H = texture_homography(texture.shape, p_CQ, camera)
    if abs(np.linalg.det(H)) < 1e-300:  # seen edge-on: no area
        return np.full((camera.height, camera.width), BACKGROUND)
    return _sample_plane(np.ascontiguousarray(texture, dtype=float), np.linalg.inv(H),
                         camera.width, camera.height, BACKGROUND)


def downsampled(image: np.ndarray, factor: int) -> np.ndarray:
    """The mean of each ``factor`` x ``factor`` block of ``image`` (float)."""
    if factor == 1:
        return np.asarray(image, dtype=float)
    h, w = image.shape
    return cv2.resize(np.asarray(image, dtype=np.float64), (w // factor, h // factor),
                      interpolation=cv2.INTER_AREA)


class SyntheticImageCamera(LeafSystem):
    """The exact image of the textured rectangle at p_WQ (4, 3) seen from X_WC, as ``config``
    servos on it (`PhotometricConfig.servoed`): the synthetic camera of ``features:
    photometric``.

    .. pydrake_system::

        name: SyntheticImageCamera
        input_ports:
        - X_WC
        output_ports:
        - features
        - depths
        - visible

    - ``features`` (h w): the servoed image's grey levels, row by row.
    - ``depths`` (1): the rectangle's centre's depth (the photometric law reads none).
    - ``visible`` (1): 1 (an image is always taken).
    """

    def __init__(self, texture: np.ndarray, p_WQ: np.ndarray, camera: PinholeCamera,
                 config: PhotometricConfig):
        super().__init__()
        self.texture, self.p_WQ = texture, np.asarray(p_WQ, dtype=float)
        self.camera, self.config = camera, config
        seen = config.image_camera(camera)
        size = seen.width * seen.height
        self.pose_port = self.DeclareAbstractInputPort("X_WC",
                                                       AbstractValue.Make(RigidTransform()))
        ticket = {self.pose_port.ticket()}
        self.DeclareVectorOutputPort("features", size, self._image, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("depths", 1, self._depth, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("visible", 1, lambda context, output: output.SetFromVector(
            [1.0]), prerequisites_of_calc={self.nothing_ticket()})

    def _corners(self, context) -> np.ndarray:
        X_CW = self.pose_port.Eval(context).inverse()
        return X_CW.multiply(self.p_WQ.T).T

    def _image(self, context, output):
        image = plane_image(self.texture, self._corners(context), self.camera)
        output.SetFromVector(self.config.servoed(image).reshape(-1))

    def _depth(self, context, output):
        output.SetFromVector([self._corners(context)[:, 2].mean()])



BOARD_THICKNESS = 0.005  # m


def board_frame(points: np.ndarray) -> RigidTransform:
    """X_TB of the printed rectangle: B at point 0, x towards point 1, y towards point 3, so
    that the face (facing -z of B) is the side the texture is seen unmirrored from."""
    u, v = points[1] - points[0], points[3] - points[0]
    u = u / np.linalg.norm(u)
    n = np.cross(u, v)
    n /= np.linalg.norm(n)
    return RigidTransform(RotationMatrix(np.column_stack([u, np.cross(n, u), n])), points[0])


def board_sdf(texture: np.ndarray, points: np.ndarray, model_name: str) -> str:
    """The SDF of a board printed with ``texture`` (grey levels) over the rectangle of
    ``points``, in its frame B (`board_frame`)."""
    grey = np.clip(np.rint(texture), 0, 255).astype(np.uint8)
    size = (float(np.linalg.norm(points[1] - points[0])),
            float(np.linalg.norm(points[3] - points[0])))
    folder = face_folder("photometric", {"texture": hashlib.sha256(grey.tobytes()).hexdigest(),
                                         "shape": grey.shape, "size": size, "version": 1},
                         np.repeat(grey[:, :, None], 3, axis=2), (0.0, 0.0), size)
    return printed_board_sdf(model_name, folder, (0.0, 0.0), size, BOARD_THICKNESS)


def add_photometric_board(plant, texture: np.ndarray, points: np.ndarray,
                          X_PT: RigidTransform, parent=None,
                          model_name: str = "target_board") -> None:
    """The printed rectangle of target points ``points`` (p_TP, 4 x 3) welded at X_PT to the
    plant frame ``parent`` (None: the world)."""
    (model,) = Parser(plant).AddModelsFromString(board_sdf(texture, points, model_name), "sdf")
    plant.WeldFrames(parent or plant.world_frame(), plant.GetFrameByName("board", model),
                     X_PT @ board_frame(points))


_RENDERED = {}  # the desired images rendered so far, by what they show (a scenario resolves
# more than once: when it is checked and when it is built)


def rendered_image(config: CameraConfig, texture: np.ndarray, points: np.ndarray,
                   X_TC: RigidTransform) -> np.ndarray:
    """The rendered camera's grey image (float, read-only) of the printed rectangle seen from
    X_TC, without noise: a photometric task's desired image."""
    texture = np.ascontiguousarray(texture, dtype=float)
    key = (repr(config), hashlib.sha256(texture.tobytes()).hexdigest(), tuple(np.ravel(points)),
           tuple(X_TC.GetAsMatrix4().ravel()))
    if key not in _RENDERED:
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        add_photometric_board(plant, texture, np.asarray(points, dtype=float), RigidTransform())
        plant.Finalize()
        camera = add_rendered_camera(builder, scene_graph, replace(config, noise_stddev=0.0),
                                     scene_graph.world_frame_id(), X_TC, 1.0, False)
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        port = camera.color_image
        grey = to_gray(port.Eval(port.get_system().GetMyContextFromRoot(context)).data)
        grey = grey.astype(float)
        grey.setflags(write=False)
        if len(_RENDERED) >= 8:
            _RENDERED.clear()
        _RENDERED[key] = grey
    return _RENDERED[key]


class PhotometricExtractor(LeafSystem):
    """The rendered camera's image, grey, as ``config`` servos on it
    (`PhotometricConfig.servoed`), at ``period`` seconds: what a photometric task reads of a
    rendered camera (held between frames).

    .. pydrake_system::

        name: PhotometricExtractor
        input_ports:
        - color_image
        output_ports:
        - features
        - depths
        - visible

    - ``color_image``: ImageRgba8U of ``camera``.
    - ``features`` (h w): the last frame's servoed grey levels, row by row.
    - ``depths`` (1): 0 (the photometric law reads none).
    - ``visible`` (1): 1 once a frame was processed, -1 before (the controller waits).
    """

    def __init__(self, camera, period: float, config: PhotometricConfig):
        super().__init__()
        self._camera, self._config = camera, config
        seen = config.image_camera(camera)
        size = seen.width * seen.height
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        self._held = HeldState(self, {"features": np.zeros(size), "depths": [0.0],
                                      "visible": [-1.0]})
        self._times = FrameTimes(self)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @property
    def camera(self):
        return self._camera

    def stats(self, context) -> dict:
        """``frames_rendered``, ``render_time_s``, ``extract_time_s`` so far."""
        return self._times.stats(context)

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        color = self._color.Eval(context)
        rendered = time.perf_counter()
        grey = self._config.servoed(to_gray(color.data).astype(float))
        self._held.set(discrete_state, {"features": grey.reshape(-1), "visible": [1.0]})
        self._times.add(context, discrete_state, rendered - start,
                        time.perf_counter() - rendered)
