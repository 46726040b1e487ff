"""What a person sees on the console: messages through `logging` (verbose or quiet; Drake's own
messages come through its ``drake`` logger, the same handler), and the progress of a
run over simulated time and of many runs: a tqdm bar on a terminal, plain lines (each with a
newline) otherwise, so that a log file or a notebook cell stays readable."""

from __future__ import annotations

import logging
import os
import sys
import time

LOGGER = logging.getLogger("ibvs")
PLAIN_PROGRESS_PERIOD_S = 1.0  # simulated seconds between plain progress lines
PLAIN_COUNT_PERIOD_S = 5.0  # wall-clock seconds between plain lines of a count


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
                from tqdm import tqdm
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


def progress_bar(total: int, unit: str, desc: str, enabled: bool = True, stream=None):
    """A count of ``total`` things done (``update(n)``, ``refresh()``, ``close()``, and a
    context manager): a tqdm bar when ``stream`` (stderr) is a terminal, else a line every
    PLAIN_COUNT_PERIOD_S and one at the end; nothing when ``enabled`` is false."""
    stream = stream or sys.stderr
    if enabled and stream.isatty():
        from tqdm import tqdm
        return tqdm(total=total, unit=unit, desc=desc, file=stream)
    return PlainCount(total, unit, desc, stream if enabled else None)


class PlainCount:
    """A progress count as plain lines, ``desc: done/total units (elapsed)``, at most one
    every PLAIN_COUNT_PERIOD_S (wall clock), and the last when closed; silent with no
    ``stream``."""

    def __init__(self, total: int, unit: str, desc: str, stream=None):
        self.total, self.unit, self.desc, self.stream = total, unit, desc, stream
        self.n = 0
        self.shown = None  # the count of the last line
        self.start = self.last_line = time.monotonic()
        self.closed = False

    def update(self, n: int = 1) -> None:
        self.n += n
        self.refresh()

    def refresh(self, final: bool = False) -> None:
        now = time.monotonic()
        due = self.shown != self.n if final else now - self.last_line >= PLAIN_COUNT_PERIOD_S
        if self.stream is not None and due:
            print(f"  {self.desc}: {self.n}/{self.total} {self.unit}s "
                  f"({now - self.start:.0f} s)", file=self.stream, flush=True)
            self.last_line, self.shown = now, self.n

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.refresh(final=True)

    def __enter__(self):
        return self

    def __exit__(self, failure, *exc_info) -> None:
        if failure is None or issubclass(failure, KeyboardInterrupt):
            self.close()
        self.closed = True  # an error's count says nothing: the error says it
