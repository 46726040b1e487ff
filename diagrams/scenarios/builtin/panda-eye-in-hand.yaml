# A Franka Panda (example-robot-data's URDF, its DAE and STL meshes converted once) with the
# rendered camera on its flange panda_link8, 17 cm out (past the fingertips) and turned by -90
# deg about the optical axis, servoing on the main job's dot board; its base turned to face it. The start: the
# desired view turned by 40 deg about the optical axis and offset by (0.05, -0.02, -0.12) m
# (Drake's InverseKinematics, once). Its fingers are held where they start.
kind: eye-in-hand
name: panda-eye-in-hand
robot:
  model: package://example-robot-data/robots/panda_description/urdf/panda.urdf
  flange_frame: panda_link8
  base_pose: {translation: [0.0, 0.0, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 180.0]}}
  q0: [0.1028, 0.0265, 0.156, -1.2211, -0.0043, 1.2474, -0.6153, 0.02, 0.02]
camera_mount: {translation: [0.0, 0.0, 0.17], rotation: !Rpy {deg: [0.0, 0.0, -90.0]}}
# The plant steps every 2 ms (the other arms: 1 ms): a rendered run's time beyond rendering
# falls by 40 % (benchmarks/bench_eye_in_hand.py), and the joints track the 25 Hz camera as
# well (the same samples to converge).
plant_time_step: 0.002
