"""The one run monitor: it records every loop's observations and decides when and how a run
ends.

Statuses, in the order they are checked at each record: ``diverged`` (the loop says so: a
non-finite value or a runaway), ``features_lost`` (too few features seen for the loop's
``lost_grace_time``), ``converged``, ``stalled`` (the error norm changed by less than the
relative tolerance over the stall time without converging, e.g. at a degenerate equilibrium of
the law), then a status of the loop's own (``joint_limit``). A run that none of them ends stops
at ``max_time``; one that raises ends ``error``; one interrupted (Ctrl-C) ends ``interrupted``
at the next step.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import EventStatus

from diagrams.run.loop import Loop, Observation


class RunMonitor:
    """Records ``loop`` at each of its samples (``Loop.record_period``) and ends the run."""

    def __init__(self, loop: Loop):
        self.loop = loop
        self.status = "max_time"
        self.end_time = None  # the observed instant that ended the run
        self.error = None  # what an exception raised during the run said
        self.last_record_time = -math.inf
        self.lost_since = None
        self.stall_reference = None
        self.rows = []  # each observation's records
        self.interrupted = False

    def record_due(self, t: float) -> bool:
        """At each multiple of the loop's record period, once (every step when it is 0)."""
        period = self.loop.record_period
        if period == 0:
            return t > self.last_record_time
        return (abs(t / period - round(t / period)) < 1e-6
                and t - self.last_record_time > 0.5 * period)

    def interrupt(self) -> None:
        """Ends the run at the next step with status `interrupted` (a SIGINT handler's)."""
        self.interrupted = True

    def __call__(self, root_context) -> EventStatus:
        if self.interrupted:
            self.status = "interrupted"
            return EventStatus.ReachedTermination(self.loop.diagram, "interrupted")
        t = root_context.get_time()
        if not self.record_due(t):
            return EventStatus.DidNothing()
        first = self.last_record_time == -math.inf
        self.last_record_time = t
        if first and self.loop.lagged:  # no results for a sample yet
            self.loop.skip(root_context)
            return EventStatus.DidNothing()
        observation = self.loop.observe(root_context)
        if observation.records:
            self.rows.append(observation.records)
        status = self.classify(observation)
        if status is None:
            return EventStatus.DidNothing()
        self.status, self.end_time = status, observation.t
        return EventStatus.ReachedTermination(self.loop.diagram, status)

    def classify(self, observation: Observation) -> str | None:
        """The status that ends the run at this observation, or None to go on."""
        t = observation.t
        if observation.diverged:
            return "diverged"
        if not observation.seen:
            self.lost_since = t if self.lost_since is None else self.lost_since
            return ("features_lost" if t - self.lost_since >= self.loop.lost_grace_time
                    else None)
        self.lost_since = None
        if observation.converged:
            return "converged"
        error_norm = observation.error_norm
        if self.loop.stall_rule is not None and error_norm is not None:
            stall_time, tolerance = self.loop.stall_rule
            if self.stall_reference is None or error_norm != error_norm:
                self.stall_reference = (t, error_norm)
            elif t - self.stall_reference[0] >= stall_time:
                e_ref = self.stall_reference[1]
                if abs(error_norm - e_ref) <= tolerance * max(e_ref, 1e-300):
                    return "stalled"
                self.stall_reference = (t, error_norm)
        return observation.status

    def arrays(self) -> dict:
        """The records as arrays, time first."""
        return {name: np.asarray([row[name] for row in self.rows])
                for name in (self.rows[0] if self.rows else ())}
