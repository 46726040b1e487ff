"""Files written whole: a reader (another process, a resumed sweep) never sees half of one;
and where the project keeps its caches."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def cache_dir(name: str) -> Path:
    """The project's cache ``name``: ``$XDG_CACHE_HOME/ibvs/<name>`` (``~/.cache/ibvs/<name>``),
    read from the environment at each call (a test or a worker may set it)."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "ibvs" / name


def write_atomically(path, write) -> Path:
    """Writes ``path`` through ``write(file)`` into a temporary file beside it, then renames it
    into place: a reader never sees half a file, and a failure leaves the old one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    file = tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.", delete=False)
    try:  # to the rename: a Ctrl-C after the file is closed leaves no temporary file either
        with file:  # closing may fail again (a full disk): the file goes all the same
            write(file)
            file.flush()
            os.fsync(file.fileno())
            os.chmod(file.name, 0o666 & ~current_umask())
        os.replace(file.name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(file.name)
        raise
    return path


def current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
