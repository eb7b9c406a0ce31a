"""SIGINT and SIGTERM during a long command: a prompt exit, the outputs left consistent.

A Python signal handler runs only when the main thread returns to the interpreter, which it
does not do for the many seconds XLA may spend compiling; and an exception raised inside JAX's
machinery can leave its C++ state broken (a segfault at exit). So :func:`exit_on_signal` does
not raise: the C-level handler writes the signal's number to a pipe
(``signal.set_wakeup_fd``), a watcher thread reads it at once, writes the command's message
(what was kept, how to resume) to stderr and ends the process with ``os._exit(128 + signal)``:
130 for SIGINT, 143 for SIGTERM, whatever the main thread is doing. That is safe because every
file is written atomically (``jaxauv.outputs``): the process ends with each file old or new,
and the next start deletes the temporaries.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_STOP = 0  # written by the main thread itself to stop the watcher; no signal is 0
_starting: contextlib.AbstractContextManager | None = None
_is_command = False  # this process is the `jaxauv` command (guard_start saw it)
_depth = 0  # exit_on_signal blocks open


def _ignore(signum, frame) -> None:
    """The Python-level handler: nothing (the watcher thread acts)."""


@contextlib.contextmanager
def exit_on_signal(
    command: str, message: Callable[[], str], *, _guard_block: bool = False
) -> Iterator[None]:
    """Within the block, SIGINT or SIGTERM ends the process within a fraction of a second.

    Args:
        command: the program's name for the message (``"jaxauv tune"``).
        message: called at the signal for the rest of the line(s) to print, e.g. the last
            checkpoint and the command that resumes it; it must not block.

    Only the main thread can install handlers; elsewhere the block runs without them.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    stop_starting()
    # A signal the process was started ignoring (SIGINT of a job started with `&` or nohup)
    # stays ignored, as the shell asked.
    handled = [s for s in SIGNALS if signal.getsignal(s) is not signal.SIG_IGN]
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    previous_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    previous = {s: signal.signal(s, _ignore) for s in handled}

    def watch() -> None:
        while True:  # other signals with Python handlers write to the pipe too
            data = os.read(read_fd, 1)
            signum = data[0] if data else _STOP
            if signum == _STOP:
                return
            if signum in previous:
                break
        name = signal.Signals(signum).name
        try:
            text = message()
        except Exception as err:  # the exit must happen even if the message cannot be made
            text = f"({type(err).__name__} while describing the state)"
        line = f"\n{command}: interrupted by {name}; {text}\n"
        with contextlib.suppress(OSError):
            os.write(2, line.encode("utf-8", "replace"))
        os._exit(128 + signum)

    watcher = threading.Thread(target=watch, name="exit-on-signal", daemon=True)
    watcher.start()
    global _depth
    counted = 0 if _guard_block else 1  # the command's own guard is not a block of work
    _depth += counted
    try:
        yield
    finally:
        _depth -= counted
        for s, handler in previous.items():
            signal.signal(s, handler)
        signal.set_wakeup_fd(previous_fd)
        with contextlib.suppress(OSError):
            os.write(write_fd, bytes([_STOP]))
        watcher.join(timeout=5)
        os.close(read_fd)
        os.close(write_fd)
        sys.stderr.flush()
        if counted and _is_command and _depth == 0 and _starting is None:
            # The command's work is done; a signal while Python shuts down must not raise
            # KeyboardInterrupt in a finaliser either.
            _guard("jaxauv", "stopped after its work")


def guard_start(argv0: str) -> None:
    """When this process is the ``jaxauv`` command (``argv0``'s name), end it at a signal
    while it imports JAX (seconds), until :func:`exit_on_signal` takes over: Python's own
    handler would raise KeyboardInterrupt there, which JAX's import can swallow (in a garbage
    collector callback, where exceptions are ignored) and the command would run on."""
    global _is_command
    if os.path.basename(argv0) != "jaxauv" or _starting is not None:
        return
    _is_command = True
    _guard("jaxauv", "stopped while starting")


def _guard(command: str, text: str) -> None:
    global _starting
    guard = exit_on_signal(command, lambda: text, _guard_block=True)
    guard.__enter__()  # before it is recorded: entering calls stop_starting itself
    _starting = guard


def stop_starting() -> None:
    """End :func:`guard_start`'s handling (its handlers and watcher), if it is on."""
    global _starting
    starting, _starting = _starting, None
    if starting is not None:
        starting.__exit__(None, None, None)
