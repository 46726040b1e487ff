# Example 6.8: PD with gravity compensation on the spherical arm, setpoint q_d = (1, 1, 1),
# continuous plant.
kind: joint-tracking
name: example-6.8
controller: pd-gravity
gains: [1.0, 1.0]
q0: [0.0, 0.0, 1.0]
desired_offset: [1.0, 1.0, 1.0]
max_time: 20.0
time_step: 0.0
