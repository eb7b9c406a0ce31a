"""The tuning objective over a batch of realisations, and its gradient.

A member's loss is a weighted sum of its run statistics (``jaxauv.RunSummary``: MSE [m²],
MAE [m], control effort = mean ‖τ‖²) accumulated inside the loop; a member that diverged
counts as the constant ``divergence_penalty`` (plus, optionally, a pitch-excursion barrier
that does have a gradient). The batch loss is the mean over members, optionally blended with
a CVaR: the mean of the worst ⌈α·B⌉ member losses.

Why per-member gradients: a diverged run is frozen at its last valid state by ``jnp.where``
inside the loop, but where its state overflowed the backward pass still multiplies a zero
cotangent by non-finite partial derivatives of the step that failed, and 0·∞ = NaN: masking
the loss is not enough. Each member's gradient is computed (``vmap`` of ``value_and_grad``)
and replaced by zero with ``jnp.where`` (not multiplied by zero) where it is not finite, and
only then averaged. The batch gradient is Σᵢ wᵢ ∇ℓᵢ with wᵢ the (sub)gradient weights of the
mean and the CVaR.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp

from jaxauv import observe, rollout, summary_of
from jaxauv.scenario import Scenario
from optimize.targets import combine, tuned_leaves, with_values


@dataclasses.dataclass(frozen=True)
class Objective:
    """What tuning minimises (hashable: a static argument of the compiled programs).

    Args:
        mse: weight of a member's MSE [1/m²].
        mae: weight of its MAE [1/m].
        control_effort: weight of its mean ‖τ‖² = τ_u² + τ_q² + τ_r², a surge force [N] and
            two moments [N m] summed, so the weight is in 1/(N² + (N m)²); ‖τ‖ is ~10³, so
            weights around 1e-7 make it comparable to the MSE.
        cvar_fraction: α in (0, 1]: also average the worst ⌈α·B⌉ member losses; ``None``: off.
        cvar_weight: with ``cvar_fraction``, loss = (1 − w)·mean + w·CVaR.
        divergence_penalty: the loss of a diverged member (in the units of the loss); it
            should exceed any converged member's loss.
        pitch_barrier: weight [1/rad²] of the mean over samples of max(0, |θ| − θ_safe)²,
            added to every member's loss, diverged ones included. A diverged member's
            penalty is a constant and gives no gradient; this term does: most divergences
            are the pitch passing the scenario's ``theta_limit`` (1.5 rad by default), and a run
            that comes near it, or went past it (its state is frozen just inside), is pushed
            back by the gradient of its excursion. 0 (default) turns it off.
        pitch_safe: θ_safe [rad], where the barrier starts.
    """

    mse: float = 1.0
    mae: float = 0.0
    control_effort: float = 0.0
    cvar_fraction: float | None = None
    cvar_weight: float = 0.5
    divergence_penalty: float = 100.0
    pitch_barrier: float = 0.0
    pitch_safe: float = 0.8

    def __post_init__(self) -> None:
        for name in ("mse", "mae", "control_effort", "divergence_penalty", "cvar_weight",
                     "pitch_barrier", "pitch_safe"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Objective.{name} is {value!r}; expected a finite number >= 0")
        if self.mse == self.mae == self.control_effort == 0:
            raise ValueError("Objective weighs nothing: mse, mae and control_effort are all 0")
        if self.cvar_fraction is not None and not 0 < self.cvar_fraction <= 1:
            raise ValueError(f"Objective.cvar_fraction is {self.cvar_fraction!r}; "
                             "expected a fraction in (0, 1] or None")
        if not self.cvar_weight <= 1:
            raise ValueError(f"Objective.cvar_weight is {self.cvar_weight!r}; expected <= 1")

    def member_loss(self, summary, pitch_excursion=0.0) -> tuple[jax.Array, jax.Array]:
        """(loss, bad) of one run's ``RunSummary`` (and mean squared pitch excursion [rad²]):
        the penalty where it diverged, plus the pitch barrier."""
        bad = summary.status.diverged
        stats = (summary.mse, summary.mae, summary.control_effort)
        # Inner where: the statistics are NaN for a diverged run, and jnp.where's gradient
        # with respect to a NaN branch it did not pick is still NaN times zero.
        safe = [jnp.where(bad, 0.0, x) for x in stats]
        loss = self.mse * safe[0] + self.mae * safe[1] + self.control_effort * safe[2]
        bad = bad | ~jnp.isfinite(loss)
        loss = jnp.where(bad, self.divergence_penalty, loss)
        if self.pitch_barrier:
            loss = loss + self.pitch_barrier * pitch_excursion
        return loss, bad

    def weights(self, losses: jax.Array) -> jax.Array:
        """Weights wᵢ (summing to 1) with batch loss = Σ wᵢ ℓᵢ; also the gradient's weights."""
        n = losses.shape[0]
        mean = jnp.full(n, 1.0 / n, losses.dtype)
        if self.cvar_fraction is None:
            return mean
        k = max(1, math.ceil(self.cvar_fraction * n))
        # The worst k members; ties broken by index, so the weights are deterministic.
        _, worst = jax.lax.top_k(losses, k)
        cvar = jnp.zeros(n, losses.dtype).at[worst].set(1.0 / k)
        return (1.0 - self.cvar_weight) * mean + self.cvar_weight * cvar

    def aggregate(self, losses: jax.Array) -> jax.Array:
        """The batch loss of member losses (B,)."""
        return jnp.sum(jax.lax.stop_gradient(self.weights(losses)) * losses)


# --------------------------------------------------------------------------------------------
# One member's run


def truncated_rollout(scenario: Scenario, segment: int, checkpoint: bool = True,
                      observer=None):
    """The closed loop with the gradient cut every ``segment`` samples (truncated BPTT).

    ``jaxauv.rollout``/``jaxauv.observe`` with ``truncate=segment``: between segments the
    vehicle state, path parameter and controller memory pass through ``lax.stop_gradient``,
    so a sample's error is differentiated back to the start of its segment only. The in-loop
    statistics are summed over the whole run as usual; ``segment`` must divide the run's
    sample count.

    Returns the final ``LoopCarry`` (``jaxauv.summary_of`` turns it into the ``RunSummary``),
    and with an ``observer`` (as ``jaxauv.observe``'s) also its final state.
    """
    if observer is None:
        carry, _ = rollout(scenario, record=False, checkpoint=checkpoint, truncate=segment)
        return carry
    return observe(scenario, observer, checkpoint=checkpoint, truncate=segment)


@dataclasses.dataclass(frozen=True)
class PitchExcursion:
    """Observer (``jaxauv.observe``) of Σₖ max(0, |θₖ| − ``safe``)² [rad²]."""

    safe: float

    def init(self, scenario: Scenario) -> jax.Array:
        return jnp.zeros((), jnp.result_type(float))

    def update(self, total, k, record, carry) -> jax.Array:
        excess = jnp.maximum(jnp.abs(record.state[3]) - self.safe, 0.0)
        return total + excess * excess


def run_summary(scenario: Scenario, checkpoint: bool = True, segment: int | None = None,
                pitch_safe: float | None = None):
    """``RunSummary`` of one run, statistics only (checkpointed; optionally truncated).

    With ``pitch_safe``, returns ``(summary, mean over samples of max(0, |θ| − pitch_safe)²)``.
    """
    if pitch_safe is None:
        if segment is None:
            carry, _ = rollout(scenario, record=False, checkpoint=checkpoint)
        else:
            carry = truncated_rollout(scenario, segment, checkpoint)
        return summary_of(scenario, carry)
    if segment is None:
        carry, total = observe(scenario, PitchExcursion(pitch_safe), checkpoint=checkpoint)
    else:
        carry, total = truncated_rollout(scenario, segment, checkpoint,
                                         PitchExcursion(pitch_safe))
    return summary_of(scenario, carry), total / scenario.n_samples


def _member(values, scenario, objective, checkpoint, segment):
    """(loss, aux) of one realisation with the tunable leaves set to ``values``."""
    tuned = with_values(scenario, values)
    if objective.pitch_barrier:
        summary, excursion = run_summary(tuned, checkpoint, segment, objective.pitch_safe)
    else:
        summary, excursion = run_summary(tuned, checkpoint, segment), 0.0
    loss, bad = objective.member_loss(summary, excursion)
    return loss, (bad, summary.mse, summary.mae, summary.control_effort)


# --------------------------------------------------------------------------------------------
# Batch loss and gradient


def loss_and_grad(trainable, frozen, mask, space, batch, objective: Objective,
                  checkpoint: bool = True, segment: int | None = None,
                  leaves: tuple[str, ...] | None = None):
    """Batch loss and its gradient with respect to ``trainable``.

    Args:
        trainable, frozen, mask: raw parameters split by ``optimize.targets.partition``.
        space: the ``ParameterSpace`` they encode.
        batch: a batched ``Scenario`` (leading axis B), e.g. ``jaxauv.sample_scenarios``.
        objective: the ``Objective``.
        checkpoint: rematerialise each sample in the backward pass.
        segment: cut the gradient every ``segment`` samples (``truncated_rollout``).
        leaves: the leaves to differentiate (static: one compiled program per choice);
            default those ``mask`` tunes. Entries the mask freezes get zero gradient either
            way, so a superset (e.g. every leaf) gives the same gradient and lets one program
            serve several masks; a subset keeps the backward pass, and its compile, small.

    Returns:
        ``(loss, grad, info)``: the batch loss (finite), the gradient (a dict like
        ``trainable``; zero at frozen entries; a member with a non-finite gradient
        contributes nothing) and ``info`` with per-member ``loss``, ``bad`` (diverged),
        ``mse``, ``mae``, ``control_effort`` and ``dropped`` (gradient not used), each (B,).
    """
    if leaves is None:
        leaves = tuned_leaves(mask)
    leaves = tuple(n for n in space.names if n in leaves)
    # One call signature, so that every caller hits the same compiled program (jit's cache
    # tells a static argument passed by keyword from one passed by position).
    return _loss_and_grad(trainable, frozen, mask, space, batch, objective, checkpoint, segment,
                          leaves)


def _member_of(differentiated, fixed, scenario, **kwargs):
    return _member({**fixed, **differentiated}, scenario, **kwargs)


@functools.partial(jax.jit, static_argnums=(5, 6, 7, 8))
def _loss_and_grad(trainable, frozen, mask, space, batch, objective, checkpoint, segment,
                   leaves):
    # Decode once, then differentiate each member with respect to the decoded values and
    # pull the weighted sum back through the decoding: the same gradient as differentiating
    # through the decoding per member, for one decoding's cost.
    values, pullback = jax.vjp(
        lambda t: space.decode(combine(t, frozen, mask), mask), trainable
    )
    differentiated = {n: values[n] for n in leaves}
    fixed = {n: v for n, v in values.items() if n not in leaves}
    member = functools.partial(_member_of, objective=objective, checkpoint=checkpoint,
                               segment=segment)
    (losses, (bad, mse, mae, effort)), grads = jax.vmap(
        jax.value_and_grad(member, has_aux=True), in_axes=(None, None, 0)
    )(differentiated, fixed, batch)
    usable = jnp.isfinite(losses) & jnp.stack(
        [jnp.all(jnp.isfinite(g), axis=tuple(range(1, g.ndim))) for g in grads.values()]
    ).all(axis=0)
    # A member whose loss is not finite counts as the penalty; one whose gradient is not
    # finite (a run that overflowed) contributes its loss but no gradient.
    bad = bad | ~jnp.isfinite(losses)
    losses = jnp.where(jnp.isfinite(losses), losses, objective.divergence_penalty)
    w = objective.weights(losses)
    weighted = {
        n: jnp.tensordot(w, jnp.where(usable.reshape((-1,) + (1,) * (g.ndim - 1)), g, 0.0),
                         axes=1)
        for n, g in grads.items()
    }
    weighted |= {n: jnp.zeros_like(v) for n, v in fixed.items()}
    (grad,) = pullback(weighted)
    info = {"loss": losses, "bad": bad, "mse": mse, "mae": mae, "control_effort": effort,
            "dropped": ~usable}
    return jnp.sum(w * losses), grad, info


def _batch_losses(trainable, frozen, mask, space, batch, objective: Objective):
    values = space.decode(combine(trainable, frozen, mask), mask)
    member = functools.partial(_member, objective=objective, checkpoint=False, segment=None)
    losses, (bad, mse, mae, effort) = jax.vmap(member, in_axes=(None, 0))(values, batch)
    bad = bad | ~jnp.isfinite(losses)
    losses = jnp.where(jnp.isfinite(losses), losses, objective.divergence_penalty)
    info = {"loss": losses, "bad": bad, "mse": mse, "mae": mae, "control_effort": effort}
    return objective.aggregate(losses), info


_batch_losses_jit = jax.jit(_batch_losses, static_argnums=5)


def batch_losses(trainable, frozen, mask, space, batch, objective: Objective):
    """Forward only: the batch loss and per-member ``info`` (see ``loss_and_grad``).

    For validation and the derivative-free tuner: nothing is differentiated, so nothing is
    checkpointed.
    """
    return _batch_losses_jit(trainable, frozen, mask, space, batch, objective)


def population_losses(population, frozen, mask, space, batch, objective: Objective):
    """Forward only, for P candidates (leading axis of every ``population`` leaf) on one batch:
    batch losses (P,), per-member losses (P, B) and ``bad`` flags (P, B)."""
    return _population_losses(population, frozen, mask, space, batch, objective)


@functools.partial(jax.jit, static_argnums=5)
def _population_losses(population, frozen, mask, space, batch, objective):
    def one(trainable):
        loss, info = _batch_losses(trainable, frozen, mask, space, batch, objective)
        return loss, info["loss"], info["bad"]

    return jax.vmap(one)(population)
