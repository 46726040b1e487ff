"""The scenario protocol: kinds and built-in files in the registry, layered loading, run folders
that reproduce their run, named diagrams, the notebook facade, and the layout by kind."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

import diagrams
from diagrams.cli.main import main
from diagrams.scenarios.base import scenario_yaml
from diagrams.scenarios.registry import KINDS, build, builtin_kind, builtin_scenarios, \
    load_scenario

REPOSITORY = Path(__file__).resolve().parent.parent
# The command that runs one scenario of each kind (the named examples are studies of several).
KIND_COMMANDS = {"free-camera": "free-camera", "eye-in-hand": "eye-in-hand",
                 "example-7.5": "example-7.5", "joint-tracking": "joint-tracking"}
TIMINGS = ("wall_time_s", "build_time_s", "realtime_factor", "render_time_s", "extract_time_s")


def test_ibvs_is_the_math_without_drake_or_opencv():
    """Importing every module of ibvs/ loads neither pydrake nor cv2."""
    modules = sorted(f"ibvs.{path.stem}" for path in (REPOSITORY / "ibvs").glob("*.py")
                     if path.stem != "__init__")
    code = ("import sys, importlib\n"
            f"for name in {modules!r}: importlib.import_module(name)\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'pydrake', 'cv2'}))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=REPOSITORY, check=True)
    assert len(modules) >= 8 and result.stdout.strip() == "[]"


def test_every_builtin_file_names_a_registered_kind_and_loads():
    names = builtin_scenarios()
    assert set(KINDS) <= set(names)  # each kind is also a built-in (its defaults)
    for name in ("example-6.6", "example-6.10", "example-7.1", "example-7.2", "example-7.4",
                 "example-7.5", "free-camera", "eye-in-hand", "visp-4pts"):
        assert name in names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.kind == builtin_kind(name) and scenario.name


def test_layers_merge_in_order_and_flags_are_fields(tmp_path):
    config = tmp_path / "c.yaml"
    config.write_text("controller: {gain: 2.0, interaction: mean}\nmax_time: 7.0\n")
    scenario = load_scenario("free-camera", config, "{controller: {gain: 3.0}}",
                             {"max_time": 9.0})
    assert scenario.controller.gain == 3.0  # the text over the file
    assert scenario.controller.interaction == "mean"  # the file over the built-in
    assert scenario.max_time == 9.0  # the overrides over everything
    assert scenario.controller.period == 0.04  # untouched fields keep the kind's defaults


def test_a_file_of_another_kind_is_bad_input(tmp_path, capsys):
    config = tmp_path / "arm.yaml"
    config.write_text("kind: eye-in-hand\n")
    assert main(["free-camera", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ibvs-sim: error: --config: ") and err.count("\n") == 1
    assert f"is an eye-in-hand scenario, which `ibvs-sim eye-in-hand --config {config}` runs" in err


QUOTE = ", in quotes for YAML to read it as one"


@pytest.mark.parametrize("command, text, message", [
    ("eye-in-hand", "{robot: {model: 42}}", f"robot.model: must be a string{QUOTE} (got 42)"),
    ("free-camera", "features: 3", f"features: must be a string{QUOTE} (got 3)"),
    ("eye-in-hand", "{arm_control: {solver: 5}}",
     f"arm_control.solver: must be a string{QUOTE} (got 5)"),
    ("eye-in-hand", "{robot: {arm_joints: [elbow, true]}}",
     f"robot.arm_joints[1]: must be a string{QUOTE} (got true)"),
    ("eye-in-hand", "{robot: {packages: {gantry: 7}}}",
     f"robot.packages.gantry: must be a string{QUOTE} (got 7)"),
    ("free-camera", "{simulator: {integration_scheme: 3}}",  # a pydrake struct's field
     f"simulator.integration_scheme: must be a string{QUOTE} (got 3)"),
    ("joint-tracking", "name: 2026-12-20", f"name: must be a string{QUOTE} (got 2026-12-20)"),
    ("eye-in-hand", "{robot: {model: null}}", "robot.model: must be a string (got null)"),
    ("eye-in-hand", "{robot: {model: [a.urdf]}}", "robot.model: must be a string (got [a.urdf])"),
])
def test_a_value_that_is_not_a_string_is_named_by_its_dotted_field(capsys, command, text,
                                                                   message):
    """Every section's text fields, checked before Drake's typed load (whose message names
    neither the section nor the field's path)."""
    assert main([command, "--scenario-text", text, "--print-scenario"]) == 2
    assert capsys.readouterr().err == f"ibvs-sim: error: {message}\n"


def test_null_is_an_optional_fields_default():
    scenario = load_scenario("eye-in-hand", scenario_text=(
        "{ibvs_form: null, joint_limit_time: null, controller: {camera_mount: null, "
        "intrinsics: {fx: null}}}"))
    controller = scenario.controller
    assert scenario.ibvs_form is scenario.joint_limit_time is controller.camera_mount \
        is controller.intrinsics.fx is None


def test_print_scenario_gives_the_resolved_yaml(capsys):
    assert main(["example-7.1", "--angle-deg", "90", "--gain", "2", "--print-scenario"]) == 0
    text = capsys.readouterr().out
    scenario = yaml_load_typed(schema=type(load_scenario("free-camera")), data=text)
    assert scenario.controller.gain == 2.0 and scenario.name == "example-7.1-rot90deg"
    angle = scenario.camera_pose_initial.GetDeterministicValue().rotation().ToAngleAxis()
    assert math.degrees(angle.angle()) == pytest.approx(90.0)


def run_folder(argv, out):
    """Runs ``argv`` into the folder ``out`` (no page: the metrics and the scenario are what is
    compared); its metrics."""
    main([*argv, "--out", str(out), "--no-report"])
    return json.loads((out / "metrics.json").read_text())


def same_metrics(first: dict, second: dict) -> None:
    """Equal metrics, timings aside; numbers to 1e-9."""
    assert first.keys() == second.keys()
    for key in first:
        if key in TIMINGS or key == "video":
            continue
        a, b = first[key], second[key]
        if isinstance(a, (int, float)) and not isinstance(a, bool) and a is not None:
            assert b == pytest.approx(a, rel=1e-9, abs=1e-12), key
        elif isinstance(a, (list, dict)):
            np.testing.assert_allclose(np.asarray(_numbers(a), float),
                                       np.asarray(_numbers(b), float), rtol=1e-9, atol=1e-12,
                                       err_msg=key)
        else:
            assert a == b, key


def _numbers(value):
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return [np.nan if value is None else float(value)] if not isinstance(value, str) else []


RENDERED_BUILTINS = ("eye-in-hand", "example-7.5", "example-7.2-rendered")


@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow)
                                  if name in RENDERED_BUILTINS else name
                                  for name in sorted(builtin_scenarios())])
@pytest.mark.slow
def test_every_builtin_run_reproduces_from_its_folder(name, tmp_path):
    """A run's scenario.yaml, given back with --config to its kind's command, gives the same
    status, iterations and final errors (runs shortened to 1.5 s of simulated time)."""
    kind = builtin_kind(name)
    base = load_scenario(name, overrides={"max_time": min(1.5, load_scenario(name).max_time)})
    first_config = tmp_path / "base.yaml"
    first_config.write_text(scenario_yaml(base))
    first = run_folder([KIND_COMMANDS[kind], "--config", str(first_config)], tmp_path / "one")
    saved = tmp_path / "one" / "scenario.yaml"
    assert f"kind: {kind}" in saved.read_text()
    second = run_folder([KIND_COMMANDS[kind], "--config", str(saved)], tmp_path / "two")
    same_metrics(first, second)
    assert (tmp_path / "two" / "scenario.yaml").read_text() == saved.read_text()


@pytest.mark.slow
def test_the_main_job_reproduces_from_its_folder(tmp_path):
    first = run_folder(["eye-in-hand"], tmp_path / "one")
    assert first["status"] == "converged"
    second = run_folder(["eye-in-hand", "--config", str(tmp_path / "one" / "scenario.yaml")],
                        tmp_path / "two")
    same_metrics(first, second)


def test_diagrams_and_their_systems_are_named():
    for name in ("free-camera", "eye-in-hand", "example-7.5", "example-6.6"):
        scenario = load_scenario(name)
        diagram = build(scenario).diagram
        assert diagram.get_name() == scenario.name
        unnamed = [system.get_name() for system in diagram.GetSystems()
                   if "@" in system.get_name()]  # Drake's default names hold an address
        assert unnamed == []


def test_the_arm_side_exports_the_ports_a_user_wires_to():
    loop = build(load_scenario("eye-in-hand"))
    arm = next(system for system in loop.diagram.GetSystems()
               if system.get_name() == "arm_and_board")
    inputs = {arm.get_input_port(i).get_name() for i in range(arm.num_input_ports())}
    outputs = {arm.get_output_port(i).get_name() for i in range(arm.num_output_ports())}
    assert inputs == {"actuation"}
    assert {"state", "color_image", "depth_image", "query_object"} <= outputs


def test_the_simulator_config_comes_from_the_scenario():
    default = diagrams.run_scenario("example-7.1", {"max_time": 2.0})
    coarse = diagrams.run_scenario("example-7.1", {"max_time": 2.0,
                                                   "simulator.integration_scheme": "explicit_euler",
                                                   "simulator.use_error_control": False,
                                                   "simulator.max_step_size": 0.01})
    # Euler's error at h = 0.01 shows in the third digit; RK5 at 1e-10 does not.
    assert coarse.series["t"][-1] == default.series["t"][-1] == 2.0
    gap = np.abs(coarse.series["p_CP"][-1] - default.series["p_CP"][-1]).max()
    assert 1e-4 < gap < 1e-1
    assert len(coarse.series["t"]) == 201  # a record per step


@pytest.mark.slow
def test_the_facade_runs_a_scenario_by_name_or_file_in_one_line(tmp_path):
    result = diagrams.run_scenario("example-7.1", {"controller.interaction": "mean"})
    assert result.status == "converged" and result.metrics["max_depth"] == pytest.approx(8.0)
    assert len(diagrams.figures(result)) == 5
    path = tmp_path / "mine.yaml"
    path.write_text(scenario_yaml(result.scenario))
    again = diagrams.run_scenario(path)
    assert again.metrics["final_error_norm"] == pytest.approx(
        result.metrics["final_error_norm"], rel=1e-9)
    with pytest.raises(ValueError, match="scenario: must be one of"):
        diagrams.load_scenario("no-such-scenario")
