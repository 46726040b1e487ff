"""What a real arm's driver accepts: per-joint limits on the commanded joint velocity,
acceleration and jerk and on the torque and its rate, checked at the driver's own rate as
libfranka checks them (backward differences of the commanded positions, one cycle apart), and
the largest of each over a run.

Franka's published limits (FER/Panda, libfranka's `rate_limiting.h` and the robot's
datasheet) are the ``franka`` preset; Universal Robots' UR5 (CB3 and e-Series: the UR5 user
manual's joint speed and UR's "Max. joint torques" article, as Universal Robots' ROS
description gives them; acceleration and jerk limits are not published) is ``ur5``, at the
e-Series' 500 Hz (a CB3 runs at 125 Hz: give ``rate_hz``).

Which of a preset's quantities a driver checks depends on what it is sent (``interface``):
joint positions (its own controller then makes the torque) or joint torques (libfranka's
torque control: the torque and its rate are the command).
"""


import math
from dataclasses import dataclass, field

import numpy as np

from ibvs.validation import FieldError, require_choice, require_positive, shown

QUANTITIES = ("velocity", "acceleration", "jerk", "torque", "torque_rate")
INTERFACES = {"position": ("velocity", "acceleration", "jerk", "torque"),
              "torque": ("torque", "torque_rate")}
UNITS = {"velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3",
         "torque": "N m", "torque_rate": "N m/s"}
PRESETS = {
    "franka": {
        "velocity": [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
        "acceleration": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
        "jerk": [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
        "torque": [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
        "torque_rate": [1000.0] * 7,
        "rate_hz": 1000.0,
    },
    "ur5": {
        "velocity": [math.pi] * 6,  # 180 deg/s
        "torque": [150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
        "rate_hz": 500.0,
    },
}
MAX_RATE_HZ = 1e5  # a sanity bound on a driver's control rate
ON_VIOLATION = ("stop", "count")  # the run ends at the first violation, or goes on counting
STEP_WINDOW_S = 0.1  # the start and the end of a run, where command steps are counted


@dataclass
class DriverLimits:
    """The YAML ``driver_limits:`` section: a ``preset`` (``franka``, ``ur5``) and/or
    per-joint lists (one value per arm joint, > 0; a list given replaces the preset's and is
    checked), checked every 1 / ``rate_hz`` s (0: the preset's, else 1 kHz). Of a preset, the
    quantities of its ``interface`` are checked (INTERFACES: ``position``, what this project's
    arm control sends, or ``torque``); a quantity with no list is not checked. The first
    violation ends the run (``on_violation: stop``, as the real driver aborts), or the run
    goes on and the violations are counted (``count``)."""

    preset: str = ""
    interface: str = "position"
    velocity: list[float] = field(default_factory=list)
    acceleration: list[float] = field(default_factory=list)
    jerk: list[float] = field(default_factory=list)
    torque: list[float] = field(default_factory=list)
    torque_rate: list[float] = field(default_factory=list)
    rate_hz: float = 0.0
    on_violation: str = "stop"

    def resolved(self, joints: int) -> tuple[dict[str, np.ndarray], float]:
        """({quantity: its limits (joints,)} of the quantities checked, the rate in Hz);
        refuses a preset, a length or a value out of range, naming the field."""
        if self.preset:
            require_choice("preset", self.preset, tuple(PRESETS))
        require_choice("interface", self.interface, tuple(INTERFACES))
        require_choice("on_violation", self.on_violation, ON_VIOLATION)
        preset = PRESETS.get(self.preset, {})
        limits = {}
        for name in QUANTITIES:
            values = getattr(self, name) or (preset.get(name, [])
                                             if name in INTERFACES[self.interface] else [])
            if not values:
                continue
            array = np.asarray(values, dtype=float).ravel()
            where = name if getattr(self, name) else f"preset {self.preset}'s {name}"
            if array.size != joints:
                raise FieldError(name if getattr(self, name) else "preset",
                                 f"{where} must have {joints} values, one per arm joint (got "
                                 f"{array.size})")
            if not (np.all(np.isfinite(array)) and np.all(array > 0)):
                raise FieldError(name, f"must be finite numbers > 0 (got {shown(array)})")
            limits[name] = array
        rate = float(self.rate_hz or preset.get("rate_hz", 1000.0))
        require_positive("rate_hz", rate)
        if rate > MAX_RATE_HZ:
            raise FieldError("rate_hz", f"must be at most {MAX_RATE_HZ:g} Hz (got {rate:g})")
        return limits, rate


class LimitWatch:
    """The driver's check, one cycle of ``period`` s at a time (`step`): the commanded
    positions' backward differences (velocity, acceleration, jerk; the history starts at rest
    at the first command) and the torque and its rate, against ``limits``; keeps each
    quantity's largest magnitude per joint, the first violation, the cycles beyond each limit
    (``violations``), the instants of the command steps (cycles beyond the jerk limit:
    ``steps``) and, every ``window`` s, the acceleration's and the jerk's largest since the
    last window (`windows`)."""

    def __init__(self, limits: dict[str, np.ndarray], period: float, joints: int,
                 window: float = 0.0):
        self.limits, self.period, self.window = limits, float(period), float(window)
        self.history = None  # the last three commanded positions, newest first
        self.last_torque = None
        self.largest = {name: np.zeros(joints) for name in QUANTITIES}
        self.violation = None  # (t, joint, quantity, value, limit) of the first
        self.violations = {name: 0 for name in limits}
        self.steps = []
        self.last_t = 0.0  # the last cycle checked
        self.windows = {"t": [], "acceleration": [], "jerk": []}
        self.in_window = {name: np.zeros(joints) for name in ("acceleration", "jerk")}

    def step(self, t: float, q: np.ndarray, torque: np.ndarray) -> None:
        q, torque = np.asarray(q, dtype=float), np.asarray(torque, dtype=float)
        self.last_t = float(t)
        if self.history is None:
            self.history = [q.copy()] * 3
            self.last_torque = torque.copy()
        q1, q2, q3 = self.history
        T = self.period
        values = {"velocity": (q - q1) / T, "acceleration": (q - 2 * q1 + q2) / T ** 2,
                  "jerk": (q - 3 * q1 + 3 * q2 - q3) / T ** 3, "torque": torque,
                  "torque_rate": (torque - self.last_torque) / T}
        self.history = [q.copy(), q1, q2]
        self.last_torque = torque.copy()
        for name, value in values.items():
            magnitude = np.abs(value)
            np.maximum(self.largest[name], magnitude, out=self.largest[name])
            if name in self.in_window:
                np.maximum(self.in_window[name], magnitude, out=self.in_window[name])
            limit = self.limits.get(name)
            if limit is None or not np.any(magnitude > limit):
                continue
            self.violations[name] += 1
            if name == "jerk":
                self.steps.append(float(t))
            if self.violation is None:
                joint = int(np.argmax(magnitude / limit))
                self.violation = (float(t), joint, name, float(value[joint]),
                                  float(limit[joint]))
        if self.window > 0 and abs(t / self.window - round(t / self.window)) < 1e-6:
            self.windows["t"].append(float(t))  # a window's end: the record at t
            for name, largest in self.in_window.items():
                self.windows[name].append(largest.copy())
                largest[:] = 0.0

    def at(self, times: np.ndarray, name: str) -> np.ndarray:
        """(T, joints) the largest of ``name`` in the window that ends at each of ``times``
        (NaN where none ended there)."""
        ends = np.asarray(self.windows["t"])
        values = np.full((len(times), len(self.in_window[name])), np.nan)
        for k, t in enumerate(times):
            match = np.flatnonzero(np.abs(ends - t) < 0.5 * self.period) if ends.size else []
            if len(match):
                values[k] = self.windows[name][match[0]]
        return values


def command_steps(watch: LimitWatch, start: float, end: float):
    """(steps in the first STEP_WINDOW_S after ``start``, steps in the last before ``end``):
    cycles whose commanded jerk is beyond the driver's limit; (None, None) without one."""
    if "jerk" not in watch.limits:
        return None, None
    steps = np.asarray(watch.steps)
    return (int(np.count_nonzero(steps <= start + STEP_WINDOW_S)),
            int(np.count_nonzero(steps >= end - STEP_WINDOW_S)))


def violation_text(violation) -> str:
    """The first violation as a person reads it: joint, quantity, value, limit, time."""
    t, joint, name, value, limit = violation
    unit = UNITS[name]
    return (f"joint {joint + 1} {name.replace('_', ' ')} {value:.4g} {unit} beyond the "
            f"driver's {limit:.4g} {unit} at t = {t:.3f} s")
