"""Path-following metrics: MSE and MAE of the path-following error.

The paper names them without defining them over a 3D error; the definitions here are
reconstructed (see docs/model.md, 'Discretisation in time').
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxauv._lanes import sum_leading


def safe_norm(x: jax.Array, axis: int = -1) -> jax.Array:
    """Euclidean norm whose gradient at 0 is 0 rather than NaN (double-where). Over axis 0
    (a vector laid out before batch lanes, as inside the loop) the squares are summed as adds
    of rows, which XLA:CPU vectorises over the lanes."""
    sq = sum_leading(x * x) if axis == 0 else jnp.sum(x * x, axis=axis)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def mse(trajectory) -> jax.Array:
    """Mean over samples of xe² + ye² + ze² [m²]; NaN for a diverged run. Batched: (B,)."""
    value = jnp.mean(jnp.sum(trajectory.error**2, axis=-1), axis=-1)
    return jnp.where(trajectory.status.diverged, jnp.nan, value)


def mae(trajectory) -> jax.Array:
    """Mean over samples of ‖ε‖ [m]; NaN for a diverged run. Batched: (B,)."""
    value = jnp.mean(safe_norm(trajectory.error), axis=-1)
    return jnp.where(trajectory.status.diverged, jnp.nan, value)
