"""One page to look at a run, or a sweep: `report.html`, a static file beside their own files.

It shows the status, the metrics table (the status first), the figures (drawn anew into
`RUN_DIR/figures`), the camera video and the Meshcat replay when the
run wrote them (copied into the folder when they were written elsewhere), and the scenario as
YAML. A sweep's page (its folder holds `summary.json` and `runs.csv`) shows its summary per
group, its figures, the runs that did not converge, and the sweep file. Nothing is fetched from
the internet and no server is needed. A line at the top says what the browser loaded: the
figures, and the video's duration once its metadata is read.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path

from diagrams.outputs.files import SCENARIO_FILE, sibling, write_atomically
from diagrams.outputs.plots import load_run, read_json_file, write_figures
from diagrams.outputs.keys import METRICS, unit_of
from ibvs.validation import FieldError

REPORT_FILE = "report.html"
FIGURES_DIR = "figures"
STATUS_COLORS = {"converged": "#1b7f3b", "interrupted": "#8a6d00"}  # any other status: red

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 1360px; color: #222;
       padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
.status { color: white; padding: 0.15em 0.6em; border-radius: 0.3em; }
table { border-collapse: collapse; display: block; max-width: 100%; overflow-x: auto;
        font-size: 0.9em; }
td { padding: 0.2em 0.8em; border-bottom: 1px solid #ddd; overflow-wrap: break-word; }
th { font-size: 0.9em; }
td:first-child { font-weight: bold; } th { text-align: left; padding: 0.2em 0.8em; } pre { background: #f4f4f4; padding: 1em; overflow: auto; }
img, video { max-width: 100%; border: 1px solid #ccc; margin: 0.4em 0; }
iframe { width: 100%; height: 600px; border: 1px solid #ccc; } #loaded { color: #555; }
"""

# What the browser loaded, shown at the top of the page: a person sees a broken figure or video
# at once (and a headless browser can read it back).
CHECK_SCRIPT = """
function report() {
  const images = [...document.images];
  const loaded = images.filter(i => i.complete && i.naturalWidth > 0).length;
  const video = document.querySelector("video");
  let text = `${loaded} of ${images.length} figures loaded`;
  if (video) {
    text += isFinite(video.duration) && video.duration > 0 ?
        `; video ${video.duration.toFixed(2)} s` : "; video not loaded";
  }
  const line = document.getElementById("loaded");
  line.textContent = text;
  line.dataset.figures = `${loaded}/${images.length}`;
  line.dataset.pageWidth = document.documentElement.scrollWidth;
  line.dataset.tablesScrolling = [...document.querySelectorAll("table")].filter(
      t => t.scrollWidth > t.clientWidth + 1).length;
  if (video) line.dataset.videoDuration = isFinite(video.duration) ? video.duration : 0;
}
window.addEventListener("load", report);
const video = document.querySelector("video");
if (video) video.addEventListener("loadedmetadata", report);
"""


SWEEP_FILES = ("summary.json", "runs.csv", "sweep.yaml")
SWEEP_FIGURES = ("convergence_rate", "basin", "max_depth", "iterations", "tracking_lag")
SUMMARY_COLUMNS = ("group", "count", "convergence_rate", "iterations_median", "iterations_p95",
                   "max_depth_median", "max_depth_max", "statuses")
MAX_LISTED_FAILURES = 200
FAILURE_COLUMNS_LEFT_OUT = ("converged", "iterations", "run_id", "wall_time_s")


def write_report(run_dir) -> Path:
    """Writes `run_dir/report.html` for the run (or sweep) folder ``run_dir``; returns its
    path. Raises ValueError with one line when the folder is neither."""
    run_dir = Path(run_dir)
    if all((run_dir / name).is_file() for name in SWEEP_FILES[:2]):
        return write_sweep_report(run_dir)
    series, metrics = load_run(run_dir)
    figures = write_figures(series, metrics, run_dir / FIGURES_DIR)  # of this run, always
    scenario = run_dir / SCENARIO_FILE
    parts = [f"<h1>{html.escape(str(metrics.get('scenario', run_dir.name)))} "
             f"{status_badge(metrics.get('status', 'unknown'))}</h1>",
             '<p id="loaded">loading...</p>',
             "<h2>Metrics</h2>", metrics_table(metrics, series.get("joint_is_prismatic"))]
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [f'<img src="{FIGURES_DIR}/{html.escape(path.name)}" '
                  f'alt="{html.escape(path.stem)}">' for path in figures]
    video = sibling(run_dir, (metrics.get("video") or {}).get("file"))
    if video is not None:
        tag = ("<video controls muted preload=\"metadata\" "
               f'src="{html.escape(video)}"></video>' if video.endswith(".mp4") else
               f'<img src="{html.escape(video)}" alt="camera video">')
        parts += ["<h2>Camera</h2>", tag]
    replay = sibling(run_dir, metrics.get("meshcat_html"))
    if replay is not None:
        parts += ["<h2>Meshcat replay</h2>",
                  f'<p><a href="{html.escape(replay)}">open the replay on its own</a></p>',
                  f'<iframe src="{html.escape(replay)}" title="Meshcat replay"></iframe>']
    if scenario.is_file():
        parts += ["<h2>Scenario</h2>",
                  f"<pre>{html.escape(scenario.read_text(encoding='utf-8', errors='replace'))}"
                  "</pre>"]
    return write_page(run_dir, f"{metrics.get('scenario', 'run')}: {metrics.get('status')}",
                      parts)


def write_sweep_report(sweep_dir: Path) -> Path:
    """Writes the sweep folder's page: the summary per group, the figures it holds, the runs
    that did not converge (at most MAX_LISTED_FAILURES) and the resolved sweep file."""
    summary = read_json_file(sweep_dir / "summary.json", dict)
    runs = read_runs_table(sweep_dir / "runs.csv")
    groups = summary.get("groups") or []
    if not isinstance(groups, list) or not all(isinstance(group, dict) for group in groups):
        raise FieldError(str(sweep_dir / "summary.json"), "groups: not a list of objects")
    rows = [[group.get(name) for name in SUMMARY_COLUMNS] for group in groups]
    rate = (summary.get("overall") or {}).get("convergence_rate")
    errors = summary.get("errors") or {}
    errored = f", {errors['count']} ended with an error" if errors.get("count") else ""
    parts = [f"<h1>sweep {html.escape(str(summary.get('sweep')))}: "
             f"{int(summary.get('runs', len(runs)))} runs, "
             f"{'n/a' if rate is None else f'{100 * rate:.1f} %'} converged{errored}</h1>",
             '<p id="loaded">loading...</p>',
             "<h2>Summary per group</h2>", table(SUMMARY_COLUMNS, rows),
             "<h2>Sweep</h2>", metrics_table({key: value for key, value in summary.items()
                                              if key not in ("groups", "overall")})]
    if errors.get("count"):
        items = "".join(f"<li>{count} &times; <code>{html.escape(message)}</code></li>"
                        for message, count in (errors.get("messages") or {}).items())
        parts += [f'<h2 id="errors">Runs that ended with an error ({errors["count"]})</h2>',
                  f"<ul>{items}</ul>"]
    figures = [name for name in SWEEP_FIGURES if (sweep_dir / f"{name}.png").is_file()]
    skipped = summary.get("figures_skipped") or {}
    if figures or skipped:
        parts.append("<h2>Figures</h2>")
        parts += [f'<img src="{name}.png" alt="{name}">' for name in figures]
        parts += [f'<p class="skipped">No {html.escape(name)} figure: {html.escape(why)}.</p>'
                  for name, why in skipped.items()]
    failed = runs[runs["status"].astype(str) != "converged"] if len(runs) else runs
    if len(failed):
        shown = failed.head(MAX_LISTED_FAILURES)
        # What tells the runs apart and how each ended; not what a failed run lacks
        # (iterations), says twice (converged) or only the engine reads (run_id).
        shown = shown[[name for name in shown.columns if name not in FAILURE_COLUMNS_LEFT_OUT
                       and shown[name].notna().any()]]
        parts += [f"<h2>Runs that did not converge ({len(failed)})</h2>",
                  table(shown.columns, shown.itertuples(index=False))]
    sweep_file = sweep_dir / "sweep.yaml"
    if sweep_file.is_file():
        parts += ["<h2>Sweep file</h2>",
                  f"<pre>{html.escape(sweep_file.read_text(encoding='utf-8', errors='replace'))}"
                  "</pre>"]
    return write_page(sweep_dir, f"sweep {summary.get('sweep')}", parts)


def read_runs_table(path: Path):
    """A sweep's runs.csv as a DataFrame; a FieldError naming the file when it is empty, not
    text, or has no status column."""
    import pandas as pd  # only here: the command line starts faster without it
    try:
        runs = pd.read_csv(path, encoding="utf-8")
    except pd.errors.EmptyDataError:
        raise FieldError(str(path), "empty: no header, no runs") from None
    except (UnicodeDecodeError, pd.errors.ParserError, ValueError) as error:
        raise FieldError(str(path), f"malformed: {' '.join(str(error).split())}") from None
    if "status" not in runs.columns:
        raise FieldError(str(path), "no status column (not a sweep's table)")
    return runs


def write_page(folder: Path, title: str, parts: list[str]) -> Path:
    """``folder/report.html``: the page of ``parts`` with the style and the load check."""
    page = (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title>"
            f"<style>{STYLE}</style></head><body>\n" + "\n".join(parts)
            + f"\n<script>{CHECK_SCRIPT}</script>\n</body></html>\n")
    return write_atomically(folder / REPORT_FILE, lambda file: file.write(page.encode()))


def table(columns, rows) -> str:
    """An HTML table of ``rows`` (sequences of values) under ``columns``: each value as
    ``readable`` writes it (a NaN, as a table reads an empty cell: nothing), long names
    breaking after their dots (not a number's), equals signs, slashes and commas (and, in the
    header, underscores), never inside a word."""
    def cell(value, breaks=r"[=,/]|\.(?=[^\W\d])") -> str:
        if isinstance(value, float) and math.isnan(value):
            return ""
        return re.sub(f"({breaks})", r"\1<wbr>", html.escape(readable(value)))
    header = "".join(f"<th>{cell(name, r'[_=,/.]')}</th>" for name in columns)
    body = "".join("<tr>" + "".join(f"<td>{cell(value)}</td>" for value in row) + "</tr>\n"
                   for row in rows)
    return f"<table><tr>{header}</tr>\n{body}</table>"


def status_badge(status: str) -> str:
    color = STATUS_COLORS.get(status, "#b3261e")
    return f'<span class="status" style="background: {color}">{html.escape(status)}</span>'


def metrics_table(metrics: dict, prismatic=None) -> str:
    """The metrics as rows (key, value, unit; the meaning on hovering the key), the status
    first; numbers to 6 significant digits. ``prismatic``: which joints are (a joint unit is
    rad or m, one of them when the joints agree)."""
    keys = ["status"] + [key for key in metrics if key != "status"]
    rows = []
    for key in keys:
        if key not in metrics:
            continue
        meaning = METRICS[key].meaning if key in METRICS else ""
        rows.append(f'<tr><td title="{html.escape(meaning)}">{html.escape(key)}</td>'
                    f"<td>{html.escape(readable(metrics[key]))}</td>"
                    f"<td>{html.escape(joint_unit(unit_of(key), prismatic))}</td></tr>")
    return ("<table>\n<tr><th>metric</th><th>value</th><th>unit</th></tr>\n"
            + "\n".join(rows) + "\n</table>")


def joint_unit(unit: str, prismatic) -> str:
    """``unit``, with "rad or m" (and its kin) made one of the two when every joint is of one
    type."""
    if " or " not in unit or prismatic is None or len(prismatic) == 0:
        return unit
    choices = unit.split(" or ")
    if all(prismatic):
        return choices[1]
    return choices[0] if not any(prismatic) else unit


def readable(value) -> str:
    """A metric as a person reads it: numbers to 6 significant digits, lists and mappings
    compact, nothing for a value that was not measured."""
    if value is None:
        return "n/a"
    if isinstance(value, bool) or isinstance(value, str):
        return str(value).lower() if isinstance(value, bool) else value
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(readable(item) for item in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{key}: {readable(item)}" for key, item in value.items())
    return str(value)
