"""Shared test helpers: float64 everywhere, the number of worker processes and a PyTree
allclose."""

import os

import jax
import numpy as np
import pytest

# The paper's numbers and the finite-difference checks need double precision.
jax.config.update("jax_enable_x64", True)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject.toml's addopts): one worker process per core this process may
    run on, at most four, since each worker is a JAX process holding its own compiled
    programs in memory. A file's tests stay on one worker (``--dist loadfile``), so they
    share what it has compiled. ``-n 0`` runs every test in this process."""
    if hasattr(os, "sched_getaffinity"):
        cores = len(os.sched_getaffinity(0))
    else:
        cores = os.cpu_count() or 1
    return max(1, min(cores, 4))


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
