"""A run's summary on one line, as the command line prints it after the run: the status, the
time, and what the run's kind measures (the final error, the retreat, the torques)."""

from __future__ import annotations

import numpy as np


def number(value, spec: str) -> str:
    """``value`` formatted with ``spec``, or n/a for a value a run could not measure (None or
    not finite)."""
    return "n/a" if value is None or not np.isfinite(value) else format(value, spec)


def summary(metrics: dict) -> str:
    """The run's line, by its kind."""
    line = {"example-7.5": example_7_5_summary,
            "joint-tracking": tracking_summary}.get(metrics.get("kind"), ibvs_summary)(metrics)
    if metrics.get("driver_limit_exceeded"):
        beyond = sum((metrics.get("driver_limit_violations") or {}).values())
        line += (f"; {metrics['driver_limit_exceeded']}" if metrics["status"] == "driver_limit"
                 else f"; {beyond} driver cycle(s) beyond its limits, the first: "
                 f"{metrics['driver_limit_exceeded']}")
    return line + (f"; {metrics['error']}" if "error" in metrics else "")


def ibvs_summary(metrics: dict) -> str:
    iterations = metrics["iterations"]
    pose_law = (metrics.get("controller") or {}).get("law", "ibvs") != "ibvs"
    return (f"  status {metrics['status']} after {metrics['sim_time_s']:.2f} s simulated"
            + (f" (converged at sample {iterations})" if iterations is not None else "")
            + f", wall {metrics['wall_time_s']:.2f} s; final error "
            + (f"{number(metrics['final_error_px'], '.3g')} px"
               if metrics["final_error_px"] is not None or metrics["final_error_norm"] is None
               else f"|e| {number(metrics['final_error_norm'], '.3g')}")  # no image points
            + (f" (of the pose, {number(metrics['final_error_norm'], '.3g')})" if pose_law
               else "")
            + (f"; max depth {number(metrics['max_depth'], '.4g')}" if "max_depth" in metrics
               else "")  # the truth's: a controller over LCM has none
            + ("" if pose_law else "; min singular value "
               f"{number(metrics['min_singular_value'], '.3g')}")
            + (link_summary(metrics) if "status_messages" in metrics else "")
            + never_seen(metrics))


def never_seen(metrics: dict) -> str:
    """What a run that lost its features before it ever had them needs to say: the camera
    never saw the target (a posture or a camera pose that does not look at it)."""
    if metrics["status"] != "features_lost" or not metrics.get("target_never_seen"):
        return ""
    hint = ("; give camera_pose_initial to find a posture that sees it"
            if metrics.get("kind") == "eye-in-hand" else "")
    return (f"; the camera never saw the target: at most {metrics['most_visible_points']} of "
            f"its {metrics['target_points']} points in a frame "
            f"({metrics['first_visible_points']} in the first){hint}")


def link_summary(metrics: dict) -> str:
    """What arrived over LCM: the status and images, their largest ages, and the losses."""
    lost = metrics.get("station_lost")
    return (f"; station: {metrics['status_messages']} status "
            f"(max age {number(metrics['max_status_age_s'], '.3f')} s), "
            f"{metrics['image_messages']} images "
            f"(max age {number(metrics['max_image_age_s'], '.3f')} s, "
            f"{metrics['images_dropped']} dropped)" + (f"; {lost}" if lost else ""))


def tracking_summary(metrics: dict) -> str:
    if "gains" not in metrics:  # it failed before its first record
        return f"  status {metrics['status']}: {metrics['controller']}"
    below = "below" if metrics["final_error_norm"] < metrics["converged_error"] else "not below"
    text = (f"  status {metrics['status']}: {metrics['controller']} gains {metrics['gains']} "
            f"model scale {metrics['model_scale']:g}: final error "
            f"{metrics['final_error_norm']:.3g} ({below} {metrics['converged_error']:g}), peak "
            f"torque {np.array2string(np.asarray(metrics['peak_torque']), precision=3)}, "
            f"{number(metrics['realtime_factor'], '.1f')}x realtime")
    if "analytic_deviation" in metrics:
        text += f", deviation from the analytic error {metrics['analytic_deviation']:.2g}"
    return text


def example_7_5_summary(metrics: dict) -> str:
    u, v, dZ = metrics["final_error"]
    return (f"  status {metrics['status']} after {metrics['sim_time_s']:.2f} s simulated, "
            f"wall {metrics['wall_time_s']:.2f} s "
            f"({number(metrics['realtime_factor'], '.2f')}x realtime); "
            f"final |u| {u:.2g}, |v| {v:.2g}, |Z - Z_d| {dZ:.2g} m; peak torque "
            f"{np.array2string(np.asarray(metrics['peak_torque']), precision=1)}; min singular "
            f"value {number(metrics['min_singular_value'], '.3g')}")
