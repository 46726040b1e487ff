"""What a person sees on the console: messages through `logging` (verbose or quiet; Drake's own
messages come through its ``drake`` logger, the same handler), and the progress of a
run over simulated time: a tqdm bar on a terminal, plain lines (each with a newline) otherwise,
so that a log file or a notebook cell stays readable."""

from __future__ import annotations

import logging
import os
import sys

from tqdm import tqdm

LOGGER = logging.getLogger("ibvs")
PLAIN_PROGRESS_PERIOD_S = 1.0  # simulated seconds between plain progress lines


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """One stderr handler for our messages and Drake's, at the level the options ask for."""
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    root = logging.getLogger()
    for handler in list(root.handlers):
        root.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root.addHandler(handler)
    root.setLevel(logging.WARNING)
    for name in ("ibvs", "drake"):
        logging.getLogger(name).setLevel(level)
    # Dask's scheduler and workers (a sweep) say what they do at INFO: only with --verbose.
    # Dask configures its logger when it is imported, in this process and in each worker it
    # spawns (which inherits this environment), from its configuration.
    os.environ["DASK_LOGGING__DISTRIBUTED"] = "info" if verbose else "warning"
    logging.getLogger("distributed").setLevel(logging.INFO if verbose else logging.WARNING)


class Progress:
    """``progress(t, max_time)`` for a run: a tqdm bar over simulated seconds when stderr is a
    terminal, else a line every PLAIN_PROGRESS_PERIOD_S; nothing when ``enabled`` is false."""

    def __init__(self, enabled: bool = True, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.bar = None
        self.next_line = 0.0

    def __call__(self, t: float, max_time: float) -> None:
        if not self.enabled:
            return
        if self.stream.isatty():
            if self.bar is None:
                self.bar = tqdm(total=max_time, unit="s", unit_scale=False, file=self.stream,
                                desc="  simulated", bar_format="{desc}: {percentage:3.0f}%|"
                                "{bar}| {n:.2f}/{total:g} s [{elapsed}<{remaining}]")
            self.bar.update(t - self.bar.n)
        elif t >= self.next_line or t >= max_time:
            print(f"  t = {t:6.2f} s of at most {max_time:g} s", file=self.stream, flush=True)
            self.next_line = t + PLAIN_PROGRESS_PERIOD_S

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
