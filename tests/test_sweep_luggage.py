"""The files a sweep's runs read travel with its tasks (`diagrams.sweep.luggage`): a user's
URDF with its STL mesh named by `package://`, relative to the client's working folder, reaches
a worker that cannot see the client's disk, and reads there as on the client; a worker that
sees the same files reads them where they are."""

from pathlib import Path

import pytest
import yaml
from pydrake.multibody.plant import MultibodyPlant
from test_own_robot import BASE_POSE, Q0, gantry_urdf

from diagrams.plants.robots import add_robot
from diagrams.scenarios.registry import load_scenario
from diagrams.sweep import luggage as carried
from diagrams.sweep.luggage import packed, unpacked
from ibvs.validation import FieldError

TEXTURE = "texture.png"


@pytest.fixture
def client_folder(tmp_path, monkeypatch):
    """The client's working folder, holding the gantry (named relative to it), a texture;
    caches of its own, none arrived yet."""
    folder = tmp_path / "client"
    gantry_urdf(folder / "gantry")
    monkeypatch.chdir(folder)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "client-cache"))
    monkeypatch.setattr(carried, "_ARRIVED", {})
    return folder


def gantry_scenario():
    return load_scenario("eye-in-hand", scenario_text=yaml.safe_dump({"robot": {
        "model": "gantry/gantry.urdf", "packages": {"gantry": "gantry"},
        "flange_frame": "tool", "q0": Q0, "base_pose": BASE_POSE}}))


def test_a_robot_packs_with_its_mesh_and_reads_from_a_copy_where_the_client_is_not_seen(
        client_folder, tmp_path, monkeypatch):
    luggage = packed(gantry_scenario())
    stl = client_folder / "gantry" / "meshes" / "wrist.stl"
    assert set(luggage.files) == {str(client_folder / "gantry" / "gantry.urdf"), str(stl)}
    assert luggage.files[str(stl)] == stl.read_bytes()
    assert luggage.folders == (str(client_folder / "gantry"),)
    # The worker: another working folder and cache, the client's folder gone from its view.
    client_folder.rename(tmp_path / "hidden")
    worker = tmp_path / "worker"
    worker.mkdir()
    monkeypatch.chdir(worker)
    monkeypatch.setenv("XDG_CACHE_HOME", str(worker / "cache"))
    scenario = unpacked(gantry_scenario(), luggage)
    root = worker / "cache" / "ibvs" / "luggage" / luggage.digest
    assert scenario.robot.model == f"{root}{client_folder}/gantry/gantry.urdf"
    assert scenario.robot.packages == {"gantry": f"{root}{client_folder}/gantry"}
    assert Path(f"{root}{stl}").read_bytes() == (tmp_path / "hidden/gantry/meshes/wrist.stl"
                                                 ).read_bytes()
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, scenario.robot)  # its package:// mesh found in the copy
    plant.Finalize()
    assert plant.num_positions() == 6 and arm.flange.name() == "tool"


def test_a_worker_that_sees_the_clients_files_reads_them_in_place(client_folder, tmp_path,
                                                                  monkeypatch):
    luggage = packed(gantry_scenario())
    elsewhere = tmp_path / "worker"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # relative paths name the client's files all the same
    monkeypatch.setenv("XDG_CACHE_HOME", str(elsewhere / "cache"))
    scenario = unpacked(gantry_scenario(), luggage)
    assert scenario.robot.model == str(client_folder / "gantry" / "gantry.urdf")
    assert not (elsewhere / "cache").exists()  # nothing copied


def test_a_changed_file_is_a_copy_of_what_the_client_had(client_folder, tmp_path,
                                                        monkeypatch):
    luggage = packed(gantry_scenario())
    model = client_folder / "gantry" / "gantry.urdf"
    model.write_text(model.read_text().replace('name="gantry"', 'name="other"'))
    scenario = unpacked(gantry_scenario(), luggage)
    assert scenario.robot.model != str(model)
    assert 'name="gantry"' in Path(scenario.robot.model).read_text()


def test_builtin_robots_and_textures_carry_nothing(client_folder):
    assert packed(load_scenario("eye-in-hand")) is None
    assert packed(load_scenario("free-camera", scenario_text="features: photometric")) is None


def test_a_texture_of_the_users_travels(client_folder):
    import cv2
    import numpy as np
    cv2.imwrite(TEXTURE, (np.random.default_rng(0).random((64, 64)) * 255).astype(np.uint8))
    luggage = packed(load_scenario("free-camera", scenario_text=yaml.safe_dump(
        {"features": "photometric", "photometric": {"texture": TEXTURE}})))
    assert list(luggage.files) == [str(client_folder / TEXTURE)]


def test_luggage_over_its_limit_stays_behind(client_folder, monkeypatch):
    monkeypatch.setattr(carried, "LIMIT_MB", 1e-6)
    assert packed(gantry_scenario()) is None


def test_a_missing_model_is_the_runs_to_name(client_folder):
    """What cannot be found is not packed: the run names the field and the file."""
    (client_folder / "gantry" / "gantry.urdf").unlink()
    luggage = packed(gantry_scenario())
    assert str(client_folder / "gantry" / "gantry.urdf") not in luggage.files
    with pytest.raises(FieldError, match="robot.model"):
        add_robot(MultibodyPlant(0.0), unpacked(gantry_scenario(), luggage).robot)


def test_templates_that_name_the_same_files_pack_them_once(client_folder, monkeypatch):
    """A grid over a user's robot is a template per grid point; its files are read and
    submitted once."""
    from diagrams.scenarios.base import scenario_yaml
    from diagrams.sweep import execute
    from diagrams.sweep.overrides import Template

    packings = []
    monkeypatch.setattr(execute, "packed", lambda scenario: packings.append(1) or packed(
        scenario))

    class Submitting:
        def submit(self, function, luggage, key):
            return key

    templates = []
    for gain in (0.5, 1.0):
        scenario = gantry_scenario()
        scenario.controller.gain = gain
        templates.append(Template(scenario.kind, scenario_yaml(scenario)))
    known = {}
    keys = [execute.carried(Submitting(), template, known) for template in templates]
    assert keys[0] == keys[1] and keys[0].startswith("luggage-") and len(packings) == 1
    builtin = load_scenario("eye-in-hand")
    assert execute.carried(Submitting(), Template(builtin.kind, scenario_yaml(builtin)),
                           known) is None


def test_templates_of_two_package_models_carry_each_its_own(client_folder):
    """A package:// model is found through its packages, not re-pointed; two of them in one
    package are still two sets of files, and so is one folder given under two packages'
    names (each model's package:// paths find their files through its own name)."""
    from diagrams.sweep.luggage import named_files
    keys = []
    for model in ("package://gantry/gantry.urdf", "package://gantry/other.urdf"):
        scenario = gantry_scenario()
        scenario.robot.model = model
        keys.append(named_files(scenario))
    assert keys[0] != keys[1]
    renamed = gantry_scenario()
    renamed.robot.packages = {"other": "gantry"}
    assert named_files(renamed) != named_files(gantry_scenario())
