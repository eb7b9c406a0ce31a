"""Feedback on long work: how long JAX spent compiling, and progress lines with rate and ETA.

``CompileTimer`` measures the wall time JAX spends tracing, lowering and compiling inside a
block (from ``jax.monitoring``'s compile events, their overlapping spans merged), so a command
can say "compiled in 41 s" apart from the run's own time, whatever entry point compiled.
``Progress`` writes ``label [####....] done/total unit  rate  ETA``: redrawn in place on a
terminal, one line per update elsewhere (at most one every ``min_interval`` seconds, so a
log stays short).
"""

from __future__ import annotations

import math
import sys
import time

import jax

# Every compile step JAX times: jaxpr tracing, lowering to MLIR, the backend's compile.
COMPILE_EVENT_PREFIX = "/jax/core/compile/"


class CompileTimer:
    """``with CompileTimer() as timer: ...``; then ``timer.seconds`` is the time JAX spent
    compiling inside the block (0 when every program came from a cache)."""

    def __init__(self) -> None:
        self.spans: list[tuple[float, float]] = []

    def _listen(self, event: str, start: float, end: float, **_) -> None:
        if event.startswith(COMPILE_EVENT_PREFIX):
            self.spans.append((start, end))

    def __enter__(self) -> CompileTimer:
        jax.monitoring.register_event_time_span_listener(self._listen)
        return self

    def __exit__(self, *exc) -> None:
        jax.monitoring.unregister_event_time_span_listener(self._listen)

    @property
    def seconds(self) -> float:
        """The union of the compile spans: nested traces are counted once."""
        total, reach = 0.0, -math.inf
        for start, end in sorted(self.spans):
            if end > reach:
                total += end - max(start, reach)
                reach = end
        return total


def clock(seconds: float) -> str:
    """``mm:ss`` or ``h:mm:ss``; ``--:--`` when unknown."""
    if not math.isfinite(seconds) or seconds < 0:
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def significant(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits (0.16 stays 0.16, 12345 becomes 1.23e+04)."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{digits}g}"


def duration(seconds: float) -> str:
    """A human duration: ``4.2 s``, ``3 min 20 s``, ``1 h 05 min``."""
    if not math.isfinite(seconds):
        return "unknown"
    if seconds < 60:
        return f"{seconds:.1f} s"
    if seconds < 3600:
        m, s = divmod(int(round(seconds)), 60)
        return f"{m} min {s:02d} s"
    h, m = divmod(int(round(seconds / 60)), 60)
    return f"{h} h {m:02d} min"


class Progress:
    """A progress line over ``total`` units of work on ``stream`` (default stderr).

    ``update(done, note)`` after each unit: the rate counts from construction (or from the
    last ``restart``, e.g. once compilation is over) and the ETA assumes it holds.
    """

    def __init__(self, total: int, label: str, unit: str = "", *, stream=None,
                 width: int = 24, min_interval: float = 2.0):
        self.total, self.label, self.unit = total, label, unit
        self.stream = sys.stderr if stream is None else stream
        self.width, self.min_interval = width, min_interval
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.restart()

    def restart(self, done: int = 0) -> None:
        """Count the rate from now, with ``done`` units already behind."""
        self.start, self.start_done = time.perf_counter(), done
        self.last_written = -math.inf

    def line(self, done: int, note: str = "") -> str:
        elapsed = time.perf_counter() - self.start
        counted = done - self.start_done
        rate = counted / elapsed if elapsed > 0 and counted > 0 else math.nan
        eta = (self.total - done) / rate if rate > 0 else math.nan
        filled = int(self.width * done / max(self.total, 1))
        bar = "#" * filled + "." * (self.width - filled)
        unit = f" {self.unit}" if self.unit else ""
        text = f"{self.label} [{bar}] {done}/{self.total}{unit}"
        if math.isfinite(rate):
            text += f"  {significant(rate)}/s  ETA {clock(0.0 if done >= self.total else eta)}"
        return text + (f"  {note}" if note else "")

    def update(self, done: int, note: str = "") -> None:
        final = done >= self.total
        now = time.perf_counter()
        if not self.tty and not final and now - self.last_written < self.min_interval:
            return
        self.last_written = now
        text = self.line(done, note)
        if self.tty:
            self.stream.write("\r" + text.ljust(100) + ("\n" if final else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
