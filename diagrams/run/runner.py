"""The one way to run a scenario: ``run(scenario) -> RunResult``, for every kind.

It builds the scenario's loop (through the registry), simulates it with the scenario's
``SimulatorConfig`` under the one monitor, and writes the metrics every run has; the loop adds
its own metrics and series.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time

from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from diagrams.scenarios.loop import Loop
from diagrams.run.result import RunResult
from diagrams.run.monitor import RunMonitor
from diagrams.scenarios.registry import build


def run(scenario, progress=None, hooks=()) -> RunResult:
    """Builds (validating it: bad input raises ValueError) and runs ``scenario`` with the
    `RunHook`s ``hooks``; ``progress(t, max_time)``, when given, is called about once per
    simulated second."""
    return run_loop(build(scenario, hooks), progress)


def run_loop(loop: Loop, progress=None) -> RunResult:
    """Runs a built loop until its monitor says it is over, or ``max_time``. Ctrl-C (SIGINT)
    ends it at the next step with status `interrupted`, its records kept."""
    scenario = loop.scenario
    simulator = Simulator(loop.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    loop.initialize(simulator.get_mutable_context())
    monitor = RunMonitor(loop)
    simulator.set_monitor(monitor)
    for hook in loop.hooks:
        hook.start(loop, simulator)
    with interrupts_to(monitor):
        wall_time = advance_until_done(simulator, monitor, scenario.max_time, progress)
    context = simulator.get_context()
    loop.stop(context, monitor.status)
    arrays = monitor.arrays()
    arrays.update(loop.series(arrays, context))
    monitor.status = loop.final_status(monitor.status, arrays)
    sim_time = context.get_time()
    metrics = {
        "scenario": scenario.name,
        "kind": scenario.kind,
        "status": monitor.status,
        "converged": monitor.status == "converged",
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "build_time_s": loop.build_time_s,
        "realtime_factor": sim_time / wall_time if wall_time > 0 else None,
        **loop.metrics(monitor, context, arrays),
    }
    if monitor.error is not None:
        metrics["error"] = monitor.error
    for hook in loop.hooks:
        try:
            metrics.update(hook.finish(loop, context))
        except Exception as error:  # noqa: BLE001 -- an optional output never costs the run
            metrics.setdefault("output_errors", []).append(one_line(error))
    return RunResult(metrics, arrays, loop.scenario_as_run())


def one_line(error: BaseException) -> str:
    return f"{type(error).__name__}: {' '.join(str(error).split())}"


@contextlib.contextmanager
def interrupts_to(monitor: RunMonitor):
    """While the block runs, SIGINT asks ``monitor`` to end the run at the next step (in the
    main thread; elsewhere signals are left as they are)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: monitor.interrupt())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def advance_until_done(simulator, monitor: RunMonitor, max_time: float, progress=None) -> float:
    """Initializes and advances ``simulator`` until its monitor ends the run (its ``status``
    leaves `max_time`) or ``max_time``; ``progress(t, max_time)``, when given, is called about
    once per simulated second. Returns the wall time of the loop."""
    start = time.perf_counter()
    try:
        simulator.Initialize()
        t = 0.0
        while monitor.status == "max_time" and t < max_time:
            t = min(t + 1.0, max_time) if progress else max_time
            monitor.loop.advance_to(simulator, t)
            if progress:
                progress(simulator.get_context().get_time(), max_time)
    except Exception as error:  # noqa: BLE001 -- a run that fails still reports
        # A failure inside the simulation (e.g. a singular matrix in a controller) ends the run
        # with status `error`; its metrics and series are still written.
        monitor.status = "error"
        monitor.error = one_line(error)
    return time.perf_counter() - start
