"""The rules that end a run, one set for every engine: the diagram's monitor
(``diagrams.run.monitor``) calls `judge` at each record and the batch engine (``ibvs.batch``)
at each of its samples, so both end a run alike.

In the order they are checked: ``diverged`` (a non-finite value or a runaway), ``features_lost``
(too few features seen for ``lost_grace_time``), ``converged``, then ``stalled`` (the error norm
changed by less than ``stall_tolerance``, relative, over ``stall_time`` without converging). A
run that none of them ends goes on to ``max_time``.
"""

from __future__ import annotations

import numpy as np
from ibvs.jit import njit

from ibvs.layout import Layout

RUN_STATUSES = ("converged", "max_time", "diverged", "features_lost", "stalled")
CONVERGED, MAX_TIME, DIVERGED, FEATURES_LOST, STALLED = range(len(RUN_STATUSES))
GOING_ON = -1
# What the rules remember between records (NaN: nothing yet): since when too few features
# were seen, and the stall rule's reference instant and error norm.
RULE_STATE = Layout(lost_since=1, stall_since=1, stall_error=1)


def initial_rule_state() -> np.ndarray:
    return np.full(RULE_STATE.size, np.nan)


@njit(cache=True)
def judge(state, t, diverged, seen, converged, error_norm, lost_grace_time, stall_time,
          stall_tolerance) -> int:
    """The index in RUN_STATUSES of the status that ends the run at the record of time ``t``,
    or GOING_ON; ``state`` (RULE_STATE) is updated in place. ``stall_time <= 0`` turns the
    stall rule off (a run with no error norm)."""
    if diverged:
        return DIVERGED
    if not seen:
        if state[0] != state[0]:
            state[0] = t
        return FEATURES_LOST if t - state[0] >= lost_grace_time else GOING_ON
    state[0] = np.nan
    if converged:
        return CONVERGED
    if stall_time > 0:
        if state[1] != state[1] or error_norm != error_norm:
            state[1], state[2] = t, error_norm
        elif t - state[1] >= stall_time:
            if abs(error_norm - state[2]) <= stall_tolerance * max(state[2], 1e-300):
                return STALLED
            state[1], state[2] = t, error_norm
    return GOING_ON
