# Example 6.10: passivity-based tracking of sinusoids on the spherical arm, continuous plant.
kind: joint-tracking
name: example-6.10
controller: passivity
gains: [1.0, 10.0]
q0: [0.0, 0.0, 1.0]
desired_offset: [0.0, 0.0, 1.0]
desired_amplitude: [-0.0625, -1.0, -0.25]
desired_frequency: [4.0, 1.0, 2.0]
max_time: 20.0
time_step: 0.0
