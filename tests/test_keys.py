"""Every key a run writes is documented, with its unit, in one table (diagrams.outputs.keys),
and docs/keys.md says the same; a RunResult writes its folder and its page."""

from pathlib import Path

import pytest

import diagrams
from diagrams.outputs import keys
from diagrams.outputs.files import METRICS_FILE, SCENARIO_FILE, SERIES_FILE
from diagrams.run.monitor import STATUSES
from diagrams.sweep import engines
from ibvs.validation import FieldError

REPOSITORY = Path(__file__).resolve().parents[1]

# One run of each kind and of each way of measuring (short: the keys are written whatever the
# outcome).
RUNS = {
    "free camera, synthetic": ("example-7.1", {"max_time": 0.3}),
    "free camera, rendered": ("example-7.2-rendered", {"max_time": 0.3}),
    "free camera, estimated depth": ("example-7.2-rendered", {
        "max_time": 0.3, "extractor.depth_source": "estimated"}),
    "eye-in-hand, synthetic": ("eye-in-hand", {"max_time": 0.3, "camera.kind": "synthetic"}),
    "eye-in-hand, markers and pose depth": ("eye-in-hand-apriltag", {"max_time": 0.3}),
    "joint tracking": ("joint-tracking", {"max_time": 0.3}),
    "joint tracking, analytic": ("example-6.6", {"max_time": 0.3}),
    "example 7.5": ("example-7.5", {"max_time": 0.3}),
}


def test_docs_keys_is_written_from_the_table():
    text = (REPOSITORY / "docs" / "keys.md").read_text()
    assert text == keys.markdown(), "run: python -m diagrams.outputs.keys > docs/keys.md"


def test_every_status_is_explained():
    assert set(keys.STATUSES) == set(STATUSES)


def test_a_sweep_row_holds_metrics_that_are_documented():
    assert set(keys.RUN_ROW) <= set(keys.METRICS)
    assert engines.RUN_ROW is keys.RUN_ROW


@pytest.mark.slow
@pytest.mark.parametrize("name", RUNS)
def test_every_key_a_run_writes_is_documented(name):
    scenario, overrides = RUNS[name]
    result = diagrams.run_scenario(scenario, overrides)
    assert result.status != "error", result.metrics.get("error")
    assert set(result.metrics) - set(keys.METRICS) == set()
    assert set(result.series) - set(keys.SERIES) == set()


@pytest.mark.slow
def test_a_result_writes_its_folder_and_page(tmp_path):
    result = diagrams.run_scenario("example-7.1", {"max_time": 0.5})
    folder = tmp_path / "run"
    written = result.write(folder)
    assert {path.name for path in written} == {METRICS_FILE, SERIES_FILE, SCENARIO_FILE}
    with pytest.raises(FieldError, match="folder: .* already holds a run; overwrite=True"):
        result.write(folder)
    page = result.report(folder, overwrite=True)
    text = page.read_text()
    assert page == folder / "report.html"
    # the unit beside its value, the meaning on the key
    assert "<td>final_error_px</td>" not in text
    assert 'title="|s - s*| in pixels at the last record">final_error_px</td>' in text
    assert any(line.endswith("<td>px</td></tr>") and "final_error_px" in line
               for line in text.splitlines())
    assert list((folder / "figures").glob("*.png"))
    # what was written reproduces the run
    again = diagrams.run_scenario(folder / SCENARIO_FILE)
    assert again.metrics["final_error_norm"] == result.metrics["final_error_norm"]


def test_joint_units_follow_the_joints():
    from diagrams.outputs.report import joint_unit
    assert joint_unit("rad or m", [False, False]) == "rad"
    assert joint_unit("N m or N", [True]) == "N"
    assert joint_unit("rad or m", [False, True]) == "rad or m"
    assert joint_unit("rad or m", None) == "rad or m"
