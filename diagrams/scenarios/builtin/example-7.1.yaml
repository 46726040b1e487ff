# Example 7.1: the textbook's four points at (+-4, +-4, 8) in the final camera frame Cf (which
# sits at (0, 0, -8) in the target frame T), seen with f = 1 on an unbounded image plane; the
# camera starts rotated by pi/4 about its optical axis. Continuous-time law, gain 1.
# `ibvs-sim example-7.1 --angle-deg A` sets the rotation (Example 7.3, Table 7.1).
kind: free-camera
name: example-7.1-rot45deg
target_points: [[4.0, 4.0, 0.0], [4.0, -4.0, 0.0], [-4.0, -4.0, 0.0], [-4.0, 4.0, 0.0]]
camera_pose_desired:
  translation: [0.0, 0.0, -8.0]
camera_pose_initial:
  translation: [0.0, 0.0, -8.0]
  rotation: !Rpy {deg: [0.0, 0.0, 45.0]}
camera: {width: 2001, height: 2001, fx: 1000.0, fy: 1000.0, cx: 1000.0, cy: 1000.0,
         bounded_image: false}
controller: {gain: 1.0, period: 0.0, tolerance: 1.0e-6}
max_time: 100.0
