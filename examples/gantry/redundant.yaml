# The gantry with a seventh joint, a tool spin of +-0.1 rad: one joint more than the camera's
# six degrees of freedom. The pseudo-inverse shares the turn the task needs between the base
# yaw and the spin, which reaches its limit; `arm_control` chooses what happens then
# (docs/arm-control.md).
kind: eye-in-hand
name: redundant-gantry
robot:
  model: examples/gantry/redundant.urdf
  packages: {gantry: examples/gantry}
  flange_frame: spin
  q0: [-0.45, -0.1, 0.8, 0.4, 0.1, -0.1, 0.0]  # m, m, m, rad, rad, rad, rad
arm_control:
  joint_limit_margin_deg: 1.0
