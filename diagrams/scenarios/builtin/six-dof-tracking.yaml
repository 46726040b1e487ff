# The 6-DOF arm tracking its working posture plus 0.2 sin(t) on every joint, each joint
# critically damped at a natural frequency of 10 rad/s (gains from the plant), 1 ms plant.
kind: joint-tracking
name: six-dof-tracking
arm: six-dof
controller: computed-torque
joint_bandwidth: 10.0
q0: [0.3, -1.2, 1.4, -1.6, -1.5, 0.2]
desired_offset: [0.3, -1.2, 1.4, -1.6, -1.5, 0.2]
desired_amplitude: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
desired_frequency: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
max_time: 2.0
time_step: 0.001
