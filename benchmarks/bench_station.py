"""What the LCM station and controller cost (the main job, rendered, 2 s simulated): the
simulated station alone per simulated second, with and without its images on the bus, and
the whole loop in one process over memq:// against the same loop in one diagram (the ratio
is the budget: what the messages add). Prints JSON."""

import json
import time

from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from diagrams.run.runner import run
from diagrams.scenarios import station
from diagrams.scenarios.registry import load_scenario

SIMULATED_S = 2.0


def station_cost(publish_images: bool = True) -> float:
    """Wall seconds per simulated second of the station alone (after its first 0.1 s)."""
    publisher = station.add_image_publisher
    if not publish_images:  # nothing then asks for a frame: neither rendered nor sent
        station.add_image_publisher = lambda *args, **kwargs: None
    try:
        loop = station.build_station(load_scenario("eye-in-hand",
                                                   overrides={"station.kind": "lcm"}),
                                     DrakeLcm("memq://"))
    finally:
        station.add_image_publisher = publisher
    simulator = Simulator(loop.diagram)
    simulator.Initialize()
    simulator.AdvanceTo(0.1)
    start = time.perf_counter()
    simulator.AdvanceTo(0.1 + SIMULATED_S)
    return (time.perf_counter() - start) / SIMULATED_S


def loop_wall_s(overrides: dict) -> float:
    scenario = load_scenario("eye-in-hand", overrides={"max_time": SIMULATED_S, **overrides})
    start = time.perf_counter()
    run(scenario)
    return time.perf_counter() - start


def main() -> None:
    one_diagram = loop_wall_s({})
    over_lcm = loop_wall_s({"station.kind": "lcm", "station.lcm_url": "memq://"})
    print(json.dumps({
        "station_wall_per_simulated_s": round(station_cost(), 3),
        "station_without_images_wall_per_simulated_s": round(station_cost(False), 3),
        "one_diagram_wall_s": round(one_diagram, 2),
        "over_memq_wall_s": round(over_lcm, 2),
        "over_memq_to_one_diagram": round(over_lcm / one_diagram, 2),
        "simulated_s": SIMULATED_S,
    }, indent=2))


if __name__ == "__main__":
    main()
