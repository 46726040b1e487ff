"""A sweep's summary and figures, from its table: per group (one per case, when there are
several, and combination of the grid's values, or one group of every run), the count, the
convergence rate, the iterations' median and 95th percentile (of the runs that converged) and
the max depth's median and maximum; figures of the convergence rate per group, the
iterations, and the basin map (the runs at two quantities: converged, coloured by their
iterations, or failed).

A grid field that is a seed (its name is ``seed`` or ends in ``_seed``) repeats the runs: its
runs are one group, not one each. The basin's two quantities are the file's ``basin`` or else
the two varied quantities that explain most of the outcome (the correlation ratio of whether
a run converged, or of its iterations when every run converged)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import NullFormatter

from diagrams.outputs.files import to_jsonable, write_atomically, write_json
from diagrams.outputs.keys import field_label
from diagrams.outputs.plots import agg_figure, log_axis
from diagrams.outputs.report import SWEEP_FIGURES, write_report
from diagrams.sweep.spec import column_value


def run_groups(plan, table: pd.DataFrame, leave_out=()) -> list[tuple[str, pd.DataFrame]]:
    """(label, rows) per case (when the sweep has several) and grid group (but the grid fields
    ``leave_out``), in the file's order; a case is labelled by its name, or else its
    fields."""
    cases = plan.spec.cases
    if len(cases) < 2 or table.empty:
        return grid_groups(plan, table, leave_out)
    groups = []
    for c, case in enumerate(cases):
        label = case.get("name") or ", ".join(f"{name}={column_value(value)}"
                                              for name, value in flat(case).items())
        for grid_label, rows in grid_groups(plan, table[table["case"] == c], leave_out):
            groups.append((label if grid_label == "all runs" else f"{label}, {grid_label}",
                           rows))
    return groups


def flat(fields: dict, prefix: str = "") -> dict:
    """A case's fields as dotted names (``{"a": {"b": 1}}`` -> ``{"a.b": 1}``)."""
    out = {}
    for name, value in fields.items():
        if isinstance(value, dict) and value:
            out.update(flat(value, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = value
    return out


def is_repetition(name: str) -> bool:
    """A grid field whose values repeat the runs (a seed) rather than change them."""
    last = name.rpartition(".")[2]
    return last == "seed" or last.endswith("_seed")


def grid_groups(plan, table: pd.DataFrame, leave_out=()) -> list[tuple[str, pd.DataFrame]]:
    """(label, rows) per grid group, in the grid's order: one per combination of the grid's
    fields but the repetitions and ``leave_out``."""
    names = [name for name in plan.spec.grid
             if not is_repetition(name) and name not in leave_out]
    if not names or table.empty:
        return [("all runs", table)]
    groups, seen = [], set()
    for point in unique_points(plan):
        label = ", ".join(f"{name}={column_value(point[name])}" for name in names)
        if label in seen:
            continue
        seen.add(label)
        mask = np.ones(len(table), dtype=bool)
        for name in names:
            mask &= matches(table[name], column_value(point[name]))
        groups.append((label, table[mask]))
    return groups


def matches(column: pd.Series, value) -> np.ndarray:
    """Where ``column`` (read back from runs.csv) holds the grid value ``value``."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) \
            and pd.api.types.is_numeric_dtype(column):
        return np.isclose(column.to_numpy(dtype=float), value, rtol=1e-12, atol=0)
    return (column.astype(str) == str(value)).to_numpy()


def unique_points(plan) -> list[dict]:
    seen, points = set(), []
    for point in plan.grid_points:
        key = json.dumps(to_jsonable(point), sort_keys=True)
        if key not in seen:
            seen.add(key)
            points.append(point)
    return points


def group_summary(rows: pd.DataFrame) -> dict:
    converged = rows[rows["converged"]] if len(rows) else rows
    iterations = pd.to_numeric(converged.get("iterations", pd.Series(dtype=float)),
                               errors="coerce").dropna()
    depth = pd.to_numeric(rows.get("max_depth", pd.Series(dtype=float)), errors="coerce").dropna()
    statuses = rows["status"].value_counts().to_dict() if len(rows) else {}
    return {
        "count": int(len(rows)),
        "converged": int(len(converged)),
        "convergence_rate": float(len(converged) / len(rows)) if len(rows) else None,
        "statuses": {str(k): int(v) for k, v in statuses.items()},
        "iterations_median": float(iterations.median()) if len(iterations) else None,
        "iterations_p95": float(iterations.quantile(0.95)) if len(iterations) else None,
        "max_depth_median": float(depth.median()) if len(depth) else None,
        "max_depth_max": float(depth.max()) if len(depth) else None,
    }


def varied_quantities(plan, table: pd.DataFrame) -> list[str]:
    """The numeric columns that vary, sampled values first, then grid fields (not the
    repetitions)."""
    sampled = [name for name in table.columns if any(
        name == path or name.startswith(f"{path}.") for run in plan.runs[:1]
        for path in run.values)]
    candidates = sampled + [name for name in plan.spec.grid
                            if name in table and not is_repetition(name)]
    return [name for name in candidates
            if pd.api.types.is_numeric_dtype(table[name]) and table[name].nunique() > 1]


def basin_axes(plan, table: pd.DataFrame) -> tuple[list[str], str | None]:
    """The basin map's two quantities, and why there is no map when there is none: the file's
    ``basin``, or the two varied quantities that explain most of the outcome."""
    if plan.spec.basin:
        missing = [name for name in plan.spec.basin if name not in table]
        if missing:
            return [], f"basin: {missing[0]} is not a column of runs.csv"
        return list(plan.spec.basin), None
    varied = varied_quantities(plan, table)
    if len(varied) < 2:
        return [], ("fewer than two quantities vary over the runs "
                    f"({', '.join(varied) or 'none'})")
    outcome = table["converged"].astype(float)
    if outcome.nunique() < 2:
        outcome = np.log(pd.to_numeric(table["iterations"], errors="coerce"))
    scores = {name: correlation_ratio(table[name], outcome) for name in varied}
    return sorted(varied, key=lambda name: -scores[name])[:2], None


def correlation_ratio(values: pd.Series, outcome: pd.Series, bins: int = 10) -> float:
    """How much of the outcome's variance the quantity explains (0 to 1): the variance of the
    outcome's means over ``bins`` quantile bins of ``values`` (its values, when fewer), over
    the outcome's variance."""
    values = pd.to_numeric(values, errors="coerce")
    keep = values.notna() & outcome.notna() & np.isfinite(outcome)
    values, outcome = values[keep], outcome[keep]
    if len(outcome) < 2 or outcome.var() == 0:
        return 0.0
    groups = (values if values.nunique() <= bins else
              pd.qcut(values, bins, labels=False, duplicates="drop"))
    means = outcome.groupby(groups).transform("mean")
    return float(((means - outcome.mean()) ** 2).sum() / ((outcome - outcome.mean()) ** 2).sum())


def write_outputs(out: Path, plan, table: pd.DataFrame, stats: dict) -> list[Path]:
    """summary.json, the figures (PNG) and the page (report.html) in ``out``."""
    groups = run_groups(plan, table)
    summary = {
        "sweep": plan.spec.name, "scenario": plan.spec.scenario, "runs": int(len(table)),
        "engines": sorted(set(plan.engines)), **stats,
        "overall": group_summary(table) if len(table) else None,
        "groups": [{"group": label, **group_summary(rows)} for label, rows in groups],
    }
    figures, skipped = {}, {}
    if len(table):
        rates = [group["convergence_rate"] or 0.0 for group in summary["groups"]]
        figures, skipped = draw_sweep_figures(plan, table, groups, rates)
    summary["errors"] = error_summary(table)
    summary["figures_skipped"] = skipped
    for name in SWEEP_FIGURES:  # a figure this sweep does not draw is not an older one's
        (out / f"{name}.png").unlink(missing_ok=True)
    paths = [write_json(out / "summary.json", summary)]
    for name, figure in figures.items():
        path = out / f"{name}.png"
        write_atomically(path, lambda f, figure=figure: figure.savefig(f, format="png", dpi=110))
        paths.append(path)
    return paths + [write_report(out)]


def error_summary(table: pd.DataFrame) -> dict:
    """How many runs ended ``error``, and each message with its count, most frequent first."""
    errored = table[table["status"].astype(str) == "error"] if len(table) else table
    messages = errored["error"].astype(str).value_counts() if len(errored) else {}
    return {"count": int(len(errored)),
            "messages": {str(message): int(count) for message, count in dict(messages).items()}}


def draw_sweep_figures(plan, table: pd.DataFrame, groups, rates: list[float]
                       ) -> tuple[dict, dict]:
    """The figures of a sweep, by file stem, and those it cannot draw with why (no run
    converged, no depth measured, no two quantities for a basin); ``rates``: each group's
    convergence rate."""
    figures, skipped = {}, {}
    labels = [label for label, _ in groups]
    # One bar per group, across: a label of any length stays readable.
    figure, ax = subplots(figsize=(7.0, 1.2 + 0.32 * len(groups)))
    ax.barh(range(len(groups)), rates, color="tab:green")
    for position, (_, rows) in enumerate(groups):
        converged = int(rows["converged"].astype(bool).sum())
        ax.text(0.01, position, f"{converged}/{len(rows)}", va="center", fontsize=7)
    ax.set_yticks(range(len(groups)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 1.0)
    ax.set_xlabel("convergence rate (runs that converged / runs)")
    ax.set_title(f"{plan.spec.name}: runs that converged, per group")
    figures["convergence_rate"] = figure

    iterations = pd.to_numeric(table["iterations"], errors="coerce")
    if not (table["converged"] & iterations.notna()).any():
        skipped["iterations"] = "no run converged"
    else:
        figure, ax = subplots(figsize=(6.5, 3.4))
        for label, rows in groups:
            converged = pd.to_numeric(rows[rows["converged"]]["iterations"], errors="coerce")
            if converged.notna().any():
                ax.hist(converged.dropna(), bins=30, alpha=0.5, label=label)
        ax.set_xlabel("iterations to converge (controller samples)")
        ax.set_ylabel("runs")
        ax.set_title("iterations of the runs that converged")
        legend(ax, len(groups))
        figures["iterations"] = figure

    axes_names, why = basin_axes(plan, table)
    if why is not None:
        skipped["basin"] = why
    else:
        figures["basin"] = draw_basin(plan, table, *axes_names)
    depth = pd.to_numeric(table["max_depth"], errors="coerce")
    varied = axes_names or varied_quantities(plan, table)
    if not varied:
        skipped["max_depth"] = "no quantity varies over the runs"
    elif not (depth > 0).any():
        skipped["max_depth"] = "no run measured a depth"
    else:
        x_name = varied[0]
        figure, ax = subplots(figsize=(6.5, 3.6))
        for label, rows in groups:
            measured = rows[pd.to_numeric(rows["max_depth"], errors="coerce") > 0]
            ax.scatter(measured[x_name], measured["max_depth"], s=8, alpha=0.6, label=label)
        log_axis(ax, depth)
        ax.set_xlabel(field_label(x_name))
        ax.set_ylabel("max depth of a point (m)")
        ax.set_title("the retreat: largest depth of a point during the run")
        legend(ax, len(groups))
        figures["max_depth"] = figure
    if "tracking_lag_theory_px" in table and \
            pd.to_numeric(table["tracking_lag_theory_px"], errors="coerce").notna().any():
        figures["tracking_lag"] = draw_tracking_lag(table)
    return figures, skipped


def draw_tracking_lag(table: pd.DataFrame):
    """Each tracking run's measured error against the lag the theory predicts for the
    proportional law, on the theory's line, one colour per feed-forward."""
    theory = pd.to_numeric(table["tracking_lag_theory_px"], errors="coerce")
    rows = table[theory.notna()]
    kinds = (rows["controller.feedforward"].astype(str) if "controller.feedforward" in rows
             else pd.Series("none", index=rows.index))
    figure, ax = subplots(figsize=(6.5, 3.6))
    for kind in sorted(set(kinds)):
        chosen = rows[kinds == kind]
        ax.scatter(chosen["tracking_lag_theory_px"], chosen["tracking_error_rms_px"], s=14,
                   label=f"feedforward: {kind}")
    line = np.geomspace(float(theory.min()), float(theory.max()), 50)
    ax.plot(line, line, color="black", linewidth=0.8, label="theory: fx V / (gain Z)")
    ax.set_xscale("log")
    lags = sorted(set(np.round(theory.dropna(), 6)))
    ax.set_xticks(lags, [f"{lag:.3g}" for lag in lags] if len(lags) <= 8 else None)
    ax.xaxis.set_minor_formatter(NullFormatter())
    log_axis(ax, pd.to_numeric(rows["tracking_error_rms_px"], errors="coerce"))
    ax.set_xlabel("steady lag the theory predicts for the proportional law (px)")
    ax.set_ylabel("tracking error, RMS (px)")
    ax.set_title("the lag of a moving target: measured against the theory")
    legend(ax, len(set(kinds)) + 1)
    return figure


MAX_BASIN_COLUMNS = 4
MAX_LEGEND_GROUPS = 12


def draw_basin(plan, table: pd.DataFrame, x_name: str, y_name: str):
    """The runs at (x, y), one panel per group of the grid fields that are not x or y: a
    point is the runs that share it (its repetitions), coloured by their median iterations
    when all converged, ringed red with "k/n" when only k of n did, a red x when none did.
    The colour scale spans the iterations of the runs that converged."""
    panels = run_groups(plan, table, leave_out=(x_name, y_name))
    columns = min(len(panels), MAX_BASIN_COLUMNS)
    rows_of_panels = -(-len(panels) // columns)
    figure, axes = subplots(columns, rows_of_panels, figsize=(4.0 * columns + 1.2,
                                                              3.6 * rows_of_panels),
                            squeeze=False, sharex=True, sharey=True)
    converged_iterations = pd.to_numeric(table[table["converged"]]["iterations"],
                                         errors="coerce").dropna()
    low, high = ((float(converged_iterations.min()), float(converged_iterations.max()))
                 if len(converged_iterations) else (0.0, 1.0))
    high = high if high > low else low + 1.0
    scatter = None
    flat_axes = axes.ravel()
    for ax, (label, rows) in zip(flat_axes, panels):
        points = basin_points(rows, x_name, y_name)
        done = points[points["converged"] == points["runs"]]
        some = points[(points["converged"] > 0) & (points["converged"] < points["runs"])]
        none = points[points["converged"] == 0]
        size = 14 if len(points) > 200 else 40
        if len(done) or len(some):
            shown = pd.concat([done, some])
            scatter = ax.scatter(shown["x"], shown["y"], c=shown["iterations"], s=size,
                                 cmap="viridis", vmin=low, vmax=high, zorder=2)
        if len(some):
            ax.scatter(some["x"], some["y"], s=size * 2.2, facecolors="none",
                       edgecolors="tab:red", linewidths=1.2, zorder=3)
            if len(some) <= 50:
                for _, point in some.iterrows():
                    ax.annotate(f"{int(point['converged'])}/{int(point['runs'])}",
                                (point["x"], point["y"]), xytext=(4, 4),
                                textcoords="offset points", fontsize=7, color="tab:red")
        ax.scatter(none["x"], none["y"], marker="x", s=size * 0.6, color="tab:red", zorder=3)
        ax.set_title(label if len(panels) > 1 else "every run", fontsize=8)
    for ax in flat_axes[len(panels):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(field_label(x_name), fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel(field_label(y_name), fontsize=8)
    if scatter is not None:
        figure.colorbar(scatter, ax=list(flat_axes[:len(panels)]),
                        label="iterations to converge (median of the repetitions)")
    figure.suptitle("basin of convergence (x: no run converged; red ring: some did)")
    return figure


def basin_points(rows: pd.DataFrame, x_name: str, y_name: str) -> pd.DataFrame:
    """The runs grouped by their (x, y): x, y, runs, converged (how many), iterations (the
    median of those that converged)."""
    frame = pd.DataFrame({
        "x": pd.to_numeric(rows[x_name], errors="coerce"),
        "y": pd.to_numeric(rows[y_name], errors="coerce"),
        "converged": rows["converged"].astype(bool),
        "iterations": pd.to_numeric(rows["iterations"], errors="coerce").where(
            rows["converged"].astype(bool))}).dropna(subset=["x", "y"])
    return frame.groupby(["x", "y"], as_index=False).agg(
        runs=("converged", "size"), converged=("converged", "sum"),
        iterations=("iterations", "median"))


def legend(ax, groups: int) -> None:
    """A legend of the groups, beside the axes; left out when there are too many to read."""
    if 1 < groups <= MAX_LEGEND_GROUPS:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))


def subplots(columns: int = 1, rows: int = 1, figsize=(6, 3.2), **options):
    """A Figure on its own Agg canvas (no pyplot state, safe in any worker), laid out by
    matplotlib's constrained layout (labels never cut off), and its axes."""
    figure = agg_figure(figsize, layout="constrained")
    axes = figure.subplots(rows, columns, **options)
    return figure, axes
