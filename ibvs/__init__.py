"""The visual-servoing math, with no Drake and no OpenCV: camera model, interaction matrices,
the IBVS law, rigid motion, convergence, the textbook ODE and the numpy loop."""
