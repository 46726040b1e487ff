"""The one run monitor: it records every loop's observations and decides when and how a run
ends, by the rules every engine shares (``ibvs.run_rules``: ``diverged``, ``features_lost``,
``converged``, ``stalled``), then a status of the loop's own (``joint_limit``, ``singular``). A
run that none of them ends stops at ``max_time``; one that raises ends ``error``; one
interrupted (Ctrl-C) ends ``interrupted`` at the next step.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import EventStatus

import diagrams.scenarios.registry  # noqa: F401 -- every kind's loops, for their statuses
from diagrams.scenarios.loop import Loop, Observation
from ibvs.run_rules import GOING_ON, RUN_STATUSES, initial_rule_state, judge


def own_statuses(kind: type = Loop) -> tuple[str, ...]:
    """The statuses of their own that ``kind`` and its subclasses declare."""
    found = list(kind.own_statuses)
    for subclass in kind.__subclasses__():
        found += [status for status in own_statuses(subclass) if status not in found]
    return tuple(found)


# Every status a run can end with: the shared rules', a loop's own, a failure, Ctrl-C.
STATUSES = RUN_STATUSES + own_statuses() + ("error", "interrupted")

class RunMonitor:
    """Records ``loop`` at each of its samples (``Loop.record_period``) and ends the run."""

    def __init__(self, loop: Loop):
        self.loop = loop
        self.status = "max_time"
        self.end_time = None  # the observed instant that ended the run
        self.error = None  # what an exception raised during the run said
        self.last_record_time = -math.inf
        self.rules = initial_rule_state()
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
        stall_time, tolerance = self.loop.stall_rule or (0.0, 0.0)
        error_norm = observation.error_norm
        ended = judge(self.rules, observation.t, observation.diverged, observation.seen,
                      observation.converged, math.nan if error_norm is None else error_norm,
                      self.loop.lost_grace_time, stall_time if error_norm is not None else 0.0,
                      tolerance)
        return observation.status if ended == GOING_ON else RUN_STATUSES[ended]

    def arrays(self) -> dict:
        """The records as arrays, time first."""
        return {name: np.asarray([row[name] for row in self.rows])
                for name in (self.rows[0] if self.rows else ())}
