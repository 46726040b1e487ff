"""A sweep's summary and figures, from its table: per group (one per case, when there are
several, and combination of the grid's values, or one group of every run), the count, the
convergence rate, the iterations' median and 95th percentile (of the runs that converged) and
the max depth's median and maximum; figures of the convergence rate per group, the
iterations, and the basin map (each run at two of its varied quantities: converged, coloured
by its iterations, or failed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from diagrams.outputs.files import to_jsonable, write_atomically, write_json
from diagrams.outputs.plots import agg_figure
from diagrams.outputs.report import write_report
from diagrams.sweep.spec import column_value


def run_groups(plan, table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """(label, rows) per case (when the sweep has several) and grid group, in the file's
    order; a case is labelled by its name, or else its fields."""
    cases = plan.spec.cases
    if len(cases) < 2 or table.empty:
        return grid_groups(plan, table)
    groups = []
    for c, case in enumerate(cases):
        label = case.get("name") or ", ".join(f"{name}={column_value(value)}"
                                              for name, value in flat(case).items())
        for grid_label, rows in grid_groups(plan, table[table["case"] == c]):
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


def grid_groups(plan, table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """(label, rows) per grid group, in the grid's order."""
    names = list(plan.spec.grid)
    if not names or table.empty:
        return [("all runs", table)]
    groups = []
    for point in unique_points(plan):
        mask = np.ones(len(table), dtype=bool)
        for name in names:
            mask &= matches(table[name], column_value(point[name]))
        groups.append((", ".join(f"{name}={column_value(point[name])}" for name in names),
                       table[mask]))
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
    """The numeric columns that vary, sampled values first, then grid fields: the basin
    map's axes are the first two."""
    sampled = [name for name in table.columns if any(
        name == path or name.startswith(f"{path}.") for run in plan.runs[:1]
        for path in run.values)]
    candidates = sampled + [name for name in plan.spec.grid if name in table]
    return [name for name in candidates
            if pd.api.types.is_numeric_dtype(table[name]) and table[name].nunique() > 1]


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
    for name in SWEEP_FIGURE_NAMES:  # a figure this sweep does not draw is not an older one's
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


SWEEP_FIGURE_NAMES = ("convergence_rate", "iterations", "basin", "max_depth")


def draw_sweep_figures(plan, table: pd.DataFrame, groups, rates: list[float]
                       ) -> tuple[dict, dict]:
    """The figures of a sweep, by file stem, and those it cannot draw with why (no run
    converged, no depth measured, fewer than two varied quantities); ``rates``: each group's
    convergence rate."""
    figures, skipped = {}, {}
    labels = [label for label, _ in groups]
    figure, ax = subplots(figsize=(max(4.0, 1.2 * len(groups) + 2), 3.2))
    ax.bar(range(len(groups)), rates, color="tab:green")
    ax.set_xticks(range(len(groups)), [wrap(label) for label in labels], fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("convergence rate")
    ax.set_title(f"{plan.spec.name}: runs that converged, per group")
    figure.tight_layout()
    figures["convergence_rate"] = figure

    iterations = pd.to_numeric(table["iterations"], errors="coerce")
    if not (table["converged"] & iterations.notna()).any():
        skipped["iterations"] = "no run converged"
    else:
        figure, ax = subplots(figsize=(6, 3.2))
        for label, rows in groups:
            converged = pd.to_numeric(rows[rows["converged"]]["iterations"], errors="coerce")
            if converged.notna().any():
                ax.hist(converged.dropna(), bins=30, alpha=0.5, label=wrap(label))
        ax.set_xlabel("iterations to converge")
        ax.set_ylabel("runs")
        ax.set_title("iterations of the runs that converged")
        ax.legend(fontsize=7)
        figure.tight_layout()
        figures["iterations"] = figure

    axes_names = varied_quantities(plan, table)
    if len(axes_names) < 2:
        skipped["basin"] = ("fewer than two quantities vary over the runs "
                            f"({', '.join(axes_names) or 'none'})")
    else:
        x_name, y_name = axes_names[:2]
        columns = len(groups)
        figure, axes = subplots(columns, figsize=(4.2 * columns, 3.8), squeeze=False,
                                sharex=True, sharey=True)
        finite = pd.to_numeric(table["iterations"], errors="coerce").dropna()
        vmax = float(finite.max()) if len(finite) else 1.0
        scatter = None
        for ax, (label, rows) in zip(axes[0], groups):
            ok = rows[rows["converged"]]
            failed = rows[~rows["converged"]]
            scatter = ax.scatter(ok[x_name], ok[y_name], c=ok["iterations"], s=10,
                                 cmap="viridis", vmin=0, vmax=vmax)
            ax.scatter(failed[x_name], failed[y_name], marker="x", s=12, color="tab:red",
                       label="failed")
            ax.set_title(wrap(label), fontsize=8)
            ax.set_xlabel(x_name, fontsize=8)
        axes[0][0].set_ylabel(y_name, fontsize=8)
        if scatter is not None:
            figure.colorbar(scatter, ax=list(axes[0]), label="iterations")
        figure.suptitle("basin of convergence (x: failed)")
        figures["basin"] = figure
    depth = pd.to_numeric(table["max_depth"], errors="coerce")
    if not axes_names:
        skipped["max_depth"] = "no quantity varies over the runs"
    elif not (depth > 0).any():
        skipped["max_depth"] = "no run measured a depth"
    else:
        x_name = axes_names[-1] if len(axes_names) >= 2 else axes_names[0]
        figure, ax = subplots(figsize=(6, 3.4))
        for label, rows in groups:
            measured = rows[pd.to_numeric(rows["max_depth"], errors="coerce") > 0]
            ax.scatter(measured[x_name], measured["max_depth"], s=6, alpha=0.6,
                       label=wrap(label))
        ax.set_yscale("log")
        ax.set_xlabel(x_name)
        ax.set_ylabel("max depth (m)")
        ax.set_title("the retreat: largest depth of a point during the run")
        ax.legend(fontsize=7)
        figure.tight_layout()
        figures["max_depth"] = figure
    return figures, skipped


def subplots(columns: int = 1, figsize=(6, 3.2), **options):
    """A Figure on its own Agg canvas (no pyplot state, safe in any worker) and its axes."""
    figure = agg_figure(figsize)
    axes = figure.subplots(1, columns, **options)
    return figure, axes


def wrap(label: str, width: int = 28) -> str:
    words, lines, line = label.split(", "), [], ""
    for word in words:
        if line and len(line) + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line}, {word}" if line else word
    return "\n".join(lines + [line])
