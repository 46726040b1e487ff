"""The visual-servoing math, with no Drake and no OpenCV.

- `ibvs.camera`: the pinhole model, projection, pixel and normalized coordinates.
- `ibvs.interaction`: interaction matrices of points; `ibvs.lines`, `ibvs.moments`,
  `ibvs.photometric`: the other feature families' features, errors and matrices.
- `ibvs.ibvs_law`: the IBVS law and its settings; `ibvs.pose_laws`: PBVS and 2 1/2-D.
- `ibvs.convergence`: the stopping rule; `ibvs.run_rules`: the rules that end a run, for
  every engine.
- `ibvs.depth_estimation`: depth from the image's motion and the camera's.
- `ibvs.target_motion`: a target that moves, and the lag theory predicts.
- `ibvs.arm_control`: what a real arm imposes on a joint command; `ibvs.driver_limits`: what
  its driver accepts.
- `ibvs.rigid_motion`: twist conventions and the exact motion under a constant twist.
- `ibvs.batch`: many sampled free-camera runs at once; `ibvs.small_matrices`: its compiled
  kernels; `ibvs.textbook_ode`: the book's closed loop as an ODE.
- `ibvs.layout`: named parts of a stacked vector; `ibvs.validation`: `FieldError` and
  `fields_of`; `ibvs.files`: files written whole, the caches; `ibvs.jit`: numba's `njit`,
  applied at the first call of a compiled function.
"""
