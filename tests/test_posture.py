"""A posture found for you (`camera_pose_initial`): Drake's InverseKinematics puts the camera at
the pose asked for, within the joints' limits less a margin, the robot clear of itself and of
the camera's lines of sight; vendor arms that are not built-ins (the UR10, the Unitree Z1) and a
user's URDF servo from a camera pose alone, rendered; a pose no posture meets is one line naming
the field and what stands in the way; a run that never saw its target says so."""

import numpy as np
import pytest
import yaml
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

from diagrams.cli.main import main
from diagrams.plants.robots import add_robot
from diagrams.run.runner import run
from diagrams.scenarios.registry import load_scenario

# The main job's start: the desired view turned by 60 deg about the optical axis and offset by
# (0.05, -0.02, -0.12) m (the comment of its q0).
MAIN_JOB_START = ("camera_pose_initial: {translation: [0.05, -0.02, -0.57], "
                  "rotation: !Rpy {deg: [0, 0, 60]}}")
VENDOR = "package://example-robot-data/robots"
UR10 = f"""robot:
  model: {VENDOR}/ur_description/urdf/ur10_robot.urdf
  flange_frame: tool0
"""
# The Z1 on a 0.5 m pedestal beside the board; its tool axis is link06's x, and the camera
# sits 10 cm above its gripper, looking along it.
Z1 = f"""robot:
  model: {VENDOR}/z1_description/urdf/z1.urdf
  flange_frame: link06
  base_pose: {{translation: [-0.55, -0.45, 0.5]}}
camera_mount: {{translation: [0.12, 0.0, 0.1], rotation: !Rpy {{deg: [0, 90, 0]}}}}
"""
MARGIN = 0.1  # of each joint's range (diagrams.plants.posture.MARGIN)


def camera_in_target(resolved, q) -> RigidTransform:
    """X_TC at the joint positions q, from the model's own kinematics."""
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, resolved.robot, None if resolved.eye_to_hand else resolved.X_FC)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    if resolved.eye_to_hand:
        X_WT = arm.flange.CalcPoseInWorld(context) @ resolved.X_FT
        return X_WT.InvertAndCompose(resolved.X_WC)
    return resolved.X_WT.InvertAndCompose(arm.tool.CalcPoseInWorld(context))


def printed_posture(capsys, *args) -> list:
    assert main(["eye-in-hand", *args, "--print-posture"]) == 0
    return yaml.safe_load(capsys.readouterr().out)["robot"]["q0"]


def assert_same_pose(X_A: RigidTransform, X_B: RigidTransform) -> None:
    np.testing.assert_allclose(X_A.translation(), X_B.translation(), atol=2e-4)
    angle = X_A.rotation().InvertAndCompose(X_B.rotation()).ToAngleAxis().angle()
    assert angle < 2e-3


def test_the_posture_found_puts_the_camera_where_asked_within_the_margins(capsys):
    """The built-in arm from the main job's start: the printed posture puts the camera at
    camera_pose_initial, each joint a tenth of its range inside its limits; kept as robot.q0
    it is the same start; and the run converges in as many samples as the main job (+-1)."""
    scenario = load_scenario("eye-in-hand", scenario_text=MAIN_JOB_START,
                             overrides={"camera.kind": "synthetic"})
    resolved = scenario.resolve()
    q0 = printed_posture(capsys, "--scenario-text", MAIN_JOB_START)
    assert_same_pose(camera_in_target(resolved, q0),
                     scenario.camera_pose_initial.GetDeterministicValue())
    plant = MultibodyPlant(0.0)
    add_robot(plant, resolved.robot)
    plant.Finalize()
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    inside = np.minimum(np.asarray(q0) - lower, upper - np.asarray(q0)) / (upper - lower)
    assert np.all(inside >= MARGIN - 1e-6)
    found = run(scenario).metrics
    main_job = run(load_scenario("eye-in-hand", overrides={"camera.kind": "synthetic"}))
    # The main job's own start is that camera pose (its q0 was found for it, once).
    assert_same_pose(camera_in_target(resolved, main_job.series["q"][0]),
                     scenario.camera_pose_initial.GetDeterministicValue())
    assert found["status"] == main_job.metrics["status"] == "converged"
    assert abs(found["iterations"] - main_job.metrics["iterations"]) <= 1


def test_eye_to_hand_finds_the_posture_that_shows_the_board(capsys):
    """The built-in eye-to-hand without its q0: the camera's pose in the target's frame at
    its q0, asked for, is met, and the run converges."""
    shipped = load_scenario("eye-to-hand", overrides={"camera.kind": "synthetic"})
    resolved = shipped.resolve()
    q_shipped = np.radians(shipped.q0_deg)
    X_TC = camera_in_target(resolved, q_shipped)
    rpy = np.degrees(RollPitchYaw(X_TC.rotation()).vector())
    text = (f"q0_deg: []\ncamera_pose_initial: {{translation: {X_TC.translation().tolist()}, "
            f"rotation: !Rpy {{deg: {rpy.tolist()}}}}}")
    q0 = printed_posture(capsys, "--config", "diagrams/scenarios/builtin/eye-to-hand.yaml",
                         "--scenario-text", text)
    assert_same_pose(camera_in_target(resolved, q0), X_TC)
    metrics = run(load_scenario("eye-to-hand", scenario_text=text,
                                overrides={"camera.kind": "synthetic"})).metrics
    assert metrics["status"] == "converged"


@pytest.mark.slow  # two rendered arm runs
@pytest.mark.parametrize("robot", [UR10, Z1], ids=["ur10", "z1"])
def test_vendor_arms_servo_rendered_from_a_camera_pose_alone(robot):
    """No posture given: the UR10 (its mid-range posture points straight up) and the Z1 see
    the board in their first rendered frame, and converge."""
    metrics = run(load_scenario("eye-in-hand", scenario_text=robot + MAIN_JOB_START)).metrics
    assert metrics["first_visible_points"] == 4
    assert metrics["status"] == "converged", metrics["status"]


@pytest.mark.slow  # a rendered arm run
def test_a_users_urdf_servos_rendered_from_a_camera_pose_alone():
    """The gantry of examples/gantry (three slides, a three-joint wrist) without its q0."""
    metrics = run(load_scenario("eye-in-hand", config="examples/gantry/eye-in-hand.yaml",
                                scenario_text="robot: {q0: []}\n" + MAIN_JOB_START)).metrics
    assert metrics["first_visible_points"] == 4
    assert metrics["status"] == "converged"


@pytest.mark.parametrize("text, message", [
    ("camera_pose_initial: {translation: [0, 0, -3]}",
     "camera_pose_initial: no posture of the robot puts the camera there: the camera cannot "
     "reach that position (out of the arm's reach)"),
    (MAIN_JOB_START + "\nq0_deg: [0, -90, 90, -90, -90, 0]",
     "camera_pose_initial: give camera_pose_initial (a posture found for it) or a posture "
     "(q0_deg, robot.q0), not both"),
    pytest.param(
        Z1.replace("[0.12, 0.0, 0.1]", "[0.16, 0.0, 0.0]") + MAIN_JOB_START,
        "camera_pose_initial: no posture of the robot puts the camera there: the robot's own "
        "gripperStator stands between the camera and the target in every posture found (the "
        "camera mount looks at the robot)", marks=pytest.mark.slow),  # every start fails
], ids=["out-of-reach", "both", "looks-at-its-gripper"])
def test_a_camera_pose_no_posture_meets_is_one_line(capsys, text, message):
    assert main(["eye-in-hand", "--scenario-text", text, "--print-posture"]) == 2
    said = [line for line in capsys.readouterr().err.splitlines()
            if "warning: A joint has specified a non-zero value for the 'friction'" not in line]
    assert said == [f"ibvs-sim: error: {message}"]  # (the Z1's URDF has joint friction)


@pytest.mark.parametrize("camera", ["synthetic", "rendered"])
def test_a_run_that_never_saw_its_target_says_so(tmp_path, capsys, camera):
    """The UR10 at its mid-range posture looks at the sky: the run ends features_lost, and
    its line says that no frame ever held the target."""
    status = main(["eye-in-hand", "--scenario-text", UR10, "--camera", camera, "--no-report",
                   "--out", str(tmp_path / "run")])
    out = capsys.readouterr().out
    assert status == 1
    assert ("status features_lost" in out and "the camera never saw the target: at most 0 of "
            "its 4 points in a frame (0 in the first)" in out), out


def test_a_gripper_whose_fingers_mimic_each_other_is_held_as_its_couplers_allow(capsys):
    """The Panda's second finger mimics its first, and Drake's IK keeps the plant's couplers:
    the fingers, held, move together (fixed at the SRDF's unequal values, no posture met
    them), and the camera is where the shipped start has it."""
    text = ("{robot: {q0: []}, camera_pose_initial: {translation: [0.05, -0.02, -0.57], "
            "rotation: !Rpy {deg: [0, 0, 40]}}}")
    q0 = printed_posture(capsys, "--config", "diagrams/scenarios/builtin/panda-eye-in-hand.yaml",
                         "--scenario-text", text)
    assert len(q0) == 9 and q0[7] == pytest.approx(q0[8])
    scenario = load_scenario("panda-eye-in-hand", scenario_text=text)
    assert_same_pose(camera_in_target(scenario.resolve(), q0),
                     scenario.camera_pose_initial.GetDeterministicValue())
