"""Feature families as objects (`diagrams.scenarios.families`), and statuses declared by the
loops that end with them: a family of a module of one's own, registered, runs in a scenario
with nothing else changed; the scenario, the loop and the sweep ask the family what it
supports; a loop's own status is known to the monitor by its declaration."""

import importlib
import sys

import pytest

from diagrams.run.runner import run
from diagrams.scenarios.families import FAMILIES, family_of
from diagrams.scenarios.registry import load_scenario
from diagrams.sweep.engines import batch_gap
from ibvs.validation import FieldError

# A family of the user's: the points' law on the points in reverse order, stopping on the
# task's error, which the batch engine does not cover.
TOY_FAMILY = '''
from diagrams.scenarios.families.points import Points
from ibvs.ibvs_law import IbvsLaw


class Reversed(Points):
    name = "reversed-points"
    batch_covered = False

    def make_law(self, scenario, settings, s_desired, Z_desired, points, camera, believed,
                 texture):
        self.built = getattr(self, "built", 0) + 1
        return IbvsLaw(settings, s_desired, Z_desired)

    def on_task_error(self, tolerance_px):
        return True


REVERSED = Reversed()
'''


@pytest.fixture
def toy(tmp_path, monkeypatch):
    (tmp_path / "toy_family.py").write_text(TOY_FAMILY)
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("toy_family")
    monkeypatch.setitem(FAMILIES, "reversed-points", module.REVERSED)
    yield module.REVERSED
    sys.modules.pop("toy_family", None)


def test_a_family_of_ones_own_runs_once_registered(toy):
    text = "{camera: {kind: synthetic}, features: reversed-points}"
    result = run(load_scenario("free-camera", scenario_text=text))
    points = run(load_scenario("free-camera", scenario_text="{camera: {kind: synthetic}}"))
    assert toy.built >= 1  # its law is the one the run used
    assert result.metrics["status"] == "converged"
    # The same math as points', stopping on the task's error instead of the pixels'.
    assert result.metrics["final_error_norm"] < 1e-3
    assert abs(result.metrics["iterations"] - points.metrics["iterations"]) <= 5


def test_what_a_family_supports_is_the_familys_to_say(toy, monkeypatch):
    def scenario(text=""):
        return load_scenario("free-camera", scenario_text="{camera: {kind: synthetic}, "
                             f"features: reversed-points{text}}}")
    assert batch_gap(scenario()) == "it servos on points (got features reversed-points)"
    scenario(", controller: {feedforward: difference}").validate()  # a point task
    monkeypatch.setattr(toy, "point_task", False)
    with pytest.raises(FieldError, match="it needs point features"):
        scenario(", controller: {feedforward: difference}").validate()
    with pytest.raises(FieldError, match="photometric, reversed-points"):
        family_of("ellipses")


def test_an_unknown_family_names_every_registered_one():
    with pytest.raises(FieldError) as error:
        load_scenario("free-camera", scenario_text="features: ellipses")
    assert str(error.value) == ("features: must be one of points, lines, moments, "
                                "photometric (got 'ellipses')")


def test_a_loop_declares_its_own_statuses_and_the_monitor_knows_them():
    """A status of one's own: a loop class that declares it; the monitor's list (what a
    sweep's folder accepts) is the rules' statuses and every loop's."""
    from diagrams.run.monitor import STATUSES, own_statuses
    from diagrams.scenarios.loop import Loop
    from ibvs.run_rules import RUN_STATUSES

    class Docked(Loop):
        own_statuses = ("docked",)

    assert "docked" in own_statuses() and "docked" not in STATUSES  # STATUSES: at import
    assert STATUSES[:len(RUN_STATUSES)] == RUN_STATUSES
    assert {"tracked", "singular", "joint_limit", "driver_limit", "station_lost",
            "driver_aborted"} <= set(STATUSES)
