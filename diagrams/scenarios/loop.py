"""What every built scenario offers a run: the `Loop` (its named diagram and how to read it),
the `Observation` a loop makes at each record and the `RunHook`s that show a run.

Each scenario kind's builder returns a `Loop` subclass; the one monitor
(``diagrams.run.monitor``) and the one runner (``diagrams.run.runner``) serve them all, and a
kind plugs in only what is its own: what it records, its extra statuses and its metrics.
"""

from __future__ import annotations

from typing import NamedTuple

from pydrake.systems.primitives import LogVectorOutput

class Observation(NamedTuple):
    """What a loop saw at one record, and what the run's rules need of it."""

    t: float  # the instant the records describe (a rendered frame's, not the monitor's)
    records: dict  # name -> fresh value, appended to the run's time series
    diverged: bool = False  # a non-finite value or a runaway: the run ends `diverged`
    seen: bool = True  # enough features seen; `features_lost` after `lost_grace_time` without
    converged: bool = False  # the task is done: the run ends `converged`
    error_norm: float | None = None  # for the `stalled` rule (None: no such rule)
    status: str | None = None  # a status of the kind's own (e.g. `joint_limit`)


class RunHook:
    """What a run drives besides its records (a video of the camera, Meshcat): it adds its
    systems to the diagram before it is built, and sees the start and the end of the run.
    The base class does nothing."""

    def add_to_diagram(self, builder, query_port, extractor) -> None:
        """Called by the builders just before ``builder.Build()``; ``query_port`` (SceneGraph's
        query output) and ``extractor`` (the rendered camera's) are None when the diagram has
        none."""

    def start(self, loop: Loop, simulator) -> None:
        """Before the simulator is initialized."""

    def finish(self, loop: Loop, root_context) -> dict:
        """After the run; returns metrics to add to the run's."""
        return {}


def build_diagram(builder, name: str, query_port=None, extractor=None, hooks=()):
    """``builder.Build()`` once each hook has added its systems, the diagram named ``name``."""
    for hook in hooks:
        hook.add_to_diagram(builder, query_port, extractor)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def add_logs(builder, ports: dict, period: float) -> dict:
    """A ``VectorLogSink`` for each output port of ``ports`` (name -> port), logging every
    ``period`` seconds (every simulator step when 0), named ``<name>_log``."""
    loggers = {}
    for name, port in ports.items():
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"{name}_log")
    return loggers


class Loop:
    """A built scenario: its diagram and what a run reads from it.

    The loop is observed at each multiple of ``record_period`` (its controller's samples), or
    after every simulator step when it is 0 (a continuous-time law).
    ``lagged``: what the loop's outputs hold at a sample are the results of the sample before
    (a sampled controller, a camera's extractor), so the first sample has nothing to judge.
    ``lost_grace_time``: how long too few features may be seen before `features_lost`.
    ``stall_rule``: (seconds, relative change) of the `stalled` rule, or None.
    ``own_statuses``: the statuses of its own a run of it may end with, besides the rules'
    (``ibvs.run_rules``); the monitor knows no other.
    """

    own_statuses: tuple[str, ...] = ()
    record_period: float = 0.0
    lagged: bool = False
    lost_grace_time: float = 0.0
    stall_rule: tuple[float, float] | None = None

    def __init__(self, scenario, diagram, build_time_s: float, hooks=()):
        self.scenario = scenario
        self.diagram = diagram
        self.build_time_s = build_time_s
        self.hooks = tuple(hooks)

    def initialize(self, root_context) -> None:
        """Sets the initial conditions that the diagram's defaults do not hold."""

    def observe(self, root_context) -> Observation:
        """What the loop sees now."""
        raise NotImplementedError

    def advance_to(self, simulator, t: float):
        """Advances ``simulator`` to ``t`` (or until its monitor ends the run); a loop that
        runs beside another simulator steps both."""
        return simulator.AdvanceTo(t)

    def skip(self, root_context) -> None:
        """Called instead of ``observe`` at the first sample of a lagged loop."""

    def stop(self, root_context, status: str) -> None:
        """Called once the run has ended with ``status``, before its series are read (a
        controller beside a real arm tells it to hold)."""

    def scene_points(self, root_context):
        """World points (N, 3) a view of the run should frame; the world origin by default."""
        return [[0.0, 0.0, 0.0]]

    def series(self, arrays: dict, root_context) -> dict:
        """Series the loop derives from its records (or logs) at the end of the run."""
        return {}

    def scenario_as_run(self):
        """The scenario as the run went, for its folder's scenario.yaml: the loop's own, with
        what the build derived written in where a field can hold it."""
        return self.scenario

    def final_status(self, status: str, arrays: dict) -> str:
        """The run's status once it has ended with ``status``."""
        return status

    def metrics(self, run, root_context, arrays: dict) -> dict:
        """The kind's own metrics; ``run`` is the monitor (status, end_time, error)."""
        return {}
