"""The axis layout every part of the fuzzy engine shares.

Internally every array puts its fuzzy axes (output, set, rule) first and the query axes (the
shape of e and ec: a point, a channel, a batch) after them, so the work is elementwise over
contiguous query axes; the public functions move the fuzzy axes last. A parameter's own axes
come first too; any axes it has beyond them line up with the query's trailing axes (a batch
laid out last, see ``jaxauv.closed_loop``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def lead(param: jax.Array, own: int, query_ndim: int) -> jax.Array:
    """``param`` reshaped to broadcast against (param's first ``own`` axes, *query)."""
    param = jnp.asarray(param)
    extra = param.ndim - own
    pad = max(query_ndim - extra, 0)
    return param.reshape(param.shape[:own] + (1,) * pad + param.shape[own:])


def contract(weights: jax.Array, values: jax.Array, axes: int) -> jax.Array:
    """sum over the first ``axes`` axes of weights * values; ``weights`` has those axes only
    (a matrix-vector product) or those plus lanes lining up with ``values``' trailing ones."""
    if all(d == 1 for d in weights.shape[axes:]):  # shared weights: a lane axis of size 1
        return jnp.tensordot(weights.reshape(weights.shape[:axes]), values, axes=axes)
    w = lead(weights, axes, values.ndim - axes)
    return jnp.sum(w * values, axis=tuple(range(axes)))
