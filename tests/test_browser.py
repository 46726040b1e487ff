"""A run's report page and its Meshcat replay, looked at in a real browser (headless Chromium):
the page loads with no console error, every figure loads, the video plays (its duration), and
the replay's canvas shows the scene. Skipped, saying how to install it, without Chromium."""

import re
import shutil
import subprocess

import numpy as np
import pytest
from PIL import Image
from pydrake.geometry import Meshcat

from diagrams.cli.main import main

CHROMIUM = next((path for path in map(shutil.which, ("chromium", "chromium-browser",
                                                      "google-chrome")) if path), None)
pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    CHROMIUM is None, reason="needs Chromium: apt-get install chromium (Debian)")]
HEADLESS = ["--headless=new", "--no-sandbox", "--use-gl=swiftshader",
            "--enable-unsafe-swiftshader", "--disable-gpu-sandbox", "--mute-audio"]
DARK = 60  # gray level: the dots and the camera body; Meshcat's empty scene has none this dark


def chromium(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, *HEADLESS, *args], capture_output=True, text=True,
                          timeout=timeout)


def load(page) -> tuple[str, list[str]]:
    """The DOM of ``page`` once its scripts ran, and the console messages it logged."""
    result = chromium("--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000",
                      "--dump-dom", page.as_uri())
    return result.stdout, [line for line in result.stderr.splitlines() if "CONSOLE" in line]


def dark_pixels(screenshot) -> int:
    """Dark pixels of a screenshot below its top bar (Meshcat's controls)."""
    gray = np.asarray(Image.open(screenshot).convert("L"))[40:]
    return int(np.count_nonzero(gray < DARK))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A short rendered free-camera run with its video, its replay and its page."""
    out = tmp_path_factory.mktemp("browser") / "run"
    status = main(["free-camera", "--camera", "rendered", "--max-time", "1.0", "--quiet",
                   "--out", str(out), "--video", str(out.parent / "camera.mp4"),
                   "--meshcat-html", str(out.parent / "replay.html"), "--report"])
    assert status == 1  # max_time: a second is not enough to converge
    return out


def test_the_console_check_catches_an_error(tmp_path):
    """The check below would fail: a page with a script error logs it to the console."""
    page = tmp_path / "broken.html"
    page.write_text("<html><body><script>undefined_function();</script></body></html>")
    _, console = load(page)
    assert any("undefined_function" in line for line in console)


def test_the_report_loads_every_figure_and_the_video_with_no_console_error(run_dir):
    dom, console = load(run_dir / "report.html")
    assert console == []
    loaded = re.search(r'id="loaded" data-figures="(\d+)/(\d+)"[^>]* data-video-duration="([\d.]+)"',
                       dom)
    assert loaded, dom[dom.find('id="loaded"') - 20:][:300]
    figures, total, duration = int(loaded[1]), int(loaded[2]), float(loaded[3])
    assert figures == total == 5
    assert duration == pytest.approx(1.0, abs=0.1)  # 25 frames at 25 frames per second
    assert "converged" not in dom.split("<h2>")[0] and "max_time" in dom  # the status first


def test_the_replay_shows_the_scene(run_dir, tmp_path):
    empty = tmp_path / "empty.html"
    empty.write_text(Meshcat().StaticHtml())
    for page, shot in ((run_dir / "replay.html", tmp_path / "replay.png"),
                       (empty, tmp_path / "empty.png")):
        for attempt in range(3):  # headless Chromium's virtual time on Meshcat's animated
            try:  # WebGL page hangs now and then (one run in four here); a run takes 10 s
                chromium("--window-size=1000,700", "--virtual-time-budget=8000",
                         f"--screenshot={shot}", page.as_uri(), timeout=90)
                break
            except subprocess.TimeoutExpired:
                if attempt == 2:
                    raise
    assert dark_pixels(tmp_path / "empty.png") == 0  # the measure sees nothing in no scene
    assert dark_pixels(tmp_path / "replay.png") > 200  # the board's dots, the camera body


def test_a_sweep_page_loads_its_figures_with_no_console_error(tmp_path):
    from dask.distributed import Client

    from diagrams.sweep.execute import sweep
    from diagrams.sweep.spec import load_sweep
    spec_file = tmp_path / "small.yaml"
    spec_file.write_text("""
scenario: visp-4pts
base:
  camera_pose_initial:
    translation: !UniformVector {min: [-0.3, -0.2, -1.1], max: [0.2, 0.2, -0.8]}
  controller.tolerance: 1.0e-4
grid: {controller.interaction: [current, desired]}
samples: 30
""")
    with Client(processes=False, dashboard_address=None) as client:
        sweep(load_sweep(spec_file), tmp_path / "out", client=client, progress=False)
    dom, console = load(tmp_path / "out" / "report.html")
    assert console == []
    loaded = re.search(r'id="loaded" data-figures="(\d+)/(\d+)"', dom)
    assert loaded and int(loaded[1]) == int(loaded[2]) == 4, dom[:500]
    assert "controller.interaction=desired" in dom.replace("<wbr>", "") and "60 runs" in dom


def test_a_sweep_page_fits_a_1400_px_window(tmp_path):
    """Its tables (the summary, the runs that did not converge, with a vector sampled and a
    grid) and figures are no wider than the window, and no table scrolls sideways in it."""
    sweep = tmp_path / "wide.yaml"
    sweep.write_text(
        "scenario: example-7.1\n"
        "base:\n"
        "  camera_pose_initial:\n"
        "    rotation: !Rpy {deg: !UniformVector {min: [0, 0, 0], max: [60, 60, 179]}}\n"
        "  controller: {period: 0.04}\n"
        "  max_time: 3.0\n"
        "grid:\n"
        "  controller.interaction: [current, desired, mean]\n"
        "  controller.gain: [0.5, 2.0]\n"
        "samples: 20\n"
        "engine: batch\n")
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--quiet"]) == 0
    page = out / "report.html"
    assert "Runs that did not converge" in page.read_text()
    result = chromium("--window-size=1400,900", "--virtual-time-budget=10000", "--dump-dom",
                      page.as_uri())
    width = re.search(r'data-page-width="(\d+)"', result.stdout)
    assert width, result.stdout[:500]
    assert int(width[1]) <= 1400
    scrolling = re.search(r'data-tables-scrolling="(\d+)"', result.stdout)
    assert scrolling and int(scrolling[1]) == 0, result.stdout[:2000]
