"""Monte Carlo at scale: many uncertain realisations of one scenario, chunked and sharded.

:func:`montecarlo` runs n realisations of a base ``Scenario`` under an
``uncertainty.UncertaintySpec``. Realisation i is drawn from ``fold_in(key, i)`` *inside* the
compiled program, so no batch of scenarios is ever held in memory and the numbers do not
depend on how the n realisations are cut into chunks. Each chunk is one call of one compiled
program: the last chunk is padded to the chunk size (the padding realisations are computed and
dropped), so the shapes never change and the program compiles once.

Per realisation the loop keeps its statistics in the carry (an observer, as in
``closed_loop.observe``), not a stored trajectory: MSE, MAE, max ‖ε‖, control effort (as
``RunSummary``), the settling time and, on request, ‖ε‖ and/or the state every
``downsample``-th sample.

**Settling time** [s]: with threshold δ (default 1 m) and k* the last sample with ‖ε‖ > δ,
settling time = (k* + 1)·T, the time from which ‖ε‖ stays within δ to the end of the run;
0 when ‖ε‖ never exceeds δ. A run still outside the band at its last sample gets the
duration and ``settled = False`` (censored: it had not settled within the horizon).
Diverged runs have NaN in every metric and are counted, never averaged.

**Sharding.** The batch axis of each chunk is split over ``devices`` (default all of
``jax.devices()``) with ``jax.shard_map`` over a one-axis ``Mesh``; each device runs the same
loop on its slice (the batch laid out last, what the realisations share kept once), so
sharded and unsharded results agree. The chunk size is rounded to a multiple of the device
count. Under several hosts, call ``jax.distributed.initialize()`` in every process first
(that is the user's call), then call :func:`montecarlo` with the same arguments in every
process (SPMD): ``jax.devices()`` then spans all hosts, the chunk's index array is assembled
from each process's shards (``jax.make_array_from_callback``), and results are gathered to
every process (``multihost_utils.process_allgather``).

The figures of a result are in ``jaxauv.plots`` (``envelope_figure``, ...); the command
``jaxauv montecarlo`` is ``jaxauv_cli.montecarlo``.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import functools
import math
import pathlib
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.core import Literal
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxauv import uncertainty as unc
from jaxauv._deprecation import warn_deprecated
from jaxauv.closed_loop import Status, _scan_batch, batch_axes, summary_of
from jaxauv.metrics import safe_norm
from jaxauv.scenario import Scenario

METRICS = ("mse", "mae", "max_error", "settling_time", "control_effort")
METRIC_UNITS = {
    "mse": "m^2",
    "mae": "m",
    "max_error": "m",
    "settling_time": "s",
    # mean of tau_u^2 [N^2] + tau_q^2 + tau_r^2 [(N m)^2]: a force and two moments
    "control_effort": "N^2 + (N m)^2",
}
TRAJECTORY_FIELDS = ("error_norm", "state")
PERCENTILES = (5, 50, 95)

DEFAULT_MEMORY_BUDGET = 1 << 30  # bytes per chunk
# The results of a study live in host memory: at most this much (n x host_bytes_per_realisation).
MAX_HOST_BYTES = 16 << 30
HOST_DRAW_VALUES = 32  # realised random values a realisation records, at most (draws)
DEFAULT_MAX_CHUNK = 1024  # realisations; keeps the progress bar moving on long studies
# A study is cut into at least MIN_CHUNKS chunks, so that its progress bar moves a handful of
# times, unless that makes chunks smaller than MIN_CHUNK_PER_DEVICE realisations a device:
# small chunks cost throughput (the benchmark's 101-point centroid loop runs at B = 64 within
# 15 % of B = 1024, the exact one at 64 %; B = 32 is not in it).
MIN_CHUNKS = 8
MIN_CHUNK_PER_DEVICE = 32
DEFAULT_TRAJECTORY_POINTS = 500  # downsampled samples kept when ``downsample`` is not given
# Device memory of one realisation in a chunk, from XLA's memory analysis of the compiled
# chunk program (CPU, float64, ellipse, 4000 samples): the loop body's working set is ~9 kB for
# the fuzzy PID (XLA fuses the sampled output sets) and ~1 kB for the PID; a Gauss-Markov
# current adds ~6x its sequence (the normal draws, the random bits behind them, the scan's
# stacked output). The constants below keep a margin over both.
WORKING_BYTES_PER_REALISATION = 64 * 1024
SEQUENCE_BYTES_FACTOR = 8
BATCH_AXIS = "batch"


# --------------------------------------------------------------------------------------------
# In-loop statistics


@dataclasses.dataclass(frozen=True)
class _LoopStatistics:
    """``closed_loop.observe`` observer: last sample outside the settling band, and optional
    downsampled ‖ε‖ (m,) and state (m, 10) buffers written in place every ``downsample``-th
    sample."""

    threshold: jax.Array
    downsample: int
    n_kept: int
    fields: tuple[str, ...]

    def init(self, scenario: Scenario):
        dtype = jnp.result_type(float)
        buffers = {
            "error_norm": jnp.zeros(self.n_kept, dtype),
            "state": jnp.zeros((self.n_kept, 10), dtype),
        }
        return jnp.asarray(-1, jnp.int32), {f: buffers[f] for f in self.fields}

    def update(self, observed, k, record, carry):
        last_outside, buffers = observed
        norm = safe_norm(record.error, axis=0)
        last_outside = jnp.where(norm > self.threshold, k, last_outside)
        if buffers:
            keep = (k % self.downsample) == 0
            j = k // self.downsample
            values = {"error_norm": norm, "state": record.state}
            buffers = {
                f: jax.lax.dynamic_update_index_in_dim(
                    b,
                    jnp.where(keep, values[f], jax.lax.dynamic_index_in_dim(b, j, 0, False)),
                    j,
                    0,
                )
                for f, b in buffers.items()
            }
        return last_outside, buffers


def _run_members(scenarios: Scenario, axes, size: int | None, threshold: jax.Array,
               downsample: int, fields) -> dict:
    """Per-realisation outputs of a batch (leading axis ``size`` where ``axes`` is 0, shared
    where None; ``size`` None: read off the batched leaves), run in one loop with the batch
    laid out last (``closed_loop._scan_batch``)."""
    n = scenarios.n_samples
    stats = _LoopStatistics(threshold, downsample, -(-n // downsample), tuple(fields))
    carry, (last_outside, buffers), _ = _scan_batch(scenarios, axes, size=size, observer=stats)
    summary = summary_of(scenarios, carry)
    finish = functools.partial(_finish, n=n, n_kept=stats.n_kept, downsample=downsample)
    return jax.vmap(finish, in_axes=(0, 0, 0, 0, axes.control_period))(
        summary, carry, last_outside, buffers, scenarios.control_period
    )


def _finish(summary, carry, last_outside, buffers, T, *, n: int, n_kept: int,
            downsample: int) -> dict:
    """One realisation's outputs from its final carry and loop statistics."""
    diverged = carry.diverged
    settling = jnp.where(diverged, jnp.nan, (last_outside + 1).astype(T.dtype) * T)
    out = {
        "mse": summary.mse,
        "mae": summary.mae,
        "max_error": summary.max_error,
        "settling_time": settling,
        "control_effort": summary.control_effort,
        "settled": ~diverged & (last_outside < n - 1),
        "diverged": diverged,
        "first_bad": carry.first_bad,
    }
    # Samples from first_bad on hold a frozen state, not a trajectory.
    sample = jnp.arange(n_kept) * downsample
    invalid = diverged & (sample >= carry.first_bad)
    for f, b in buffers.items():
        mask = invalid if b.ndim == 1 else invalid[:, None]
        out[f] = jnp.where(mask, jnp.nan, b)
    return out


def _index_dependence(fn, example):
    """``fn(example)``'s output structure with, at each leaf, whether it depends on ``example``.

    Read off the jaxpr: an equation with any dependent input makes all its outputs dependent
    (conservative through nested calls), constants and closed-over values do not. A
    realisation's unchanged parts (the fuzzy system, the path, the gains) then stay shared
    across the batch instead of being copied per member.
    """
    closed, shapes = jax.make_jaxpr(fn, return_shape=True)(example)
    jaxpr = closed.jaxpr
    dependent = set(jaxpr.invars)

    def is_dependent(v) -> bool:
        return not isinstance(v, Literal) and v in dependent

    for eqn in jaxpr.eqns:
        if any(is_dependent(v) for v in eqn.invars):
            dependent.update(eqn.outvars)
    tree = jax.tree_util.tree_structure(shapes)
    return jax.tree_util.tree_unflatten(tree, [is_dependent(v) for v in jaxpr.outvars])


def _sampled_chunk(base, spec, key_data, indices, threshold, *, downsample, fields):
    """Realisations ``indices`` of ``base`` under ``spec``, drawn and run in one program."""
    key = jax.random.wrap_key_data(key_data)

    def one(i):
        return unc.realise(base, spec, unc.realisation_key(key, i))

    varying, _ = _index_dependence(one, indices[0])
    axes = jax.tree_util.tree_map(lambda v: 0 if v else None, varying)
    scenarios, draws = jax.vmap(one, out_axes=(axes, 0))(indices)
    size = indices.shape[0]
    return _run_members(scenarios, axes, size, threshold, downsample, fields) | {"draws": draws}


def _given_chunk(batch, threshold, *, downsample, fields):
    """The members of an explicit batch of scenarios."""
    return _run_members(batch, batch_axes(batch), None, threshold, downsample, fields)


# --------------------------------------------------------------------------------------------
# Devices, compilation, chunk size


def _mesh(devices: Sequence | None) -> Mesh:
    devices = list(jax.devices() if devices is None else devices)
    return Mesh(np.array(devices), (BATCH_AXIS,))


@functools.lru_cache(maxsize=16)
def _program(kind: str, mesh: Mesh, downsample: int, fields: tuple[str, ...]):
    """The jitted, shard-mapped chunk program (one per kind, mesh and static options)."""
    batch, replicated = P(BATCH_AXIS), P()
    if kind == "sampled":
        body = functools.partial(_sampled_chunk, downsample=downsample, fields=fields)
        in_specs = (replicated, replicated, replicated, batch, replicated)
    else:
        body = functools.partial(_given_chunk, downsample=downsample, fields=fields)
        in_specs = (batch, replicated)
    # check_vma=False: the loop is library code written for one realisation; its initial carry
    # is device-invariant while the scanned one varies per device, which the check refuses.
    # Nothing here communicates across devices, so there is nothing for the check to protect.
    sharded = jax.shard_map(body, mesh=mesh, in_specs=in_specs, out_specs=batch, check_vma=False)
    return jax.jit(sharded)


_COMPILED: collections.OrderedDict = collections.OrderedDict()
_COMPILED_MAX = 16


def _compiled(program, args) -> tuple[Any, float]:
    """``program`` compiled for ``args``' shapes, from a small in-process cache; and the
    seconds spent compiling (0 on a hit)."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    signature = (id(program), tree, tuple((x.shape, x.dtype, x.sharding) for x in leaves))
    if signature in _COMPILED:
        _COMPILED.move_to_end(signature)
        return _COMPILED[signature][1], 0.0
    start = time.perf_counter()
    compiled = program.lower(*args).compile()
    elapsed = time.perf_counter() - start
    # Keep the program alive with its executable: the signature holds its id.
    _COMPILED[signature] = (program, compiled)
    while len(_COMPILED) > _COMPILED_MAX:
        _COMPILED.popitem(last=False)
    return compiled, elapsed


def bytes_per_realisation(
    base: Scenario,
    uncertainty: unc.UncertaintySpec | None = None,
    *,
    downsample: int = 1,
    fields: Sequence[str] = (),
) -> int:
    """Estimated device memory [bytes] one realisation of a chunk needs.

    ``SEQUENCE_BYTES_FACTOR`` times the disturbance sequence carried through the scan (e.g. a
    Gauss–Markov current, n×5), the downsampled buffers (twice: carry and output) and
    ``WORKING_BYTES_PER_REALISATION``.
    """
    n = base.n_samples
    scenario = base
    if uncertainty is not None:
        scenario = jax.eval_shape(lambda: unc.realise(base, uncertainty, jax.random.key(0))[0])
    sequence = jax.eval_shape(lambda s: s.disturbance.sequence(n, s.control_period), scenario)
    seq_bytes = sum(
        math.prod(x.shape) * x.dtype.itemsize for x in jax.tree_util.tree_leaves(sequence)
    )
    width = {"error_norm": 1, "state": 10}
    buffer_bytes = 2 * 8 * (-(-n // downsample)) * sum(width[f] for f in fields)
    return int(
        WORKING_BYTES_PER_REALISATION
        + SEQUENCE_BYTES_FACTOR * seq_bytes
        + buffer_bytes
        + _centroid_grid_bytes(base)
    )


def _centroid_grid_bytes(scenario: Scenario) -> int:
    """Working memory of a discrete centroid finer than the default 101 points: each
    evaluation holds the 3 outputs' sets of every rule sampled at ``resolution`` points
    (``WORKING_BYTES_PER_REALISATION`` covers the default)."""
    system = getattr(scenario.controller, "system", None)
    if system is None or system.defuzz != "centroid" or system.resolution <= 101:
        return 0
    n_sets = np.shape(system.input_centres)[-1]
    return 3 * n_sets**2 * (system.resolution - 101) * 8


def choose_chunk_size(
    n: int,
    per_realisation_bytes: int,
    *,
    n_devices: int = 1,
    memory_budget_bytes: int = DEFAULT_MEMORY_BUDGET,
    max_chunk: int = DEFAULT_MAX_CHUNK,
    min_chunks: int = MIN_CHUNKS,
) -> int:
    """Realisations per chunk: as many as the budget holds, at most ``max_chunk``, no more
    than n needs, and small enough for ``min_chunks`` chunks (progress updates) unless that
    goes below ``MIN_CHUNK_PER_DEVICE`` a device; a multiple of ``n_devices`` (at least one
    per device). The results do not depend on it."""
    fits = max(1, memory_budget_bytes // max(1, per_realisation_bytes))
    for_progress = max(MIN_CHUNK_PER_DEVICE * n_devices, -(-n // max(1, min_chunks)))
    size = min(fits, max_chunk, for_progress, _round_up(n, n_devices))
    return max(n_devices, (size // n_devices) * n_devices)


def _round_up(x: int, multiple: int) -> int:
    return -(-x // multiple) * multiple


def _trajectory_fields(trajectories) -> tuple[str, ...]:
    if trajectories is True:
        return ("error_norm",)
    if not trajectories:
        return ()
    names = (trajectories,) if isinstance(trajectories, str) else tuple(trajectories)
    unknown = [f for f in names if f not in TRAJECTORY_FIELDS]
    if unknown:
        raise ValueError(
            f"trajectories names {unknown!r}; expected True, False or some of {TRAJECTORY_FIELDS}"
        )
    return tuple(f for f in TRAJECTORY_FIELDS if f in names)


# --------------------------------------------------------------------------------------------
# Result


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """Per-realisation results of a Monte Carlo run (NumPy arrays, leading axis n).

    ``mse`` [m²], ``mae`` [m], ``max_error`` [m], ``settling_time`` [s], ``control_effort``
    [mean ‖τ‖², N² + (N m)²]: NaN where the realisation diverged. ``settled`` (n,) bool (see
    the module's definition of settling time). ``status``: ``diverged`` (n,), ``first_bad``
    (n,) (−1 when ok). ``draws``: the realised random values by name (``amplitude``,
    ``omega``, ``phase``, ``onset``, ``duration``, ``scale``, ``model_factors`` (n, 12),
    ``initial_offset`` (n, 10)), for the models that were on. ``t`` (m,) [s] the times of the
    downsampled samples, ``error_norm`` (n, m) [m] and ``state`` (n, m, 10) when requested
    (NaN from a diverged run's first bad sample on), else ``None``. ``n_devices``: the
    devices each chunk was sharded over (all processes'); ``shard_shapes``: the shapes of a
    chunk's shards on this process's devices.
    """

    mse: np.ndarray
    mae: np.ndarray
    max_error: np.ndarray
    settling_time: np.ndarray
    control_effort: np.ndarray
    settled: np.ndarray
    status: Status
    draws: dict[str, np.ndarray]
    t: np.ndarray | None
    error_norm: np.ndarray | None
    state: np.ndarray | None
    duration: float
    settle_threshold: float
    chunk_size: int
    n_chunks: int
    n_devices: int
    shard_shapes: tuple
    compile_time: float
    run_time: float

    @property
    def n(self) -> int:
        return int(self.mse.shape[0])

    @property
    def ok(self) -> np.ndarray:
        return ~np.asarray(self.status.diverged)

    @property
    def failures(self) -> int:
        return int(np.sum(self.status.diverged))

    @property
    def failure_rate(self) -> float:
        return self.failures / self.n if self.n else 0.0

    def metrics(self) -> dict[str, np.ndarray]:
        return {m: getattr(self, m) for m in METRICS}

    def statistics(self) -> dict:
        """Mean, std (ddof 1), percentiles 5/50/95 of each metric over the successful
        realisations only; failure count and rate; count of not-settled ones."""
        ok = self.ok
        out: dict[str, Any] = {
            "n": self.n,
            "successful": int(ok.sum()),
            "failures": {"count": self.failures, "rate": self.failure_rate},
            "not_settled": int(np.sum(ok & ~self.settled)),
            "metrics": {},
        }
        for name in METRICS:
            values = np.asarray(getattr(self, name))[ok]
            out["metrics"][name] = _describe(values) | {"unit": METRIC_UNITS[name]}
        return out


def _describe(values: np.ndarray) -> dict:
    if values.size == 0:
        nan = float("nan")
        return {"mean": nan, "std": nan, **{f"p{p}": nan for p in PERCENTILES}}
    pct = np.percentile(values, PERCENTILES)
    return {
        "mean": float(np.mean(values)),
        "std": float(np.std(values, ddof=1)) if values.size > 1 else 0.0,
        **{f"p{p}": float(v) for p, v in zip(PERCENTILES, pct, strict=True)},
    }


# --------------------------------------------------------------------------------------------
# Running


def _to_host(tree):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)


def _replicated(tree, mesh: Mesh):
    """``tree``'s leaves as global arrays replicated on every device of ``mesh`` (built from
    host data per shard, so it works with several processes, each passing the same values)."""
    sharding = NamedSharding(mesh, P())

    def put(x):
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])

    return jax.tree_util.tree_map(put, tree)


def _batch_sharded(host_array: np.ndarray, mesh: Mesh):
    """A global array of ``host_array`` split along axis 0; works with several processes."""
    sharding = NamedSharding(mesh, P(BATCH_AXIS))
    return jax.make_array_from_callback(host_array.shape, sharding, lambda idx: host_array[idx])


def _execute(
    n: int,
    chunk_size: int,
    chunk_args: Callable[[int], tuple],
    program,
    mesh: Mesh,
    progress: Callable[[int, int], None] | None,
) -> tuple[dict, dict]:
    """Run ``ceil(n / chunk_size)`` chunks, one compile; concatenate and drop the padding.

    The next chunk is dispatched before the previous one is brought to the host, so the
    devices stay busy while the host copies.
    """
    n_chunks = -(-n // chunk_size)
    if progress is not None:
        progress(0, n)
    compiled, compile_time = _compiled(program, chunk_args(0))
    if progress is not None:
        progress(0, n)  # compiled: the clock of the rate starts here
    start = time.perf_counter()
    pieces, layout = [], {}
    pending = compiled(*chunk_args(0))
    for c in range(n_chunks):
        following = compiled(*chunk_args(c + 1)) if c + 1 < n_chunks else None
        if c == 0:
            layout = {
                "n_devices": mesh.devices.size,
                "shard_shapes": tuple(s.data.shape for s in pending["mse"].addressable_shards),
            }
        pieces.append(_to_host(pending))
        pending = following
        if progress is not None:
            progress(min((c + 1) * chunk_size, n), n)
    run_time = time.perf_counter() - start
    host = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *pieces)
    info = layout | {"n_chunks": n_chunks, "compile_time": compile_time, "run_time": run_time}
    return host, info


def _result(
    host: dict, info: dict, scenario: Scenario, threshold: float, downsample: int, chunk_size: int
) -> MonteCarloResult:
    n_samples = scenario.n_samples
    T = float(scenario.control_period)
    has_traj = any(f in host for f in TRAJECTORY_FIELDS)
    # A realisation whose state stayed finite but whose error overflowed (a start at 1e300 m)
    # has no metrics: it counts as diverged (from its first sample), never as a success.
    overflowed = ~host["diverged"] & ~np.isfinite(host["mse"])
    if overflowed.any():
        host = dict(host)
        host["diverged"] = host["diverged"] | overflowed
        host["first_bad"] = np.where(overflowed, 0, host["first_bad"])
        host["settled"] = host["settled"] & ~overflowed
        for name in ("mse", "mae", "max_error", "settling_time", "control_effort"):
            host[name] = np.where(overflowed, np.nan, host[name])
    return MonteCarloResult(
        mse=host["mse"],
        mae=host["mae"],
        max_error=host["max_error"],
        settling_time=host["settling_time"],
        control_effort=host["control_effort"],
        settled=host["settled"],
        status=Status(diverged=host["diverged"], first_bad=host["first_bad"]),
        draws=dict(host.get("draws", {})),
        t=np.arange(0, n_samples, downsample) * T if has_traj else None,
        error_norm=host.get("error_norm"),
        state=host.get("state"),
        duration=n_samples * T,
        settle_threshold=threshold,
        chunk_size=chunk_size,
        n_chunks=info["n_chunks"],
        n_devices=info["n_devices"],
        shard_shapes=info["shard_shapes"],
        compile_time=info["compile_time"],
        run_time=info["run_time"],
    )


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _options(scenario, n, trajectories, downsample, devices, key=None, settle_threshold=1.0):
    from jaxauv.scenario_file import check_samples

    # A Scenario built in Python has not been through a scenario file's checks.
    check_samples("the scenario's duration", scenario.duration, float(scenario.control_period))
    if not _is_int(n) or not 1 <= n <= unc.MAX_N:
        raise ValueError(f"n is {n!r}; expected an integer in 1 ... {unc.MAX_N} (realisations)")
    if _is_int(key) and not 0 <= key <= unc.MAX_SEED:
        raise ValueError(f"key is {key!r}; expected a seed in 0 ... {unc.MAX_SEED} (32 bits)")
    if isinstance(settle_threshold, bool) or not (
        isinstance(settle_threshold, (int, float, np.number))
        and math.isfinite(settle_threshold)
        and settle_threshold > 0
    ):
        raise ValueError(f"settle_threshold is {settle_threshold!r}; expected a number > 0 [m]")
    fields = _trajectory_fields(trajectories)
    if downsample is None:
        downsample = max(1, -(-scenario.n_samples // DEFAULT_TRAJECTORY_POINTS))
    if not _is_int(downsample) or downsample < 1:
        raise ValueError(f"downsample is {downsample!r}; expected a positive integer")
    host = n * host_bytes_per_realisation(scenario.n_samples, int(downsample), fields)
    if host > MAX_HOST_BYTES:
        raise ValueError(
            f"n is {n}: the results would take an estimated {host / 2**30:.3g} GiB of host "
            f"memory ({host // n:,} bytes a realisation: metrics, draws and "
            f"{', '.join(fields) or 'no'} trajectories every {int(downsample)} samples); expected "
            f"at most {MAX_HOST_BYTES / 2**30:g} GiB: fewer realisations or a coarser downsample"
        )
    return fields, int(downsample), _mesh(devices)


def host_bytes_per_realisation(n_samples: int, downsample: int, fields: Sequence[str]) -> int:
    """Host memory [bytes] one realisation's results take: the metrics and status (float64
    and int), the draws (at most ``HOST_DRAW_VALUES``) and the kept trajectory samples."""
    width = {"error_norm": 1, "state": 10}
    kept = -(-n_samples // downsample) * sum(width[f] for f in fields)
    return 8 * (len(METRICS) + 3 + HOST_DRAW_VALUES + kept)


def _checked_chunk(chunk_size, n, n_devices, estimate, memory_budget_bytes):
    """The chunk size: ``chunk_size`` (at most n, rounded up to the devices), else the most
    the budget holds; refused when not even one realisation per device fits the budget."""
    budget = memory_budget_bytes
    if isinstance(budget, bool) or not (
        isinstance(budget, (int, float, np.number)) and math.isfinite(budget) and budget > 0
    ):
        raise ValueError(
            f"memory_budget_bytes is {budget!r}; expected a finite number of bytes > 0"
        )
    if chunk_size is None:
        per_realisation = estimate()
        if per_realisation * n_devices > budget:
            raise ValueError(
                f"memory budget is {int(budget):,} bytes, but one realisation needs an estimated "
                f"{per_realisation:,} bytes (bytes_per_realisation) on each of {n_devices} "
                "device(s); expected a budget of at least "
                f"{per_realisation * n_devices:,} bytes, or a shorter horizon"
            )
        return choose_chunk_size(
            n, per_realisation, n_devices=n_devices, memory_budget_bytes=int(budget)
        )
    if not _is_int(chunk_size) or chunk_size < 1:
        raise ValueError(f"chunk_size is {chunk_size!r}; expected a positive integer")
    # More than n would only compute padding.
    return _round_up(min(int(chunk_size), n), n_devices)


def _sampled_chunk_args(scenario, spec, key, settle_threshold, size: int, mesh: Mesh):
    """``chunk_args(c)``: the arguments of the ``"sampled"`` program for chunk c, realisations
    c * size ... (c + 1) * size - 1; what every chunk shares is put on the devices once."""
    key_data = jax.random.key_data(unc.as_key(key))
    fixed = _replicated((scenario, spec, key_data), mesh)
    threshold = _replicated(jnp.asarray(settle_threshold, dtype=jnp.result_type(float)), mesh)

    def chunk_args(c: int):
        indices = np.arange(c * size, (c + 1) * size, dtype=np.uint32)
        return (*fixed, _batch_sharded(indices, mesh), threshold)

    return chunk_args


def montecarlo(
    scenario: Scenario,
    n: int | None = None,
    key: jax.Array | int | None = None,
    *,
    uncertainty: unc.UncertaintySpec | None = None,
    chunk_size: int | None = None,
    memory_budget_bytes: int = DEFAULT_MEMORY_BUDGET,
    trajectories: bool | str | Sequence[str] = False,
    downsample: int | None = None,
    settle_threshold: float = unc.DEFAULT_SETTLE_THRESHOLD,
    devices: Sequence | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> MonteCarloResult:
    """Run n uncertain realisations of ``scenario`` in chunks; realisation i from
    ``fold_in(key, i)``. Or, with ``n`` and ``key`` left out, the members of an explicit
    batch, with the same chunking, sharding and in-loop statistics.

    Args:
        scenario: the base (unbatched) ``Scenario``; or a batch of scenarios
            (``jaxauv.stack_scenarios``, leading axis B) whose B members are run as they are
            (``n``, ``key`` and ``uncertainty`` left out; ``draws`` is then empty, and the
            last chunk is padded with copies of the last member).
        n: number of realisations.
        key: a PRNG key (typed or raw) or an int seed.
        uncertainty: what is random; ``None`` = ``uncertainty.default_uncertainty(scenario)``
            (paper disturbance amplitude/phase/scale if it has one, ±10 % model error,
            initial position/heading/surge spread; ``uncertainty.DEFAULT_TABLE``);
            ``UncertaintySpec()`` for none.
        chunk_size: realisations per compiled call (rounded up to a multiple of the device
            count); default from ``memory_budget_bytes`` and the horizon
            (:func:`bytes_per_realisation`, :func:`choose_chunk_size`).
        memory_budget_bytes: device memory one chunk may use. Two chunks are in flight at
            once (the next is dispatched while the last is copied to the host).
        trajectories: ``True`` or ``"error_norm"`` keeps ‖ε‖ every ``downsample``-th sample,
            ``"state"`` the state, or a sequence of both; ``False`` keeps none.
        downsample: keep every k-th sample; default so that about 500 are kept.
        settle_threshold: δ [m] of the settling time.
        devices: the devices to shard each chunk over (default all).
        progress: called ``progress(0, n)`` before and after compiling, then
            ``progress(done, n)`` after each chunk.

    Returns:
        A ``MonteCarloResult``; identical (to rounding, ≤ 1e-12 relative) whatever
        ``chunk_size`` and ``devices``, and the same for the same key.
    """
    options = dict(
        chunk_size=chunk_size, memory_budget_bytes=memory_budget_bytes,
        trajectories=trajectories, downsample=downsample, settle_threshold=settle_threshold,
        devices=devices, progress=progress,
    )
    if n is None and key is None:
        if uncertainty is not None:
            raise ValueError(
                "uncertainty is given for an explicit batch (n and key left out); expected "
                "None, or n and key to draw realisations of a base scenario"
            )
        return _given(scenario, **options)
    if n is None or key is None:
        raise ValueError(
            f"n is {n!r} and key is {key!r}; expected both (realisations drawn from a base "
            "scenario) or neither (the members of an explicit batch)"
        )
    return _sampled(scenario, n, key, uncertainty, **options)


def _sampled(scenario, n, key, uncertainty, *, chunk_size, memory_budget_bytes, trajectories,
             downsample, settle_threshold, devices, progress) -> MonteCarloResult:
    """:func:`montecarlo` of n realisations of a base scenario."""
    spec = unc.default_uncertainty(scenario) if uncertainty is None else uncertainty
    unc.check_applicable(scenario, spec)
    fields, downsample, mesh = _options(
        scenario, n, trajectories, downsample, devices, key, settle_threshold
    )
    n_devices = mesh.devices.size
    size = _checked_chunk(
        chunk_size,
        n,
        n_devices,
        lambda: bytes_per_realisation(scenario, spec, downsample=downsample, fields=fields),
        memory_budget_bytes,
    )
    chunk_args = _sampled_chunk_args(scenario, spec, key, settle_threshold, size, mesh)
    program = _program("sampled", mesh, downsample, fields)
    host, info = _execute(n, size, chunk_args, program, mesh, progress)
    return _result(host, info, scenario, float(settle_threshold), downsample, size)


def _given(batch, *, chunk_size, memory_budget_bytes, trajectories, downsample,
           settle_threshold, devices, progress) -> MonteCarloResult:
    """:func:`montecarlo` of the members of an explicit batch (leading axis B)."""
    leaves = jax.tree_util.tree_leaves(batch)
    if not leaves or np.ndim(leaves[0]) == 0 or np.ndim(batch.control_period) != 1:
        raise ValueError(
            "scenario is not a batch (its leaves have no leading batch axis); expected "
            "jaxauv.stack_scenarios(...) when n and key are left out, or n and key to draw "
            "realisations of it"
        )
    n = int(np.shape(leaves[0])[0])
    first = jax.tree_util.tree_map(lambda x: x[0], batch)
    fields, downsample, mesh = _options(
        first, n, trajectories, downsample, devices, None, settle_threshold
    )
    n_devices = mesh.devices.size
    size = _checked_chunk(
        chunk_size,
        n,
        n_devices,
        lambda: bytes_per_realisation(first, downsample=downsample, fields=fields),
        memory_budget_bytes,
    )
    host_batch = jax.tree_util.tree_map(np.asarray, batch)
    threshold = _replicated(jnp.asarray(settle_threshold, dtype=jnp.result_type(float)), mesh)

    def chunk_args(c: int):
        rows = np.minimum(np.arange(c * size, (c + 1) * size), n - 1)
        members = jax.tree_util.tree_map(lambda x: _batch_sharded(x[rows], mesh), host_batch)
        return members, threshold

    program = _program("given", mesh, downsample, fields)
    host, info = _execute(n, size, chunk_args, program, mesh, progress)
    return _result(host, info, first, float(settle_threshold), downsample, size)


def run_batch(batch: Scenario, **options) -> MonteCarloResult:
    """Deprecated: ``montecarlo(batch, **options)``, the members of an explicit batch."""
    warn_deprecated("run_batch(batch, ...)", "montecarlo(batch, ...)")
    return montecarlo(batch, **options)


def load_study(path: str | pathlib.Path, duration: float | None = None):
    """``(runs, table)`` of a scenario file: ``runs`` a list of ``(label, Scenario)`` (one per
    ``[[montecarlo.compare]]`` entry, else the file's own), ``table`` its checked
    ``[montecarlo]`` table or ``None``.

    Raises:
        ValueError: the file is not TOML or fails validation (the message names the key).
        FileNotFoundError: no such file.
    """
    from jaxauv import scenario_file
    from jaxauv.scenario import build_scenario

    config = scenario_file.load_config(path)  # checks [montecarlo] too
    if duration is not None:
        config["duration"] = duration
        config = scenario_file.validate(config, source=f"{path} with --duration {duration!r}")
    table = config.pop("montecarlo", None)
    entries = (table or {}).get("compare")
    if not entries:
        return [(str(config["name"]), build_scenario(config))], table
    runs = []
    for i, entry in enumerate(entries):
        variant = copy.deepcopy(config)
        variant["controller"] |= {k: v for k, v in entry.items() if k != "label"}
        variant = scenario_file.validate(variant, source=f"{path} (montecarlo.compare[{i}])")
        variant.pop("montecarlo", None)
        runs.append((entry["label"], build_scenario(variant)))
    return runs, table
