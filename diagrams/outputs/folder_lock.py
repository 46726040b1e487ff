"""A folder claimed by the one command that writes it: a run, a calibration, a comparison or a
sweep locks its folder before it looks at what the folder holds, and keeps it until its last
file is written, so that of two commands started together on one folder the second is refused
(naming the folder) instead of both writing and one result being lost."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from ibvs.validation import FieldError

LOCK_FILE = ".ibvs-sim.lock"


class FolderLock:
    """``folder``'s lock, taken on entering (the folder is made if needed) and released on
    leaving: a file naming the process that holds it, made exclusively; one left by a process
    that no longer runs is taken over. A folder the lock made and nothing was written into is
    removed again. ``option`` is the command-line option that named the folder."""

    def __init__(self, folder: Path, option: str = "--out"):
        self.folder, self.option = Path(folder), option
        self.path = self.folder / LOCK_FILE
        self.made = False

    def __enter__(self) -> "FolderLock":
        self.made = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        owner = f"{socket.gethostname()} {os.getpid()}\n"
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self.holder()
                if holder is not None:
                    raise FieldError(self.option, f"{self.folder} is being written by another "
                                     f"command ({holder}); wait for it, or give another "
                                     "folder") from None
                self.path.unlink(missing_ok=True)  # left by a process that is gone
                continue
            os.write(fd, owner.encode())
            os.close(fd)
            return self
        raise FieldError(self.option, f"{self.folder}: its lock could not be taken")

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)
        if self.made:
            try:
                self.folder.rmdir()  # only when empty: a command that failed before writing
            except OSError:
                pass

    def holder(self) -> str | None:
        """Who holds the lock, while that process runs on this machine; None otherwise."""
        try:
            host, pid = self.path.read_text().split()
            pid = int(pid)
        except (OSError, ValueError):
            return None
        if host != socket.gethostname():
            return f"process {pid} on {host}"
        try:
            os.kill(pid, 0) if pid > 0 else None
        except PermissionError:  # another user's process: it runs
            pass
        except OSError:
            return None
        return f"process {pid}" if pid > 0 else None


def held_files(folder: Path) -> list[str]:
    """The names of what ``folder`` holds, without its lock and other hidden files."""
    return sorted(path.name for path in folder.iterdir()
                  if not path.name.startswith(".")) if folder.is_dir() else []
