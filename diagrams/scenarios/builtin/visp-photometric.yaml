# ViSP's photometricVisualServoing geometry: a 0.6 x 0.43 m textured plane (the built-in
# value-noise texture), desired view cdMo = (0, 0, 1), initial cMo = (0, 0, 1.2; theta-u
# (15, -5, 20) deg), ViSP's 320 x 240 camera (px = py = 870) without downsampling, a border of
# 10 pixels, the desired L with the Levenberg-Marquardt-like law (mu 0.001), gain 30 every
# 0.04 s, run to |e| < 1 grey level (norm over the 66000 pixels). camera_pose_initial is
# X_TC0 = cMo^-1.
kind: free-camera
name: visp-photometric
features: photometric
target_points: [[-0.3, -0.215, 0], [0.3, -0.215, 0], [0.3, 0.215, 0], [-0.3, 0.215, 0]]
camera: {width: 320, height: 240, fx: 870.0, fy: 870.0, cx: 160.0, cy: 120.0}
photometric: {texture: value-noise, downsample: 1, border: 10, mu: 0.001}
camera_pose_desired:
  translation: [0.0, 0.0, -1.0]
camera_pose_initial:
  translation: [-0.1552303975728143, -0.2859166397030893, -1.1550563617461616]
  rotation: !AngleAxis
    angle_deg: 25.495097567963924
    axis: [-0.588348405414552, 0.19611613513818404, -0.7844645405527362]
controller: {gain: 30.0, period: 0.04, interaction: desired, rank_threshold: 1.0e-6, tolerance: 1.0}
max_time: 40.0
