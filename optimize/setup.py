"""What a tuning run is set up from: the realisation streams, the training and validation
batches, the fingerprint a resumed run must match, and the validation.

Training and validation realisations come from disjoint keys (``fold_in(key, 0)`` and
``fold_in(key, 1)``; held-out tests use stream 2); training batch t is realisations
``t·B … (t+1)·B − 1`` of the training stream, so a batch depends only on the key and the step.
Both tuners (``optimize.tune`` and ``optimize.tune_derivative_free``) build their ``Setup``
here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from collections.abc import Iterable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxauv.controllers import FuzzyPIDController
from jaxauv.scenario import Scenario
from jaxauv.scenario_file import check_samples
from jaxauv.uncertainty import (
    MAX_N,
    MAX_SEED,
    UncertaintySpec,
    as_key,
    default_uncertainty,
    sample_scenarios,
)
from optimize.objective import Objective, batch_losses
from optimize.targets import (
    ParameterSpace,
    expand_targets,
    select_mask,
)

TRAIN_STREAM, VALIDATION_STREAM, TEST_STREAM = 0, 1, 2
VALIDATION_FIELDS = ("loss", "bad", "mse", "mae", "control_effort")  # per member, (N,)
MAX_BATCH_BYTES = 16 << 30  # device memory of one batch of realisations run at once


def _validation_template(n: int) -> dict:
    """Arrays of a validation result (``validate``), for loading a checkpoint."""
    out = {k: np.zeros(n, bool if k == "bad" else float) for k in VALIDATION_FIELDS}
    out["batch_loss"] = np.zeros((), float)
    return out


def default_optimizer(learning_rate: float | optax.Schedule = 0.05,
                      max_consecutive_errors: int = 5):
    """Adam on the raw parameters with global-norm clipping, skipping non-finite updates.

    The raw parameters are mostly logarithms, so ``learning_rate`` is roughly the relative
    change of a gain per step; an optax schedule (a function of the step count) gives it per
    step. ``optax.apply_if_finite`` drops an update whose gradient is not
    finite (the state is kept) and gives up after ``max_consecutive_errors`` in a row.
    """
    inner = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(learning_rate))
    return optax.apply_if_finite(inner, max_consecutive_errors=max_consecutive_errors)


def with_duration(scenario: Scenario, duration: float | None) -> Scenario:
    """``scenario`` run for ``duration`` seconds (a whole number of periods), or as it is."""
    if duration is None:
        return scenario
    T = float(scenario.control_period)
    if isinstance(duration, bool) or not (
        isinstance(duration, (int, float, np.number)) and math.isfinite(duration) and duration > 0
    ):
        raise ValueError(f"duration is {duration!r}; expected a number of seconds > 0")
    check_samples("duration", float(duration), T)
    n = round(duration / T)
    if n < 1 or abs(n * T - duration) > 1e-9 * max(duration, 1.0):
        raise ValueError(f"duration is {duration!r} s; expected a positive whole number of "
                         f"control periods of {T!r} s")
    return dataclasses.replace(scenario, n_samples=n)


def prepare_scenario(scenario: Scenario, defuzz: str | None, dense_rules: bool) -> Scenario:
    """The scenario to tune: its defuzzifier replaced (``defuzz``), and, when rules are tuned,
    the fuzzy system's static ``rule_support`` dropped so that weights on every output set
    count (a support restricts each rule to its table entry)."""
    c = scenario.controller
    if not isinstance(c, FuzzyPIDController):
        return scenario
    changes: dict[str, Any] = {}
    if defuzz is not None and defuzz != c.system.defuzz:
        changes["defuzz"] = defuzz
    if dense_rules and getattr(c.system, "rule_support", None) is not None:
        changes["rule_support"] = None
    if not changes:
        return scenario
    system = dataclasses.replace(c.system, **changes)
    return dataclasses.replace(scenario, controller=dataclasses.replace(c, system=system))


def stream_key(key: jax.Array | int, stream: int) -> jax.Array:
    """The key of one realisation stream (training 0, validation 1, test 2) of a root key."""
    return jax.random.fold_in(as_key(key), stream)


@dataclasses.dataclass
class Setup:
    """Everything a tuner needs, built once: bases, uncertainty, parameterisation, keys."""

    base: Scenario  # the scenario to tune, prepared, full duration
    train_base: Scenario
    validation_base: Scenario
    train_spec: UncertaintySpec
    validation_spec: UncertaintySpec
    space: ParameterSpace
    mask: dict
    targets: dict
    key_data: np.ndarray
    validation_batch: Scenario
    objective: Objective

    @property
    def train_key(self) -> jax.Array:
        return stream_key(jax.random.wrap_key_data(jnp.asarray(self.key_data)), TRAIN_STREAM)

    def train_batch(self, start: int, size: int) -> Scenario:
        batch, _ = sample_scenarios(self.train_base, self.train_spec, self.train_key, size, start)
        return batch

    def fingerprint(self) -> dict:
        """What a resumed run must share with the run it continues: everything that changes
        its numbers (the scenario's content and the realisations' models by digest)."""
        return {
            "scenario": self.base.name,
            "scenario_digest": tree_digest(self.base),
            "uncertainty_digest": tree_digest((self.train_spec, self.validation_spec)),
            "targets": {k: list(v) if v is not None else None for k, v in self.targets.items()},
            "rules_mode": self.space.rules_mode,
            "defuzz": getattr(getattr(self.base.controller, "system", None), "defuzz", None),
            "train_samples": self.train_base.n_samples,
            "validation_samples": self.validation_base.n_samples,
            "validation_size": int(self.validation_batch.initial_state.shape[0]),
            "objective": dataclasses.asdict(self.objective),
            "key": np.asarray(self.key_data).tolist(),
        }


def tree_digest(tree) -> str:
    """SHA-256 of a PyTree: its structure (static fields included) and every leaf's dtype,
    shape and bytes."""
    digest = hashlib.sha256()
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    # Static callables (a CustomPath's function) print with their address: drop it, so the
    # digest is the same in the process that resumes.
    digest.update(re.sub(r" at 0x[0-9a-fA-F]+", "", str(treedef)).encode("utf-8"))
    for leaf in leaves:
        a = np.asarray(leaf)
        digest.update(f"{a.dtype.str}{a.shape}".encode())
        digest.update(np.ascontiguousarray(a).tobytes())
    return digest.hexdigest()


def optimizer_digest(optimizer: optax.GradientTransformation, trainable) -> str:
    """A digest of what ``optimizer`` does: the updates of three steps on fixed probe
    gradients (rounded to 10 significant digits), so its kind, learning rate and other
    hyper-parameters are told apart without reading its closures."""
    leaves, treedef = jax.tree_util.tree_flatten(trainable)
    probes = [
        jax.tree_util.tree_unflatten(
            treedef,
            [np.full(np.shape(x), 0.1 * (k + 1) * (i + 1), np.asarray(x).dtype)
             for i, x in enumerate(leaves)],
        )
        for k in range(3)
    ]
    state = optimizer.init(trainable)
    digest = hashlib.sha256()
    params = trainable
    for grad in probes:
        updates, state = optimizer.update(grad, state, params)
        params = optax.apply_updates(params, updates)
        for u in jax.tree_util.tree_leaves(updates):
            digest.update(np.array2string(np.asarray(u, float), precision=9,
                                          floatmode="maxprec_equal").encode())
    return digest.hexdigest()


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _check_counts(**counts: tuple[Any, int, int]) -> None:
    """Each ``name=(value, minimum, maximum)`` an integer in range, else ``ValueError``."""
    for name, (value, lo, hi) in counts.items():
        if not _is_int(value) or not lo <= value <= hi:
            raise ValueError(f"{name} is {value!r}; expected an integer in {lo} ... {hi}")


def check_batch_memory(name: str, size: int, base: Scenario, spec: UncertaintySpec) -> None:
    """Refuse a batch whose realisations, run at once, need more than ``MAX_BATCH_BYTES`` of
    device memory by the Monte Carlo engine's estimate (``bytes_per_realisation``)."""
    from jaxauv.monte_carlo import bytes_per_realisation

    per = bytes_per_realisation(base, spec)
    if size * per > MAX_BATCH_BYTES:
        raise ValueError(
            f"{name} is {size}: its realisations run at once and need an estimated "
            f"{size * per / 2**30:.3g} GiB ({per:,} bytes each); expected at most "
            f"{MAX_BATCH_BYTES / 2**30:g} GiB, i.e. {name} <= {MAX_BATCH_BYTES // per:,}"
        )


def make_setup(
    scenario: Scenario,
    targets: str | Iterable[str],
    objective: Objective,
    key: jax.Array | int,
    *,
    uncertainty: UncertaintySpec | None = None,
    validation_uncertainty: UncertaintySpec | None = None,
    train_duration: float | None = None,
    validation_duration: float | None = None,
    validation_size: int = 256,
    defuzz: str | None = None,
    rules: str = "value",
) -> Setup:
    """Build the ``Setup`` shared by ``tune`` and the derivative-free tuner (arguments as
    ``tune``'s)."""
    _check_counts(validation_size=(validation_size, 1, MAX_N))
    # A Scenario built in Python has not been through a scenario file's checks.
    check_samples("the scenario's duration", scenario.duration, float(scenario.control_period))
    if _is_int(key) and not 0 <= key <= MAX_SEED:
        raise ValueError(f"key is {key!r}; expected a seed in 0 ... {MAX_SEED} (32 bits)")
    probe = ParameterSpace.of(scenario, rules)
    chosen = expand_targets(targets, probe)
    base = prepare_scenario(scenario, defuzz, dense_rules="rules" in chosen)
    space = ParameterSpace.of(base, rules)
    mask = select_mask(space, targets)
    train_spec = uncertainty if uncertainty is not None else default_uncertainty(base)
    validation_spec = validation_uncertainty if validation_uncertainty is not None else train_spec
    key_data = np.asarray(jax.random.key_data(as_key(key)))
    validation_base = with_duration(base, validation_duration)
    check_batch_memory("validation_size", validation_size, validation_base, validation_spec)
    validation_batch, _ = sample_scenarios(
        validation_base, validation_spec, stream_key(key, VALIDATION_STREAM), validation_size
    )
    return Setup(
        base=base,
        train_base=with_duration(base, train_duration),
        validation_base=validation_base,
        train_spec=train_spec,
        validation_spec=validation_spec,
        space=space,
        mask=mask,
        targets=chosen,
        key_data=key_data,
        validation_batch=validation_batch,
        objective=objective,
    )


def validate(setup: Setup, trainable, frozen) -> dict[str, np.ndarray]:
    """Per-member validation results (``VALIDATION_FIELDS``, arrays (N,)) and the batch loss."""
    loss, info = batch_losses(trainable, frozen, setup.mask, setup.space,
                              setup.validation_batch, setup.objective)
    out = {k: np.asarray(info[k]) for k in VALIDATION_FIELDS}
    out["batch_loss"] = np.asarray(loss)
    return out


def penalty_part(losses, bad, objective: Objective | None = None) -> float:
    """The part of the batch loss ``Σ wᵢ ℓᵢ`` that the diverged members (``bad``) contribute:
    their divergence penalty, with the objective's weights (the mean's, or with its CVaR)."""
    losses = np.asarray(losses, dtype=float)
    objective = objective if objective is not None else Objective()
    w = np.asarray(objective.weights(jnp.asarray(losses)))
    return float(np.sum(np.where(np.asarray(bad), w * losses, 0.0)))


def validation_row(results: Mapping[str, np.ndarray], objective: Objective | None = None) -> dict:
    """The log's validation columns: loss and its divergence-penalty part, mean MSE and MAE of
    the runs that stayed valid, and the failure rate."""
    ok = ~results["bad"]
    mean = lambda x: float(np.mean(x[ok])) if ok.any() else math.nan  # noqa: E731
    return {
        "val_loss": float(results["batch_loss"]),
        "val_penalty": penalty_part(results["loss"], results["bad"], objective),
        "val_mse": mean(results["mse"]),
        "val_mae": mean(results["mae"]),
        "val_failure_rate": float(np.mean(results["bad"])),
    }
