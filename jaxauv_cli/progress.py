"""Progress of a command on stderr (stdout keeps the results): log lines, and the chunk
progress bar of ``jaxauv montecarlo``."""

from __future__ import annotations

import sys
import time

from jaxauv.progress import clock
from jaxauv_cli.common import PROG

# Whether the last progress message on stderr left its line open (``end=""``), so that an
# error printed next starts a line of its own.
_open_line = False


def stderr_log(command: str):
    """``log(message, end="\\n", prefix=True)``: progress of ``jaxauv <command>`` on stderr."""

    def log(message: str, end: str = "\n", prefix: bool = True) -> None:
        global _open_line
        head = f"{PROG} {command}: " if prefix else ""
        print(head + message, end=end, file=sys.stderr, flush=True)
        _open_line = not end.endswith("\n")

    return log


def close_open_line() -> None:
    """End a progress line left open, so that what is printed next starts its own line."""
    global _open_line
    if _open_line:
        print(file=sys.stderr, flush=True)
        _open_line = False


class ProgressBar:
    """A text progress bar over chunks on ``stream``: realisations done/total, rate, ETA; the
    ``progress`` argument of ``jaxauv.montecarlo``.

    Redraws in place on a terminal; writes one line per update otherwise (logs). The rate
    counts from the end of compilation, so the compile time does not distort it.
    """

    def __init__(self, label: str = "", stream=None, width: int = 28):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.zero_calls = 0
        self.start = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if done == 0:
            # First call: before compiling; second: compiled, the clock starts.
            self.zero_calls += 1
            if self.zero_calls == 1:
                self._write(f"{self.label}compiling ...", final=False)
            elif self.zero_calls == 2:
                self._write(f"{self.label}compiled in {now - self.start:.1f} s", final=False)
            self.start = now
            return
        elapsed = now - self.start
        rate = done / elapsed if elapsed > 0 else float("inf")
        eta = (total - done) / rate if rate > 0 else float("inf")
        filled = int(self.width * done / total)
        bar = "#" * filled + "." * (self.width - filled)
        line = f"{self.label}[{bar}] {done}/{total} realisations  {rate:,.1f}/s  ETA {clock(eta)}"
        self._write(line, final=done >= total)

    def _write(self, line: str, final: bool) -> None:
        if self.tty:
            self.stream.write("\r" + line.ljust(90) + ("\n" if final else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
