# Example 7.2: the geometry of Example 7.1, the camera rotated by pi/4 about x_c(tf) and offset
# by (0, D/sqrt2, D - D/sqrt2) with D = 8 (`ibvs-sim example-7.2 --distance D` sets D).
kind: free-camera
name: example-7.2
target_points: [[4.0, 4.0, 0.0], [4.0, -4.0, 0.0], [-4.0, -4.0, 0.0], [-4.0, 4.0, 0.0]]
camera_pose_desired:
  translation: [0.0, 0.0, -8.0]
camera_pose_initial:
  translation: [0.0, 5.656854249492381, -5.65685424949238]
  rotation: !Rpy {deg: [45.0, 0.0, 0.0]}
camera: {width: 2001, height: 2001, fx: 1000.0, fy: 1000.0, cx: 1000.0, cy: 1000.0,
         bounded_image: false}
controller: {gain: 1.0, period: 0.0, tolerance: 1.0e-6}
max_time: 100.0
