"""Helpers for arrays laid out with their own axes first and any batch lanes last.

Both keep a gradient's reverse pass on XLA's CPU backend as elementwise as the forward one:
the transposes of n slices ``x[i]`` pad each row back to x's full shape and add the n
results, and the reductions over a leading axis that other transposes bring are slow there.
In forward code slices fuse better than a split, so ``rows`` is for tangents that a
gradient transposes many times over.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def rows(x: jax.Array) -> list[jax.Array]:
    """``[x[0], x[1], ...]`` by one ``lax.split``, whose transpose is one concatenate."""
    return [r.reshape(r.shape[1:]) for r in jax.lax.split(x, [1] * x.shape[0], axis=0)]


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def sum_leading(x: jax.Array, axis: int = 0) -> jax.Array:
    """Sum over one of x's own (leading, non-lane) axes written as adds of its slices: an
    elementwise loop over the remaining axes, which XLA's CPU backend vectorises, where its
    reduction kernels over a leading axis are far slower (and moving the axis to the front
    first would copy x). The tangent is a plain ``jnp.sum``, whose transpose (what a
    gradient runs) is a broadcast."""
    index = (slice(None),) * axis
    return functools.reduce(jnp.add, [x[(*index, i)] for i in range(x.shape[axis])])


@sum_leading.defjvp
def _sum_leading_jvp(axis, primals, tangents):
    (x,), (dx,) = primals, tangents
    return sum_leading(x, axis), jnp.sum(dx, axis=axis)
