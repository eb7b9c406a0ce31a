"""Membership sets: the triangular and Gaussian families, and the paper's partitions.

A variable's ``n`` sets are given by their centres (ascending) and, for the Gaussian family,
their widths. The paper's partitions (its 5- and 7-valued TMF and its 7-valued GMF) place the
centres evenly over the universe, ends included, and give Gaussian sets the width at which
neighbours cross at grade 0.5, as neighbouring triangles do.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv.fuzzy._layout import lead
from jaxauv.fuzzy._system import FAMILIES, FuzzySystem, check_choice, check_system

LABELS_7 = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
"""The seven sets' names, in ascending order of their centres."""
LABELS_5 = ("NB", "NS", "ZE", "PS", "PB")
"""The five sets' names, in ascending order of their centres."""


def grades(family: str, centres: jax.Array, widths: jax.Array | None, x: jax.Array) -> jax.Array:
    """(n, *x.shape) grades of ``x`` in the sets of ``centres`` (n, *lanes)."""
    x = jnp.asarray(x)
    c = lead(centres, 1, x.ndim)
    if family == "gaussian":
        if widths is None:
            raise ValueError("membership: the gaussian family needs widths; got None")
        return jnp.exp(-0.5 * jnp.square((x - c) / lead(widths, 1, x.ndim)))
    n = c.shape[0]
    # Padding by one unit keeps the end sets' (unused) ramps finite, so their gradients are too.
    prev = jnp.concatenate([c[:1] - 1.0, c[:-1]], axis=0)
    nxt = jnp.concatenate([c[1:], c[-1:] + 1.0], axis=0)
    rising = jnp.clip((x - prev) / (c - prev), 0.0, 1.0)
    falling = jnp.clip((nxt - x) / (nxt - c), 0.0, 1.0)
    index = np.arange(n).reshape((n,) + (1,) * (rising.ndim - 1))
    rising = jnp.where(index == 0, 1.0, rising)
    falling = jnp.where(index == n - 1, 1.0, falling)
    return jnp.minimum(rising, falling)


def membership(
    family: str, centres: jax.Array, widths: jax.Array | None, x: jax.Array
) -> jax.Array:
    """Membership grades of ``x`` in ``n`` fuzzy sets.

    Args:
        family: ``"triangular"`` or ``"gaussian"``.
        centres: (..., n) set centres, ascending; leading axes broadcast with ``x``'s.
        widths: (..., n) Gaussian sigmas; ignored (may be ``None``) for triangles.
        x: (...,) points, in the variable's units.

    Returns:
        (..., n) grades in [0, 1]. Triangles peak at c_j with feet at c_{j-1} and c_{j+1};
        the first set is 1 for x <= c_0 and the last is 1 for x >= c_{n-1} (shoulders, which
        for centres spanning the universe and clipped inputs are the paper's half triangles).
    """
    check_choice("family", family, FAMILIES)
    centres = jnp.moveaxis(jnp.asarray(centres), -1, 0)
    widths = None if widths is None else jnp.moveaxis(jnp.asarray(widths), -1, 0)
    return jnp.moveaxis(grades(family, centres, widths, x), 0, -1)


def _widths(widths: jax.Array | None, row: int) -> jax.Array | None:
    return None if widths is None else widths[row]


def input_grades(system: FuzzySystem, e: jax.Array, ec: jax.Array):
    """(n, *query) grades of the clipped inputs e and ec in their sets."""
    check_system(system)
    e, ec = jnp.broadcast_arrays(jnp.asarray(e, dtype=float), jnp.asarray(ec, dtype=float))
    universe = system.input_universe
    e = jnp.clip(e, universe[0, 0], universe[0, 1])
    ec = jnp.clip(ec, universe[1, 0], universe[1, 1])
    mu_e = grades(system.family, system.input_centres[0], _widths(system.input_widths, 0), e)
    mu_ec = grades(system.family, system.input_centres[1], _widths(system.input_widths, 1), ec)
    return mu_e, mu_ec


def even_centres(universe: np.ndarray, n: int) -> np.ndarray:
    """(rows, n) centres evenly spaced from each row's lower to its upper end, ends included.

    ``universe`` is (rows, 2), columns (lo, hi)."""
    fractions = np.linspace(0.0, 1.0, n)
    lo, hi = universe[:, :1], universe[:, 1:]
    return lo + (hi - lo) * fractions


def crossing_widths(universe: np.ndarray, n: int) -> np.ndarray:
    """(rows, n) Gaussian sigmas for :func:`even_centres`: spacing / (2 sqrt(2 ln 2)), so
    neighbouring sets cross at grade 0.5."""
    spacing = (universe[:, 1:] - universe[:, :1]) / (n - 1)
    return np.broadcast_to(spacing / (2 * math.sqrt(2 * math.log(2))), (len(universe), n))
