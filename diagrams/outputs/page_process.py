"""A run's page written by a process forked as the run starts: it imports the page's writer
(matplotlib, 0.4 s) on the other core while the run builds and runs, then writes the page of
the run folder it is sent (`diagrams.outputs.report.write_report`). Where it cannot (no fork,
one core, a writer that failed to import, a process that died or hung), the page is written
in the calling process, as without it.
"""

from __future__ import annotations

import gc
import os
import select
import signal
import sys
import threading
from pathlib import Path

PAGE_TIMEOUT_S = 30.0  # a page takes about a second; one still not written after this is hung
MAX_MESSAGE = 1 << 12  # a run folder's path, or the page's: one write, whole (PIPE_BUF)


class PageProcess:
    """``write(run_dir)``: the run folder's page, by the process started here if it could be
    (``fork``: whether to try; ``close`` ends it when no page is asked for)."""

    def __init__(self, fork: bool = True):
        self.pid = None
        if not fork or (os.cpu_count() or 1) < 2 or not hasattr(os, "fork"):
            return
        requests, self.requests = os.pipe()
        self.replies, replies = os.pipe()
        sys.stdout.flush()  # or the child's forks would write what it holds once more
        sys.stderr.flush()
        collecting = gc.isenabled()
        # The child runs without the garbage collector (collecting its parent's objects,
        # pydrake's among them, crashed a forked helper once) and ignores Ctrl-C, which its
        # parent handles; it is forked before the run's threads and its folder's lock.
        gc.disable()
        in_main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None
        try:
            self.pid = os.fork()
        except OSError:  # no memory or process left for it
            self.pid = None
        finally:
            if self.pid != 0:
                if in_main:
                    signal.signal(signal.SIGINT, previous)
                if collecting:
                    gc.enable()
        if self.pid == 0:
            os.close(self.requests)
            os.close(self.replies)
            serve(requests, replies)
        os.close(requests)
        os.close(replies)
        if self.pid is None:
            os.close(self.requests)
            os.close(self.replies)

    def write(self, run_dir: Path) -> Path:
        """The page of ``run_dir``, written by the process if it answers in time, else here;
        an error of the writer's is raised here as it would be without the process."""
        if self.pid is None:
            return here(run_dir)
        try:
            os.write(self.requests, str(Path(run_dir).resolve()).encode())
            ready, _, _ = select.select([self.replies], [], [], PAGE_TIMEOUT_S)
            reply = os.read(self.replies, MAX_MESSAGE).decode() if ready else ""
        except OSError:  # it died: its pipe is closed
            reply = ""
        self.close()
        if reply.startswith("page\n"):
            return Path(reply.removeprefix("page\n"))
        return here(run_dir)  # its error, or none, is the page's own

    def close(self) -> None:
        """The process ended (asked nothing, it leaves) and reaped."""
        if self.pid is None:
            return
        os.close(self.requests)  # it reads nothing more: it leaves
        os.close(self.replies)
        try:
            if os.waitpid(self.pid, os.WNOHANG) == (0, 0):
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass
        self.pid = None


def here(run_dir: Path) -> Path:
    """The page of ``run_dir`` written in this process (matplotlib imported now)."""
    from diagrams.outputs.report import write_report
    return write_report(run_dir)


def serve(requests: int, replies: int) -> None:
    """The child: the writer imported, one run folder read from ``requests`` (nothing: it
    leaves), its page written and its path (or nothing, on an error) sent to ``replies``."""
    reply = b""
    try:
        from diagrams.outputs.report import write_report
        request = os.read(requests, MAX_MESSAGE).decode()
        if request:
            reply = b"page\n" + str(write_report(Path(request))).encode()
    except BaseException:  # noqa: BLE001 -- the parent writes the page, and says the error
        reply = b""
    finally:
        try:
            os.write(replies, reply)
        finally:
            os._exit(0)  # not the parent's exit handlers
