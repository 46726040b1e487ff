# Corke's classic IBVS example (Robotics, Vision and Control, section 15.2; the Machine Vision
# Toolbox's IBVS class): a 0.5 m square at z = 3 m, the camera starting at
# Trans(1, 1, -3) Rz(0.6), the desired image a 400 px square centred in a 1000 x 1000 image
# with f = 800 px. Corke's gain 0.08 is per step: here 2 /s at 0.04 s per step. The target
# frame here is the square's (Corke's world shifted by 3 m along z).
kind: free-camera
name: corke-ibvs
target_points: [[-0.25, -0.25, 0.0], [-0.25, 0.25, 0.0], [0.25, 0.25, 0.0], [0.25, -0.25, 0.0]]
camera_pose_initial:
  translation: [1.0, 1.0, -6.0]
  rotation: !Rpy {deg: [0.0, 0.0, 34.37746770784939]}
# f 0.5 m / Z = 400 px at Z = 1 m: the desired pose is 1 m from the square.
camera_pose_desired:
  translation: [0.0, 0.0, -1.0]
desired_features_px: [[300, 300], [300, 700], [700, 700], [700, 300]]
camera: {width: 1000, height: 1000, fx: 800, fy: 800, cx: 500, cy: 500}
controller: {gain: 2.0, period: 0.04, tolerance_px: 0.5}
max_time: 20.0
