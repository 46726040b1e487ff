"""Mounting a rendered camera (Drake's `RgbdSensor`) on any SceneGraph frame, rendered by
`RenderEngineGl` (on an X display, a virtual one when there is none) or `RenderEngineVtk`:
``camera.renderer``.

The sensor renders whenever its output is evaluated with a new context, so nothing here pulls
it: the consumer (the `FeatureExtractor`) evaluates the image inside its periodic update at
the camera's period, and that is the only render per frame.
"""

from __future__ import annotations

import functools
import logging
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                              MakeRenderEngineGl, MakeRenderEngineVtk, RenderCameraCore,
                              RenderEngineGlParams, RenderEngineVtkParams)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, OutputPort
from pydrake.systems.sensors import CameraInfo, ImageRgba8U, RgbdSensor

from cameras.config import CameraConfig, to_camera_info
from cameras.display import NoDisplay, x_display
from cameras.lens import ImageDistortion
from ibvs.camera import PinholeCamera
from ibvs.validation import FieldError

# Both engines draw the image of p_CP half a pixel up and left of K p_CP (measured: VTK mean
# (-0.49, -0.50) px, spread 0.04 px, over 45 dots in 5 camera set-ups, Drake PR #10190; GL
# (-0.50, -0.50) px on the same dots). This is the one place that accounts for it: the renderer
# is handed a principal point shifted by its opposite, so rendered images agree with the
# camera model everywhere else in the code.
CENTROID_OFFSET_PX = np.array([-0.5, -0.5])
LOGGER = logging.getLogger("ibvs")


def render_camera_info(camera: PinholeCamera) -> CameraInfo:
    """The `CameraInfo` to give the renderer so that its images follow ``camera``'s K."""
    du, dv = -CENTROID_OFFSET_PX
    return to_camera_info(PinholeCamera(camera.width, camera.height, camera.fx, camera.fy,
                                        camera.cx + du, camera.cy + dv))


class RenderedCamera(NamedTuple):
    """What `add_rendered_camera` built."""

    sensor: RgbdSensor
    color_image: OutputPort  # ImageRgba8U (with noise when configured)
    depth_image: OutputPort | None  # ImageDepth32F in metres, when asked for
    camera: PinholeCamera  # the intrinsics every consumer should use
    period: float  # seconds between frames: the consumer's update period


def add_rendered_camera(builder, scene_graph, config: CameraConfig, parent_id,
                        X_PC: RigidTransform, period: float, depth: bool,
                        name: str = "camera", camera: PinholeCamera | None = None
                        ) -> RenderedCamera:
    """Adds an `RgbdSensor` named ``name`` whose camera frame C sits at ``X_PC`` on the
    SceneGraph frame ``parent_id`` (a FrameId: a plant body's
    ``plant.GetBodyFrameIdOrThrow(body.index())``, a frame registered by any geometry source, or
    ``scene_graph.world_frame_id()``), for frames every ``period`` seconds, with a depth image
    when ``depth``. Adds the engine of ``config.renderer`` (`make_render_engine`) named
    ``config.renderer_name`` to ``scene_graph`` if it has none. With
    ``config.distortion`` the renderer draws a pinhole image wide enough for what the lens
    sees, warped into the image that lens gives (`ImageDistortion`). ``camera``: the model of
    ``config`` when the caller has made it (``config.model()``).
    """
    camera = camera or config.model()
    lenses = {}
    if any(config.distortion):  # the lens, before the sensor's noise
        lenses = {kind: builder.AddNamedSystem(f"{name}_{kind}_lens", ImageDistortion(
            camera, config.distortion, kind)) for kind in (("color", "depth") if depth
                                                           else ("color",))}
    rendered = lenses["color"].ideal_camera if lenses else camera
    if not scene_graph.HasRenderer(config.renderer_name):
        scene_graph.AddRenderer(config.renderer_name, make_render_engine(config.renderer))
    core = RenderCameraCore(config.renderer_name, render_camera_info(rendered),
                            ClippingRange(config.clipping_near, config.clipping_far),
                            RigidTransform())
    sensor = builder.AddNamedSystem(name, RgbdSensor(
        parent_id, X_PC, ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(config.depth_min, config.depth_max))))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    color = sensor.color_image_output_port()
    depth_image = sensor.depth_image_32F_output_port() if depth else None
    if lenses:
        builder.Connect(color, lenses["color"].get_input_port())
        color = lenses["color"].get_output_port()
        if depth:
            builder.Connect(depth_image, lenses["depth"].get_input_port())
            depth_image = lenses["depth"].get_output_port()
    if config.noise_stddev > 0:
        noise = builder.AddNamedSystem(f"{name}_noise", ColorImageNoise(
            config.width, config.height, config.noise_stddev, config.noise_seed, 1.0 / period))
        builder.Connect(color, noise.get_input_port())
        color = noise.get_output_port()
    return RenderedCamera(sensor, color, depth_image, camera, period)


def make_render_engine(renderer: str):
    """A new render engine: ``"vtk"`` is `RenderEngineVtk`; ``"gl"`` is `RenderEngineGl` (a
    frame 2.7x sooner here) where GL can run, else `RenderEngineVtk`. VTK draws through EGL,
    except once the process has made a GL engine: EGL then cannot make VTK's context current
    (EGL_BAD_ACCESS), and VTK draws through GLX on GL's X display (a VTK engine made before
    the first GL one cannot render after it)."""
    if renderer == "gl" and gl_problem() is None:
        return MakeRenderEngineGl(RenderEngineGlParams())
    gl_asked = gl_problem.cache_info().currsize > 0  # asked (and cached) in this process
    backend = "GLX" if gl_asked and gl_problem() is None else "EGL"
    return MakeRenderEngineVtk(RenderEngineVtkParams(backend=backend))


@functools.cache
def gl_problem() -> str | None:
    """Why GL cannot render in this process (warned once), or None when it can (and a GL
    context exists)."""
    try:
        x_display()
        MakeRenderEngineGl(RenderEngineGlParams())
        return None
    except (NoDisplay, RuntimeError) as error:
        LOGGER.warning("ibvs-sim: warning: camera.renderer: gl cannot run here (%s); "
                       "rendering with vtk", error)
        return str(error)


def connect_to_extractor(builder, camera: RenderedCamera, extractor) -> None:
    """Connects the camera's images to a `FeatureExtractor`'s inputs, checking at build time
    that they agree: same intrinsics, and a depth image when the extractor wants one."""
    if extractor.camera != camera.camera:
        raise FieldError("camera", f"the extractor's ({extractor.camera}) differs from the "
                         f"rendered camera's ({camera.camera})")
    wants_depth = extractor.HasInputPort("depth_image")
    if wants_depth and camera.depth_image is None:
        raise FieldError("depth", "the rendered camera must render a depth image for an "
                         "extractor that reads one")
    builder.Connect(camera.color_image, extractor.GetInputPort("color_image"))
    if wants_depth:
        builder.Connect(camera.depth_image, extractor.GetInputPort("depth_image"))


class ColorImageNoise(LeafSystem):
    """Adds Gaussian noise to the RGB channels of a color image, a pure function of the frame
    index ``round(t * rate_hz)`` and ``seed`` (so reruns see the same noise).

    .. pydrake_system::

        name: ColorImageNoise
        input_ports:
        - color_image
        output_ports:
        - color_image
    """

    def __init__(self, width: int, height: int, stddev: float, seed: int, rate_hz: float):
        super().__init__()
        self._stddev, self._seed, self._rate = float(stddev), int(seed), float(rate_hz)
        model = AbstractValue.Make(ImageRgba8U(width, height))
        self.DeclareAbstractInputPort("color_image", model)
        self.DeclareAbstractOutputPort("color_image", lambda: model.Clone(), self._calc,
                                       {self.all_input_ports_ticket(), self.time_ticket()})

    def _calc(self, context, output):
        clean = self.get_input_port().Eval(context)
        frame = int(round(context.get_time() * self._rate))
        image = output.get_mutable_value()
        image.resize(clean.width(), clean.height())
        image.mutable_data[:, :, :3] = with_noise(
            clean.data[:, :, :3], self._stddev, np.random.default_rng([self._seed, frame]))
        image.mutable_data[:, :, 3] = clean.data[:, :, 3]


def with_noise(rgb: np.ndarray, stddev: float, rng: np.random.Generator) -> np.ndarray:
    """The uint8 image ``rgb`` with Gaussian noise of ``stddev`` (0-255 levels) from ``rng``
    added to each channel of each pixel, rounded and clipped as a sensor's 8 bits are."""
    noisy = rgb.astype(np.float32) + rng.normal(0.0, stddev, rgb.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
