"""Mamdani inference: rule activations, output set strengths and the aggregated output set.

A t-norm (min or product) of the two clipped inputs' grades gives each rule's activation;
implication is min, so output set j of an output is cut at its strength W_j, the max over
rules of activation * rule weight; aggregation is max over the cut sets.
"""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv.fuzzy._layout import lead
from jaxauv.fuzzy._rules import set_terms, t_norm
from jaxauv.fuzzy._sets import grades, input_grades
from jaxauv.fuzzy._system import FuzzySystem


def activations(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """(n, n, *query) rule activations [e-set, ec-set]."""
    mu_e, mu_ec = input_grades(system, e, ec)
    return t_norm(system.tnorm, mu_e[:, None], mu_ec[None, :])


def firing_strengths(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """Rule activations: t-norm of the clipped inputs' grades.

    Args:
        system: the fuzzy system.
        e, ec: broadcastable arrays of the error and its change (clipped to their universes
            before fuzzification, a chosen setting).

    Returns:
        (..., n, n) activations, indexed [e-set, ec-set].
    """
    return jnp.moveaxis(activations(system, e, ec), (0, 1), (-2, -1))


def set_strengths(
    system: FuzzySystem, e: jax.Array, ec: jax.Array, whole: bool = False
) -> jax.Array:
    """W[o, j] = max_ab activation_ab * rules[o, a, b, j]: (3, n, *query).

    With a static ``rule_support`` each output set's max runs over the rules that name it
    (49 products per output for the paper's 7x7 table, not 343). ``whole`` picks how its
    derivative is formed (see ``supported_strengths``); the values are the same."""
    rules = system.rules
    if system.rule_support is None:
        act = activations(system, e, ec)
        weighted = act[None, :, :, None] * lead(rules, 4, act.ndim - 2)
        return jnp.max(weighted, axis=(1, 2))
    mu_e, mu_ec = input_grades(system, e, ec)
    return supported_strengths(system.rule_support, system.tnorm, whole, mu_e, mu_ec, rules)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2))
def supported_strengths(
    rule_support: tuple, tnorm: str, whole: bool, mu_e: jax.Array, mu_ec: jax.Array,
    rules: jax.Array,
):
    """W with a static rule table, unrolled from the input grades (n, *query): a max over each
    set's own rules of t-norm(mu_e[a], mu_ec[b]) * weight. Each activation is formed where it
    is used, so XLA fuses the t-norms into the maxima: a (n, n, *query) activation array, were
    it formed, would be written and read back each sample, and XLA recomputes the grades for
    each of its elements (n times each) rather than store them. Differentiated by the rule in
    ``jaxauv.fuzzy._derivatives``: term by term, fused into the same kernels (forward mode
    through a constant system), or with ``whole`` as a few whole-array operations, which
    compile to few kernels in a gradient with respect to the system's leaves."""
    table = np.asarray(rule_support)
    zero = jnp.zeros_like(t_norm(tnorm, mu_e[0], mu_ec[0]) * rules[0, 0, 0, 0])
    by_set = set_terms(table, tnorm, mu_e, mu_ec, rules)
    outputs = []
    for _ in range(3):  # one output's n sets at a time
        sets = [
            functools.reduce(jnp.maximum, terms) if terms else zero
            for *_, terms in itertools.islice(by_set, table.shape[-1])
        ]
        outputs.append(jnp.stack(sets))
    return jnp.stack(outputs)


def output_set_strengths(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """Activation of each output set: W_j = max over rules of (activation * rule weight).

    Returns:
        (..., 3, n): per output (dkp, dki, dkd), per output set. With one-hot rules this is
        the usual max over the rules whose consequent is set j.
    """
    strengths = set_strengths(system, e, ec)
    return jnp.moveaxis(strengths, (0, 1), (-2, -1))


def aggregate(
    system: FuzzySystem, strengths: jax.Array, y: jax.Array, whole: bool = False
) -> jax.Array:
    """max_j min(W_j, mu_j(y)): strengths (3, n, *query), y (3, m, *lanes) -> (3, m, *query).
    ``whole`` as for ``set_strengths``."""
    widths = system.output_widths
    mu = jnp.stack([
        grades(system.family, system.output_centres[o], None if widths is None else widths[o],
               y[o])
        for o in range(3)
    ])  # (3, n, m, *lanes)
    return clipped_max(whole, strengths, mu)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def clipped_max(whole: bool, strengths: jax.Array, mu: jax.Array) -> jax.Array:
    """max_j min(W_j, mu_j(y)) of strengths (3, n, *query) and set grades mu (3, n, m, *lanes):
    (3, m, *query), reduced one set at a time, so no (3, n, m, *query) array is formed (n is
    static, small). Differentiated by the rule in ``jaxauv.fuzzy._derivatives``: with
    ``whole`` over all sets at once, otherwise as autodiff of this chain of maxima."""
    query_ndim = strengths.ndim - 2
    out = []
    for o in range(3):
        clipped = (
            jnp.minimum(strengths[o, j][None], lead(mu[o, j], 1, query_ndim))
            for j in range(mu.shape[1])
        )
        out.append(functools.reduce(jnp.maximum, clipped))
    return jnp.stack(out)


def aggregated_output(system: FuzzySystem, e: jax.Array, ec: jax.Array, y: jax.Array) -> jax.Array:
    """The aggregated output sets mu(y) = max_j min(W_j, mu_j(y)) sampled at ``y``.

    Args:
        system: the fuzzy system.
        e, ec: broadcastable inputs, shape (...).
        y: (3, m) sample points per output (dkp, dki, dkd).

    Returns:
        (..., 3, m) aggregated membership.
    """
    strengths = set_strengths(system, e, ec)
    mu = aggregate(system, strengths, jnp.asarray(y, dtype=float))
    return jnp.moveaxis(mu, (0, 1), (-2, -1))
