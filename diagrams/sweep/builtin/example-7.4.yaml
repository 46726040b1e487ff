# Example 7.4: task-space computed torque of the tip over the book's gain pairs (g0, g1).
# `ibvs-sim example-7.4` prints a line per run.
scenario: example-7.4
grid:
  gains: [[1.0, 1.0], [5.0, 5.0], [10.0, 10.0], [100.0, 100.0]]
engine: diagram
