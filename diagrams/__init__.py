"""The Drake side of the project: controller systems, plants, scenario kinds and their builders,
the one run framework, outputs, and the `ibvs-sim` command line.

The facade (``diagrams.notebook``): ``run_scenario``, ``load_scenario``, ``figures``,
``run_sweep``.
"""

from diagrams.notebook import figures, load_scenario, run_scenario, run_sweep  # noqa: F401
