# Example 6.9: sliding mode with the book's gains (40, 4), its model 20 % lighter and 20 %
# heavier than the arm (model_scale 0.8 and 1.2). `ibvs-sim example-6.9` prints a line per run.
scenario: example-6.9
grid:
  model_scale: [0.8, 1.2]
  gains: [[40.0, 4.0]]
engine: diagram
