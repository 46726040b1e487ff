# A UFACTORY xArm7 (seven joints; example-robot-data's URDF, its meshes converted once) with
# the rendered camera 5 cm out of its flange link_eef, servoing on the main job's dot board;
# its base turned to face it. The start: the desired view turned by 60 deg about the optical
# axis and offset by (0.05, -0.02, -0.12) m (Drake's InverseKinematics, once).
kind: eye-in-hand
name: xarm7-eye-in-hand
robot:
  model: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
  flange_frame: link_eef
  base_pose: {translation: [0.0, 0.0, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 180.0]}}
  q0: [0.0347, 0.3468, 0.3466, 2.2562, -0.1235, 1.926, -1.7753]
