# The lag of a target that moves: the free camera starts at its goal (0.75 m from the 0.2 m
# square, fx 800) and the target translates parallel to the image plane at 2.5, 5 and 10 cm/s.
# The proportional law lags each point by fx V / (gain Z) (tracking_lag_theory_px, the
# theory's line on the page's tracking_lag figure); the Kalman feed-forward removes it. Gains
# 0.5, 1 and 2, sampled at 25 Hz with the exact L_hat (current); the error is measured from
# 12 s (six time constants of the slowest gain) to 15 s. 18 full diagram runs.
scenario: free-camera
base:
  camera_pose_initial: {translation: [0.0, 0.0, -0.75]}
  controller: {interaction: current}
  target_motion: {constant_velocity: {linear: [0.05, 0.0, 0.0]}, settling_time: 12.0}
  max_time: 15.0
grid:
  controller.gain: [0.5, 1.0, 2.0]
  target_motion.constant_velocity.linear: [[0.025, 0.0, 0.0], [0.05, 0.0, 0.0], [0.1, 0.0, 0.0]]
  controller.feedforward: [none, kalman]
engine: diagram
