"""Eye-to-hand: the camera fixed in the world, the dot board on the arm's flange. The built-ins
(the 6-DOF arm's, and the Panda's: the camera on the floor looking up at the board under its
hand) converge with IBVS (both cameras), PBVS and 2 1/2-D; the camera stays where camera_pose puts
it (the logged pose, the camera's in the board's frame, is the arm's kinematics seen from the
fixed camera at every sample); the final pose is the desired one; bad settings name the
field."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant

from diagrams.cli.main import main
from diagrams.notebook import load_scenario, run_scenario
from diagrams.plants.robots import add_robot, arm_positions

NAME = "eye-to-hand"
BUILTINS = (NAME, "panda-eye-to-hand")
SCENARIO_FILE = Path(__file__).resolve().parents[1] / "diagrams/scenarios/builtin/eye-to-hand.yaml"


@pytest.fixture(scope="module", params=BUILTINS)
def ibvs_run(request):
    return request.param, run_scenario(request.param, {"camera.kind": "synthetic"})


@pytest.mark.slow
def test_the_camera_stays_put_and_the_board_ends_at_the_desired_pose(ibvs_run):
    name, ibvs_run = ibvs_run
    scenario = load_scenario(name)
    assert ibvs_run.metrics["status"] == "converged"
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, scenario.robot)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    arm_q = arm_positions(plant, arm)  # the logged columns; the others (fingers) are held
    q = np.asarray(scenario.robot.q0 or np.radians(scenario.q0_deg), dtype=float)
    X_WC = scenario.camera_pose.GetDeterministicValue()
    X_FT = scenario.target_mount.GetDeterministicValue()
    series = ibvs_run.series
    for k in range(0, len(series["t"]), 5):
        q[arm_q] = series["q"][k]
        plant.SetPositions(context, q)
        X_WT = arm.flange.CalcPoseInWorld(context) @ X_FT  # the board, by the arm's kinematics
        X_TC = RigidTransform(RotationMatrix(series["camera_rotation"][k]),
                              series["camera_position"][k])
        np.testing.assert_allclose((X_WT @ X_TC).GetAsMatrix4(), X_WC.GetAsMatrix4(),
                                   atol=1e-9)  # the camera never moved
    X_TC_final = RigidTransform(RotationMatrix(series["camera_rotation"][-1]),
                                series["camera_position"][-1])
    error = scenario.camera_pose_desired.GetDeterministicValue().InvertAndCompose(X_TC_final)
    assert np.linalg.norm(error.translation()) < 1e-3
    assert abs(error.rotation().ToAngleAxis().angle()) < np.radians(0.1)


@pytest.mark.slow
@pytest.mark.parametrize("overrides", [{"camera.kind": "rendered"},
                                       {"camera.kind": "synthetic", "controller.law": "pbvs"},
                                       {"camera.kind": "synthetic", "controller.law": "2.5d"}],
                         ids=["ibvs-rendered", "pbvs", "2.5d"])
@pytest.mark.parametrize("name", BUILTINS)
def test_eye_to_hand_converges(name, overrides):
    result = run_scenario(name, overrides)
    assert result.metrics["status"] == "converged", result.metrics["status"]


@pytest.mark.parametrize("overrides, message", [
    ({"camera_placement": "eye-on-wall"}, "camera_placement: must be one of"),
    ({"occlusion": {"dot": 1, "start": 0.5, "end": 1.0}}, "occlusion.dot: must be negative"),
    ({"q0_deg": []}, "robot.q0: must be given with camera_placement eye-to-hand"),
])
def test_bad_eye_to_hand_settings_name_the_field(overrides, message, capsys):
    status = main(["eye-in-hand", "--config", str(SCENARIO_FILE),
                   "--camera", "synthetic", "--max-time", "0.1", "--quiet",
                   "--scenario-text", yaml.safe_dump(overrides)])
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err
