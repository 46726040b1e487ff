# The main job on a fiducial marker: the rendered UR5-like arm servos on one AprilTag 36h11
# (id 0, 0.16 m) with PBVS, its pose X_CT from cv2.solvePnP (IPPE's square solver) on the
# tag's refined corners. `controller.law: ibvs` servos on the same four corners instead.
kind: eye-in-hand
name: eye-in-hand-apriltag
target: markers
marker_board:
  dictionary: DICT_APRILTAG_36h11
  markers: [{id: 0, size: 0.16, position: [0.0, 0.0]}]
extractor: {depth_source: pose}
controller: {law: pbvs, gain: 0.8, period: 0.04, tolerance: 5.0e-4}
