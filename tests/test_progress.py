"""Feedback on long work (``jaxauv.progress``): the compile clock and the progress line."""

import io
import time

import jax
import jax.numpy as jnp

from jaxauv.progress import CompileTimer, Progress, clock, duration, significant


def test_compile_timer_counts_compilation_only():
    @jax.jit
    def f(x):
        return jnp.sin(x) * 2.0 + x  # a program of its own: compiled inside the block

    x = jnp.arange(7.0)
    start = time.perf_counter()
    with CompileTimer() as first:
        f(x).block_until_ready()
    wall = time.perf_counter() - start
    assert 0 < first.seconds <= wall
    with CompileTimer() as cached:
        f(x).block_until_ready()
    assert cached.seconds == 0.0  # from jit's cache: nothing compiled


def test_overlapping_spans_count_once():
    timer = CompileTimer()
    timer.spans = [(0.0, 2.0), (1.0, 1.5), (1.5, 3.0), (5.0, 6.0)]  # nested and chained
    assert timer.seconds == 4.0


def test_progress_line_rate_eta_and_throttle():
    stream = io.StringIO()
    bar = Progress(10, "figures", "written", stream=stream, min_interval=60.0)
    bar.update(0)
    for i in range(1, 11):
        bar.update(i, f"f{i}.png")
    lines = stream.getvalue().splitlines()
    # Not a terminal: the first line, then nothing until the final one (60 s throttle).
    assert len(lines) == 2
    assert lines[0] == "figures [........................] 0/10 written"
    assert lines[1].startswith("figures [" + "#" * 24 + "] 10/10 written  ")
    assert "/s  ETA 00:00  f10.png" in lines[1]


def test_number_formats():
    assert significant(0.16) == "0.16" and significant(12345.0) == "1.23e+04"
    assert significant(float("nan")) == "-"
    assert clock(65) == "01:05" and clock(3725) == "1:02:05" and clock(float("inf")) == "--:--"
    assert duration(4.25) == "4.2 s" and duration(200) == "3 min 20 s"
    assert duration(3900) == "1 h 05 min"
