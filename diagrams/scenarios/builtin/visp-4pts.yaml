# ViSP's tutorial-ibvs-4pts: a 0.2 m square, desired view cdMo = (0, 0, 0.75), initial
# cMo = (0.15, -0.1, 1; theta-u (10, -10, 50) deg), current L, gain 0.5, sampled every 0.04 s
# (vpSimulatorCamera's default), run to |e| < 1e-12. camera_pose_initial is X_TC0 = cMo^-1.
kind: free-camera
name: visp-4pts
camera_pose_desired:
  translation: [0.0, 0.0, -0.75]
camera_pose_initial:
  translation: [-0.2428447698970662, 0.0983553890621852, -0.9817599682081497]
  rotation: !AngleAxis
    angle_deg: 51.96152422706632
    axis: [-0.19245008972987523, 0.19245008972987523, -0.9622504486493763]
controller: {gain: 0.5, period: 0.04, interaction: current, tolerance: 1.0e-12}
max_time: 100.0
