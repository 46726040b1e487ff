# Example 6.10: passivity-based tracking over the book's gain pairs (lambda, k).
# `ibvs-sim example-6.10` prints a line per run.
scenario: example-6.10
grid:
  gains: [[1.0, 10.0], [2.0, 10.0], [4.0, 10.0], [20.0, 100.0]]
engine: diagram
