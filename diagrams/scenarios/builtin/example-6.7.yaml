# Example 6.7: exact computed torque on the spherical arm tracking sinusoids, continuous plant;
# the error is compared with its ODE.
kind: joint-tracking
name: example-6.7
controller: computed-torque
gains: [1.0, 1.0]
q0: [0.0, 0.0, 1.0]
desired_offset: [0.0, 0.0, 1.0]
desired_amplitude: [-0.0625, -1.0, -0.25]
desired_frequency: [4.0, 1.0, 2.0]
max_time: 20.0
time_step: 0.0
analytic: true
