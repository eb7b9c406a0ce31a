"""The gain scheduler: the error and its change to gain increments, by inference then the
system's defuzzifier."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxauv.fuzzy._defuzzify import centre_of_sets, discrete_centroid, exact_centroid
from jaxauv.fuzzy._inference import activations, set_strengths
from jaxauv.fuzzy._system import FuzzySystem


def evaluate(system: FuzzySystem, e: jax.Array, ec: jax.Array, whole: bool = False) -> jax.Array:
    """The increments (3, *query) of inputs e, ec of one shape, by ``system.defuzz``;
    ``whole`` forms the set strengths' and the aggregated set's derivatives as whole arrays
    (for a derivative with respect to the system's leaves; the values are the same)."""
    if system.defuzz == "centre_of_sets":
        return centre_of_sets(system, activations(system, e, ec))
    strengths = set_strengths(system, e, ec, whole)
    if system.defuzz == "exact":
        return exact_centroid(system, strengths, whole)
    return discrete_centroid(system, strengths, whole)


@jax.custom_jvp
def scheduled(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """``evaluate``, differentiated by the input-slope rule in ``jaxauv.fuzzy._derivatives``."""
    return evaluate(system, e, ec)


def increments(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """:func:`infer` with the output axis first: (3, ...) for inputs of shape (...)."""
    e, ec = jnp.broadcast_arrays(jnp.asarray(e, dtype=float), jnp.asarray(ec, dtype=float))
    return scheduled(system, e, ec)


def infer(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """Gain increments (dkp, dki, dkd) for the error ``e`` and its change ``ec``.

    Args:
        system: the fuzzy system; ``system.defuzz`` picks the defuzzifier:

            - ``"centroid"``: discrete centroid sum(mu(y_k) y_k) / sum(mu(y_k)) over
              ``system.resolution`` evenly spaced points of each output universe (101 is
              MATLAB's default and reproduces the paper's Table 5).
            - ``"exact"``: the continuous centroid ∫y mu dy / ∫mu dy of the aggregated set.
              Analytic for the triangular family (piecewise-linear integration, no sample
              grid, cheap: the high-throughput mode); for the Gaussian family a composite
              Simpson rule on ``GAUSSIAN_EXACT_POINTS`` (2001) points of the universe, which
              is accurate to about 4e-7 of the universe's width (it is O(h^2) at the kinks
              that min and max put in the aggregated set), not exact.
            - ``"centre_of_sets"``: a smooth surrogate for gradients,
              sum_ab a_ab v_ab / sum_ab a_ab, with a_ab the rule activations and
              v_ab = sum_j rules[o, a, b, j] centroid_j / sum_j rules[o, a, b, j], where
              centroid_j is output set j's own centroid within its universe (for a
              symmetric interior triangle, its centre; for the paper's end half-triangles,
              a third of the way in). Not the Mamdani centroid, so it does not reproduce
              Table 5. Smooth almost everywhere with triangles, everywhere with Gaussian
              sets and the product t-norm.

            Where no set is active (possible far out with Gaussians and the product t-norm)
            the output is the universe's midpoint, with finite gradients.
        e, ec: broadcastable arrays, shape (...); clipped to the input universes.

    Returns:
        (..., 3) increments (dkp, dki, dkd).
    """
    return jnp.moveaxis(increments(system, e, ec), 0, -1)
