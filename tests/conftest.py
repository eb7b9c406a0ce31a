"""Shared test helpers: float64 everywhere and a PyTree allclose."""

import jax
import numpy as np

# The paper's numbers and the finite-difference checks need double precision.
jax.config.update("jax_enable_x64", True)


def tree_allclose(a, b, rtol: float = 1e-7, atol: float = 0.0) -> bool:
    """True when ``a`` and ``b`` have the same tree structure and all leaves are close."""
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    if tree_a != tree_b:
        return False
    return all(
        np.shape(x) == np.shape(y) and np.allclose(x, y, rtol=rtol, atol=atol)
        for x, y in zip(leaves_a, leaves_b, strict=True)
    )
