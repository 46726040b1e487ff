# Example 7.4: task-space computed torque of the spherical arm's tip, x_d = 1 + 0.1 sin 2t on
# each axis, from q = (pi/2, pi/2, 1), continuous plant; the error is compared with its ODE.
kind: joint-tracking
name: example-7.4
controller: task-computed-torque
gains: [1.0, 1.0]
q0: [1.5707963267948966, 1.5707963267948966, 1.0]
desired_offset: [1.0, 1.0, 1.0]
desired_amplitude: [0.1, 0.1, 0.1]
desired_frequency: [2.0, 2.0, 2.0]
max_time: 20.0
time_step: 0.0
analytic: true
