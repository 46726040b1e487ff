# What calibration error does to each law: the main job's arm and camera (a lens with radial
# and tangential distortion) calibrated from 4, 8 or 16 rendered views of the chessboard with
# image noise of 0, 24 or 64 grey levels, three calibration seeds each; the controller
# believes each calibration (controller.intrinsics.calibration: made once, kept in the cache)
# and servos with IBVS, PBVS and 2 1/2-D. The synthetic camera sees the target through the
# true lens, so that the final pose error is the calibration's alone (a rendered camera adds
# its dots' detection bias). `ibvs-sim calibration-to-servo` runs it and tabulates the
# calibration error against the final pose error.
scenario: eye-in-hand
base:
  camera: {kind: synthetic, distortion: [-0.12, 0.05, 0.001, -0.0005]}
  controller:
    tolerance: 1.0e-5
    tolerance_px: 0.01
    intrinsics: {calibration: {views: 16, noise_stddev: 0.0, seed: 0}}
  max_time: 20.0
grid:
  controller.intrinsics.calibration.views: [4, 8, 16]
  controller.intrinsics.calibration.noise_stddev: [0.0, 24.0, 64.0]
  controller.intrinsics.calibration.seed: [0, 1, 2]
  controller.law: [ibvs, pbvs, 2.5d]
engine: diagram
