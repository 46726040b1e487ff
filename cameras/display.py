"""An X display for Drake's `RenderEngineGl`, which needs one on Linux: the process's own
``DISPLAY`` when it has one, else a virtual one (Debian's ``xvfb``) started the first time GL
asks. A watcher shell stops the server once this process is gone, however it ends (it waits for
the end of a pipe only this process holds): stopping it earlier, at Python's exit, would pull
the display from under Drake's own clean-up."""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import time

XVFB_START_TIMEOUT_S = 10.0
_server: subprocess.Popen | None = None


class NoDisplay(RuntimeError):
    """No X display can be had (the reason is the message)."""


def x_display() -> str:
    """The X display GL should render on: ``$DISPLAY``, or a virtual one started now (and
    exported as ``$DISPLAY``, so processes started from here share it)."""
    if os.environ.get("DISPLAY") and (_server is None or _server.poll() is None):
        return os.environ["DISPLAY"]
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise NoDisplay("no X display ($DISPLAY is unset) and no Xvfb to start one "
                        "(apt-get install xvfb)")
    os.environ["DISPLAY"] = _start_xvfb(xvfb)
    return os.environ["DISPLAY"]


def _start_xvfb(xvfb: str) -> str:
    global _server
    read_end, write_end = os.pipe()
    with os.fdopen(read_end, "rb", buffering=0) as reader:
        try:
            _server = subprocess.Popen(
                ["sh", "-c", '"$0" "$@" & server=$!; read _; kill $server; wait', xvfb,
                 "-displayfd", str(write_end), "-screen", "0", "64x64x24", "-nolisten", "tcp"],
                pass_fds=(write_end,), stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, start_new_session=True)
        finally:
            os.close(write_end)
        number = _read_line(reader, XVFB_START_TIMEOUT_S)
    if not number.isdigit():
        _server.kill()
        raise NoDisplay(f"Xvfb did not start within {XVFB_START_TIMEOUT_S:g} s")
    return f":{number}"


def _read_line(reader, timeout_s: float) -> str:
    """What ``reader`` gives up to a newline (Xvfb dies if the pipe closes before it has
    written one), or up to ``timeout_s``."""
    line, deadline = b"", time.monotonic() + timeout_s
    while not line.endswith(b"\n"):
        ready, _, _ = select.select([reader], [], [], max(0.0, deadline - time.monotonic()))
        chunk = reader.read(64) if ready else b""
        if not chunk:
            break
        line += chunk
    return line.decode().strip()
