# Example 6.6: exact computed torque on the spherical arm, setpoint q_d = (1, 1, 1) from
# (0, 0, 1), continuous plant; the error is compared with its ODE e'' + g1 e' + g0 e = 0.
kind: joint-tracking
name: example-6.6
controller: computed-torque
gains: [1.0, 1.0]
q0: [0.0, 0.0, 1.0]
desired_offset: [1.0, 1.0, 1.0]
max_time: 50.0
time_step: 0.0
analytic: true
