# Table 7.1: Example 7.1 (the four points at (+-4, +-4, 0), the desired view from 8 m, the
# continuous-time law with gain 1) with the camera turned about its optical axis by pi/4,
# pi/2, 3pi/4, 7pi/8 and 99pi/100: the retreat (max depth) and the smallest singular value
# of L over each run. `ibvs-sim table-7-1` prints it as the book's table.
scenario: example-7.1
cases:
  - {name: example-7.1-rot45deg, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 45.0]}}}
  - {name: example-7.1-rot90deg, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 90.0]}}}
  - {name: example-7.1-rot135deg, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 135.0]}}}
  - {name: example-7.1-rot157.5deg, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 157.5]}}}
  - {name: example-7.1-rot178.2deg, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 178.2]}}}
engine: diagram
