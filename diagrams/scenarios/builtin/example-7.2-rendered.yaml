# Example 7.2's geometry scaled by 1/20 for a real camera (`ibvs-sim example-7.2 --camera
# rendered`): a 0.4 m square at 0.4 m, D = 0.4 m, rendered 640 x 480 with f = 300 px (the
# desired points at +-150 px), sampled at 25 Hz, stopping at 0.5 px.
kind: free-camera
name: example-7.2-rendered
target_points: [[0.2, 0.2, 0.0], [0.2, -0.2, 0.0], [-0.2, -0.2, 0.0], [-0.2, 0.2, 0.0]]
camera_pose_desired:
  translation: [0.0, 0.0, -0.4]
camera_pose_initial:
  translation: [0.0, 0.282842712474619, -0.282842712474619]
  rotation: !Rpy {deg: [45.0, 0.0, 0.0]}
camera: {kind: rendered, fx: 300.0, fy: 300.0}
controller: {gain: 0.5, period: 0.04, tolerance_px: 0.5}
max_time: 60.0
