"""The run report page: what it holds, and its command line (the browser checks are in
test_browser.py)."""

import re

import pytest

from diagrams.cli.main import main


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_report_command_writes_one_page_with_the_run(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["example-7.1", "--max-time", "2", "--out", str(run), "--quiet"]) == 1
    assert main(["report", str(run)]) == 0
    assert f"wrote {run / 'report.html'}" in capsys.readouterr().out
    page = (run / "report.html").read_text()
    rows = re.findall(r"<tr><td[^>]*>([^<]+)</td>", page)
    assert rows[0] == "status" and {"final_error_px", "max_depth", "iterations"} <= set(rows)
    figures = re.findall(r'<img src="(figures/[^"]+)"', page)
    assert len(figures) == 5 and all((run / figure).is_file() for figure in figures)
    assert "kind: free-camera" in page  # the scenario, as YAML
    assert "http" not in page  # nothing fetched from the internet
    assert "<video" not in page and "<iframe" not in page  # none was written


@pytest.mark.slow  # a few seconds: out of `make test-fast`
def test_report_after_a_run_and_its_siblings(tmp_path):
    run = tmp_path / "run"
    assert main(["eye-in-hand", "--camera", "synthetic", "--max-time", "0.2", "--quiet",
                 "--out", str(run), "--meshcat-html", str(tmp_path / "replay.html"),
                 "--report"]) == 1
    page = (run / "report.html").read_text()
    assert '<iframe src="replay.html"' in page and (run / "replay.html").is_file()


def test_report_needs_a_run_folder(tmp_path, capsys):
    assert main(["free-camera", "--json", str(tmp_path / "m.json"), "--report"]) == 2
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and err[0].startswith("ibvs-sim: error: --report: needs a results")
    assert "not a run folder" in err[1]
