# One chapter-6 tracking run (the joint-tracking kind's defaults): computed torque on the
# spherical arm, setpoint q_d = (1, 1, 1) from (0, 0, 1), 1 ms discrete plant.
kind: joint-tracking
name: joint-tracking
