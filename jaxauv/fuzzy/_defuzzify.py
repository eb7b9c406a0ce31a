"""Defuzzifiers: the aggregated output set, or the rule activations, to crisp increments.

- ``"centroid"``: the discrete centroid of the aggregated set over ``resolution`` evenly spaced
  points of each output universe (MATLAB's, and the paper's).
- ``"exact"``: the continuous centroid ∫y mu dy / ∫mu dy; in closed form for triangular sets
  (the aggregated set is piecewise linear), by Simpson's rule for Gaussian sets.
- ``"centre_of_sets"``: the activation-weighted mean of the rules' consequents, each the
  centroid of its output sets within the universe; a smooth surrogate, not the Mamdani centroid.

Where no set is active each returns the output universe's midpoint, with finite gradients.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr

from jaxauv._lanes import sum_leading
from jaxauv.fuzzy._inference import aggregate
from jaxauv.fuzzy._layout import contract, lead
from jaxauv.fuzzy._system import FuzzySystem

GAUSSIAN_EXACT_POINTS = 2001
"""Points of the composite Simpson rule behind the Gaussian family's ``"exact"`` centroid (odd,
so the rule applies; 2000 panels make the quadrature error small next to the kinks that min
and max put in the aggregated set)."""


def safe_ratio(num: jax.Array, den: jax.Array, fallback: jax.Array) -> jax.Array:
    """num / den, or ``fallback`` where den == 0, with finite gradients (double where)."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), fallback)


def midpoint(system: FuzzySystem, query_ndim: int) -> jax.Array:
    """(3, *query) midpoint of each output universe: every defuzzifier's value where no set
    is active."""
    universe = system.output_universe
    return lead(0.5 * (universe[:, 0] + universe[:, 1]), 1, query_ndim)


def _grid(system: FuzzySystem, m: int) -> jax.Array:
    """(3, m, *lanes) evenly spaced points spanning each output universe, ends included."""
    universe = system.output_universe
    lo, hi = universe[:, 0], universe[:, 1]
    fractions = np.linspace(0.0, 1.0, m).reshape((m,) + (1,) * (lo.ndim - 1))
    return lo[:, None] + (hi - lo)[:, None] * fractions


def _weighted_centroid(system: FuzzySystem, mu: jax.Array, y: jax.Array, weights=None):
    """sum_k w_k mu_k y_k / sum_k w_k mu_k per output, as matrix-vector products over k.

    mu (3, m, *query), y (3, m, *lanes), weights (m,) quadrature weights (None: all ones).
    """
    w = jnp.ones(mu.shape[1], mu.dtype) if weights is None else weights
    area = jnp.stack([jnp.tensordot(w, mu[o], axes=1) for o in range(3)])
    moment = jnp.stack([contract(lead(w, 1, y[o].ndim - 1) * y[o], mu[o], 1) for o in range(3)])
    return safe_ratio(moment, area, midpoint(system, mu.ndim - 2))


def discrete_centroid(system: FuzzySystem, strengths: jax.Array, whole: bool = False) -> jax.Array:
    """(3, *query) centroid of the aggregated set sampled at ``system.resolution`` points of
    each output universe; ``strengths`` (3, n, *query) are the output sets' W; ``whole`` as
    for ``aggregate``."""
    y = _grid(system, system.resolution)
    return _weighted_centroid(system, aggregate(system, strengths, y, whole), y)


# ---------------------------------------------------------------------------------------
# The exact centroid of triangular sets: on each interval between neighbouring centres the
# aggregated set is piecewise linear, and integrated in closed form.


def interval_knots(w_a, w_b, t_lo, t_hi):
    """The five knots of mu = max(min(w_a, 1 - t), min(w_b, t)) on [t_lo, t_hi] (see
    ``_triangular_area_moment``): mu = w_a on [k0, k1], 1 - t on [k1, k2], t on [k2, k3]
    and w_b on [k3, k4] (pieces may be empty)."""
    # g_b - g_a rises from -W_i to W_{i+1}; it crosses zero on g_b's slope against g_a's
    # plateau (t* = W_i), on g_a's slope against g_b's plateau (1 - W_{i+1}), or on both
    # slopes (1/2).
    crossing = jnp.where(w_a <= w_b, jnp.minimum(w_a, 0.5), 1.0 - jnp.minimum(w_b, 0.5))
    inner = [jnp.minimum(1.0 - w_a, crossing), crossing, jnp.maximum(w_b, crossing)]
    # Clipped to [t_lo, t_hi] (0 <= t_lo <= t_hi <= 1), still ascending: each piece becomes
    # its part inside the limits, and the end knots 0 and 1 become the limits.
    return [t_lo, *(jnp.clip(k, t_lo, t_hi) for k in inner), t_hi]


def piecewise_integrals(w_a, w_b, knots):
    """∫ mu dt and ∫ t mu dt over the four pieces of ``interval_knots``, in closed form."""
    k0, k1, k2, k3, k4 = knots
    sq = [k * k for k in knots]
    cube = [s * k for s, k in zip(sq[1:4], knots[1:4], strict=True)]  # k1³, k2³, k3³
    area = w_a * (k1 - k0) + (k2 - k1) + 0.5 * (sq[3] - 2.0 * sq[2] + sq[1]) + w_b * (k4 - k3)
    moment = (
        0.5 * (w_a * (sq[1] - sq[0]) + (sq[2] - sq[1]) + w_b * (sq[4] - sq[3]))
        + (cube[2] - 2.0 * cube[1] + cube[0]) / 3.0
    )
    return area, moment


def interval_mu(w_a, w_b, t):
    """The aggregated set on one interval at local coordinate t:
    max(min(w_a, 1 - t), min(w_b, t))."""
    return jnp.maximum(jnp.minimum(w_a, 1.0 - t), jnp.minimum(w_b, t))


@jax.custom_jvp
def interval_integrals(w_a, w_b, t_lo, t_hi):
    """∫ mu dt and ∫ t mu dt over [t_lo, t_hi] of mu = max(min(w_a, 1 - t), min(w_b, t)),
    integrated exactly over its four linear pieces (elementwise; w <= 1). Differentiated by
    the rule in ``jaxauv.fuzzy._derivatives``."""
    return piecewise_integrals(w_a, w_b, interval_knots(w_a, w_b, t_lo, t_hi))


def _triangular_area_moment(
    centres: jax.Array, universe: jax.Array, strengths: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Exact ∫mu dy and ∫y mu dy over the universe of the aggregated triangular set.

    Args:
        centres: (3, n, *lanes) ascending output centres.
        universe: (3, 2, *lanes) output universes.
        strengths: (3, n, *query) output set activations W.

    Returns:
        Two (3, *query) arrays: area and first moment.

    On [c_i, c_{i+1}] only sets i and i+1 are non-zero and, with t the local coordinate,
    mu = max(g_a, g_b), g_a = min(W_i, 1 - t) non-increasing, g_b = min(W_{i+1}, t)
    non-decreasing. So mu = g_a up to their crossing t* and g_b after it, and its only kinks
    are min(1 - W_i, t*) <= t* <= max(W_{i+1}, t*): four linear pieces, already in order,
    integrated exactly. The knots are chosen as the kinks that are really there (not sorted
    from all candidate kinks, 1 - W_i, W_{i+1}, ...): where two candidates coincide, as
    1 - W_i = W_{i+1} does whenever two neighbouring grades sum to one, a sort would hand the
    knot the wrong candidate's derivative. Outside [c_0, c_{n-1}] the shoulders are flat at
    W_0 and W_{n-1}.
    """
    layout = triangle_layout(centres, universe, strengths.ndim - 2)
    # min(W, mu_j) = min(min(W, 1), mu_j) since grades are <= 1: the kink algebra needs W <= 1.
    strengths = jnp.minimum(strengths, 1.0)
    t_lo, t_hi = layout[:2]
    area_t, moment_t = interval_integrals(strengths[:, :-1], strengths[:, 1:], t_lo, t_hi)
    return assemble(layout, area_t, moment_t, strengths[:, 0], strengths[:, -1])


def triangle_layout(centres: jax.Array, universe: jax.Array, q: int):
    """What the exact integrals of the triangular family take from the sets alone: each
    interval's limits (t_lo, t_hi) in its local coordinate, width h and left end (3, n-1, *q),
    and the flat shoulders' lengths and first moments below c_0 and above c_{n-1} (3, *q)."""
    lo, hi = universe[:, 0], universe[:, 1]  # (3, *lanes)
    left, right = centres[:, :-1], centres[:, 1:]  # (3, n-1, *lanes)
    h = right - left
    # The universe cuts interval i at local coordinates t_lo, t_hi. In the paper's layout a
    # universe end sits exactly on an end centre, where shoulder and interval trade area at
    # equal rates (the centroid is C1 there). Clip/min/max would split that tie's derivative
    # unevenly between the two, so each where() picks one side of it (centre inside the
    # universe) and its one-sided derivative, which is the derivative.
    raw_lo = (lo[:, None] - left) / h
    raw_hi = (hi[:, None] - left) / h
    t_lo = lead(jnp.where(raw_lo <= 0.0, 0.0, jnp.where(raw_lo <= 1.0, raw_lo, 1.0)), 2, q)
    t_hi = lead(jnp.where(raw_hi >= 1.0, 1.0, jnp.where(raw_hi >= 0.0, raw_hi, 0.0)), 2, q)
    # Flat shoulders below c_0 and above c_{n-1}, where those centres lie inside the universe.
    first, last = centres[:, 0], centres[:, -1]
    left_end = jnp.where(first <= hi, first, hi)
    left_len = jnp.where(left_end >= lo, left_end - lo, 0.0)
    right_start = jnp.where(last >= lo, last, lo)
    right_len = jnp.where(right_start <= hi, hi - right_start, 0.0)
    lead_q = functools.partial(lead, own=1, query_ndim=q)
    shoulders = (
        lead_q(left_len),
        lead_q(right_len),
        lead_q(left_len * 0.5 * (lo + left_end)),
        lead_q(right_len * 0.5 * (right_start + hi)),
    )
    return t_lo, t_hi, lead(h, 2, q), lead(left, 2, q), shoulders


def assemble(layout, area_t, moment_t, w_first, w_last):
    """∫mu dy and ∫y mu dy from the intervals' local integrals (y = c_i + h t, dy = h dt,
    summed over the intervals, axis 1) and the end sets' strengths on the shoulders. Linear in
    (area_t, moment_t, w_first, w_last), so it assembles their tangents alike."""
    _, _, h, left, (left_len, right_len, left_moment, right_moment) = layout
    area = sum_leading(h * area_t, axis=1)
    moment = sum_leading(h * (left * area_t + h * moment_t), axis=1)
    area = area + w_first * left_len + w_last * right_len
    moment = moment + w_first * left_moment + w_last * right_moment
    return area, moment


def _simpson_weights(m: int) -> np.ndarray:
    weights = np.ones(m)
    weights[1:-1:2] = 4.0
    weights[2:-1:2] = 2.0
    return weights / 3.0


def exact_centroid(system: FuzzySystem, strengths: jax.Array, whole: bool = False) -> jax.Array:
    """(3, *query) continuous centroid of the aggregated set of strengths (3, n, *query):
    closed form for triangular sets, composite Simpson on ``GAUSSIAN_EXACT_POINTS`` points
    for Gaussian sets (``whole`` as for ``aggregate``)."""
    if system.family == "triangular":
        area, moment = _triangular_area_moment(
            system.output_centres, system.output_universe, strengths
        )
        return safe_ratio(moment, area, midpoint(system, strengths.ndim - 2))
    y = _grid(system, GAUSSIAN_EXACT_POINTS)
    mu = aggregate(system, strengths, y, whole)
    # The grid spacing cancels in the ratio, so unscaled Simpson weights suffice.
    weights = jnp.asarray(_simpson_weights(GAUSSIAN_EXACT_POINTS), dtype=float)
    return _weighted_centroid(system, mu, y, weights)


# ---------------------------------------------------------------------------------------
# Centre of sets


def _output_set_centroids(system: FuzzySystem) -> jax.Array:
    """(3, n, *lanes) centroid of each output set alone, within its universe."""
    universe, centres = system.output_universe, system.output_centres
    lo, hi = universe[:, :1], universe[:, 1:]  # (3, 1, *lanes)
    if system.family == "triangular":
        n = centres.shape[1]
        lanes = centres.ndim - 2
        one_set = np.eye(n).reshape((1, n, n) + (1,) * lanes)  # W[o, i] = [i == j], query j
        area, moment = _triangular_area_moment(centres, universe, jnp.asarray(one_set, float))
        return safe_ratio(moment, area, jnp.clip(centres, lo, hi))
    # Mean of a Gaussian truncated to [lo, hi]: c + sigma (phi(alpha) - phi(beta)) / Z.
    sigma = system.output_widths
    alpha, beta = (lo - centres) / sigma, (hi - centres) / sigma
    mass = ndtr(beta) - ndtr(alpha)
    density = jnp.exp(-0.5 * alpha**2) - jnp.exp(-0.5 * beta**2)
    shift = safe_ratio(density / math.sqrt(2 * math.pi), mass, 0.0)
    return jnp.where(mass > 0, centres + sigma * shift, jnp.clip(centres, lo, hi))


def centre_of_sets(system: FuzzySystem, activations: jax.Array) -> jax.Array:
    """(3, *query) activation-weighted mean of the rules' consequents, from the rule
    activations (n, n, *query)."""
    centroids = _output_set_centroids(system)  # (3, n, *lanes)
    rules = system.rules  # (3, n, n, n, *lanes)
    mid = midpoint(system, rules.ndim - 4)
    rule_value = safe_ratio(
        jnp.sum(rules * centroids[:, None, None], axis=3),
        jnp.sum(rules, axis=3),
        mid[:, None, None],
    )  # (3, n, n, *lanes): each rule's consequent as a number
    q = activations.ndim - 2
    weighted = lead(rule_value, 3, q) * activations[None]  # (3, n, n, *query)
    num = sum_leading(sum_leading(weighted, axis=1), axis=1)
    den = sum_leading(sum_leading(activations))[None]
    return safe_ratio(num, den, midpoint(system, q))
