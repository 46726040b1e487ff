"""The Drake side of the project: controller systems, plants, scenario kinds and their builders,
the one run framework, outputs, and the `ibvs-sim` command line.

The facade (``diagrams.notebook``): ``run_scenario``, ``load_scenario``, ``figures``,
``run_sweep``, imported on first use, so that importing a part of the package (the command
line, a sweep worker's start) does not import all of it.
"""

FACADE = ("figures", "load_scenario", "run_scenario", "run_sweep")


def __getattr__(name):
    if name in FACADE:
        from diagrams import notebook
        return getattr(notebook, name)
    raise AttributeError(f"module 'diagrams' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(FACADE))
