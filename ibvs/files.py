"""Files written whole: a reader (another process, a resumed sweep) never sees half of one;
input files read through one reader; and where the project keeps its caches."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from ibvs.validation import FieldError


def cache_dir(name: str) -> Path:
    """The project's cache ``name``: ``$XDG_CACHE_HOME/ibvs/<name>`` (``~/.cache/ibvs/<name>``),
    read from the environment at each call (a test or a worker may set it)."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "ibvs" / name


@contextlib.contextmanager
def writing_cache(folder: Path):
    """Writes into the cache ``folder`` (a ``cache_dir``): an OSError there is a FieldError
    naming XDG_CACHE_HOME, which places the caches, and the folder."""
    try:
        yield
    except OSError as error:
        given = os.environ.get("XDG_CACHE_HOME") or f"unset, so {Path.home() / '.cache'}"
        reason = error.strerror or str(error)
        if error.filename:
            reason += f": {error.filename}"
        raise FieldError("XDG_CACHE_HOME", f"cannot write the cache {folder} ({reason}); give "
                         f"a writable folder (got {given})") from None


def read_text_file(path, field: str) -> str:
    """The text of the input file ``path``, which the field ``field`` names; a FieldError naming
    it and the file when the file is missing, not a regular file (a folder, a FIFO, a device:
    they are never opened, so nothing blocks), binary or not UTF-8."""
    path = Path(path)
    try:
        if not path.exists():
            raise FieldError(field, f"no such file (got {path})")
        if not path.is_file():
            raise FieldError(field, f"not a file (got {path})")
        data = path.read_bytes()
    except OSError as error:  # a name too long, a folder that cannot be entered, ...
        raise FieldError(field, f"cannot read {path} ({error.strerror})") from None
    if b"\0" in data:
        raise FieldError(field, f"a binary file, not text (got {path})")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise FieldError(field, f"not UTF-8 text at byte {error.start} (got {path})") from None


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
