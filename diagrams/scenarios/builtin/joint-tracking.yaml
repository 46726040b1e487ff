# One chapter-6 tracking run (the joint-tracking kind's defaults): computed torque on the
# spherical arm, setpoint q_d = (1, 1, 1) from (0, 0, 1), 1 ms discrete plant, 20 s (the
# error falls below 1e-3 by 15 s).
kind: joint-tracking
name: joint-tracking
