"""Dotted paths: one meaning in a scenario's text, a sweep's layers and a loaded scenario."""

import numpy as np
import pytest
import yaml

from diagrams.scenarios.base import merge_yaml, overrides_yaml
from diagrams.scenarios.dotted import set_at, undotted, value_at
from diagrams.scenarios.eye_in_hand import EyeInHandScenario
from diagrams.scenarios.free_camera import FreeCameraScenario


@pytest.mark.parametrize("text", [
    "controller.gain: 0.7\ncontroller: {law: pbvs}\n",
    "controller: {law: pbvs}\ncontroller.gain: 0.7\n",
    "controller: {law: pbvs, intrinsics.fx: 700}\ncontroller.gain: 0.7\n",
])
def test_dotted_keys_merge_with_the_mapping_beside_them(text):
    nested = yaml.safe_load(undotted(text, "test"))
    assert nested["controller"]["gain"] == 0.7 and nested["controller"]["law"] == "pbvs"
    scenario = merge_yaml(FreeCameraScenario(), text=text)
    assert scenario.controller.gain == 0.7 and scenario.controller.law == "pbvs"


def test_a_dotted_key_below_the_top_is_nested_too():
    text = "controller: {intrinsics.fx: 700.0}\n"
    assert yaml.safe_load(undotted(text, "test")) == {"controller": {"intrinsics": {"fx": 700.0}}}


def test_the_keys_of_a_mapping_of_names_are_names():
    text = "robot: {packages: {my.pkg: /d, \"2\": /e}}\nrobot.model: a.urdf\n1.5: x\n"
    nested = yaml.safe_load(undotted(text, "test", EyeInHandScenario))
    assert nested["robot"] == {"packages": {"my.pkg": "/d", "2": "/e"}, "model": "a.urdf"}
    assert nested[1.5] == "x"  # not a field's name: check_yaml names it


def test_tags_and_the_way_values_are_written_are_kept():
    text = "camera_pose_initial.rotation: !Rpy {deg: [1, 2, 3]}\ncontroller.gain: 1e-3\n"
    out = undotted(text, "test")
    assert "!Rpy" in out and "1e-3" in out and "'1e-3'" not in out


@pytest.mark.parametrize("text, message", [
    ("controller.gain: 1\ncontroller.gain: 2\n", "controller.gain: is given twice in src"),
    ("controller: 1\ncontroller.gain: 2\n", "controller: is given twice in src"),
    ("controller.gain: 2\ncontroller: 1\n", "controller: is given twice in src"),
    ("controller: {gain: 1}\ncontroller: {law: pbvs}\nmax.time: 1\n",
     "controller: is given twice in src"),
    ("controller: {}\ncontroller: {gain: 2}\ncamera.fx: 900\n",
     "controller: is given twice in src"),
    ("camera_pose_initial.translation.2: 1.0\n",
     "camera_pose_initial.translation.2: a list's entry cannot be set alone in src"),
])
def test_a_field_given_twice_or_a_list_entry_alone_is_named(text, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        undotted(text, "src")


def test_aliases_are_walked_once_and_one_inside_its_own_mapping_is_named():
    """YAML's aliases repeat a mapping (or name one that holds them): each is walked once,
    so 40 levels of aliases of two aliases each (2**40 paths) take no time."""
    chain = "".join(f", l{i}: &l{i} {{p: *l{i - 1}, q: *l{i - 1}}}" for i in range(1, 40))
    text = f"extra: {{l0: &l0 {{p: 1}}{chain}}}\ncontroller: {{gain: *l39}}\ncamera.fx: 9\n"
    assert yaml.compose(undotted(text, "src")).value[-1][1].value[0][0].value == "fx"
    with pytest.raises(ValueError, match="^extra: unknown field"):
        merge_yaml(FreeCameraScenario(), text=text)
    for looped in ("controller: &A {gain: *A}\n", "controller: &A {gain: *A}\ncamera.fx: 9\n"):
        with pytest.raises(ValueError, match=r"^controller\.gain: must be a number \(got "
                                             r"\{gain: \.\.\.\}\)"):
            merge_yaml(FreeCameraScenario(), text=looped)


def test_overrides_are_the_same_dotted_paths():
    scenario = merge_yaml(FreeCameraScenario(), text=overrides_yaml(
        {"controller.gain": np.float64(0.25), "camera.fx": 600}), origin="overrides")
    assert scenario.controller.gain == 0.25 and scenario.camera.fx == 600


def test_a_loaded_scenario_is_walked_by_the_same_paths():
    scenario = FreeCameraScenario()
    set_at(scenario, "controller.gain", 0.3)
    set_at(scenario, "camera_pose_initial.translation.2", -0.9)
    set_at(scenario, "camera_pose_initial.rotation.deg", [0.0, 0.0, 30.0])
    assert value_at(scenario, "controller.gain") == 0.3
    assert value_at(scenario, "camera_pose_initial.translation.2") == -0.9
    assert value_at(scenario, "camera_pose_initial.rotation.deg") == pytest.approx([0, 0, 30])
    pose = scenario.camera_pose_initial.GetDeterministicValue()
    assert pose.translation()[2] == -0.9
    with pytest.raises(ValueError, match="^controller.gian: .* has no field 'gian'"):
        set_at(scenario, "controller.gian", 1.0)
    with pytest.raises(ValueError, match="^camera_pose_initial.translation.3: '3' is not an "
                                         "index of a list of 3"):
        value_at(scenario, "camera_pose_initial.translation.3")
