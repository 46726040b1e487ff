"""A video of the rendered camera's view with the features drawn over it: `--video FILE.mp4`
(H.264, yuv420p, which browsers play: imageio with the ffmpeg that the imageio-ffmpeg wheel
carries) or `FILE.gif` (Pillow), one video frame per camera frame.

No frame costs a render of its own. `RgbdSensor` renders when its image is evaluated with a new
context. `ProcessedFrames` evaluates the image in a periodic discrete update at the extractor's
period: the simulator computes all the discrete updates at t_k from one context, so it and the
extractor share the one rendered image. (Evaluating the image in the run's monitor, before the
updates, does not work with the arm: a discrete MultibodyPlant with sampled output ports, the
default, steps by an unrestricted update, applied before the discrete updates are computed, and
that invalidates the image: two renders per frame, measured.)

Drawn on each frame: the desired features (blue rings), the features the extractor found in
that frame (green circles with a cross, only the visible ones), the time and the extractor's
status.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np
from PIL import Image  # Pillow, which matplotlib (the figures) brings
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from diagrams.scenarios.loop import Loop, RunHook
from cameras.feature_extractor import FeatureExtractor
from cameras.lens import distort_normalized
from ibvs.validation import FieldError

VIDEO_SUFFIXES = (".mp4", ".gif")
MP4_CODEC, MP4_PIXEL_FORMAT = "libx264", "yuv420p"  # H.264 as browsers play it
DESIRED_RGB = (0, 90, 255)
DETECTED_RGB = (0, 255, 0)
TEXT_RGB = (0, 0, 0)
SUBPIXEL_BITS = 4  # cv2 drawing with fixed-point sub-pixel centres
EXTRACTOR_RESULTS = ("features_px", "visible", "status")


class ProcessedFrames(LeafSystem):
    """Hands each color frame the extractor processes, with the extractor's results for it, to
    ``on_frame(t, rgb, features_px, visible, status)``; it renders nothing of its own.

    .. pydrake_system::

        name: ProcessedFrames
        input_ports:
        - color_image
        - features_px
        - visible
        - status

    Connect ``color_image`` to the extractor's image source and the others to the extractor's
    outputs of the same names. A periodic discrete update at the extractor's period and offset
    takes the frame of t_k together with the extractor's update. The extractor's outputs at t_k
    are still its results for frame k-1, so frame k is held (in this object, outside the
    context) and handed on at t_{k+1}, or by ``flush`` after the run. The state counts the
    frames taken.
    """

    def __init__(self, extractor: FeatureExtractor, on_frame):
        super().__init__()
        camera = extractor.camera
        self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width, camera.height)))
        for name in EXTRACTOR_RESULTS:
            self.DeclareVectorInputPort(name, extractor.GetOutputPort(name).size())
        self._taken = self.DeclareDiscreteState(1)
        event = extractor.GetUniquePeriodicDiscreteUpdateAttribute()
        self.period = event.period_sec()
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, event.offset_sec(), self._take)
        self.on_frame = on_frame
        self.held = None  # (t, RGB) of the last frame taken, until its results are out

    def frames_taken(self, context) -> int:
        return int(context.get_discrete_state(self._taken).value()[0])

    def flush(self, context) -> None:
        """Hands on the held frame, whose results the extractor's outputs now hold."""
        if self.held is not None:
            t, rgb = self.held
            self.held = None
            self.on_frame(t, rgb, *(self.GetInputPort(name).Eval(context)
                                    for name in EXTRACTOR_RESULTS))

    def _take(self, context, discrete_state):
        self.flush(context)
        image = self.GetInputPort("color_image").Eval(context)
        self.held = (context.get_time(), np.array(image.data[:, :, :3]))
        discrete_state.get_mutable_vector(self._taken).SetFromVector(
            [self.frames_taken(context) + 1])


class CameraVideo(RunHook):
    """Writes the rendered camera's frames, with the features drawn, to ``path`` (.mp4 or
    .gif; anything else raises ValueError)."""

    def __init__(self, path):
        self.path = Path(path)
        if self.path.suffix.lower() not in VIDEO_SUFFIXES:
            raise FieldError("--video", f"must end in {' or '.join(VIDEO_SUFFIXES)} "
                             f"(got {self.path})")
        self.frames = self.writer = self.error = None
        self.write_time_s = 0.0

    def add_to_diagram(self, builder, query_port, extractor) -> None:
        if extractor is None:
            raise FieldError("--video", "needs a rendered camera (camera.kind is synthetic)")
        self.frames = builder.AddNamedSystem("video_frames",
                                             ProcessedFrames(extractor, self.write))
        self.status_type = extractor.Status  # the extractor's own status values
        builder.ConnectToSame(extractor.GetInputPort("color_image"),
                              self.frames.GetInputPort("color_image"))
        for name in EXTRACTOR_RESULTS:
            builder.Connect(extractor.GetOutputPort(name), self.frames.GetInputPort(name))

    def start(self, loop: Loop, simulator) -> None:
        camera = loop.believed_camera  # the desired image drawn where the lens puts it
        self.desired_px = camera.normalized_to_pixel(distort_normalized(
            loop.law.s_desired.reshape(-1, 2), loop.resolved.believed_distortion))
        open_writer = Mp4Writer if self.path.suffix.lower() == ".mp4" else GifWriter
        self.guarded(lambda: open_writer(self.path, self.frames.period,
                                         (camera.width, camera.height)))

    def guarded(self, action):
        """``action()``'s value; a failure stops the video (reported by ``finish``), never the
        run: the writer runs inside the simulation's updates."""
        try:
            self.writer = action()
        except Exception as error:  # noqa: BLE001 -- an optional output never costs the run
            self.error, self.writer = f"{type(error).__name__}: {error}", None

    def write(self, t, rgb, features_px, visible, status) -> None:
        if self.writer is None:
            return
        start = time.perf_counter()
        detected = features_px.reshape(-1, 2)[visible > 0.5]
        text = f"t = {t:.2f} s  {self.status_type(int(status[0])).name}"
        writer = self.writer
        self.guarded(lambda: writer.write(draw_overlay(rgb, detected, self.desired_px, text))
                     or writer)
        self.write_time_s += time.perf_counter() - start

    def finish(self, loop: Loop, root_context) -> dict:
        context = self.frames.GetMyContextFromRoot(root_context)
        self.frames.flush(context)
        if self.writer is not None:
            writer = self.writer
            self.guarded(lambda: writer.close())
        if self.error is not None:
            raise RuntimeError(f"--video: {self.error}")
        return {"video": {"file": str(self.path.resolve()),
                          "frames": self.frames.frames_taken(context),
                          "write_time_s": self.write_time_s}}


def draw_overlay(rgb: np.ndarray, detected_px: np.ndarray, desired_px: np.ndarray,
                 text: str) -> np.ndarray:
    """``rgb`` (H, W, 3, modified in place) with the desired features as blue rings, the
    detected ones as green circles with a cross, and ``text`` at the top left."""
    scale = 1 << SUBPIXEL_BITS
    size = max(4, min(rgb.shape[:2]) // 60)  # symbol radius in pixels
    line = cv2.LINE_AA
    for u, v in np.rint(np.asarray(desired_px) * scale).astype(int):
        cv2.circle(rgb, (u, v), (size + 2) * scale, DESIRED_RGB, 2, line, SUBPIXEL_BITS)
    for u, v in np.rint(np.asarray(detected_px) * scale).astype(int):
        cv2.circle(rgb, (u, v), size * scale, DETECTED_RGB, 2, line, SUBPIXEL_BITS)
        for du, dv in ((size, 0), (0, size)):
            cv2.line(rgb, (u - du * scale, v - dv * scale), (u + du * scale, v + dv * scale),
                     DETECTED_RGB, 1, line, SUBPIXEL_BITS)
    cv2.putText(rgb, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT_RGB, 1, line)
    return rgb


class Mp4Writer:
    """H.264 MP4 through imageio's ffmpeg writer. yuv420p needs even sizes: an odd width or
    height is padded by one pixel (macro_block_size 2)."""

    def __init__(self, path: Path, period: float, size: tuple[int, int]):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = imageio.get_writer(path, format="FFMPEG", fps=1.0 / period,
                                         codec=MP4_CODEC, pixelformat=MP4_PIXEL_FORMAT,
                                         macro_block_size=2, ffmpeg_log_level="error")

    def write(self, rgb: np.ndarray) -> None:
        self.writer.append_data(rgb)

    def close(self) -> None:
        self.writer.close()


class GifWriter:
    """An animated GIF through Pillow, written on close (frames held as 255-colour images)."""

    def __init__(self, path: Path, period: float, size: tuple[int, int]):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.duration_ms = path, max(10, round(1000 * period))
        self.frames = []

    def write(self, rgb: np.ndarray) -> None:
        self.frames.append(Image.fromarray(rgb).quantize(colors=255))

    def close(self) -> None:
        if self.frames:
            self.frames[0].save(self.path, save_all=True, append_images=self.frames[1:],
                                duration=self.duration_ms, loop=0)
