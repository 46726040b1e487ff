# Example 6.9: sliding mode on the spherical arm with a 20% mass error (model_scale 0.8; the
# command also runs 1.2), setpoint q_d = (1, 1, 1), 1 ms discrete plant (the discontinuous law
# needs fixed steps).
kind: joint-tracking
name: example-6.9
controller: sliding-mode
gains: [40.0, 4.0]
model_scale: 0.8
q0: [0.0, 0.0, 1.0]
desired_offset: [1.0, 1.0, 1.0]
max_time: 10.0
time_step: 0.001
