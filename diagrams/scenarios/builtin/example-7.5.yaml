# Example 7.5: the spherical arm with a wide-angle rendered camera in frame 3 servoing (u, v, Z)
# of one dot by visual task-space computed torque; case 2 of the book's initial conditions
# (`ibvs-sim example-7.5 --case 1` for the other). The example-7.5 kind's defaults.
kind: example-7.5
name: example-7.5
