"""A run beside an arm, looked at afterwards: ``ibvs-sim replay LOG`` turns the LCM log that
the controller wrote (``station.log_file``) into a run folder with its page: the scenario,
the joints the arm reported (measured and commanded, against the station's stamps), the
camera's images as a video, and the messages counted."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
from drake import lcmt_image, lcmt_image_array

from diagrams.outputs.files import save_run
from diagrams.outputs.video import Mp4Writer
from diagrams.run.result import RunResult
from diagrams.scenarios.lcm_controller import END_CHANNEL, SCENARIO_CHANNEL, STATUS_TYPES
from diagrams.scenarios.registry import load_scenario
from diagrams.scenarios.station_config import lcm_bus
from ibvs.validation import FieldError

VIDEO_FILE = "camera.mp4"


def read_log(path: Path) -> dict[str, list[bytes]]:
    """Every message of the LCM log ``path``, by channel, in order (Drake's ``file://``
    provider, read as fast as it can)."""
    if not path.is_file():
        raise FieldError("LOG", f"no such file: {path}")
    log = lcm_bus(f"file://{path.resolve()}?mode=r&speed=0")
    messages: dict[str, list[bytes]] = {}
    log.SubscribeAllChannels(lambda channel, data: messages.setdefault(channel, []).append(data))
    idle = 0
    while idle < 3:  # the provider says nothing once the file is read
        idle = 0 if log.HandleSubscriptions(10) else idle + 1
    return messages


def color_frame(message: lcmt_image_array) -> np.ndarray | None:
    """The RGB image of an image array message (its colour image, zlib or raw), or None."""
    for image in message.images:
        if image.pixel_format != lcmt_image.PIXEL_FORMAT_RGBA:
            continue
        data = (zlib.decompress(image.data)
                if image.compression_method == lcmt_image.COMPRESSION_METHOD_ZLIB else image.data)
        rows = np.frombuffer(data, np.uint8).reshape(image.height, image.row_stride)
        return rows[:, :4 * image.width].reshape(image.height, image.width, 4)[..., :3]
    return None


def replay(log_path: Path, out: Path) -> RunResult:
    """The run folder ``out`` of the log ``log_path``; returns what it wrote."""
    messages = read_log(log_path)
    if SCENARIO_CHANNEL not in messages:
        raise FieldError("LOG", f"{log_path} holds no {SCENARIO_CHANNEL} message: not a log "
                         "that ibvs-sim wrote (station.log_file)")
    scenario = load_scenario("eye-in-hand", scenario_text=messages[SCENARIO_CHANNEL][0].decode())
    station = scenario.station
    status_channel, command_channel, image_channel = station.channels
    statuses = [STATUS_TYPES[station.protocol].decode(data)
                for data in messages.get(status_channel, [])]
    if not statuses:
        raise FieldError("LOG", f"{log_path} holds no {status_channel} message")
    iiwa = station.protocol == "iiwa"
    utime = np.array([status.utime for status in statuses], dtype=float)
    series = {
        "t": (utime - utime[0]) * 1e-6,
        "q": np.array([status.joint_position_measured if iiwa else status.joint_position
                       for status in statuses]),
        "v": np.array([status.joint_velocity_estimated if iiwa else status.joint_velocity
                       for status in statuses]),
        "q_d": np.array([status.joint_position_commanded if iiwa
                         else status.joint_position_desired for status in statuses]),
    }
    out.mkdir(parents=True, exist_ok=True)
    frames, writer = 0, None
    for data in messages.get(image_channel, []):
        rgb = color_frame(lcmt_image_array.decode(data))
        if rgb is None:
            continue
        if writer is None:
            writer = Mp4Writer(out / VIDEO_FILE, scenario.controller.period,
                               (rgb.shape[1], rgb.shape[0]))
        writer.write(np.ascontiguousarray(rgb))
        frames += 1
    if writer is not None:
        writer.close()
    ended = messages.get(END_CHANNEL)
    metrics = {
        "scenario": scenario.name, "kind": scenario.kind,
        # A log without its end: the controller was stopped before it could write one.
        "status": ended[-1].decode() if ended else "interrupted",
        "replay_of": str(log_path), "sim_time_s": float(series["t"][-1]),
        "status_messages": len(statuses), "image_messages": frames,
        "command_messages": len(messages.get(command_channel, [])),
        "station": {"kind": "lcm", "protocol": station.protocol, "lcm_url": station.lcm_url,
                    "status_channel": status_channel, "command_channel": command_channel,
                    "image_channel": image_channel},
        "q_final": series["q"][-1],
    }
    if frames:
        metrics["video"] = {"file": VIDEO_FILE, "frames": frames}
    result = RunResult(metrics, series, scenario)
    save_run(out, result)
    return result
