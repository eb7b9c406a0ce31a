"""The deprecated batch entries: each warns once per calling line and returns exactly what the
entry it names returns (it calls it), so old code keeps its numbers while it moves.

Kept: ``simulate_batch`` for an explicit batch (``record=False`` for summaries) and
``montecarlo`` for chunked, sharded statistics (sampled, or an explicit batch's members).
"""

from __future__ import annotations

import dataclasses
import warnings

import jax
import numpy as np
import pytest

import jaxauv
from jaxauv import closed_loop
from jaxauv.scenario import stack


@pytest.fixture(scope="module")
def batch():
    """Two short PID 1 runs that differ in their surge mass."""
    base = jaxauv.paper_scenario("ellipse", "pid1", duration=1.0)
    members = [
        dataclasses.replace(base, plant=dataclasses.replace(base.plant, m11=base.plant.m11 * f))
        for f in (0.8, 1.25)
    ]
    return stack(members)


def _assert_identical(a, b) -> None:
    """Bit for bit: the alias runs the same compiled program as the kept entry."""
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_summarize_batch_is_simulate_batch_without_recording(batch):
    with pytest.warns(DeprecationWarning, match=r"summarize_batch.*simulate_batch\(batch, record"):
        old = jaxauv.summarize_batch(batch)
    _assert_identical(old, jaxauv.simulate_batch(batch, record=False))
    assert old.mse[0] != old.mse[1]  # two different members, not one broadcast


def test_scan_batch_records_are_simulate_batchs_trajectory(batch):
    axes = closed_loop.batch_axes(batch)
    with pytest.warns(DeprecationWarning, match="scan_batch"):
        carry, observed, records = closed_loop.scan_batch(batch, axes, record=True)
    assert observed is None
    kept = jaxauv.simulate_batch(batch)
    # The batch without shared leaves and with them (simulate_batch keeps equal leaves once)
    # lay the same numbers out differently, so the last bits may differ.
    for name in ("t", "state", "s", "error", "tau", "gains"):
        ours, ref = np.asarray(getattr(records, name)), np.asarray(getattr(kept, name))
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(carry.diverged, kept.status.diverged)


def test_run_batch_is_montecarlo_of_the_batch(batch):
    options = dict(chunk_size=1, trajectories=True, downsample=2)
    with pytest.warns(DeprecationWarning, match=r"run_batch.*montecarlo\(batch"):
        old = jaxauv.run_batch(batch, **options)
    kept = jaxauv.montecarlo(batch, **options)
    for name in ("mse", "mae", "max_error", "settling_time", "control_effort", "error_norm"):
        np.testing.assert_array_equal(getattr(old, name), getattr(kept, name), err_msg=name)
    assert old.draws == kept.draws == {} and old.n == 2 and old.n_chunks == 2


def test_an_alias_warns_once_per_calling_line_under_the_default_filters(batch):
    """Python's ``default`` action: shown the first time a line calls it, not on every call."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        for _ in range(3):
            jaxauv.summarize_batch(batch)
    deprecations = [w for w in caught if issubclass(w.category, DeprecationWarning)]
    assert len(deprecations) == 1 and deprecations[0].filename == __file__


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda b, s: jaxauv.montecarlo(s, 4), "n is 4 and key is None; expected both"),
        (lambda b, s: jaxauv.montecarlo(s), "scenario is not a batch"),
        (
            lambda b, s: jaxauv.montecarlo(b, uncertainty=jaxauv.UncertaintySpec()),
            "uncertainty is given for an explicit batch",
        ),
    ],
)
def test_montecarlo_refuses_a_mix_of_the_two_forms(batch, call, message):
    single = jaxauv.paper_scenario("ellipse", "pid1", duration=1.0)
    with pytest.raises(ValueError, match=message):
        call(batch, single)
