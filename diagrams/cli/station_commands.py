"""`ibvs-sim station`: the simulated world of an arm scenario alone, in real time, behind
Drake's LCM as a real arm and camera are (the controller runs elsewhere:
`ibvs-sim eye-in-hand --station lcm`)."""

from __future__ import annotations

import math
from pathlib import Path

from diagrams.cli.main import add_command
from diagrams.cli.run_commands import add_scenario_options, scenario_from_args
from diagrams.outputs.console import LOGGER
from diagrams.outputs.files import write_json
from diagrams.run.runner import run_loop
from diagrams.scenarios.base import scenario_yaml
from diagrams.scenarios.registry import builtin_scenarios
from diagrams.systems.lcm_arm import PROTOCOLS
from ibvs.validation import FieldError

STATION_FLAGS = (("lcm_url", "station.lcm_url"), ("protocol", "station.protocol"))


def add_commands(subparsers) -> None:
    parser = add_command(subparsers, "station")
    parser.add_argument("scenario", nargs="?", default="eye-in-hand", metavar="SCENARIO",
                        help="an arm scenario: a built-in name or a YAML file")
    add_scenario_options(parser)
    parser.add_argument("--lcm-url", metavar="URL", help="the LCM bus; override "
                        "station.lcm_url")
    parser.add_argument("--protocol", choices=PROTOCOLS, help="the arm's LCM messages; "
                        "override station.protocol")
    parser.add_argument("--max-time", type=float, help="stop after this many seconds "
                        "(default: run until Ctrl-C)")
    parser.add_argument("--json", type=Path, help="write the station's metrics here")
    parser.add_argument("--meshcat", action="store_true", help="show the world live in "
                        "Meshcat (prints the URL)")
    parser.set_defaults(run=run_station)


def run_station(args) -> int:
    """Runs the station until Ctrl-C or --max-time; 1 when its driver aborted."""
    name = args.scenario
    if name not in builtin_scenarios():
        if not Path(name).is_file():
            raise FieldError("SCENARIO", f"must be a built-in arm scenario or a YAML file "
                             f"(got {name!r})")
        if args.config is not None:
            raise FieldError("--config", "give SCENARIO as a file or --config, not both")
        name, args.config = "eye-in-hand", Path(name)
    scenario = scenario_from_args(args, name, STATION_FLAGS)
    if scenario.kind != "eye-in-hand":
        raise FieldError("SCENARIO", f"must be an arm scenario (kind eye-in-hand; got "
                         f"{scenario.kind})")
    scenario.station.kind = "lcm"
    if args.print_scenario:
        print(scenario_yaml(scenario), end="")
        return 0
    if scenario.station.in_process:
        raise FieldError("station.lcm_url", "memq:// is one process's own bus: a station "
                         "there has no controller (run `ibvs-sim eye-in-hand --station lcm "
                         "--lcm-url memq://`, which runs the station itself), or give udpm://")
    scenario.max_time = math.inf if args.max_time is None else args.max_time
    scenario.simulator.target_realtime_rate = 1.0
    from diagrams.scenarios.station import build_station
    hooks = []
    if args.meshcat:
        from diagrams.outputs.meshcat import MeshcatView
        hooks.append(MeshcatView(live=True))
    loop = build_station(scenario, hooks=hooks)
    status, command, images = scenario.station.channels
    LOGGER.info("ibvs-sim station: %s on %s: publishing %s every %g s and %s every %g s, "
                "taking commands on %s (Ctrl-C stops it)", scenario.name,
                scenario.station.lcm_url, status, scenario.station.status_period, images,
                scenario.controller.period, command)
    result = run_loop(loop)
    metrics = result.metrics
    if args.json is not None:
        print(f"  wrote {write_json(args.json, metrics)}")
    print(f"  station {metrics['status']} after {metrics['sim_time_s']:.2f} s: "
          f"{metrics['commands_accepted']} commands accepted, {metrics['commands_expired']} "
          "expired" + (f"; the driver aborted: {metrics['driver_aborted']}"
                       if metrics["driver_aborted"] else ""))
    return 1 if metrics["status"] == "driver_aborted" else 0  # Ctrl-C: how a station stops
