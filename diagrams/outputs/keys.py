"""What the keys of a run's files mean, and their units: `metrics.json` (METRICS),
`trajectory.npz` (SERIES) and the statuses (STATUSES). One table serves the run page (a unit
beside each value) and `docs/keys.md`, which is written from it::

    python -m diagrams.outputs.keys > docs/keys.md

A test runs every scenario kind and fails on a key written that is not here, or a
`docs/keys.md` that says something else.
"""

from __future__ import annotations

from typing import NamedTuple


class Key(NamedTuple):
    unit: str  # "" for a number without unit, or a word (text, list) for what is not a number
    meaning: str
    written_by: str  # which runs write it


EVERY = "every run"
IBVS = "free-camera, eye-in-hand"
EYE_IN_HAND = "eye-in-hand"
RENDERED = "a rendered camera"
TRACKING = "joint-tracking"
EXAMPLE_7_5 = "example-7.5"
DRIVER = "eye-in-hand with driver_limits"
OVER_LCM = "eye-in-hand with station.kind lcm (the controller)"
STATION = "ibvs-sim station (its --json)"
# (name, unit, what, how it is measured) of what a driver checks
DIFFERENCED = ", from the commanded positions' differences at the driver's rate"
DRIVER_QUANTITIES = (("velocity", "rad/s", "commanded velocity", DIFFERENCED),
                     ("acceleration", "rad/s^2", "commanded acceleration", DIFFERENCED),
                     ("jerk", "rad/s^3", "commanded jerk", DIFFERENCED),
                     ("torque", "N m", "torque", ""),
                     ("torque_rate", "N m/s", "torque rate", " (one driver cycle apart)"))
MONOCULAR = "a camera that measures no depth (extractor.depth_source estimated, constant, pose)"

METRICS = {
    "scenario": Key("text", "the scenario's name", EVERY),
    "kind": Key("text", "the scenario kind (free-camera, eye-in-hand, joint-tracking, "
                "example-7.5)", EVERY),
    "status": Key("text", "how the run ended (see Statuses)", EVERY),
    "converged": Key("true/false", "status is `converged`", EVERY),
    "sim_time_s": Key("s", "simulated time when the run ended", EVERY),
    "wall_time_s": Key("s", "wall-clock time of the simulation (not the build)", EVERY),
    "build_time_s": Key("s", "wall-clock time to build the diagram", EVERY),
    "realtime_factor": Key("", "sim_time_s / wall_time_s", EVERY),
    "error": Key("text", "what failed, when the status is `error`", EVERY),
    "output_errors": Key("list", "optional outputs (video, Meshcat) that failed; the run did "
                         "not", EVERY),
    "video": Key("object", "the camera video: file, frames, write_time_s (s)",
                 "a run with --video"),
    "meshcat_html": Key("path", "the Meshcat replay, a static HTML file", "a run with "
                        "--meshcat-html"),
    "iterations": Key("samples", "controller samples to convergence (null unless converged "
                      "with a sampled law)", IBVS),
    "final_error_norm": Key("normalized", "|s - s*| at the last record over the points seen "
                            "(null with fewer than the task needs); features lines: |e| of "
                            "the lines (rho, theta); a pose law: of its task; joint-tracking: "
                            "|q - q_d| (rad or m)", f"{IBVS}, {TRACKING}"),
    "final_error_px": Key("px", "|s - s*| in pixels at the last record", IBVS),
    "tracking_error_rms_px": Key("px", "RMS of each seen point's |s - s*| after "
                                 "tracking_settling_time (target_motion)", IBVS),
    "tracking_error_max_px": Key("px", "the largest |s - s*| of a seen point after "
                                 "tracking_settling_time (target_motion)", IBVS),
    "tracking_error_mean_px": Key("px", "(2,) the mean of s - s* over the seen points after "
                                  "tracking_settling_time: the steady error's direction "
                                  "(target_motion)", IBVS),
    "tracking_lag_theory_px": Key("px", "the proportional law's steady RMS lag that theory "
                                  "predicts for target_motion.constant_velocity (a "
                                  "translation; L_hat exact): each point's image velocity "
                                  "at the goal over the gain, exact parallel to the image "
                                  "plane, else first order in the lag over the depth; null "
                                  "for other motions, laws and features", IBVS),
    "tracking_settling_time": Key("s", "target_motion.settling_time: the tracking error is "
                                  "measured after it", IBVS),
    "lost_at": Key("s", "when a moving target's features were lost (null: never; "
                   "target_motion)", IBVS),
    "final_visible_points": Key("points", "points seen at the last record", IBVS),
    "first_visible_points": Key("points", "points seen at the first record", IBVS),
    "most_visible_points": Key("points", "the most points seen at one record: below the task's "
                               "least, the camera never saw the target", IBVS),
    "target_points": Key("points", "the target's points (of its features)", IBVS),
    "target_never_seen": Key("", "true when no record saw enough points for the task (the "
                             "camera never looked at the target)", IBVS),
    "max_depth": Key("m", "largest depth of a target point in front of the camera", IBVS),
    "min_singular_value": Key("", "smallest singular value of the estimated interaction matrix "
                              "L_hat (example-7.5: of its task Jacobian) over the run",
                              f"{IBVS}, {EXAMPLE_7_5}"),
    "camera_pose_final": Key("object", "X_WC at the last record: translation (m), rpy_deg "
                             "(deg, roll-pitch-yaw)", IBVS),
    "final_position_error_m": Key("m", "distance of the camera at the last record from its "
                                  "desired pose relative to the target (null with "
                                  "desired_features_px)", IBVS),
    "final_rotation_error_deg": Key("deg", "angle of the rotation between the camera at the "
                                    "last record and its desired pose (null with "
                                    "desired_features_px)", IBVS),
    "controller": Key("object", "the law, interaction (L estimate), period (s), gain; "
                      "joint-tracking: the joint controller's name", f"{IBVS}, {TRACKING}"),
    "camera_kind": Key("text", "synthetic or rendered", f"{IBVS}, {EXAMPLE_7_5}"),
    "depth_error_at_1s": Key("", "largest relative error of the depth the controller used, "
                             "over the points seen, at the record closest to 1 s", MONOCULAR),
    "depth_error_final": Key("", "the same at the last record", MONOCULAR),
    "depth_frames_holding": Key("frames", "frames that gave the depth estimator no information",
                                "a depth estimator"),
    "frames_rendered": Key("frames", "images rendered and processed", RENDERED),
    "render_time_s": Key("s", "wall-clock time rendering", RENDERED),
    "extract_time_s": Key("s", "wall-clock time finding the features in the images", RENDERED),
    "detection_error_px": Key("px", "RMS distance between the features found and the exact "
                              "projection of the dot centres", RENDERED),
    "joint_controller": Key("text", "the joint-space controller under the IBVS law",
                            EYE_IN_HAND),
    "q_final": Key("rad or m", "joint positions at the last record",
                   f"{EYE_IN_HAND}, {EXAMPLE_7_5}"),
    "peak_torque": Key("N m or N", "largest |torque| of each joint",
                       f"{EYE_IN_HAND}, {TRACKING}, {EXAMPLE_7_5}"),
    "peak_torque_fraction_of_limit": Key("", "largest |torque| / effort limit over the joints",
                                         f"{EYE_IN_HAND}, {EXAMPLE_7_5}"),
    "task_min_singular_value": Key("", "smallest singular value of L_hat J_c (the points seen) "
                                   "over the run", EYE_IN_HAND),
    "min_joint_limit_margin_deg": Key("deg", "smallest distance of a revolute arm joint to its "
                                      "limit over the run (negative: beyond it)", EYE_IN_HAND),
    "min_joint_limit_margin_m": Key("m", "the same for a prismatic joint", EYE_IN_HAND),
    "max_condition_number": Key("", "largest condition number of the arm's camera Jacobian "
                                "J_c at the commands", EYE_IN_HAND),
    "min_velocity_scale": Key("", "smallest factor the joint command was scaled by "
                              "(singularity and speed limits; 1 = never)", EYE_IN_HAND),
    **{f"max_joint_{name}": Key(unit, f"(n,) largest |{words}| of each arm joint{how}", DRIVER)
       for name, unit, words, how in DRIVER_QUANTITIES},
    **{f"max_joint_{name}_overall": Key(unit, f"the largest of max_joint_{name}", DRIVER)
       for name, unit, _, _ in DRIVER_QUANTITIES},
    "driver_rate_hz": Key("Hz", "the rate the driver checks its commands at", DRIVER),
    "command_rate_hz": Key("Hz", "the rate of the joint commands (1 / plant_time_step)",
                           DRIVER),
    "driver_limit_violations": Key("cycles", "{quantity: driver cycles beyond its limit}, "
                                   "counted to the run's end with driver_limits.on_violation: "
                                   "count", DRIVER),
    "command_steps_at_start": Key("cycles", "driver cycles beyond the jerk limit in the run's "
                                  "first 0.1 s (None without a jerk limit)", DRIVER),
    "command_steps_at_stop": Key("cycles", "driver cycles beyond the jerk limit in the run's "
                                 "last 0.1 s (None without a jerk limit)", DRIVER),
    "command_to_driver_rate": Key("", "command_rate_hz / driver_rate_hz: below 1, the driver "
                                  "sees each command several times, as steps", DRIVER),
    "driver_limit_exceeded": Key("text", "the first command beyond a driver limit: joint, "
                                 "quantity, value, limit, time (null: none)", DRIVER),
    "station": Key("object", "where the world was: kind, protocol, lcm_url, the status, "
                   "command and image channels (and whether the station ran in this "
                   "process, memq://)", f"{OVER_LCM}, {STATION}"),
    "station_lost": Key("text", "which channel went quiet, for how long, when the status is "
                        "`station_lost` (null: none)", OVER_LCM),
    **{f"{name}_messages": Key("count", f"{words} that arrived during the run (a replay: "
                               "that its log holds)", f"{OVER_LCM}, ibvs-sim replay")
       for name, words in (("status", "the arm's status messages"),
                           ("image", "the camera's image messages"))},
    **{f"max_{name}_age_s": Key("s", f"the longest wait for a {words}, on the controller's "
                                "clock (between arrivals, and from the last to the end)",
                                OVER_LCM)
       for name, words in (("status", "status"), ("image", "image"))},
    "status_dropped": Key("count", "statuses missing from the sender's stamps (gaps of more "
                          "than one station.status_period)", OVER_LCM),
    "images_dropped": Key("count", "frames missing from the sender's stamps (gaps of more "
                          "than one controller.period)", OVER_LCM),
    "status_duplicated": Key("count", "statuses whose stamp arrived again", OVER_LCM),
    "images_duplicated": Key("count", "frames whose stamp arrived again", OVER_LCM),
    "malformed_messages": Key("count", "messages on the status or image channel that did "
                              "not decode", OVER_LCM),
    "commands_accepted": Key("count", "position commands the station's driver took", STATION),
    "commands_expired": Key("count", "commands it dropped as the real driver would (Panda: "
                            "stamped more than 0.1 s from the wall clock)", STATION),
    "max_command_stamp_offset_s": Key("s", "the largest gap between a Panda command's stamp "
                                      "and the wall clock (null: iiwa)", STATION),
    "driver_aborted": Key("text", "why the driver aborted (iiwa: a command within 0.25 s of "
                          "its first status; null: it did not)", STATION),
    "replay_of": Key("path", "the LCM log a replayed run folder was made of",
                     "ibvs-sim replay"),
    "command_messages": Key("count", "the commands the log holds", "ibvs-sim replay"),
    "arm": Key("text", "the arm model", TRACKING),
    "gains": Key("list", "the gain pair each joint ran with (from joint_bandwidth when set); "
                 "example-7.5: g0, g1", f"{TRACKING}, {EXAMPLE_7_5}"),
    "model_scale": Key("", "the controller's model over the true one", TRACKING),
    "time_step": Key("s", "the plant's time step (0: continuous)", TRACKING),
    "duration": Key("s", "max_time", TRACKING),
    "converged_error": Key("rad or m", "the |q - q_d| below which the run is `converged` at "
                           "its end", TRACKING),
    "final_error": Key("rad or m", "|q - q_d| of each joint at the end; example-7.5: |u|, |v| "
                       "(normalized), |Z - Z_d| (m) as measured", f"{TRACKING}, {EXAMPLE_7_5}"),
    "peak_error": Key("rad or m", "largest |q - q_d| of each joint; example-7.5: of (u, v, Z) "
                      "while seen", f"{TRACKING}, {EXAMPLE_7_5}"),
    "effort_limit": Key("N m or N", "each joint's effort limit",
                        f"{TRACKING}, {EXAMPLE_7_5}"),
    "analytic_deviation": Key("rad or m", "largest difference between the error and the "
                              "closed-form response of the exact model", "joint-tracking with "
                              "an exact model"),
    "case": Key("", "the book's case (1: camera in the plane, 2: tilted)", EXAMPLE_7_5),
    "time_to_converge_s": Key("s", "when the task converged (null otherwise)", EXAMPLE_7_5),
    "x_desired": Key("normalized, m", "the desired (u, v, Z)", EXAMPLE_7_5),
    "target_position": Key("m", "the target point in the world", EXAMPLE_7_5),
    "final_error_true": Key("normalized, m", "final_error of the true camera pose",
                            EXAMPLE_7_5),
    "q_initial": Key("rad or m", "joint positions at the start", EXAMPLE_7_5),
    "q_min": Key("rad or m", "smallest position of each joint over the run", EXAMPLE_7_5),
    "q_max": Key("rad or m", "largest position of each joint over the run", EXAMPLE_7_5),
    "final_torque": Key("N m or N", "torques at the last record", EXAMPLE_7_5),
    "tolerance": Key("normalized", "the |u|, |v| below which the task is converged",
                     EXAMPLE_7_5),
    "depth_tolerance": Key("m", "the |Z - Z_d| below which the task is converged", EXAMPLE_7_5),
    "camera_rate_hz": Key("Hz", "the rendered camera's frame rate (0: exact projection)",
                          EXAMPLE_7_5),
}

SERIES = {
    "t": Key("s", "(T,) the instant each record describes", f"{IBVS}, {EXAMPLE_7_5}"),
    "p_CP": Key("m", "(T, N, 3) the target points in the camera frame (the truth)", IBVS),
    "camera_position": Key("m", "(T, 3) p_WC", IBVS),
    "camera_rotation": Key("", "(T, 3, 3) R_WC", IBVS),
    "features": Key("normalized", "(T, 2N) what the controller measured, x = X/Z, y = Y/Z; "
                    "example-7.5: (T, 2) u, v", f"{IBVS}, {EXAMPLE_7_5}"),
    "features_px": Key("px", "(T, N, 2) the features in pixels of the believed camera",
                       f"{IBVS}, {EXAMPLE_7_5}"),
    "depths": Key("m", "(T, N) the depths the controller used", IBVS),
    "visible": Key("true/false", "(T, N) which points the controller saw",
                   f"{IBVS}, {EXAMPLE_7_5}"),
    "twist": Key("m/s, rad/s", "(T, 6) the commanded camera twist (v, omega) in the camera "
                 "frame", IBVS),
    "error_norm": Key("normalized", "(T,) |e| of the task: |s - s*| over the points seen; "
                      "features lines: of the lines seen (rho, theta); a pose law: its task's",
                      IBVS),
    "error_px_norm": Key("px", "(T,) |s - s*| of the points in pixels", IBVS),
    "min_singular_value": Key("", "(T,) smallest singular value of L_hat (NaN: none formed)",
                              IBVS),
    "desired_features": Key("normalized", "(2N,) s*", f"{IBVS}, {EXAMPLE_7_5}"),
    "desired_features_px": Key("px", "(N, 2) s* in pixels", f"{IBVS}, {EXAMPLE_7_5}"),
    "camera_K": Key("px", "(3, 3) the believed camera's intrinsic matrix",
                    f"{IBVS}, {EXAMPLE_7_5}"),
    "image_size": Key("px", "(2,) width, height", f"{IBVS}, {EXAMPLE_7_5}"),
    "bounded_image": Key("true/false", "() whether points leave the image when outside it",
                         IBVS),
    "depth_error": Key("", "(T, N) depths / true depth - 1", MONOCULAR),
    "depth_status": Key("index", "(T,) into estimating, holding", "a depth estimator"),
    "q": Key("rad or m", "(T, n) joint positions; joint-tracking: (n, T)",
             f"{EYE_IN_HAND}, {TRACKING}, {EXAMPLE_7_5}"),
    "v": Key("rad/s or m/s", "(T, n) joint velocities; joint-tracking: (n, T)",
             f"{EYE_IN_HAND}, {TRACKING}, {EXAMPLE_7_5}"),
    "tau": Key("N m or N", "(T, n) joint torques", f"{EYE_IN_HAND}, {EXAMPLE_7_5}"),
    "task_min_singular_value": Key("", "(T,) smallest singular value of L_hat J_c",
                                   f"{EYE_IN_HAND}, {EXAMPLE_7_5}"),
    "joint_is_prismatic": Key("true/false", "(n,) which joints are prismatic (their unit is m)",
                              f"{EYE_IN_HAND}, {TRACKING}"),
    "condition_number": Key("", "(T,) condition number of J_c at the last command",
                            EYE_IN_HAND),
    "velocity_scale": Key("", "(T,) factor the joint command was scaled by (1 = none)",
                          EYE_IN_HAND),
    "joint_limits": Key("rad or m", "(n, 2) each arm joint's [lower, upper] limit",
                        EYE_IN_HAND),
    "joint_bounds": Key("rad or m", "(n, 2) the limits narrowed by arm_control's margins",
                        EYE_IN_HAND),
    "joint_acceleration": Key("rad/s^2", "(T, n) largest |commanded acceleration| at the "
                              "driver's rate since the previous record", DRIVER),
    "joint_jerk": Key("rad/s^3", "(T, n) the same for the commanded jerk", DRIVER),
    "driver_acceleration_limit": Key("rad/s^2", "(n,) the driver's acceleration limits (NaN: "
                                     "not checked)", DRIVER),
    "driver_jerk_limit": Key("rad/s^3", "(n,) the driver's jerk limits (NaN: not checked)",
                             DRIVER),
    "time": Key("s", "(T,) the log's instants", TRACKING),
    "torque": Key("N m or N", "(n, T) joint torques", TRACKING),
    "desired": Key("rad or m", "(3n, T) q_d, its rate and its acceleration (a task-space "
                   "controller: of the tool point)", TRACKING),
    "error": Key("rad or m", "(n, T) q - q_d (task space: the tool point's, m)", TRACKING),
    "error_rate": Key("rad/s or m/s", "(n, T) the error's rate", TRACKING),
    "analytic_error": Key("rad or m", "(n, T) the closed-form response of the exact model",
                          "joint-tracking with an exact model"),
    "x": Key("normalized, m", "(T, 3) the measured task coordinates (u, v, Z)", EXAMPLE_7_5),
    "x_true": Key("normalized, m", "(T, 3) the task coordinates of the true camera pose",
                  EXAMPLE_7_5),
    "x_desired": Key("normalized, m", "(T, 3) the desired (u, v, Z)", EXAMPLE_7_5),
}

STATUSES = {
    "converged": "the task is done: every point seen and the error below the tolerance "
                 "(joint-tracking: |q - q_d| below converged_error at the end)",
    "max_time": "max_time reached first",
    "tracked": "a moving target (target_motion) tracked for max_time, its features seen "
               "(the tracking_error_* metrics say how well)",
    "diverged": "a non-finite value, or a point beyond divergence_depth_factor times the "
                "largest desired depth",
    "features_lost": "too few features seen for longer than lost_grace_time",
    "stalled": "the error changed by less than stall_tolerance (relative) in stall_time",
    "joint_limit": "a joint at its bound (limit minus arm_control's margin) kept the arm "
                   "halted for arm_control.joint_limit_time (eye-in-hand)",
    "singular": "the camera Jacobian's condition number reached "
                "arm_control.singularity.hard_condition: the arm is halted (eye-in-hand)",
    "driver_limit": "a command beyond driver_limits, which the real driver would have "
                    "aborted (metric driver_limit_exceeded says which; eye-in-hand)",
    "station_lost": "the station's status or images stopped arriving for longer than "
                    "station.status_timeout_s / image_timeout_s (metric station_lost says "
                    "which channel; station.kind lcm)",
    "driver_aborted": "the station's driver aborted, as the real one would (metric "
                      "driver_aborted says why; ibvs-sim station)",
    "error": "the simulation raised; the message is the metric `error`",
    "interrupted": "Ctrl-C; the records so far are kept",
}


# What a swept field is, in words, and its unit, for the axes of a sweep's figures: a vector's
# elements (``path.0``, ``path.1``, ...) each have their words.
FIELDS = {
    "camera_pose_initial.translation": (("initial camera x", "initial camera y",
                                         "initial camera z"), "m"),
    "camera_pose_initial.rotation.deg": (("initial camera roll, about x",
                                          "initial camera pitch, about y",
                                          "initial camera yaw, about z"), "deg"),
    "camera_pose_initial.rotation.angle_deg": ("initial camera rotation angle", "deg"),
    "camera_pose_desired.translation": (("desired camera x", "desired camera y",
                                         "desired camera z"), "m"),
    "controller.gain": ("gain lambda", "1/s"),
    "controller.period": ("controller period", "s"),
    "controller.constant_depth": ("constant depth Z_c in L_hat", "m"),
    "controller.damping": ("damping of the pseudo-inverse", ""),
    "controller.gain_at_zero": ("adaptive gain at e = 0", "1/s"),
    "controller.max_linear_speed": ("linear speed limit", "m/s"),
    "controller.max_angular_speed": ("angular speed limit", "rad/s"),
    "controller.smooth_start": ("smooth start rate mu", "1/s"),
    "controller.intrinsics.fx_error": ("believed fx error", "relative"),
    "controller.intrinsics.fy_error": ("believed fy error", "relative"),
    "controller.intrinsics.cx_error": ("believed cx error", "px"),
    "controller.intrinsics.cy_error": ("believed cy error", "px"),
    "camera.noise_stddev": ("image noise sigma", "gray levels"),
    "camera.noise_seed": ("noise seed", ""),
    "camera.latency": ("camera latency", "s"),
    "camera.fx": ("focal length fx", "px"),
    "camera.fy": ("focal length fy", "px"),
    "max_time": ("max_time", "s"),
    "q0": ("initial joint position", "rad or m"),
}


def field_label(column: str) -> str:
    """A swept field (a runs.csv column: a dotted path, ``.k`` for a vector's element) in
    words with its unit; the path itself when it is not in FIELDS."""
    path, _, last = column.rpartition(".")
    index = int(last) if path and last.isdigit() else None
    words, unit = FIELDS.get(path if index is not None else column, (None, ""))
    if words is None:
        return column
    if isinstance(words, tuple):
        words = words[index] if index is not None and index < len(words) else column
    elif index is not None:
        words = f"{words} {index}"
    return f"{words} ({unit})" if unit else words


# The metrics each row of a sweep's runs.csv holds, in its order (diagrams.sweep.engines).
RUN_ROW = ("status", "converged", "iterations", "max_depth", "min_singular_value",
           "final_error_norm", "final_error_px", "final_position_error_m",
           "final_rotation_error_deg", "tracking_error_rms_px", "tracking_lag_theory_px",
           "sim_time_s", "wall_time_s")


def unit_of(name: str) -> str:
    """The unit of the metric ``name``, or "" when it has none (or is not a metric)."""
    key = METRICS.get(name)
    if key is None or key.unit in ("", "text", "true/false", "object", "list", "path"):
        return ""
    return key.unit


def markdown() -> str:
    """docs/keys.md."""
    lines = ["# The keys of a run's files", "",
             "Written by `python -m diagrams.outputs.keys > docs/keys.md` from `diagrams/outputs/keys.py`; "
             "a test keeps the two equal. A sweep's `runs.csv` has, per run: `run`, `case`, "
             "`sample`, each swept field (a vector one column per element, `path.0`, ...), "
             + ", ".join(f"`{name}`" for name in RUN_ROW)
             + ", `error` (a run that raised) and `run_id` (a hash of what the run ran).", ""]
    for title, table in (("metrics.json", METRICS), ("trajectory.npz", SERIES)):
        lines += [f"## {title}", "", "| key | unit | meaning | written by |",
                  "|---|---|---|---|"]
        lines += [f"| `{name}` | {key.unit} | {key.meaning} | {key.written_by} |"
                  for name, key in table.items()]
        lines.append("")
    lines += ["## Statuses", "", "| status | meaning |", "|---|---|"]
    lines += [f"| `{name}` | {meaning} |" for name, meaning in STATUSES.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown(), end="")
