# Your own robot in five lines: a gantry (three slides and a three-joint wrist, an STL mesh,
# no <transmission>) carrying the camera on its `tool` link. Paths are relative to the folder
# the command runs in (the repository's top here).
kind: eye-in-hand
name: gantry
robot:
  model: examples/gantry/gantry.urdf
  packages: {gantry: examples/gantry}  # the URDF's package://gantry/meshes/wrist.stl
  flange_frame: tool
  q0: [-0.45, -0.1, 0.8, 0.4, 0.1, -0.1]  # m, m, m, rad, rad, rad
