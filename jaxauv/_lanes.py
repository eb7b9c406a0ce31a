"""Helpers for arrays laid out with their own axes first and any batch lanes last.

Both keep a gradient's reverse pass on XLA's CPU backend as elementwise as the forward one:
the transposes of n slices ``x[i]`` pad each row back to x's full shape and add the n
results, and the reductions over a leading axis that other transposes bring are slow there.
In forward code slices fuse better than a split, so ``rows`` is for arrays a gradient
transposes many times over (tangents, small shared parameters).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def rows(x: jax.Array) -> list[jax.Array]:
    """``[x[0], x[1], ...]`` by one ``lax.split``, whose transpose is one concatenate."""
    return [r.reshape(r.shape[1:]) for r in jax.lax.split(x, [1] * x.shape[0], axis=0)]


@jax.custom_jvp
def sum_leading(x: jax.Array) -> jax.Array:
    """Sum over axis 0 written as adds of its rows: an elementwise loop over the remaining
    (lane) axes, which XLA's CPU backend vectorises, where its reduction kernels over a
    leading axis are far slower. The tangent is a plain ``jnp.sum``, whose transpose (what
    a gradient runs) is a broadcast."""
    return functools.reduce(jnp.add, [x[i] for i in range(x.shape[0])])


@sum_leading.defjvp
def _sum_leading_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return sum_leading(x), jnp.sum(dx, axis=0)

