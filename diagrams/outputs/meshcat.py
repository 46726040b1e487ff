"""The run in Drake's Meshcat: `--meshcat` shows it live in a browser (the URL is printed; the
run is paced at real time so it can be watched), `--meshcat-html FILE.html` saves a replay of
the whole run that opens in a browser with no server.

Both draw the SceneGraph's illustration geometry (the arm, the target board, the free camera's
body) with `MeshcatVisualizer`, and record the run into a Meshcat animation, published when the
run ends (so a live browser can replay it too) and saved by `Meshcat.StaticHtml`.
"""

from __future__ import annotations

from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatVisualizer

from diagrams.run.loop import Loop, RunHook


def add_meshcat_options(parser) -> None:
    """Adds ``--meshcat`` and ``--meshcat-html FILE`` to a run command."""
    parser.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat "
                        "(prints the URL; paced at real time)")
    parser.add_argument("--meshcat-html", type=Path, metavar="FILE", help="save a replay of "
                        "the run in Meshcat as a standalone HTML file")


class MeshcatView(RunHook):
    """Meshcat for a run: live (``live``) and/or saved to ``html`` when the run ends."""

    def __init__(self, live: bool = False, html=None):
        self.live = live
        self.html = None if html is None else Path(html)
        self.meshcat = self.visualizer = None

    def add_to_diagram(self, builder, query_port, extractor) -> None:
        if query_port is None:
            raise ValueError("--meshcat and --meshcat-html need a scene to show: this run has "
                             "none (a free camera with camera.kind synthetic)")
        self.meshcat = Meshcat()
        if self.live:
            print(f"  Meshcat: {self.meshcat.web_url()}")
        self.visualizer = MeshcatVisualizer.AddToBuilder(builder, query_port, self.meshcat)

    def start(self, loop: Loop, simulator) -> None:
        if self.live:
            simulator.set_target_realtime_rate(1.0)
        self.visualizer.StartRecording()

    def finish(self, loop: Loop, root_context) -> dict:
        self.visualizer.StopRecording()
        self.visualizer.PublishRecording()
        if self.html is None:
            return {}
        self.html.parent.mkdir(parents=True, exist_ok=True)
        self.html.write_text(self.meshcat.StaticHtml())
        return {"meshcat_html": str(self.html)}
