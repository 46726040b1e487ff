# IBVS, PBVS and 2 1/2-D on the classic cases (Chaumette, "Potential problems of stability and
# convergence in image-based and position-based visual servoing", 1998): the free camera and
# Example 7.1's target, turned by 90 and by 170 degrees about the optical axis (IBVS
# retreats), and a large combined motion (PBVS's straight path takes the target out of the
# image). A 1600 x 1600 image at f = 1000 px, unbounded, so that every run goes on and the
# comparison says when the target left the view. `ibvs-sim compare-laws` prints the
# comparison and draws its figures.
scenario: example-7.1
base:
  controller: {period: 0.01, gain: 1.0, tolerance: 1.0e-4}
  camera: {width: 1600, height: 1600, cx: 799.5, cy: 799.5, bounded_image: false}
  max_time: 30.0
cases:
  - {name: rotation-90, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 90.0]}}}
  - {name: rotation-170, camera_pose_initial: {translation: [0, 0, -8], rotation: !Rpy {deg: [0, 0, 170.0]}}}
  - {name: combined, camera_pose_initial: {translation: [3.5, 1.5, -10.5], rotation: !Rpy {deg: [-20.0, 10.0, 130.0]}}}
grid:
  controller.law: [ibvs, pbvs, 2.5d]
engine: diagram
