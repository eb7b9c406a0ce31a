"""The hand-written derivative rules of the fuzzy scheduler.

What they compute: the same derivatives JAX's autodiff gives for the primal code of the other
modules (each is tested against it, and against one-sided differences at kinks and ties),
written so that reverse mode is elementwise and stores little.

- The output set strengths with a rule table (``_inference.supported_strengths``): each
  W_j = max over its rules of activation * weight moves with its largest term, equal largest
  terms sharing alike, as the derivative of ``jnp.max`` does; the tangent is a masked sum of
  the terms' tangents, so its transpose is one select per term.
- The exact triangular centroid's interval integrals (``_defuzzify.interval_integrals``):
  the aggregated set depends on the strengths only on its plateaus, and the limits move the
  integrals by the set's value there (Leibniz), so the tangent is a few products.
- The whole scheduler (``_scheduler.scheduled``): where the fuzzy system is a constant
  (tuning gains, initial states, disturbances: anything but the memberships and rules), each
  increment depends on its own element's e and ec only, so its tangent is
  ∂/∂e · de + ∂/∂ec · dec, with the six partials per element computed in the forward pass and
  kept as the only residuals; for the exact centroid of triangular sets with a rule table the
  partials are written out (``_exact_slopes``). Where a membership or rule leaf moves, the two
  rules above differentiate everything.

Why they exist: the autodiff of the unrolled maxima and of the piecewise integrals compiles,
through the closed loop, to reverse passes several to tens of times slower than the forward
pass, and a gradient through the scheduler would otherwise keep over 2,000 intermediates per
lane and sample where these keep 18.

The ``custom_jvp`` functions are declared beside their primal code, so each module's
semantics read without their derivatives; this module attaches the rules (``defjvp``) and
``jaxauv.fuzzy`` imports it, so the rules are in place before any of them runs.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero

from jaxauv._lanes import rows
from jaxauv.fuzzy._defuzzify import (
    assemble,
    interval_integrals,
    interval_knots,
    interval_mu,
    midpoint,
    piecewise_integrals,
    safe_ratio,
    triangle_layout,
)
from jaxauv.fuzzy._inference import clipped_max, supported_strengths
from jaxauv.fuzzy._layout import lead
from jaxauv.fuzzy._rules import set_terms, t_norm
from jaxauv.fuzzy._scheduler import evaluate, scheduled
from jaxauv.fuzzy._sets import input_grades
from jaxauv.fuzzy._system import FuzzySystem

# ---------------------------------------------------------------------------------------
# The output set strengths with a rule table


def _rule_rows(activations: jax.Array) -> np.ndarray:
    """The (n, n) activation arrays of (n, n, *query) as an object array, split off by one
    ``lax.split``."""
    n = activations.shape[0]
    flat = rows(activations.reshape((n * n,) + activations.shape[2:]))
    table = np.empty((n, n), dtype=object)
    for k, row in enumerate(flat):
        table[divmod(k, n)] = row
    return table


def _max_sharing_ties(terms: list, slopes: list[list], zero: jax.Array):
    """The max of ``terms`` and, for each list of per-term ``slopes``, the mean of the slopes of
    the terms equal to it (the derivative ``jnp.max`` gives: equal largest terms share alike).
    ``zero`` (no terms: an output set no rule names) for both."""
    if not terms:
        return zero, [zero for _ in slopes]
    best = functools.reduce(jnp.maximum, terms)
    ties = [term == best for term in terms]
    count = functools.reduce(jnp.add, [zero + tie for tie in ties])
    means = [
        functools.reduce(jnp.add, [jnp.where(t, s, 0.0) for t, s in zip(ties, row, strict=True)])
        / count
        for row in slopes
    ]
    return best, means


def _rule_layout(table: np.ndarray):
    """For a (3, n, n) rule table: the index arrays (o, a, b, j) of each rule's own weight
    ``rules[o, a, b, table[o, a, b]]`` and the (3, n, n, n) one-hot of the set each rule
    names."""
    o, a, b = np.indices(table.shape)
    onehot = (table[..., None] == np.arange(table.shape[-1])).astype(float)
    return (o, a, b, table), onehot


def _by_set(onehot: np.ndarray, x: jax.Array) -> jax.Array:
    """(3, n, *query) sums per output set of the per-rule values x (3, n, n, *query): one
    contraction with the rule table's one-hot, whose transpose is one contraction too."""
    flat = x.reshape(x.shape[:3] + (-1,))
    summed = jnp.einsum("oabj,oabq->ojq", jnp.asarray(onehot, dtype=x.dtype), flat)
    return summed.reshape(x.shape[:1] + onehot.shape[-1:] + x.shape[3:])


def _strengths_term_by_term(rule_support, tnorm, primals, tangents):
    """Each W_j moves with its largest term, equal largest terms sharing alike (as the
    derivative of ``jnp.max`` does, and central differences across that kink): the tangent is
    a masked sum of the terms' tangents, so its transpose (what a gradient runs) is one
    select per term. (The autodiff of the unrolled maxima compiles several times slower
    through the closed loop; a chain of selects transposes to a chain as long as the rule
    list; a one-hot matrix form runs its transpose tens of times slower than the forward.)
    The activations move as ``jax.jvp`` of the t-norm says (for min, ties share alike)."""
    mu_e, mu_ec, rules = primals
    d_e, d_ec, d_rules = (None if type(t) is SymbolicZero else t for t in tangents)
    table = np.asarray(rule_support)
    # The activations' tangent as one (n, n, *query) array, its rows split off by one split
    # (the transpose of a split is one concatenate, where that of n * n slices pads each back
    # to the full shape and adds them all); the primal rows by slicing, which fuses better.
    d_act = None
    if d_e is not None or d_ec is not None:
        d_e = jnp.zeros_like(mu_e) if d_e is None else d_e
        d_ec = jnp.zeros_like(mu_ec) if d_ec is None else d_ec
        outer = lambda a, b: t_norm(tnorm, a[:, None], b[None, :])  # noqa: E731
        d_act = _rule_rows(jax.jvp(outer, (mu_e, mu_ec), (d_e, d_ec))[1])
    zero = jnp.zeros_like(t_norm(tnorm, mu_e[0], mu_ec[0]) * rules[0, 0, 0, 0])
    values, slopes = [], []
    for o, j, members, activations, terms in set_terms(table, tnorm, mu_e, mu_ec, rules):
        term_slopes = []
        for act, (a, b) in zip(activations, members, strict=True):
            parts = []
            if d_act is not None:
                parts.append(d_act[a, b] * rules[o, a, b, j])
            if d_rules is not None:
                parts.append(act * d_rules[o, a, b, j])
            term_slopes.append(functools.reduce(jnp.add, parts) if parts else zero)
        best, (slope,) = _max_sharing_ties(terms, [term_slopes], zero)
        values.append(best)
        slopes.append(slope)
    shape = (3, table.shape[-1]) + zero.shape
    return jnp.stack(values).reshape(shape), jnp.stack(slopes).reshape(shape)


@functools.partial(supported_strengths.defjvp, symbolic_zeros=True)
def _supported_strengths_jvp(rule_support, tnorm, whole, primals, tangents):
    """Term by term where only the inputs move (the scheduler's input slopes, forward mode),
    as whole arrays where the system does (a gradient with respect to its leaves)."""
    if whole:
        return _strengths_whole(rule_support, tnorm, primals, tangents)
    return _strengths_term_by_term(rule_support, tnorm, primals, tangents)


def _strengths_whole(rule_support, tnorm, primals, tangents):
    """Each W_j moves with its largest term, equal largest terms sharing alike (as the
    derivative of ``jnp.max`` does, and central differences across that kink). The terms are
    laid out as one (3, n, n, *query) array, a rule per element, and each set's tangent is
    the mean of its tied terms' tangents, summed per set by one contraction with the rule
    table's one-hot: the tangent and its transpose (what a gradient runs) are a few
    whole-array operations whatever the rule count, so they compile to a few kernels. The
    activations move as ``jax.jvp`` of the t-norm says (for min, ties share alike)."""
    mu_e, mu_ec, rules = primals
    d_e, d_ec, d_rules = (None if type(t) is SymbolicZero else t for t in tangents)
    table = np.asarray(rule_support)
    strengths = supported_strengths(rule_support, tnorm, True, mu_e, mu_ec, rules)
    if d_e is None and d_ec is None and d_rules is None:
        return strengths, jnp.zeros_like(strengths)
    index, onehot = _rule_layout(table)
    query_ndim = mu_e.ndim - 1
    outer = lambda a, b: t_norm(tnorm, a[:, None], b[None, :])  # noqa: E731
    own = lambda w: lead(w[index], 3, query_ndim)  # noqa: E731  (3, n, n, 1.., *lanes)
    act = outer(mu_e, mu_ec)
    weight = own(rules)
    terms = act[None] * weight
    tied = terms == strengths[index[0], index[3]]
    slope = jnp.zeros_like(terms)
    if d_e is not None or d_ec is not None:
        d_e = jnp.zeros_like(mu_e) if d_e is None else d_e
        d_ec = jnp.zeros_like(mu_ec) if d_ec is None else d_ec
        slope = slope + jax.jvp(outer, (mu_e, mu_ec), (d_e, d_ec))[1][None] * weight
    if d_rules is not None:
        slope = slope + act[None] * own(d_rules)
    count = _by_set(onehot, jnp.where(tied, 1.0, 0.0))
    total = _by_set(onehot, jnp.where(tied, slope, 0.0))
    return strengths, total / jnp.maximum(count, 1.0)


# ---------------------------------------------------------------------------------------
# The aggregated output set


def _clip_slopes(w, grade, d_w, d_mu):
    """min(w, grade) and its tangent, as ``jnp.minimum``'s derivative gives it (ties share
    alike); ``d_w`` or ``d_mu`` ``None`` for a zero tangent."""
    on_w = jnp.where(w < grade, 1.0, jnp.where(w == grade, 0.5, 0.0))
    parts = []
    if d_w is not None:
        parts.append(on_w * d_w)
    if d_mu is not None:
        parts.append((1.0 - on_w) * d_mu)
    clipped = jnp.minimum(w, grade)
    return clipped, functools.reduce(jnp.add, parts) if parts else jnp.zeros_like(clipped)


def _chain_weights(clipped: jax.Array) -> jax.Array:
    """(3, n, m, *query) weights of each clipped set in the derivative of the chain of maxima
    max(...max(max(C_0, C_1), C_2)..., C_{n-1}) over axis 1, as autodiff of that chain gives
    them: at each step the larger operand takes the tangent, a tie halves it between the two."""
    sets = [clipped[:, j] for j in range(clipped.shape[1])]
    best = sets[0]
    takes = [jnp.ones_like(best)]  # the weight each step gives its new operand
    for c in sets[1:]:
        takes.append(jnp.where(c > best, 1.0, jnp.where(c == best, 0.5, 0.0)))
        best = jnp.maximum(best, c)
    weights, kept = [], jnp.ones_like(best)  # kept: the weight later steps leave the chain
    for take in reversed(takes):
        weights.append(take * kept)
        kept = kept * (1.0 - take)
    return jnp.stack(weights[::-1], axis=1)


@functools.partial(clipped_max.defjvp, symbolic_zeros=True)
def _clipped_max_jvp(whole, primals, tangents):
    """With ``whole`` (a derivative with respect to the system's leaves), the tangent of the
    aggregated set formed over all sets at once: each clipped set min(W_j, mu_j) moves with
    the smaller of the two (both halves on a tie, as ``jnp.minimum``'s derivative), weighted
    as autodiff of the set-by-set chain of maxima weighs it, so that the tangent and its
    transpose are a few whole-array operations where that autodiff compiles to a few kernels
    per set and output. Otherwise that autodiff itself, which forward mode fuses into the
    chain's kernels; the two agree."""
    strengths, mu = primals
    if not whole:
        zeros = tuple(jnp.zeros_like(p) if type(t) is SymbolicZero else t
                      for p, t in zip(primals, tangents, strict=True))
        return jax.jvp(functools.partial(clipped_max.fun, False), tuple(primals), zeros)
    d_w, d_mu = (None if type(t) is SymbolicZero else t for t in tangents)
    out = clipped_max(True, strengths, mu)
    if d_w is None and d_mu is None:
        return out, jnp.zeros_like(out)
    w = strengths[:, :, None]  # (3, n, 1, *query)
    query_ndim = strengths.ndim - 2
    grade = mu.reshape(mu.shape[:3] + (1,) * (query_ndim - (mu.ndim - 3)) + mu.shape[3:])
    on_w = jnp.where(w < grade, 1.0, jnp.where(w == grade, 0.5, 0.0))
    parts = []
    if d_w is not None:
        parts.append(on_w * d_w[:, :, None])
    if d_mu is not None:
        parts.append((1.0 - on_w) * d_mu.reshape(grade.shape))
    slope = functools.reduce(jnp.add, parts)
    return out, jnp.sum(_chain_weights(jnp.minimum(w, grade)) * slope, axis=1)


# ---------------------------------------------------------------------------------------
# The exact triangular centroid's interval integrals


def _plateau_tangents(knots, dw_a, dw_b):
    """The interval integrals' tangents for fixed limits: mu = w_a on [k0, k1], w_b on [k3, k4]."""
    k0, k1, _, k3, k4 = knots
    area = (k1 - k0) * dw_a + (k4 - k3) * dw_b
    moment = 0.5 * (k1 * k1 - k0 * k0) * dw_a + 0.5 * (k4 * k4 - k3 * k3) * dw_b
    return area, moment


@interval_integrals.defjvp
def _interval_integrals_jvp(primals, tangents):
    """mu depends on w_a only on g_a's plateau [k0, k1] (where mu = w_a), on w_b only on g_b's
    plateau [k3, k4], and the limits move the integrals by mu there (Leibniz). Written as
    products with the tangents, so the reverse pass is elementwise too (the autodiff of the
    piecewise sum, through every knot, compiles to a loop far slower than the forward)."""
    w_a, w_b, t_lo, t_hi = primals
    knots = interval_knots(*primals)
    k0, _, _, _, k4 = knots
    f_lo, f_hi = interval_mu(w_a, w_b, t_lo), interval_mu(w_a, w_b, t_hi)
    dw_a, dw_b, dt_lo, dt_hi = tangents
    area, moment = _plateau_tangents(knots, dw_a, dw_b)
    area = area + f_hi * dt_hi - f_lo * dt_lo
    moment = moment + (k4 * f_hi) * dt_hi - (k0 * f_lo) * dt_lo
    return piecewise_integrals(w_a, w_b, knots), (area, moment)


# ---------------------------------------------------------------------------------------
# The whole scheduler, for a constant fuzzy system


@functools.partial(scheduled.defjvp, symbolic_zeros=True)
def _scheduled_jvp(primals, tangents):
    """Where the fuzzy system is a constant (tuning gains, a Monte Carlo gradient), each
    increment depends on its own element's e and ec only, so its tangent is
    (∂/∂e) de + (∂/∂ec) dec with both partials elementwise arrays computed in the forward
    pass: a gradient then keeps those 2 x 3 values per element instead of the scheduler's
    intermediates (over 2,000 per lane and sample in the closed loop), and its backward step
    is six products. For the exact centroid of triangular sets with a rule table the
    partials are written out (``_exact_slopes``); otherwise they are forward-mode tangents.
    Where a leaf of the system moves too, the general rules (the set strengths' and the
    intervals' JVPs) differentiate everything."""
    system, e, ec = primals
    _, d_e, d_ec = tangents
    is_zero = lambda t: type(t) is SymbolicZero  # noqa: E731
    leaves, tree = jax.tree_util.tree_flatten(primals)
    d_leaves = jax.tree_util.tree_leaves(tangents, is_leaf=is_zero)
    moving = [i for i, t in enumerate(d_leaves) if not is_zero(t)]
    if any(i < len(leaves) - 2 for i in moving):  # a leaf of the system moves

        def of_moving(*values):  # the still leaves stay constants: their tangents no work
            full = list(leaves)
            for i, v in zip(moving, values, strict=True):
                full[i] = v
            return evaluate(*jax.tree_util.tree_unflatten(tree, full), whole=True)

        return jax.jvp(of_moving, [leaves[i] for i in moving], [d_leaves[i] for i in moving])
    if system.defuzz == "exact" and system.family == "triangular" and system.rule_support:
        out, slopes = _exact_slopes(system, e, ec)
    else:
        of_inputs = lambda a, b: evaluate(system, a, b)  # noqa: E731
        one, zero = jnp.ones_like(e), jnp.zeros_like(e)
        out, slope_e = jax.jvp(of_inputs, (e, ec), (one, zero))
        slopes = (slope_e, jax.jvp(of_inputs, (e, ec), (zero, one))[1])
    moved = [(slope, d) for slope, d in zip(slopes, (d_e, d_ec), strict=True) if not is_zero(d)]
    if not moved:
        return out, jnp.zeros_like(out)
    # Output by output, so that the transpose is elementwise too (no sum over a leading axis).
    return out, jnp.stack(
        [functools.reduce(jnp.add, [slope[o] * d for slope, d in moved]) for o in range(len(out))]
    )


def _tnorm_partials(tnorm: str, a: jax.Array, b: jax.Array):
    """∂/∂a and ∂/∂b of the t-norm, as ``jax.jvp`` gives them (min: ties share alike)."""
    if tnorm == "min":
        on_a = jnp.where(a < b, 1.0, jnp.where(a == b, 0.5, 0.0))
        return on_a, 1.0 - on_a
    return b, a


def _exact_slopes(system: FuzzySystem, e: jax.Array, ec: jax.Array):
    """The exact triangular centroid (3, *query) of a rule-table system and its partials with
    respect to e and to ec, written out: the derivatives ``jax.jvp`` gives through the
    strengths' and the intervals' JVP rules above, at a fraction of forward mode's cost
    through those rules."""
    table = np.asarray(system.rule_support)
    one = jnp.ones_like(e)
    (mu_e, mu_ec), (s_e, s_ec) = jax.jvp(
        lambda a, b: input_grades(system, a, b), (e, ec), (one, one)
    )
    rules = system.rules
    zero = jnp.zeros_like(mu_e[0])
    strengths, on_e, on_ec = [], [], []
    for o, j, members, _, terms in set_terms(table, system.tnorm, mu_e, mu_ec, rules):
        slopes_e, slopes_ec = [], []
        for a, b in members:
            da, db = _tnorm_partials(system.tnorm, mu_e[a], mu_ec[b])
            slopes_e.append(da * s_e[a] * rules[o, a, b, j])
            slopes_ec.append(db * s_ec[b] * rules[o, a, b, j])
        best, (d_e, d_ec) = _max_sharing_ties(terms, [slopes_e, slopes_ec], zero)
        strengths.append(best)
        on_e.append(d_e)
        on_ec.append(d_ec)
    shape = (3, table.shape[-1]) + zero.shape
    W = jnp.stack(strengths).reshape(shape)
    dWs = [jnp.stack(d).reshape(shape) for d in (on_e, on_ec)]

    layout = triangle_layout(system.output_centres, system.output_universe, W.ndim - 2)
    # min(W, 1) as in the exact centroid's area and moment, with jnp.minimum's derivative.
    dWs = [d * _tnorm_partials("min", W, 1.0)[0] for d in dWs]
    W = jnp.minimum(W, 1.0)
    knots = interval_knots(W[:, :-1], W[:, 1:], *layout[:2])
    area, moment = assemble(
        layout, *piecewise_integrals(W[:, :-1], W[:, 1:], knots), W[:, 0], W[:, -1]
    )
    centroid = safe_ratio(moment, area, midpoint(system, W.ndim - 2))
    ok = area > 0
    den = jnp.where(ok, area, 1.0)
    slopes = []
    for d in dWs:
        d_area, d_moment = assemble(
            layout, *_plateau_tangents(knots, d[:, :-1], d[:, 1:]), d[:, 0], d[:, -1]
        )
        # safe_ratio's derivative, as jax.jvp of num / den gives it.
        slopes.append(jnp.where(ok, d_moment / den - d_area * moment / (den * den), 0.0))
    return centroid, tuple(slopes)
