# The basin of the chapter's free camera (Examples 7.1 to 7.3: the four points at (+-4, +-4, 0),
# the desired view from 8 m), Table 7.1 over a continuum: the initial camera turned about its
# optical axis by 0 to 179 degrees and tilted by 0 to 60 degrees about its x axis, for the
# three choices of L_hat. Sampled at 100 Hz with gain 1 (the book's continuous law, to within
# 0.5 % per second), on an unbounded image, run to |e| < 1e-6 or 60 s.
scenario: example-7.1
base:
  camera_pose_initial:
    translation: [0.0, 0.0, -8.0]
    rotation: !Rpy {deg: !UniformVector {min: [0.0, 0.0, 0.0], max: [60.0, 0.0, 179.0]}}
  controller: {period: 0.01, gain: 1.0}
  max_time: 60.0
grid:
  controller.interaction: [current, desired, mean]
samples: 2000
seed: 0
engine: batch
