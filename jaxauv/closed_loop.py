"""The closed loop: guidance → controller → zero-order hold → RK4, one ``lax.scan``.

At sample k (t = kT) read the state, compute guidance, errors and the controller's
τ; hold τ over [t, t + T) and advance (X, s) with ``substeps`` classic RK4 steps, evaluating
the disturbance at each stage's time and ṡ from guidance at each stage's state. Sample k
records the state at t and the τ applied from t; a run records n = D/T samples.

``init(scenario) -> LoopCarry`` and ``step(scenario, carry, (k, held)) -> (carry,
SampleRecord)`` are the public pair; ``rollout`` and ``observe`` are the one loop that scans
them, with its options as arguments (what to record, an observer, checkpointing, gradient
truncation every L samples); the batch entry points run the same loop with lanes.

Library code is written for one realisation, with every array's own axes first, so that
the same code runs a batch laid out with the batch as the *last* axis of every array ("lanes"):
the batch entry points move each leaf's batch axis to the end once, outside the loop, so each
step is elementwise over contiguous batch vectors, which XLA vectorises (a ``vmap`` puts the
batch first and leaves the small per-realisation axes innermost). Leaves equal across the batch
(the fuzzy system, the path, shared gains) are kept once, with a lane axis of size 1. The
rules a component must keep for this are stated in ``jaxauv.interfaces``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv._deprecation import warn_deprecated
from jaxauv._lanes import sum_leading
from jaxauv._pytree import pytree_dataclass
from jaxauv.controllers import Measurement
from jaxauv.guidance import desired_surge, guidance
from jaxauv.metrics import safe_norm
from jaxauv.plant import dynamics, flow_angles
from jaxauv.precision import warn_if_float32
from jaxauv.scenario import DEFAULT_THETA_LIMIT, Scenario

# The default pitch limit [rad]: a run whose pitch leaves |θ| < ``scenario.theta_limit`` (the
# scenario file's ``theta_limit``) is flagged diverged.
THETA_LIMIT = DEFAULT_THETA_LIMIT


@pytree_dataclass
class Status:
    """Per-run health: ``diverged`` (bool) and ``first_bad`` (int, the first sample whose state
    would have been non-finite or past the pitch limit; −1 when the run is ok)."""

    diverged: jax.Array
    first_bad: jax.Array

    @property
    def ok(self) -> jax.Array:
        return ~self.diverged


@pytree_dataclass
class Trajectory:
    """A recorded run, n samples (docs/model.md, 'Discretisation in time').

    ``t`` (n,) [s]; ``state`` (n, 10) = (x, y, z, θ, ψ, u, v, w, q, r); ``s`` (n,);
    ``error`` (n, 3) = (xe, ye, ze) [m]; ``tau`` (n, 3) = (τu [N], τq, τr [N m]);
    ``gains`` (n, 3, 3) = [channel u/θ/ψ, (kp, ki, kd)] applied (zeros for backstepping);
    ``status``. After a divergence the state is frozen at the last valid sample.
    """

    t: jax.Array
    state: jax.Array
    s: jax.Array
    error: jax.Array
    tau: jax.Array
    gains: jax.Array
    status: Status


@pytree_dataclass
class RunSummary:
    """Per-run statistics accumulated inside the loop, without storing the trajectory.

    ``mse`` mean of ‖ε‖² [m²], ``mae`` mean of ‖ε‖ [m], ``max_error`` max ‖ε‖ [m],
    ``control_effort`` mean of ‖τ‖² over samples; NaN where the run diverged.
    """

    mse: jax.Array
    mae: jax.Array
    max_error: jax.Array
    control_effort: jax.Array
    status: Status


class LoopCarry(NamedTuple):
    """The loop's state between samples (``init``, ``step``): vehicle state ``X`` (10,),
    path parameter ``s``, the controller's ``memory``, ``diverged`` and ``first_bad`` (as
    ``Status``) and the running ``sums`` behind ``RunSummary``. With lanes, each has a
    trailing batch axis."""

    X: jax.Array
    s: jax.Array
    memory: object
    diverged: jax.Array
    first_bad: jax.Array
    sums: jax.Array  # (Σ‖ε‖², Σ‖ε‖, max ‖ε‖, Σ‖τ‖²)


class SampleRecord(NamedTuple):
    """What ``step`` records of sample k: time kT [s], the state and s at kT, the path-frame
    error (3,) [m], the τ (3,) applied from kT and the controller's gains (3, 3)."""

    t: jax.Array
    state: jax.Array
    s: jax.Array
    error: jax.Array
    tau: jax.Array
    gains: jax.Array


def _state_rate(scenario: Scenario, tau, held, t, X, s):
    """(Ẋ, ṡ) with τ held: plant dynamics under the disturbance at t, and the LOS ṡ."""
    tau_w = scenario.disturbance.force(t, scenario.plant, held)
    s_dot = guidance(scenario.path, scenario.guidance, X[:3], s).s_dot
    return dynamics(scenario.plant, X, tau, tau_w), s_dot


def rk4_hold(scenario: Scenario, tau, held, t, X, s, h, first_rate=None):
    """One classic RK4 step of size ``h`` of (X, s) with τ held (zero-order hold).

    ``held`` is this sample's slice of the disturbance sequence; ``first_rate`` optionally
    supplies the stage-1 rate already computed at (t, X, s).

    Each stage's rate is a ``jax.checkpoint``: reverse-mode differentiation keeps the stage's
    inputs and recomputes the plant and guidance inside the backward step, instead of storing
    their many intermediates (sines, cosines, products) for every sample. Forward runs are
    unchanged. ``prevent_cse=False``, as JAX advises inside a ``scan`` (where this runs): the
    barriers that keep XLA from merging the recomputation with the forward pass are not needed
    there, and the gradients are the same to the bit.
    """
    f = jax.checkpoint(functools.partial(_state_rate, scenario, tau, held), prevent_cse=False)
    k1 = first_rate if first_rate is not None else f(t, X, s)
    k2 = f(t + 0.5 * h, X + 0.5 * h * k1[0], s + 0.5 * h * k1[1])
    k3 = f(t + 0.5 * h, X + 0.5 * h * k2[0], s + 0.5 * h * k2[1])
    k4 = f(t + h, X + h * k3[0], s + h * k3[1])
    X_next = X + (h / 6.0) * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    s_next = s + (h / 6.0) * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    return X_next, s_next


def step(scenario: Scenario, carry: LoopCarry, inputs) -> tuple[LoopCarry, SampleRecord]:
    """One control sample: measure, control, integrate over [kT, (k+1)T).

    ``inputs`` = (k, this sample's disturbance data): the k-th entries of
    ``sample_inputs(scenario)``. Returns the carry after the sample and its record. The
    public loops (``rollout``, ``observe``) scan this step; a driver of one's own can too.
    """
    k, held = inputs
    T = scenario.control_period
    t = k * T
    X, s = carry.X, carry.s

    g = guidance(scenario.path, scenario.guidance, X[:3], s)
    chi, upsilon, _ = flow_angles(X)
    u_d = desired_surge(scenario.guidance.speed, X)
    measurement = Measurement(X, u_d, g.upsilon_d, g.chi_d, upsilon, chi)
    memory, tau, gains = scenario.controller.step(carry.memory, measurement, T)

    h = T / scenario.substeps
    tau_w = scenario.disturbance.force(t, scenario.plant, held)
    first_rate = (dynamics(scenario.plant, X, tau, tau_w), g.s_dot)
    X_next, s_next = rk4_hold(scenario, tau, held, t, X, s, h, first_rate)
    for j in range(1, scenario.substeps):
        X_next, s_next = rk4_hold(scenario, tau, held, t + j * h, X_next, s_next, h)

    # A sum is finite only if every term is (NaN and inf propagate).
    valid = (
        jnp.isfinite(sum_leading(X_next) + s_next + sum_leading(tau))
        & (jnp.abs(X_next[3]) < scenario.theta_limit)
    )
    newly_bad = ~valid & ~carry.diverged
    diverged = carry.diverged | ~valid
    # A diverged run keeps its last valid state, so its later samples stay finite.
    keep = lambda new, old: jax.tree_util.tree_map(  # noqa: E731
        lambda a, b: jnp.where(diverged, b, a), new, old
    )
    err_norm_sq = sum_leading(g.error * g.error)
    err_norm = safe_norm(g.error, axis=0)
    sums = jnp.stack(
        [
            carry.sums[0] + err_norm_sq,
            carry.sums[1] + err_norm,
            jnp.maximum(carry.sums[2], err_norm),
            carry.sums[3] + sum_leading(tau * tau),
        ]
    )
    new_carry = LoopCarry(
        X=keep(X_next, X),
        s=keep(s_next, s),
        memory=keep(memory, carry.memory),
        diverged=diverged,
        first_bad=jnp.where(newly_bad, k + 1, carry.first_bad),
        sums=sums,
    )
    return new_carry, SampleRecord(t, X, s, g.error, tau, gains)


def _with_lanes(lanes: int | None):
    """Broadcast a per-realisation constant (no lane axis) to ``lanes`` trailing lanes."""
    if lanes is None:
        return lambda x: x
    return lambda x: jnp.broadcast_to(jnp.asarray(x)[..., None], jnp.shape(x) + (lanes,))


def init(scenario: Scenario, lanes: int | None = None) -> LoopCarry:
    """The ``LoopCarry`` before sample 0: the initial state and s, the controller's
    ``init()`` memory, no divergence, zero sums. ``lanes``: None for one realisation, else
    the batch size of a scenario laid out with lanes (``to_lanes``)."""
    dtype = jnp.result_type(float)
    add = _with_lanes(lanes)

    def fit(x):  # a leaf that has its lane axis already: size 1 or lanes, made lanes
        return x if lanes is None else jnp.broadcast_to(x, x.shape[:-1] + (lanes,))

    return LoopCarry(
        X=fit(jnp.asarray(scenario.initial_state, dtype)),
        s=fit(jnp.asarray(scenario.initial_s, dtype)),
        memory=jax.tree_util.tree_map(add, scenario.controller.init()),
        diverged=add(jnp.asarray(False)),
        first_bad=add(jnp.asarray(-1, jnp.int32)),
        sums=add(jnp.zeros(4, dtype)),
    )


def sample_inputs(scenario: Scenario):
    """``(k, held)``: the sample indices (n,) int32 and the disturbance's ``sequence`` (leaves
    with leading axis n, or None), what ``step`` is scanned over."""
    ks = jnp.arange(scenario.n_samples, dtype=jnp.int32)
    return ks, scenario.disturbance.sequence(scenario.n_samples, scenario.control_period)


def _check_truncate(truncate: int | None, n: int) -> None:
    if truncate is not None and (truncate < 1 or n % truncate):
        raise ValueError(f"segment is {truncate!r} samples; expected a divisor of the run's "
                         f"{n} samples")


# A batch's recorded trajectories (``record=True``) may take at most this much memory.
MAX_RECORDED_BYTES = 16 << 30


def check_sizes(scenario: Scenario, record: bool = True, lanes: int | None = None) -> None:
    """Refuse a loop too large to trace or hold: a horizon over ``MAX_SAMPLES`` samples, more
    than ``MAX_SUBSTEPS`` RK4 substeps (unrolled in the compiled body), a fuzzy resolution over
    ``MAX_FUZZY_RESOLUTION``, or recorded trajectories of ``lanes`` members over
    ``MAX_RECORDED_BYTES``: the bounds a scenario file is read with, for a ``Scenario`` built
    in Python. Called where the loop is traced, before anything is allocated.

    Raises:
        ValueError: naming the field, its value, the estimate and the bound.
    """
    from jaxauv import scenario_file as sf

    n, substeps = scenario.n_samples, scenario.substeps
    if n > sf.MAX_SAMPLES:
        raise ValueError(
            f"Scenario.n_samples is {n}, whose trajectory would take "
            f"{sf.format_bytes(n * sf.TRAJECTORY_BYTES_PER_SAMPLE)} ("
            f"{sf.TRAJECTORY_VALUES_PER_SAMPLE} float64 values a sample); expected at most "
            f"{sf.MAX_SAMPLES} samples ({sf.format_bytes(sf.MAX_TRAJECTORY_BYTES)})")
    if substeps > sf.MAX_SUBSTEPS:
        raise ValueError(f"Scenario.substeps is {substeps}; expected at most {sf.MAX_SUBSTEPS} "
                         "(the RK4 substeps are unrolled in the compiled loop)")
    resolution = getattr(getattr(scenario.controller, "system", None), "resolution", None)
    if isinstance(resolution, int) and resolution > sf.MAX_FUZZY_RESOLUTION:
        raise ValueError(f"Scenario.controller.system.resolution is {resolution}; expected at "
                         f"most {sf.MAX_FUZZY_RESOLUTION}")
    recorded = n * (lanes or 1) * sf.TRAJECTORY_BYTES_PER_SAMPLE
    if record and recorded > MAX_RECORDED_BYTES:
        raise ValueError(
            f"recording {lanes or 1} runs of {n} samples would take "
            f"{sf.format_bytes(recorded)}; expected at most "
            f"{sf.format_bytes(MAX_RECORDED_BYTES)} (record=False keeps the summaries only, "
            "and jaxauv.montecarlo runs a large batch in chunks)")


def _scan(scenario: Scenario, record: bool, checkpoint: bool, observer, held=None,
          lanes: int | None = None, truncate: int | None = None):
    """The one ``lax.scan`` over control samples behind ``rollout``, ``observe`` and the batch
    entry points.

    ``lanes``: None for one realisation; else ``scenario``'s leaves carry a trailing batch axis
    (size ``lanes`` or 1) and ``held`` is the disturbance sequence laid out the same way.
    ``truncate``: cut the gradient every ``truncate`` samples (see ``rollout``).
    Returns ``(final carry, final observer state or None, per-sample records or None)``.
    """
    warn_if_float32()  # at trace time: the dtype of every run is fixed here
    check_sizes(scenario, record, lanes)
    n = scenario.n_samples
    _check_truncate(truncate, n)

    def body(state, inputs):
        carry, observed = state
        carry, rec = step(scenario, carry, inputs)
        if observer is not None:
            observed = observer.update(observed, inputs[0], rec, carry)
        return (carry, observed), (rec if record else None)

    if checkpoint:
        # A scan body: no CSE barriers needed (JAX's advice); the same memory without them.
        body = jax.checkpoint(body, prevent_cse=False)
    if lanes is None:
        ks, held = sample_inputs(scenario)
    else:
        ks = jnp.arange(n, dtype=jnp.int32)
    observed = None
    if observer is not None:
        observed = jax.tree_util.tree_map(_with_lanes(lanes), observer.init(scenario))
    start = (init(scenario, lanes), observed)
    if truncate is None:
        (carry, observed), records = jax.lax.scan(body, start, (ks, held))
        return carry, observed, records

    def segment(state, inputs):
        # The vehicle state, s and the controller memory enter each segment as constants,
        # so a sample's error is differentiated back to its segment's start only.
        carry, observed = state
        cut = jax.lax.stop_gradient
        carry = carry._replace(
            X=cut(carry.X), s=cut(carry.s), memory=jax.tree_util.tree_map(cut, carry.memory)
        )
        return jax.lax.scan(body, (carry, observed), inputs)

    def split(x):  # (n, ...) -> (n / truncate, truncate, ...)
        return x.reshape(n // truncate, truncate, *x.shape[1:])

    (carry, observed), records = jax.lax.scan(
        segment, start, jax.tree_util.tree_map(split, (ks, held))
    )
    records = jax.tree_util.tree_map(lambda x: x.reshape(n, *x.shape[2:]), records)
    return carry, observed, records


# --------------------------------------------------------------------------------------------
# Batches, laid out with the batch last


def batch_axes(scenarios: Scenario, shared=None) -> Scenario:
    """The ``in_axes`` tree of a batch: 0 for a leaf with a leading batch axis, None for a
    leaf shared by every member. ``shared`` is a tuple of bools, one per leaf in
    ``jax.tree_util`` order (see :func:`shared_leaves`); None marks every leaf batched."""
    leaves, tree = jax.tree_util.tree_flatten(scenarios)
    shared = (False,) * len(leaves) if shared is None else shared
    return jax.tree_util.tree_unflatten(tree, [None if sh else 0 for sh in shared])


def shared_leaves(scenarios: Scenario) -> tuple[bool, ...]:
    """Per leaf of a stacked batch (leading axis B), whether all B entries are equal. Tracers
    (a batch built inside ``jit`` or ``grad``) count as not shared."""
    out = []
    for x in jax.tree_util.tree_leaves(scenarios):
        if isinstance(x, jax.core.Tracer):
            out.append(False)
            continue
        x = np.asarray(x)
        same = x.ndim > 0 and x.shape[0] > 0 and np.array_equal(x, np.broadcast_to(x[:1], x.shape))
        out.append(bool(same))
    return tuple(out)


def _per_leaf(f, axes, tree):
    """``tree`` with ``f(leaf, batched)`` at each leaf, ``batched`` from ``axes`` (a prefix of
    ``tree`` with 0/None leaves, as vmap's ``in_axes``)."""
    return jax.tree_util.tree_map(
        lambda a, sub: jax.tree_util.tree_map(lambda x: f(x, a == 0), sub),
        axes, tree, is_leaf=lambda a: a is None,
    )


def _batch_size(scenarios: Scenario, axes: Scenario) -> int:
    sized = _per_leaf(lambda x, batched: jnp.shape(x)[0] if batched else None, axes, scenarios)
    sizes = set(jax.tree_util.tree_leaves(sized))
    if len(sizes) != 1:
        raise ValueError(f"batch leaves have leading sizes {sorted(sizes)}; expected one size")
    return sizes.pop()


def to_lanes(tree, axes):
    """Move each batched leaf's batch axis (0) to the end; give shared leaves a lane of 1."""
    return _per_leaf(
        lambda x, batched: jnp.moveaxis(x, 0, -1) if batched else jnp.asarray(x)[..., None],
        axes, tree,
    )


def from_lanes(tree, lanes: int):
    """Inverse of ``to_lanes`` for loop outputs: the trailing lane axis, broadcast to
    ``lanes``, becomes the leading batch axis."""
    return jax.tree_util.tree_map(
        lambda x: jnp.moveaxis(jnp.broadcast_to(x, x.shape[:-1] + (lanes,)), -1, 0), tree
    )


def held_lanes(scenarios: Scenario, axes: Scenario):
    """The disturbance sequences of a batch, (n, ..., lanes), computed per member."""
    n, d, T = scenarios.n_samples, scenarios.disturbance, scenarios.control_period
    in_axes = (axes.disturbance, axes.control_period)
    if not any(jax.tree_util.tree_leaves(_per_leaf(lambda x, batched: batched, in_axes, (d, T)))):
        return jax.tree_util.tree_map(lambda x: x[..., None], d.sequence(n, T))
    held = jax.vmap(lambda d, T: d.sequence(n, T), in_axes=in_axes)(d, T)
    return jax.tree_util.tree_map(lambda x: jnp.moveaxis(x, 0, -1), held)


def _scan_batch(scenarios: Scenario, axes: Scenario, *, size: int | None = None,
                record: bool = False, checkpoint: bool = False, observer=None):
    """Run a batch (leaves batched along axis 0 where ``axes`` says 0, shared where None) in
    one loop with the batch laid out last. ``size`` is the batch size (needed only when every
    leaf is shared). Returns ``(final carry, observer state or None, records or None)``, every
    array with the batch as its leading axis again."""
    size = _batch_size(scenarios, axes) if size is None else size
    held = held_lanes(scenarios, axes)
    lanes = to_lanes(scenarios, axes)
    carry, observed, records = _scan(lanes, record, checkpoint, observer, held, size)
    return from_lanes(carry, size), from_lanes(observed, size), from_lanes(records, size)


def rollout(scenario: Scenario, *, record: bool = True, checkpoint: bool = False,
            truncate: int | None = None):
    """Run the closed loop, ``step`` scanned from ``init``: ``(final carry, per-sample
    records or None)``.

    ``record=False`` keeps only the in-loop statistics (memory independent of the horizon);
    ``checkpoint=True`` rematerialises each sample in the backward pass (``jax.checkpoint``),
    trading compute for the memory of reverse-mode gradients over long horizons.
    ``truncate=L`` cuts the gradient every L samples (truncated backpropagation through
    time): the state, s and controller memory pass through ``lax.stop_gradient`` at the
    start of each segment of L samples. The forward run is unchanged; L must divide
    ``scenario.n_samples``.
    """
    carry, _, records = _scan(scenario, record, checkpoint, None, truncate=truncate)
    return carry, records


def observe(scenario: Scenario, observer, *, checkpoint: bool = False,
            truncate: int | None = None):
    """Run the closed loop without recording it, folding each sample into ``observer``.

    ``observer`` has ``init(scenario) -> state`` and ``update(state, k, record, carry) ->
    state``, called after sample k with its ``SampleRecord`` (state at kT, error, τ, gains)
    and the ``LoopCarry`` after the step (``carry.diverged`` included). This is how
    statistics beyond ``RunSummary`` (a settling time, a downsampled error norm) are kept in
    the loop without storing the trajectory. Returns ``(final carry, final observer state)``;
    ``summary_of(scenario, carry)`` turns the carry into the ``RunSummary``. ``checkpoint``
    and ``truncate`` as in ``rollout``.
    """
    carry, observed, _ = _scan(scenario, False, checkpoint, observer, truncate=truncate)
    return carry, observed


def _status(carry: LoopCarry) -> Status:
    return Status(diverged=carry.diverged, first_bad=carry.first_bad)


def _simulate(scenario: Scenario, checkpoint: bool = False) -> Trajectory:
    carry, rec = rollout(scenario, record=True, checkpoint=checkpoint)
    return Trajectory(rec.t, rec.state, rec.s, rec.error, rec.tau, rec.gains, _status(carry))


def summary_of(scenario: Scenario, carry: LoopCarry) -> RunSummary:
    """The ``RunSummary`` of a run from its final carry (sums over ``scenario.n_samples``)."""
    n = scenario.n_samples
    nan_if_bad = lambda x: jnp.where(carry.diverged, jnp.nan, x)  # noqa: E731
    s = carry.sums  # (4,), or (B, 4) for a batch
    return RunSummary(
        mse=nan_if_bad(s[..., 0] / n),
        mae=nan_if_bad(s[..., 1] / n),
        max_error=nan_if_bad(s[..., 2]),
        control_effort=nan_if_bad(s[..., 3] / n),
        status=_status(carry),
    )


def _summarize(scenario: Scenario, checkpoint: bool = False) -> RunSummary:
    carry, _ = rollout(scenario, record=False, checkpoint=checkpoint)
    return summary_of(scenario, carry)


simulate = jax.jit(_simulate, static_argnames="checkpoint")
simulate.__doc__ = """Run one scenario and record its ``Trajectory`` (compiled once per structure).

Args:
    scenario: a ``Scenario`` (``jaxauv.load_scenario`` or ``jaxauv.build_scenario``).
    checkpoint: rematerialise each sample in reverse-mode differentiation.
"""

def _simulate_batch(scenarios: Scenario, checkpoint: bool = False, shared=None) -> Trajectory:
    size, axes = _leading_size(scenarios), batch_axes(scenarios, shared)
    scenarios = unbatch_shared(scenarios, axes)
    carry, _, rec = _scan_batch(scenarios, axes, size=size, record=True, checkpoint=checkpoint)
    return Trajectory(rec.t, rec.state, rec.s, rec.error, rec.tau, rec.gains, _status(carry))


def _summarize_batch(scenarios: Scenario, checkpoint: bool = False, shared=None) -> RunSummary:
    size, axes = _leading_size(scenarios), batch_axes(scenarios, shared)
    scenarios = unbatch_shared(scenarios, axes)
    carry, _, _ = _scan_batch(scenarios, axes, size=size, checkpoint=checkpoint)
    return summary_of(scenarios, carry)


def _leading_size(scenarios: Scenario) -> int:
    return jnp.shape(jax.tree_util.tree_leaves(scenarios)[0])[0]


def unbatch_shared(scenarios: Scenario, axes: Scenario) -> Scenario:
    """Keep entry 0 of each leaf that ``axes`` marks shared."""
    return _per_leaf(lambda x, batched: x if batched else x[0], axes, scenarios)


_simulate_batch_jit = jax.jit(_simulate_batch, static_argnames=("checkpoint", "shared"))
_summarize_batch_jit = jax.jit(_summarize_batch, static_argnames=("checkpoint", "shared"))


def simulate_batch(scenarios: Scenario, checkpoint: bool = False, *, record: bool = True,
                   shared: tuple[bool, ...] | None = None) -> Trajectory | RunSummary:
    """Run a batch of scenarios (leaves with a leading axis B, see ``jaxauv.stack_scenarios``)
    with one compile: the entry point for an explicit batch, under ``jit``, ``grad`` and
    ``vmap`` too. A diverging member is flagged in its own ``status`` and leaves the others
    untouched.

    Args:
        scenarios: the batch.
        checkpoint: rematerialise each sample in reverse-mode differentiation.
        record: ``True`` returns the ``Trajectory`` of every member (leading axis B);
            ``False`` only each member's ``RunSummary`` (memory independent of the horizon).
        shared: which leaves are equal across the batch (:func:`shared_leaves`, one bool per
            leaf), kept once instead of B times; None checks them here, on the host. Inside
            ``jit`` or ``grad`` every leaf then counts as batched, which computes the same
            numbers; pass it to keep the shared leaves once there too (inside ``shard_map``,
            say).

    The loop runs with the batch as the last axis of every array. For chunked, sharded
    statistics of a large batch (settling time, failure rate), see ``jaxauv.montecarlo``.
    """
    shared = shared_leaves(scenarios) if shared is None else shared
    program = _simulate_batch_jit if record else _summarize_batch_jit
    return program(scenarios, checkpoint, shared)


def summarize_batch(scenarios: Scenario, checkpoint: bool = False, *,
                    shared: tuple[bool, ...] | None = None) -> RunSummary:
    """Deprecated: ``simulate_batch(scenarios, checkpoint, record=False, shared=shared)``."""
    warn_deprecated("summarize_batch(batch)", "simulate_batch(batch, record=False)")
    return simulate_batch(scenarios, checkpoint, record=False, shared=shared)


def scan_batch(scenarios: Scenario, axes: Scenario, *, size: int | None = None,
               record: bool = False, checkpoint: bool = False, observer=None):
    """Deprecated: the loop behind ``simulate_batch``; use ``simulate_batch`` (or, for an
    observer, ``jaxauv.observe`` under ``jax.vmap``)."""
    warn_deprecated("closed_loop.scan_batch", "simulate_batch")
    return _scan_batch(scenarios, axes, size=size, record=record, checkpoint=checkpoint,
                       observer=observer)


summarize = jax.jit(_summarize, static_argnames="checkpoint")
