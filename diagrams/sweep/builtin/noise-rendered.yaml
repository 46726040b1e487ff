# The rendered free camera (Example 7.2's geometry at 1/20 scale, 640 x 480, 25 Hz) under image
# noise and a wrong constant depth in L_hat: 3 noise levels x 3 depths (the true final depth is
# 0.4 m) x 3 noise seeds = 27 full Drake diagram runs, one per task on the workers.
scenario: example-7.2-rendered
base:
  controller: {interaction: constant_depth}
  max_time: 30.0
grid:
  camera.noise_stddev: [0.0, 8.0, 16.0]
  controller.constant_depth: [0.2, 0.4, 0.8]
  camera.noise_seed: [0, 1, 2]
