"""End-to-end diagram builders, scenario configurations and the `ibvs-sim` command line."""
