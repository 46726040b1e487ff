# Eye-to-hand on a Franka Panda: the camera fixed in the world 5 cm above the floor, looking up,
# and the dot board held under the hand, 13 cm out of the flange panda_link8 (past the
# fingertips) facing down, the arm above it. The goal, camera_pose_desired, is the camera's
# pose in the board's frame (0.45 m in front of it). The start: the desired view turned by
# 40 deg about the optical axis and offset by (0.05, -0.02, -0.12) m (Drake's
# InverseKinematics, once, every joint at least a third of its range from its limits at the
# start and at the goal). Its fingers are held where they start.
kind: eye-in-hand
name: panda-eye-to-hand
camera_placement: eye-to-hand
camera_pose: {translation: [0.5, 0.0, 0.05], rotation: !Rpy {deg: [0.0, 0.0, 0.0]}}
target_mount: {translation: [0.0, 0.0, 0.13], rotation: !Rpy {deg: [180.0, 0.0, 45.0]}}
robot:
  model: package://example-robot-data/robots/panda_description/urdf/panda.urdf
  flange_frame: panda_link8
  q0: [0.0745, -0.0961, 0.0227, -1.3396, 0.0023, 1.2436, 0.0106, 0.02, 0.02]
# The plant steps every 2 ms (the other arms: 1 ms): a rendered run's time beyond rendering
# falls by 40 % (benchmarks/bench_eye_in_hand.py), and the joints track the 25 Hz camera as
# well (the same samples to converge).
plant_time_step: 0.002
