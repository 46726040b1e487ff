"""A run's page written by the process forked as the run starts, or, where that process is
gone, in the run's own process: the same page either way."""

import os
import signal

import numpy as np
import pytest

from diagrams.outputs import page_process
from diagrams.outputs.page_process import PageProcess
from diagrams.outputs.plots import FIGURE_SIZE_PX
from diagrams.outputs.report import FIGURES_DIR
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario
from diagrams.outputs.files import save_run
from ibvs.validation import FieldError

pytestmark = pytest.mark.skipif((os.cpu_count() or 1) < 2 or not hasattr(os, "fork"),
                                reason="one core or no fork: no page process")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    save_run(folder, run(load_scenario("free-camera", overrides={"max_time": 0.3})))
    return folder


def figures_of(folder):
    import imageio.v3 as iio
    return {path.name: iio.imread(path) for path in sorted((folder / FIGURES_DIR).glob("*.png"))}


def test_the_process_writes_the_page_the_run_would_and_leaves(run_dir, monkeypatch):
    pages = PageProcess()
    child = pages.pid
    assert child

    def not_here(folder):
        raise AssertionError("the page was written by the run's process")
    monkeypatch.setattr(page_process, "here", not_here)
    page = pages.write(run_dir)
    monkeypatch.undo()
    assert page == (run_dir / "report.html").resolve() and page.is_file()
    by_child = figures_of(run_dir)
    with pytest.raises(ChildProcessError):  # reaped
        os.waitpid(child, os.WNOHANG)
    PageProcess(fork=False).write(run_dir)  # the same page, drawn here
    here = figures_of(run_dir)
    assert by_child.keys() == here.keys() and len(here) >= 4
    for name, image in here.items():
        assert image.shape[:2] == FIGURE_SIZE_PX[::-1]
        assert np.array_equal(image, by_child[name]), name


def test_a_process_gone_leaves_the_page_to_the_run_and_one_not_needed_is_ended(run_dir):
    pages = PageProcess()
    os.kill(pages.pid, signal.SIGKILL)
    (run_dir / "report.html").unlink()
    assert pages.write(run_dir).is_file()
    unused = PageProcess()
    child = unused.pid
    unused.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(child, os.WNOHANG)


def test_a_folder_that_is_not_a_run_is_the_writers_error(tmp_path):
    with pytest.raises(FieldError, match="not a run folder"):
        PageProcess().write(tmp_path)
