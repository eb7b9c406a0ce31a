"""Helpers for arrays laid out with their own axes first and any batch lanes last."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def sum_leading(x: jax.Array) -> jax.Array:
    """Sum over axis 0 written as adds of its rows: an elementwise loop over the remaining
    (lane) axes, which XLA's CPU backend vectorises, where its reduction kernels over a
    leading axis are far slower."""
    return functools.reduce(jnp.add, [x[i] for i in range(x.shape[0])])
