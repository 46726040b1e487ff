"""The run in Drake's Meshcat: `--meshcat` shows it live in a browser (the URL is printed; the
run is paced at real time so it can be watched), `--meshcat-html FILE.html` saves a replay of
the whole run that opens in a browser with no server.

Both draw the SceneGraph's illustration geometry (the arm, the target board, the free camera's
body) with `MeshcatVisualizer`, and record the run into a Meshcat animation, published when the
run ends (so a live browser can replay it too) and saved by `Meshcat.StaticHtml`. The view
opens framing what the loop names as its scene (`Loop.scene_points`: the target, the camera,
the arm's base), from the front right and above.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer

from diagrams.scenarios.loop import Loop, RunHook
from ibvs.validation import FieldError


class MeshcatView(RunHook):
    """Meshcat for a run: live (``live``) and/or saved to ``html`` when the run ends."""

    def __init__(self, live: bool = False, html=None):
        self.live = live
        self.html = None if html is None else Path(html)
        self.meshcat = self.visualizer = None

    def add_to_diagram(self, builder, query_port, extractor) -> None:
        if query_port is None:
            raise FieldError("--meshcat", "and --meshcat-html need a scene to show: this run has "
                             "none (a free camera with camera.kind synthetic)")
        drake = logging.getLogger("drake")
        level = drake.level
        if not self.live:  # a replay only: no server to announce
            drake.setLevel(logging.WARNING)
        try:
            self.meshcat = Meshcat()
        finally:
            drake.setLevel(level)
        if self.live:
            print(f"  Meshcat: {self.meshcat.web_url()} (it closes when the run ends; "
                  "--meshcat-wait keeps it open until Ctrl-C)")
        self.visualizer = MeshcatVisualizer.AddToBuilder(builder, query_port, self.meshcat)

    def start(self, loop: Loop, simulator) -> None:
        if self.live:
            simulator.set_target_realtime_rate(1.0)
        eye, target = framing_view(loop.scene_points(simulator.get_context()))
        self.meshcat.SetCameraPose(eye, target)
        self.visualizer.StartRecording()

    def finish(self, loop: Loop, root_context) -> dict:
        self.visualizer.StopRecording()
        self.visualizer.PublishRecording()
        if self.html is None:
            return {}
        self.html.parent.mkdir(parents=True, exist_ok=True)
        self.html.write_text(self.meshcat.StaticHtml())
        return {"meshcat_html": str(self.html.resolve())}


    def wait(self) -> None:
        """Keeps serving the live view (the run's replay) until Ctrl-C."""
        print(f"  Meshcat: {self.meshcat.web_url()} serves the replay until Ctrl-C", flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass


# From where the view looks at the scene: in front of it (-y), to the right (+x) and above.
VIEW_DIRECTION = np.array([0.9, -1.0, 0.7]) / np.linalg.norm([0.9, -1.0, 0.7])
VIEW_DISTANCE_FACTOR = 2.5  # times the scene's radius
MIN_SCENE_RADIUS_M = 0.3


def framing_view(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(eye, target) of a view whose target is the centre of ``points`` (N, 3) and which sees
    them all."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = max(MIN_SCENE_RADIUS_M, float(np.max(np.linalg.norm(points - centre, axis=1))))
    return centre + VIEW_DISTANCE_FACTOR * radius * VIEW_DIRECTION, centre
