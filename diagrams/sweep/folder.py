"""A sweep's folder, which its user publishes from: claimed before anything is written (never a
folder of something else, never over the sweep file, never two sweeps at once), and its table
``runs.csv``, whose rows are written whole and read back checked.

A run is identified by what it runs, ``run_id``: a hash of its resolved scenario and its
sampled values, so that a resumed sweep skips exactly the runs it already has, whatever their
place in the file's order. A folder holding runs that the sweep does not make is another
sweep's: resuming into it is refused, naming what differs between the two files.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from contextlib import contextmanager
from pathlib import Path

from diagrams.outputs.folder_lock import FolderLock, held_files
from diagrams.run.monitor import STATUSES
from ibvs.validation import FieldError

RUNS_FILE, SUMMARY_FILE, SWEEP_FILE = "runs.csv", "summary.json", "sweep.yaml"
# What a sweep writes into its folder: --overwrite removes these and nothing else.
WRITTEN = (RUNS_FILE, SUMMARY_FILE, SWEEP_FILE, "report.html", "convergence_rate.png",
           "iterations.png", "basin.png", "max_depth.png")
ID_COLUMN = "run_id"


def run_id(template_text: str, values: dict) -> str:
    """What a run runs, as 16 hex digits: its template's resolved YAML and its sampled
    values (plain numbers, in their order)."""
    digest = hashlib.sha256(template_text.encode())
    digest.update(json.dumps(values, sort_keys=True, default=float).encode())
    return digest.hexdigest()[:16]


@contextmanager
def claim(out: Path, inputs: list[Path], resume: bool, overwrite: bool):
    """Locks ``out`` for this sweep (`FolderLock`) while the ``with`` block runs, once it is
    checked to be a folder that may hold it. A folder that holds anything is refused unless it
    is a sweep's and ``resume`` or ``overwrite`` says what to do with it (to resume an empty
    one is to start it); a run's folder is refused outright. ``overwrite`` removes the files a
    sweep writes (and no other). ``inputs`` (the sweep file, its base file) are never written
    over."""
    if out.exists() and not out.is_dir():
        raise FieldError("--out", f"{out} is a file; a sweep writes a folder")
    written = {(out / name).resolve() for name in WRITTEN}
    for path in inputs:
        if path.resolve() in written and not (resume and path.name == SWEEP_FILE):
            raise FieldError("--out", f"the sweep would write over its input {path}; give "
                             "another folder")
    with FolderLock(out):
        holds = held_files(out)
        if "metrics.json" in holds:
            raise FieldError("--out", f"{out} holds a run (metrics.json), not a sweep; give "
                             "another folder")
        is_sweep = RUNS_FILE in holds or SWEEP_FILE in holds
        if resume and holds and not is_sweep:  # (an empty folder: a sweep stopped at its start)
            raise FieldError("--resume", f"{out} holds no sweep to resume (no {SWEEP_FILE})")
        if holds and not (resume or overwrite):
            what = "a sweep" if is_sweep else f"{len(holds)} files ({', '.join(holds[:3])}...)"
            raise FieldError("--out", f"{out} already holds {what}; give --resume to go on "
                             "with it, --overwrite to replace it, or another folder")
        if overwrite and not resume:
            for name in WRITTEN:
                (out / name).unlink(missing_ok=True)
        yield


def append_rows(path: Path, columns: list[str], rows: list[dict]) -> None:
    """Appends ``rows`` to the table ``path`` (a header first when it is new), each task's rows
    in one write, so that a row is either whole or, cut by a kill or a full disk, missing its
    end of line, which `read_rows` sees."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, lineterminator="\n")
    if not path.exists() or path.stat().st_size == 0:
        writer.writeheader()
    writer.writerows(rows)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, text.getvalue().encode())
        finally:
            os.close(fd)
    except OSError as error:
        raise OSError(error.errno, f"{error.strerror}; the runs written before are kept "
                      "(--resume goes on)", str(path)) from None


def read_rows(path: Path) -> tuple[list[str], dict[str, dict]]:
    """(the columns, each run's row by run_id; the last written wins) of the table ``path``.
    A last row cut before its end of line is dropped (its run runs again) and cut from the
    file; anything else that is not a whole row is an error naming the file and the line."""
    if not path.exists():
        return [], {}
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise FieldError(str(path), f"not UTF-8 text at byte {error.start}") from None
    if text and not text.endswith("\n"):  # a row cut as it was written
        text = text[:text.rfind("\n") + 1]
        with path.open("r+b") as file:
            file.truncate(len(text.encode()))
    lines = text.splitlines()
    if not lines:
        return [], {}
    columns = next(csv.reader([lines[0]]))
    for name in (ID_COLUMN, "status"):
        if name not in columns:
            raise FieldError(str(path), f"line 1: not a sweep's table (no {name} column)")
    rows = {}
    for number, line in enumerate(lines[1:], start=2):
        fields = next(csv.reader([line]), [])
        if len(fields) != len(columns):
            raise FieldError(str(path), f"line {number}: {len(fields)} fields where the header "
                             f"has {len(columns)}")
        row = dict(zip(columns, fields))
        identity = row[ID_COLUMN]
        if len(identity) != 16 or any(c not in "0123456789abcdef" for c in identity):
            raise FieldError(str(path), f"line {number}: run_id must be 16 hex digits (got "
                             f"{identity!r})")
        if row["status"] not in STATUSES:
            raise FieldError(str(path), f"line {number}: status must be one of "
                             f"{', '.join(STATUSES)} (got {row['status']!r})")
        rows[identity] = row
    return columns, rows


def differences(old, new, path: str = "") -> list[str]:
    """Where two sweep files (as data) differ: ``field: old -> new``, by dotted field."""
    if isinstance(old, dict) and isinstance(new, dict):
        found = []
        for key in list(old) + [key for key in new if key not in old]:
            where = f"{path}.{key}" if path else str(key)
            if key not in new:
                found.append(f"{where}: removed")
            elif key not in old:
                found.append(f"{where}: added")
            else:
                found += differences(old[key], new[key], where)
        return found
    return [] if old == new else [f"{path}: {shown_value(old)} -> {shown_value(new)}"]


def shown_value(value) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= 40 else text[:37] + "..."
