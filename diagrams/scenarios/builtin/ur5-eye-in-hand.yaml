# A Universal Robots UR5 (example-robot-data's URDF, its meshes converted once) with the
# rendered camera 5 cm out of its flange tool0, servoing on the main job's dot board; its base
# turned to face it. The start: the desired view turned by 60 deg about the optical axis and
# offset by (0.05, -0.02, -0.12) m (Drake's InverseKinematics, once).
kind: eye-in-hand
name: ur5-eye-in-hand
robot:
  model: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  flange_frame: tool0
  base_pose: {translation: [0.0, 0.0, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 180.0]}}
  q0: [0.0415, -1.407, 0.8902, -1.0539, -1.5708, 2.6595]
