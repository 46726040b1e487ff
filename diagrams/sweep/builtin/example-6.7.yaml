# Example 6.7 over the book's gain pairs (g0, g1): one run each of the built-in scenario
# example-6.7. `ibvs-sim example-6.7` prints a line per run.
scenario: example-6.7
grid:
  gains: [[1.0, 1.0], [5.0, 5.0], [10.0, 10.0], [100.0, 100.0]]
engine: diagram
