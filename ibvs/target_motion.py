"""A target that moves: its pose relative to where it starts, at time t, for a constant twist, a
sinusoidal translation or waypoints (the world's axes; rotation about the target's own
origin)."""


import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ibvs.rigid_motion import exp_body_twist
from ibvs.validation import FieldError, fields_of, require_finite, require_non_negative, shown

MAX_SPEED = 100.0  # m/s or rad/s: a sanity bound
MAX_FREQUENCY = 1000.0  # Hz: a sanity bound
MOTIONS = ("constant_velocity", "sinusoid", "waypoints")


@dataclass
class ConstantVelocity:
    """``linear`` (m/s) and ``angular`` (rad/s, about the target's origin), in the world."""

    linear: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    angular: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def check(self) -> None:
        for name in ("linear", "angular"):
            value = vector3(name, getattr(self, name))
            if np.linalg.norm(value) > MAX_SPEED:
                raise FieldError(name, f"must be at most {MAX_SPEED:g} in norm (got "
                                 f"{shown(value)})")


@dataclass
class Sinusoid:
    """A translation ``amplitude`` (m) sin(2 pi ``frequency`` (Hz) t) along ``axis`` (the
    world's; normalized)."""

    amplitude: float = 0.0
    frequency: float = 0.0
    axis: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])

    def check(self) -> None:
        require_non_negative("amplitude", self.amplitude)
        require_non_negative("frequency", self.frequency)
        if self.frequency > MAX_FREQUENCY:
            raise FieldError("frequency", f"must be at most {MAX_FREQUENCY:g} Hz (got "
                             f"{self.frequency:g})")
        if not np.linalg.norm(vector3("axis", self.axis)) > 0:
            raise FieldError("axis", f"must be a non-zero vector (got {shown(self.axis)})")


@dataclass
class Waypoints:
    """Translations ``positions`` (m, the world's, from where the target starts) reached at
    ``times`` (s, increasing from 0), straight between them; held after the last."""

    times: list[float] = field(default_factory=list)
    positions: list[list[float]] = field(default_factory=list)

    def check(self) -> None:
        times = np.asarray(self.times, dtype=float)
        if times.size < 2 or times[0] != 0 or not np.all(np.diff(times) > 0):
            raise FieldError("times", f"must be at least 2 increasing times from 0 (got "
                             f"{shown(self.times)})")
        if len(self.positions) != times.size:
            raise FieldError("positions", f"must have one position per time ({times.size}; "
                             f"got {len(self.positions)})")
        for i, position in enumerate(self.positions):
            vector3(f"positions[{i}]", position)

    def at(self, t: float) -> np.ndarray:
        positions = np.asarray(self.positions, dtype=float)
        return np.array([np.interp(t, self.times, positions[:, k]) for k in range(3)])


@dataclass
class TargetMotion:
    """The YAML ``target_motion:`` section: one of ``constant_velocity``, ``sinusoid`` or
    ``waypoints``; a run that tracks it measures its error after ``settling_time`` (s)."""

    constant_velocity: Optional[ConstantVelocity] = None
    sinusoid: Optional[Sinusoid] = None
    waypoints: Optional[Waypoints] = None
    settling_time: float = 2.0

    def check(self) -> None:
        """Raises a FieldError naming the field by its whole path (target_motion....)."""
        given = [name for name in MOTIONS if getattr(self, name)]
        if len(given) != 1:
            raise FieldError("target_motion", f"must give one motion: {', '.join(MOTIONS)} "
                             f"(got {', '.join(given) or 'none'})")
        with fields_of(f"target_motion.{given[0]}"):
            getattr(self, given[0]).check()
        require_non_negative("target_motion.settling_time", self.settling_time)

    def pose(self, t: float) -> tuple:
        """(R, p): the target's displacement at ``t`` from its pose at 0, in the world
        (X_WT(t) = [R R_WT0, p_WT0 + p])."""
        if self.constant_velocity is not None:
            motion = self.constant_velocity
            spin = np.concatenate([np.zeros(3), np.asarray(motion.angular, dtype=float)])
            return exp_body_twist(spin, t)[0], np.asarray(motion.linear, dtype=float) * t
        if self.waypoints is not None:
            return np.eye(3), self.waypoints.at(t)
        wave = self.sinusoid
        axis = np.asarray(wave.axis, dtype=float)
        offset = wave.amplitude * math.sin(2 * math.pi * wave.frequency * t)
        return np.eye(3), offset * axis / np.linalg.norm(axis)


def vector3(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=float).ravel()
    if array.size != 3:
        raise FieldError(name, f"must have 3 entries (got {shown(value)})")
    for i, entry in enumerate(array):
        require_finite(f"{name}[{i}]", entry)
    return array


def steady_lag_px(camera, p_CP: np.ndarray, velocity_C: np.ndarray, gain: float) -> float:
    """The RMS over the points of the proportional law's steady pixel error for a target
    translating at ``velocity_C`` (m/s, the camera's frame at the goal), the points at
    ``p_CP`` (N, 3) there, with an exact L_hat: each point's own image velocity over
    ``gain`` (it is in L's range, so the camera then follows at the target's speed). A
    sampled law's steady lag is the same (the fixed point of d = (1 - gain T) d + V T)."""
    X, Y, Z = np.asarray(p_CP, dtype=float).T
    V = np.asarray(velocity_C, dtype=float)
    x_rate, y_rate = (V[0] - X / Z * V[2]) / Z, (V[1] - Y / Z * V[2]) / Z
    du = (camera.fx * x_rate + camera.skew * y_rate) / gain
    dv = camera.fy * y_rate / gain
    return float(np.sqrt(np.mean(du ** 2 + dv ** 2)))
