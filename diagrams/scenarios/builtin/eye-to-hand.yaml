# Eye-to-hand: the camera fixed in the world, 0.45 m above the floor, looking along the world's
# x axis at the built-in arm, which holds the dot board on its flange (3 cm out) facing the
# camera, the arm behind it. The goal, camera_pose_desired, is the camera's pose in the board's
# frame (0.45 m in front of it), as on the arm. The start: the desired view turned by 40 deg
# about the optical axis and offset by (0.05, -0.02, -0.12) m (Drake's InverseKinematics, once,
# keeping every link behind the board and above the floor).
kind: eye-in-hand
name: eye-to-hand
camera_placement: eye-to-hand
camera_pose: {translation: [-1.0, -0.1, 0.45], rotation: !Rpy {deg: [-90.0, 0.0, -90.0]}}
target_mount: {translation: [0.0, 0.0, 0.03], rotation: !Rpy {deg: [180.0, 0.0, 0.0]}}
q0_deg: [-6.3343, -93.5905, 125.1736, -211.5831, 276.3342, 219.9997]
