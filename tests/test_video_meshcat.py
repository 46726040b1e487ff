"""What a run shows: figures (--plots), the camera video (--video), the Meshcat replay
(--meshcat-html); the video costs no render of its own; options that cannot apply are bad
input (exit status 2)."""

import base64
import json
import re
import subprocess

import cv2
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from cameras import rendering
from diagrams.cli.main import main
from diagrams.outputs.plots import FIGURE_SIZE_PX

pytestmark = pytest.mark.slow  # renders or executes whole runs

ARM_FIGURES = {"image_trajectories.png", "camera_coordinates.png", "min_singular_value.png",
               "error_norm.png", "camera_twist.png", "joint_positions.png", "joint_torques.png",
               "arm_control.png"}
MESHCAT_FPS = 64  # MeshcatVisualizer's default publish rate, the recording's frame rate


def video_frames(path) -> list[np.ndarray]:
    """Every frame of a video file, BGR."""
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            return frames
        frames.append(frame)


def video_codec(path) -> str:
    """The first video stream's codec, as the ffmpeg of imageio-ffmpeg reports it."""
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                           capture_output=True, text=True)
    return re.search(r"Stream #0:0.*?Video: (\S+)", probe.stderr)[1]


def messages(html: str) -> list[bytes]:
    """The Meshcat messages StaticHtml embeds (base64 msgpack)."""
    return [base64.b64decode(blob) for blob in re.findall(r"base64,([A-Za-z0-9+/=]+)", html)]


def animation(html: str) -> bytes:
    """The recorded animation."""
    animations = [message for message in messages(html) if b"set_animation" in message]
    assert len(animations) == 1
    return animations[0]


def window(frame_bgr: np.ndarray, u: float, v: float, half: int = 25):
    """The pixels around (u, v) and their column and row indices."""
    u0, v0 = int(round(u)) - half, int(round(v)) - half
    patch = frame_bgr[v0:v0 + 2 * half + 1, u0:u0 + 2 * half + 1].astype(int)
    rows, cols = np.mgrid[v0:v0 + patch.shape[0], u0:u0 + patch.shape[1]]
    return patch, cols, rows


def dark_centroid(frame_bgr, u, v) -> np.ndarray:
    """(u, v) centroid of the dark (dot) pixels near (u, v)."""
    patch, cols, rows = window(frame_bgr, u, v)
    dark = patch.max(axis=2) < 80
    return np.array([cols[dark].mean(), rows[dark].mean()])


def count_dominant(frame_bgr, u, v, channel: int) -> int:
    """Pixels near (u, v) where the BGR ``channel`` exceeds both others by 80 levels."""
    patch, _, _ = window(frame_bgr, u, v)
    others = np.delete(patch, channel, axis=2).max(axis=2)
    return int(np.count_nonzero(patch[:, :, channel] - others > 80))


def test_eye_in_hand_writes_figures_video_and_replay(tmp_path):
    run = tmp_path / "run"
    status = main(["eye-in-hand", "--max-time", "1", "--out", str(run),
                   "--plots", str(run / "plots"), "--video", str(run / "camera.mp4"),
                   "--meshcat-html", str(run / "replay.html")])
    assert status == 1  # max_time
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["status"] == "max_time"

    pngs = sorted(path.name for path in (run / "plots").glob("*.png"))
    assert set(pngs) == ARM_FIGURES
    for name in pngs:
        assert Image.open(run / "plots" / name).size == FIGURE_SIZE_PX

    frames = video_frames(run / "camera.mp4")
    assert video_codec(run / "camera.mp4").startswith("h264")  # what browsers play
    assert metrics["frames_rendered"] == 25  # t = 0, 0.04, ..., 0.96
    assert len(frames) == metrics["video"]["frames"] == metrics["frames_rendered"]
    assert all(frame.shape == (480, 640, 3) for frame in frames)
    # Frame k carries the detections made on it: the extractor's results for frame k, which
    # the run records as sample k. The board moves up to 6 px per frame here.
    series = np.load(run / "trajectory.npz")
    for k in (4, 8, 12):
        detected, before = series["features_px"][k], series["features_px"][k - 1]
        assert np.all(series["visible"][k])
        dots = np.array([dark_centroid(frames[k], u, v) for u, v in detected])
        assert np.max(np.linalg.norm(dots - detected, axis=1)) < 1.0
        assert np.max(np.linalg.norm(dots - before, axis=1)) > 4.0  # not the frame before's
        for u, v in detected:
            assert count_dominant(frames[k], u, v, channel=1) > 100  # the green circle
    for u, v in series["desired_features_px"]:
        assert count_dominant(frames[0], u, v, channel=0) > 100  # the blue ring

    html = (run / "replay.html").read_text()
    assert len(html) > 1_000_000  # Meshcat's viewer, the scene's meshes and the animation
    recorded = animation(html)
    assert b"six_dof_arm" in recorded and b"target_board" in recorded
    # One key per recorded frame on each track (position, quaternion) of each animated body.
    assert recorded.count(b"\xa4time") >= 2 * (MESHCAT_FPS * metrics["sim_time_s"] + 1)

    # `ibvs-sim plot` redraws the same figures from the saved run.
    assert main(["plot", str(run)]) == 0
    for name in pngs:
        redrawn = np.asarray(Image.open(run / "figures" / name))
        assert np.array_equal(redrawn, np.asarray(Image.open(run / "plots" / name)))


@pytest.fixture
def count_renders(monkeypatch):
    """Counts the color frames computed, with the camera's noise on: ColorImageNoise computes
    its output once each time the sensor's image (its only input) is evaluated anew."""
    calls = []
    calc = rendering.ColorImageNoise._calc

    def counting(self, context, output):
        calls.append(context.get_time())
        calc(self, context, output)

    monkeypatch.setattr(rendering.ColorImageNoise, "_calc", counting)
    return calls


def test_the_video_renders_no_frame_of_its_own(tmp_path, count_renders):
    config = tmp_path / "noisy.yaml"
    config.write_text("camera: {noise_stddev: 2.0}\n")
    runs = {}
    for video in (None, tmp_path / "camera.gif"):
        count_renders.clear()
        out = tmp_path / ("video" if video else "plain")
        options = ["--video", str(video)] if video else []
        assert main(["eye-in-hand", "--config", str(config), "--max-time", "1",
                     "--out", str(out), *options]) == 1
        metrics = json.loads((out / "metrics.json").read_text())
        assert len(count_renders) == metrics["frames_rendered"] == 25
        runs[video is not None] = (metrics, np.load(out / "trajectory.npz"))
    metrics, series = runs[True]
    gif = Image.open(tmp_path / "camera.gif")
    assert gif.n_frames == metrics["video"]["frames"] == metrics["frames_rendered"]
    assert gif.size == (640, 480)
    # Watching changes nothing.
    for key in ("q", "tau", "features_px"):
        assert np.array_equal(series[key], runs[False][1][key])


def test_rendered_free_camera_video_and_replay_show_the_camera(tmp_path):
    video, html = tmp_path / "camera.mp4", tmp_path / "replay.html"
    assert main(["free-camera", "--camera", "rendered", "--max-time", "0.4",
                 "--out", str(tmp_path), "--video", str(video),
                 "--meshcat-html", str(html)]) == 1
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    frames = video_frames(video)
    assert len(frames) == metrics["frames_rendered"] == 10
    assert frames[0].shape == (480, 640, 3)
    # The free camera's body is in the scene, and moves in the replay.
    assert any(b"set_object" in message and b"camera_body/body" in message
               for message in messages(html.read_text()))
    assert b"camera_body" in animation(html.read_text())


def test_synthetic_eye_in_hand_replays_the_arm(tmp_path):
    html = tmp_path / "replay.html"
    assert main(["eye-in-hand", "--camera", "synthetic", "--max-time", "0.2",
                 "--out", str(tmp_path), "--meshcat-html", str(html)]) == 1
    assert b"six_dof_arm" in animation(html.read_text())


BAD_OPTIONS = {
    "video of a synthetic camera": (["free-camera", "--video", "v.mp4"],
                                    "--video: needs a rendered camera"),
    "video of unknown type": (["free-camera", "--camera", "rendered", "--video", "v.avi"],
                              "--video: must end in .mp4 or .gif"),
    "Meshcat with no scene": (["example-7.1", "--meshcat-html", "r.html"],
                              "need a scene to show"),
}


@pytest.mark.parametrize("options, message", BAD_OPTIONS.values(), ids=list(BAD_OPTIONS))
def test_options_that_cannot_apply_are_status_2(tmp_path, capsys, monkeypatch, options,
                                                message):
    monkeypatch.chdir(tmp_path)
    assert main([*options, "--max-time", "0.1", "--out", "run"]) == 2
    error = capsys.readouterr().err
    assert message in error and len(error.strip().splitlines()) == 1
    assert not any(tmp_path.glob("v.*")) and not (tmp_path / "r.html").exists()
