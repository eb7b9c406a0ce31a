"""Bounds on the sizes a configuration may ask for, checked before anything is built or
compiled (each message gives the estimate it is checked against)."""

from __future__ import annotations

# A scenario file is a page of text: a tuned file with a 7-set rule table is ~30 kB.
MAX_FILE_BYTES = 1 << 20
# Arrays, inline tables and tables nested deeper than this are refused (a scenario file needs 4).
MAX_NESTING = 32
# One run's recorded trajectory (``closed_loop.Trajectory``): t, state (10), s, error (3),
# tau (3), gains (9) per sample, float64.
TRAJECTORY_VALUES_PER_SAMPLE = 27
TRAJECTORY_BYTES_PER_SAMPLE = 8 * TRAJECTORY_VALUES_PER_SAMPLE
MAX_TRAJECTORY_BYTES = 2 << 30
MAX_SAMPLES = MAX_TRAJECTORY_BYTES // TRAJECTORY_BYTES_PER_SAMPLE
# The RK4 substeps are unrolled in the compiled loop body: compile time grows with each.
MAX_SUBSTEPS = 100
MIN_FUZZY_RESOLUTION = 3
# The discrete centroid samples each output's aggregated set at ``resolution`` points for every
# rule: 3 outputs x sets^2 rules x resolution values per evaluation.
MAX_FUZZY_RESOLUTION = 10_001
MAX_FUZZY_WORKING_BYTES = 3 * 7 * 7 * MAX_FUZZY_RESOLUTION * 8
# Relative tolerance on duration / control_period being a whole number: float division of a
# duration written as n*T is off by a few ulps, a real mismatch by far more.
WHOLE_SAMPLES_RTOL = 1e-9


def format_bytes(n: float) -> str:
    """A byte count for a message: ``"2.0 GiB"``."""
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1024:.3g} KiB" if n >= 1024 else f"{int(n)} bytes"


def samples_problem(key: str, duration: float, period: float) -> str:
    """The message for a horizon over ``MAX_SAMPLES``: its samples and trajectory memory."""
    n = duration / period
    longest = float(f"{MAX_SAMPLES * period:.6g}")
    return (
        f"{key} is {duration!r} s, {n:.3g} samples of {period!r} s, whose trajectory would take "
        f"{format_bytes(n * TRAJECTORY_BYTES_PER_SAMPLE)} ({TRAJECTORY_VALUES_PER_SAMPLE} float64 "
        f"values a sample); expected at most {format_bytes(MAX_TRAJECTORY_BYTES)}: {key} <= "
        f"{longest!r} s at this control period"
    )


def check_samples(key: str, duration: float, period: float) -> None:
    """Raise ``ValueError`` naming ``key`` if ``duration / period`` exceeds ``MAX_SAMPLES``."""
    if duration / period > MAX_SAMPLES:
        raise ValueError(samples_problem(key, duration, period))
