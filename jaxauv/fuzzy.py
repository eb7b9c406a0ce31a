"""Mamdani fuzzy gain scheduler, SPEC §5 (the paper's §3.3, Tables 2–5).

Two inputs, the error ``e`` and its change ``ec``, fire a rule base whose consequents are
fuzzy sets of the three gain increments ``(dkp, dki, dkd)``. Inference is Mamdani: a t-norm
(min or product) of the two input grades gives each rule's activation, implication is min,
aggregation is max, and the aggregated output set is defuzzified.

Everything here is pure JAX on a :class:`FuzzySystem` PyTree whose membership parameters,
universes and rule weights are traced leaves, so :func:`infer` can be ``jit``-ed, ``vmap``-ed,
run inside ``lax.scan`` and differentiated with respect to any of them. Loops appear only over
the (static, small) number of fuzzy sets.
"""

from __future__ import annotations

import functools
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jax.scipy.special import ndtr

from jaxauv._lanes import rows, sum_leading
from jaxauv._pytree import pytree_dataclass, static_field

__all__ = [
    "FuzzySystem",
    "paper_system",
    "membership",
    "firing_strengths",
    "output_set_strengths",
    "aggregated_output",
    "infer",
    "increments",
    "paper_rule_indices",
]

FAMILIES = ("triangular", "gaussian")
TNORMS = ("min", "product")
DEFUZZ_METHODS = ("centroid", "exact", "centre_of_sets")

# Points of the composite Simpson rule behind the Gaussian family's "exact" centroid (odd, so
# the rule applies; 2000 panels make the quadrature error small next to the kinks that min and
# max put in the aggregated set).
GAUSSIAN_EXACT_POINTS = 2001

LABELS_7 = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
LABELS_5 = ("NB", "NS", "ZE", "PS", "PB")

# SPEC §5 rule tables, rows = e (NB..PB), columns = ec (NB..PB).
_PAPER_RULES_7 = {
    "dkp": """
        PB PB PM PM PS ZE ZE
        PB PB PM PS PS ZE NS
        PB PM PM PS ZE NS NS
        PB PM PS ZE NS NM NM
        PS PS ZE NS NS NM NM
        PS ZE NS NM NM NM NB
        ZE ZE NM NM NM NB NB
    """,
    "dki": """
        NB NB NM NM NS ZE ZE
        NB NB NM NS NS ZE ZE
        NB NM NS NS ZE PS PS
        NM NM NS ZE PS PM PM
        NM NS ZE PS PS PM PB
        ZE ZE PS PS PM PB PB
        ZE ZE PS PM PM PB PB
    """,
    "dkd": """
        PS NS NB NB NB NM PS
        PS NS NB NM NM NS ZE
        ZE NS NM NM NS NS ZE
        ZE NS NS NS NS NS ZE
        ZE ZE ZE ZE ZE ZE ZE
        PS NS PS PS PS PB PB
        PS PM PM PM PS PS PB
    """,
}

# SPEC §5 universes [reconstructed]: (lo, hi) per variable.
_PAPER_INPUT_UNIVERSE = ((-0.3, 0.3), (-1.5, 1.5))  # e, ec
_PAPER_OUTPUT_UNIVERSE = ((0.0, 3.0), (-0.005, 0.005), (-1.0, 4.0))  # dkp, dki, dkd


@pytree_dataclass
class FuzzySystem:
    """A two-input, three-output Mamdani fuzzy system with ``n`` sets per variable.

    Fields (all arrays are traced leaves; the strings and ``resolution`` are static):

    - ``input_universe``: (2, 2), rows (e, ec), columns (lo, hi). Inputs are clipped to it.
    - ``input_centres``: (2, n), set centres per input, ascending.
    - ``input_widths``: (2, n) Gaussian sigmas, or ``None`` for the triangular family.
    - ``output_universe``: (3, 2), rows (dkp, dki, dkd), columns (lo, hi).
    - ``output_centres``: (3, n), ascending.
    - ``output_widths``: (3, n) or ``None``.
    - ``rules``: (3, n, n, n), indexed [output, e-set, ec-set, output-set]: consequent weights.
      One-hot along the last axis is the classical rule table; continuous non-negative
      weights (a soft assignment over output sets) are allowed, for rule tuning.
    - ``family``: ``"triangular"`` (set j peaks at c_j, feet at c_{j-1}, c_{j+1}; the end
      sets are shoulders, 1 below c_0 / above c_{n-1}) or ``"gaussian"``
      (exp(-(x - c)^2 / (2 sigma^2))).
    - ``tnorm``: ``"min"`` or ``"product"``, combining the two input grades of a rule.
    - ``defuzz``: ``"centroid"`` (discrete centroid over ``resolution`` evenly spaced points
      of each output universe: MATLAB's and the paper's, reproduces Table 5), ``"exact"``
      (continuous centroid of the aggregated set) or ``"centre_of_sets"`` (smooth surrogate
      for gradients). See :func:`infer`.
    - ``resolution``: points of the discrete centroid grid.
    - ``rule_support``: ``None`` (dense rules) or the classical rule table, nested tuples
      (3, n, n) of the consequent set index per [output, e-set, ec-set], when ``rules`` may be
      non-zero only there (its one-hot encoding, or weights on the table's cells). Static, so
      each output set's max runs over its own rules only (about n² instead of n³ products per
      output); weights off the support are ignored, so tune soft rules with ``None``.
    """

    input_universe: jax.Array
    input_centres: jax.Array
    input_widths: jax.Array | None
    output_universe: jax.Array
    output_centres: jax.Array
    output_widths: jax.Array | None
    rules: jax.Array
    family: str = static_field(default="triangular")
    tnorm: str = static_field(default="min")
    defuzz: str = static_field(default="centroid")
    resolution: int = static_field(default=101)
    rule_support: tuple | None = static_field(default=None)

    def __post_init__(self) -> None:
        # Only static fields are checked here: unflattening under jit/vmap rebuilds the
        # dataclass with tracers (or placeholders) as leaves, which must not be inspected.
        _check_choice("FuzzySystem.family", self.family, FAMILIES)
        _check_choice("FuzzySystem.tnorm", self.tnorm, TNORMS)
        _check_choice("FuzzySystem.defuzz", self.defuzz, DEFUZZ_METHODS)
        if not isinstance(self.resolution, (int, np.integer)) or self.resolution < 2:
            raise ValueError(f"FuzzySystem.resolution is {self.resolution!r}; expected an int >= 2")


def _check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} is {value!r}; expected one of {allowed}")


def _check_system(system: FuzzySystem) -> int:
    """Refuse inconsistent shapes (static, so safe under tracing); return n.

    Each field's leading axes must be as documented; trailing axes beyond them are lanes of a
    batch (``jaxauv.closed_loop`` runs a batch with the batch as the last axis of every leaf).
    """
    n = system.input_centres.shape[1] if jnp.ndim(system.input_centres) >= 2 else 0
    expected = {
        "input_universe": (2, 2),
        "input_centres": (2, n),
        "output_universe": (3, 2),
        "output_centres": (3, n),
        "rules": (3, n, n, n),
    }
    if system.family == "gaussian":
        expected["input_widths"] = (2, n)
        expected["output_widths"] = (3, n)
    for name, shape in expected.items():
        value = getattr(system, name)
        if value is None:
            raise ValueError(
                f"FuzzySystem.{name} is None; the {system.family} family needs shape {shape}"
            )
        if tuple(jnp.shape(value))[: len(shape)] != shape:
            raise ValueError(
                f"FuzzySystem.{name} has shape {tuple(jnp.shape(value))}; expected {shape}"
            )
    if n < 2:
        raise ValueError(f"FuzzySystem has {n} sets per variable; expected at least 2")
    return n


def _safe_ratio(num: jax.Array, den: jax.Array, fallback: jax.Array) -> jax.Array:
    """num / den, or ``fallback`` where den == 0, with finite gradients (double where)."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), fallback)


# ---------------------------------------------------------------------------------------
# Layout. Internally every array puts its fuzzy axes (output, set, rule) first and the query
# axes (the shape of e and ec: a point, a channel, a batch) after them, so the work is
# elementwise over contiguous query axes; the public functions move the fuzzy axes last.
# A parameter's own axes come first too; any axes it has beyond them line up with the
# query's trailing axes (a batch laid out last, see jaxauv.closed_loop).


def _lead(param: jax.Array, own: int, query_ndim: int) -> jax.Array:
    """``param`` reshaped to broadcast against (param's first ``own`` axes, *query)."""
    param = jnp.asarray(param)
    extra = param.ndim - own
    pad = max(query_ndim - extra, 0)
    return param.reshape(param.shape[:own] + (1,) * pad + param.shape[own:])


def _contract(weights: jax.Array, values: jax.Array, axes: int) -> jax.Array:
    """sum over the first ``axes`` axes of weights * values; ``weights`` has those axes only
    (a matrix-vector product) or those plus lanes lining up with ``values``' trailing ones."""
    if all(d == 1 for d in weights.shape[axes:]):  # shared weights: a lane axis of size 1
        return jnp.tensordot(weights.reshape(weights.shape[:axes]), values, axes=axes)
    w = _lead(weights, axes, values.ndim - axes)
    return jnp.sum(w * values, axis=tuple(range(axes)))


# ---------------------------------------------------------------------------------------
# Fuzzification


def _grades(family: str, centres: jax.Array, widths: jax.Array | None, x: jax.Array) -> jax.Array:
    """(n, *x.shape) grades of ``x`` in the sets of ``centres`` (n, *lanes)."""
    x = jnp.asarray(x)
    c = _lead(centres, 1, x.ndim)
    if family == "gaussian":
        if widths is None:
            raise ValueError("membership: the gaussian family needs widths; got None")
        return jnp.exp(-0.5 * jnp.square((x - c) / _lead(widths, 1, x.ndim)))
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
        for centres spanning the universe and clipped inputs are the SPEC's half triangles).
    """
    _check_choice("family", family, FAMILIES)
    centres = jnp.moveaxis(jnp.asarray(centres), -1, 0)
    widths = None if widths is None else jnp.moveaxis(jnp.asarray(widths), -1, 0)
    return jnp.moveaxis(_grades(family, centres, widths, x), 0, -1)


def _widths(widths: jax.Array | None, row: int) -> jax.Array | None:
    return None if widths is None else widths[row]


def _input_grades(system: FuzzySystem, e: jax.Array, ec: jax.Array):
    """(n, *query) grades of the clipped inputs e and ec in their sets."""
    _check_system(system)
    e, ec = jnp.broadcast_arrays(jnp.asarray(e, dtype=float), jnp.asarray(ec, dtype=float))
    universe = system.input_universe
    e = jnp.clip(e, universe[0, 0], universe[0, 1])
    ec = jnp.clip(ec, universe[1, 0], universe[1, 1])
    mu_e = _grades(system.family, system.input_centres[0], _widths(system.input_widths, 0), e)
    mu_ec = _grades(system.family, system.input_centres[1], _widths(system.input_widths, 1), ec)
    return mu_e, mu_ec


def _tnorm(tnorm: str, a: jax.Array, b: jax.Array) -> jax.Array:
    return jnp.minimum(a, b) if tnorm == "min" else a * b


def _activations(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """(n, n, *query) rule activations [e-set, ec-set]."""
    mu_e, mu_ec = _input_grades(system, e, ec)
    return _tnorm(system.tnorm, mu_e[:, None], mu_ec[None, :])


def firing_strengths(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """Rule activations: t-norm of the clipped inputs' grades.

    Args:
        system: the fuzzy system.
        e, ec: broadcastable arrays of the error and its change (clipped to their universes
            before fuzzification, SPEC [choice]).

    Returns:
        (..., n, n) activations, indexed [e-set, ec-set].
    """
    return jnp.moveaxis(_activations(system, e, ec), (0, 1), (-2, -1))


def _set_strengths(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """W[o, j] = max_ab activation_ab * rules[o, a, b, j]: (3, n, *query).

    With a static ``rule_support`` each output set's max runs over the rules that name it
    (49 products per output for the paper's 7x7 table, not 343)."""
    rules = system.rules
    if system.rule_support is None:
        activations = _activations(system, e, ec)
        weighted = activations[None, :, :, None] * _lead(rules, 4, activations.ndim - 2)
        return jnp.max(weighted, axis=(1, 2))
    mu_e, mu_ec = _input_grades(system, e, ec)
    return _supported_strengths(system.rule_support, system.tnorm, mu_e, mu_ec, rules)


def _rule_terms(table: np.ndarray, o: int, j: int) -> list[tuple[int, int]]:
    return [tuple(ab) for ab in np.argwhere(table[o] == j)]


def _rule_rows(activations: jax.Array) -> np.ndarray:
    """The (n, n) activation arrays of (n, n, *query) as an object array, split off by one
    ``lax.split``."""
    n = activations.shape[0]
    flat = rows(activations.reshape((n * n,) + activations.shape[2:]))
    table = np.empty((n, n), dtype=object)
    for k, row in enumerate(flat):
        table[divmod(k, n)] = row
    return table


def _set_terms(table: np.ndarray, tnorm: str, mu_e, mu_ec, rules):
    """For each output o and set j in turn: the rules naming j as (a, b) pairs, their
    activations t-norm(mu_e[a], mu_ec[b]) and their terms activation * weight."""
    for o in range(3):
        for j in range(table.shape[-1]):
            members = _rule_terms(table, o, j)
            activations, terms = [], []
            for a, b in members:
                activations.append(_tnorm(tnorm, mu_e[a], mu_ec[b]))
                terms.append(activations[-1] * rules[o, a, b, j])
            yield o, j, members, activations, terms


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _supported_strengths(rule_support: tuple, tnorm: str, mu_e: jax.Array, mu_ec: jax.Array,
                         rules: jax.Array):
    """W with a static rule table, unrolled from the input grades (n, *query): a max over each
    set's own rules of t-norm(mu_e[a], mu_ec[b]) * weight. Each activation is formed where it
    is used, so XLA fuses the t-norms into the maxima: a (n, n, *query) activation array, were
    it formed, would be written and read back each sample, and XLA recomputes the grades for
    each of its elements (n times each) rather than store them."""
    table = np.asarray(rule_support)
    zero = jnp.zeros_like(_tnorm(tnorm, mu_e[0], mu_ec[0]) * rules[0, 0, 0, 0])
    by_set = _set_terms(table, tnorm, mu_e, mu_ec, rules)
    outputs = []
    for _ in range(3):  # one output's n sets at a time
        sets = [
            functools.reduce(jnp.maximum, terms) if terms else zero
            for *_, terms in itertools.islice(by_set, table.shape[-1])
        ]
        outputs.append(jnp.stack(sets))
    return jnp.stack(outputs)


@functools.partial(_supported_strengths.defjvp, symbolic_zeros=True)
def _supported_strengths_jvp(rule_support, tnorm, primals, tangents):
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
        outer = lambda a, b: _tnorm(tnorm, a[:, None], b[None, :])  # noqa: E731
        d_act = _rule_rows(jax.jvp(outer, (mu_e, mu_ec), (d_e, d_ec))[1])
    zero = jnp.zeros_like(_tnorm(tnorm, mu_e[0], mu_ec[0]) * rules[0, 0, 0, 0])
    values, slopes = [], []
    for o, j, members, activations, terms in _set_terms(table, tnorm, mu_e, mu_ec, rules):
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


def output_set_strengths(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """Activation of each output set: W_j = max over rules of (activation * rule weight).

    Returns:
        (..., 3, n): per output (dkp, dki, dkd), per output set. With one-hot rules this is
        the usual max over the rules whose consequent is set j.
    """
    strengths = _set_strengths(system, e, ec)
    return jnp.moveaxis(strengths, (0, 1), (-2, -1))


# ---------------------------------------------------------------------------------------
# Aggregation and defuzzification


def _grid(system: FuzzySystem, m: int) -> jax.Array:
    """(3, m, *lanes) evenly spaced points spanning each output universe, ends included."""
    universe = system.output_universe
    lo, hi = universe[:, 0], universe[:, 1]
    fractions = np.linspace(0.0, 1.0, m).reshape((m,) + (1,) * (lo.ndim - 1))
    return lo[:, None] + (hi - lo)[:, None] * fractions


def _aggregate(system: FuzzySystem, strengths: jax.Array, y: jax.Array) -> jax.Array:
    """max_j min(W_j, mu_j(y)): strengths (3, n, *query), y (3, m, *lanes) -> (3, m, *query).

    Reduced one set at a time, so no (3, m, n, *query) array is formed (n is static, small).
    """
    widths = system.output_widths
    query_ndim = strengths.ndim - 2
    out = []
    for o in range(3):
        w = None if widths is None else widths[o]
        grades = _grades(system.family, system.output_centres[o], w, y[o])  # (n, m, *lanes)
        clipped = (
            jnp.minimum(strengths[o, j][None], _lead(grades[j], 1, query_ndim))
            for j in range(grades.shape[0])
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
    strengths = _set_strengths(system, e, ec)
    mu = _aggregate(system, strengths, jnp.asarray(y, dtype=float))
    return jnp.moveaxis(mu, (0, 1), (-2, -1))


def _midpoint(system: FuzzySystem, query_ndim: int) -> jax.Array:
    universe = system.output_universe
    return _lead(0.5 * (universe[:, 0] + universe[:, 1]), 1, query_ndim)


def _weighted_centroid(system: FuzzySystem, mu: jax.Array, y: jax.Array, weights=None):
    """sum_k w_k mu_k y_k / sum_k w_k mu_k per output, as matrix-vector products over k.

    mu (3, m, *query), y (3, m, *lanes), weights (m,) quadrature weights (None: all ones).
    """
    w = jnp.ones(mu.shape[1], mu.dtype) if weights is None else weights
    area = jnp.stack([jnp.tensordot(w, mu[o], axes=1) for o in range(3)])
    moment = jnp.stack(
        [_contract(_lead(w, 1, y[o].ndim - 1) * y[o], mu[o], 1) for o in range(3)]
    )
    return _safe_ratio(moment, area, _midpoint(system, mu.ndim - 2))


def _discrete_centroid(system: FuzzySystem, strengths: jax.Array) -> jax.Array:
    y = _grid(system, system.resolution)
    return _weighted_centroid(system, _aggregate(system, strengths, y), y)


def _interval_knots(w_a, w_b, t_lo, t_hi):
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


def _piecewise_integrals(w_a, w_b, knots):
    """∫ mu dt and ∫ t mu dt over the four pieces of ``_interval_knots``, in closed form."""
    k0, k1, k2, k3, k4 = knots
    sq = [k * k for k in knots]
    cube = [s * k for s, k in zip(sq[1:4], knots[1:4], strict=True)]  # k1³, k2³, k3³
    area = w_a * (k1 - k0) + (k2 - k1) + 0.5 * (sq[3] - 2.0 * sq[2] + sq[1]) + w_b * (k4 - k3)
    moment = (
        0.5 * (w_a * (sq[1] - sq[0]) + (sq[2] - sq[1]) + w_b * (sq[4] - sq[3]))
        + (cube[2] - 2.0 * cube[1] + cube[0]) / 3.0
    )
    return area, moment


def _mu(w_a, w_b, t):
    return jnp.maximum(jnp.minimum(w_a, 1.0 - t), jnp.minimum(w_b, t))


@jax.custom_jvp
def _interval_integrals(w_a, w_b, t_lo, t_hi):
    """∫ mu dt and ∫ t mu dt over [t_lo, t_hi] of mu = max(min(w_a, 1 - t), min(w_b, t)),
    integrated exactly over its four linear pieces (elementwise; w <= 1)."""
    return _piecewise_integrals(w_a, w_b, _interval_knots(w_a, w_b, t_lo, t_hi))


@_interval_integrals.defjvp
def _interval_integrals_jvp(primals, tangents):
    """mu depends on w_a only on g_a's plateau [k0, k1] (where mu = w_a), on w_b only on g_b's
    plateau [k3, k4], and the limits move the integrals by mu there (Leibniz). Written as
    products with the tangents, so the reverse pass is elementwise too (the autodiff of the
    piecewise sum above, through every knot, compiles to a loop far slower than the forward)."""
    w_a, w_b, t_lo, t_hi = primals
    knots = _interval_knots(*primals)
    k0, _, _, _, k4 = knots
    f_lo, f_hi = _mu(w_a, w_b, t_lo), _mu(w_a, w_b, t_hi)
    dw_a, dw_b, dt_lo, dt_hi = tangents
    area, moment = _plateau_tangents(knots, dw_a, dw_b)
    area = area + f_hi * dt_hi - f_lo * dt_lo
    moment = moment + (k4 * f_hi) * dt_hi - (k0 * f_lo) * dt_lo
    return _piecewise_integrals(w_a, w_b, knots), (area, moment)


def _plateau_tangents(knots, dw_a, dw_b):
    """The interval integrals' tangents for fixed limits: mu = w_a on [k0, k1], w_b on [k3, k4]."""
    k0, k1, _, k3, k4 = knots
    area = (k1 - k0) * dw_a + (k4 - k3) * dw_b
    moment = 0.5 * (k1 * k1 - k0 * k0) * dw_a + 0.5 * (k4 * k4 - k3 * k3) * dw_b
    return area, moment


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
    layout = _triangle_layout(centres, universe, strengths.ndim - 2)
    # min(W, mu_j) = min(min(W, 1), mu_j) since grades are <= 1: the kink algebra needs W <= 1.
    strengths = jnp.minimum(strengths, 1.0)
    t_lo, t_hi = layout[:2]
    area_t, moment_t = _interval_integrals(strengths[:, :-1], strengths[:, 1:], t_lo, t_hi)
    return _assemble(layout, area_t, moment_t, strengths[:, 0], strengths[:, -1])


def _triangle_layout(centres: jax.Array, universe: jax.Array, q: int):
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
    t_lo = _lead(jnp.where(raw_lo <= 0.0, 0.0, jnp.where(raw_lo <= 1.0, raw_lo, 1.0)), 2, q)
    t_hi = _lead(jnp.where(raw_hi >= 1.0, 1.0, jnp.where(raw_hi >= 0.0, raw_hi, 0.0)), 2, q)
    # Flat shoulders below c_0 and above c_{n-1}, where those centres lie inside the universe.
    first, last = centres[:, 0], centres[:, -1]
    left_end = jnp.where(first <= hi, first, hi)
    left_len = jnp.where(left_end >= lo, left_end - lo, 0.0)
    right_start = jnp.where(last >= lo, last, lo)
    right_len = jnp.where(right_start <= hi, hi - right_start, 0.0)
    lead = lambda x: _lead(x, 1, q)  # noqa: E731
    shoulders = (
        lead(left_len), lead(right_len),
        lead(left_len * 0.5 * (lo + left_end)), lead(right_len * 0.5 * (right_start + hi)),
    )
    return t_lo, t_hi, _lead(h, 2, q), _lead(left, 2, q), shoulders


def _assemble(layout, area_t, moment_t, w_first, w_last):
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


def _exact_centroid(system: FuzzySystem, strengths: jax.Array) -> jax.Array:
    if system.family == "triangular":
        area, moment = _triangular_area_moment(
            system.output_centres, system.output_universe, strengths
        )
        return _safe_ratio(moment, area, _midpoint(system, strengths.ndim - 2))
    y = _grid(system, GAUSSIAN_EXACT_POINTS)
    mu = _aggregate(system, strengths, y)
    # The grid spacing cancels in the ratio, so unscaled Simpson weights suffice.
    weights = jnp.asarray(_simpson_weights(GAUSSIAN_EXACT_POINTS), dtype=float)
    return _weighted_centroid(system, mu, y, weights)


def _output_set_centroids(system: FuzzySystem) -> jax.Array:
    """(3, n, *lanes) centroid of each output set alone, within its universe."""
    universe, centres = system.output_universe, system.output_centres
    lo, hi = universe[:, :1], universe[:, 1:]  # (3, 1, *lanes)
    if system.family == "triangular":
        n = centres.shape[1]
        lanes = centres.ndim - 2
        one_set = np.eye(n).reshape((1, n, n) + (1,) * lanes)  # W[o, i] = [i == j], query j
        area, moment = _triangular_area_moment(centres, universe, jnp.asarray(one_set, float))
        return _safe_ratio(moment, area, jnp.clip(centres, lo, hi))
    # Mean of a Gaussian truncated to [lo, hi]: c + sigma (phi(alpha) - phi(beta)) / Z.
    sigma = system.output_widths
    alpha, beta = (lo - centres) / sigma, (hi - centres) / sigma
    mass = ndtr(beta) - ndtr(alpha)
    density = jnp.exp(-0.5 * alpha**2) - jnp.exp(-0.5 * beta**2)
    shift = _safe_ratio(density / math.sqrt(2 * math.pi), mass, 0.0)
    return jnp.where(mass > 0, centres + sigma * shift, jnp.clip(centres, lo, hi))


def _centre_of_sets(system: FuzzySystem, activations: jax.Array) -> jax.Array:
    centroids = _output_set_centroids(system)  # (3, n, *lanes)
    rules = system.rules  # (3, n, n, n, *lanes)
    midpoint = _midpoint(system, rules.ndim - 4)
    rule_value = _safe_ratio(
        jnp.sum(rules * centroids[:, None, None], axis=3),
        jnp.sum(rules, axis=3),
        midpoint[:, None, None],
    )  # (3, n, n, *lanes): each rule's consequent as a number
    q = activations.ndim - 2
    weighted = _lead(rule_value, 3, q) * activations[None]  # (3, n, n, *query)
    num = sum_leading(sum_leading(weighted, axis=1), axis=1)
    den = sum_leading(sum_leading(activations))[None]
    return _safe_ratio(num, den, _midpoint(system, q))


def increments(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """:func:`infer` with the output axis first: (3, ...) for inputs of shape (...)."""
    e, ec = jnp.broadcast_arrays(jnp.asarray(e, dtype=float), jnp.asarray(ec, dtype=float))
    return _scheduled(system, e, ec)


def _increments(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    if system.defuzz == "centre_of_sets":
        return _centre_of_sets(system, _activations(system, e, ec))
    strengths = _set_strengths(system, e, ec)
    if system.defuzz == "exact":
        return _exact_centroid(system, strengths)
    return _discrete_centroid(system, strengths)


@jax.custom_jvp
def _scheduled(system: FuzzySystem, e: jax.Array, ec: jax.Array) -> jax.Array:
    """``_increments`` of inputs e, ec of one shape, differentiated by ``_scheduled_jvp``."""
    return _increments(system, e, ec)


@functools.partial(_scheduled.defjvp, symbolic_zeros=True)
def _scheduled_jvp(primals, tangents):
    """Where the fuzzy system is a constant (tuning gains, a Monte Carlo gradient), each
    increment depends on its own element's e and ec only, so its tangent is
    (∂/∂e) de + (∂/∂ec) dec with both partials elementwise arrays computed in the forward
    pass: a gradient then keeps those 2 x 3 values per element instead of the scheduler's
    intermediates (over 2,000 per lane and sample in the closed loop), and its backward step
    is six products. For the exact centroid of triangular sets with a rule table the
    partials are written out (``_exact_slopes``); otherwise they are forward-mode tangents.
    Where a leaf of the system moves too, the general rules (the set strengths' and the
    intervals' JVPs) differentiate everything, as before this rule existed."""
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
            return _increments(*jax.tree_util.tree_unflatten(tree, full))

        return jax.jvp(of_moving, [leaves[i] for i in moving], [d_leaves[i] for i in moving])
    if system.defuzz == "exact" and system.family == "triangular" and system.rule_support:
        out, slopes = _exact_slopes(system, e, ec)
    else:
        of_inputs = lambda a, b: _increments(system, a, b)  # noqa: E731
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
    strengths' and the intervals' JVP rules, at about 11 times the scheduler's primal cost
    on this CPU backend, where forward mode through those rules runs at 20 to 35 times."""
    table = np.asarray(system.rule_support)
    one = jnp.ones_like(e)
    (mu_e, mu_ec), (s_e, s_ec) = jax.jvp(
        lambda a, b: _input_grades(system, a, b), (e, ec), (one, one)
    )
    rules = system.rules
    zero = jnp.zeros_like(mu_e[0])
    strengths, on_e, on_ec = [], [], []
    for o, j, members, _, terms in _set_terms(table, system.tnorm, mu_e, mu_ec, rules):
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

    layout = _triangle_layout(system.output_centres, system.output_universe, W.ndim - 2)
    # min(W, 1) as in _triangular_area_moment, with jnp.minimum's derivative.
    dWs = [d * _tnorm_partials("min", W, 1.0)[0] for d in dWs]
    W = jnp.minimum(W, 1.0)
    knots = _interval_knots(W[:, :-1], W[:, 1:], *layout[:2])
    area, moment = _assemble(layout, *_piecewise_integrals(W[:, :-1], W[:, 1:], knots),
                             W[:, 0], W[:, -1])
    centroid = _safe_ratio(moment, area, _midpoint(system, W.ndim - 2))
    ok = area > 0
    den = jnp.where(ok, area, 1.0)
    slopes = []
    for d in dWs:
        d_area, d_moment = _assemble(layout, *_plateau_tangents(knots, d[:, :-1], d[:, 1:]),
                                     d[:, 0], d[:, -1])
        # _safe_ratio's derivative, as jax.jvp of num / den gives it.
        slopes.append(jnp.where(ok, d_moment / den - d_area * moment / (den * den), 0.0))
    return centroid, tuple(slopes)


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


# ---------------------------------------------------------------------------------------
# The paper's system


def _parse_table(text: str) -> np.ndarray:
    index = {label: k for k, label in enumerate(LABELS_7)}
    return np.array([[index[cell] for cell in row.split()] for row in text.strip().splitlines()])


def paper_rule_indices(n_sets: int = 7) -> np.ndarray:
    """(3, n, n) consequent set index per (output, e-set, ec-set) of the paper's rule base.

    ``n_sets=7``: SPEC §5's tables. ``n_sets=5`` [choice; the paper's 5x5 table is
    unprinted]: rows and columns NB, NS, ZE, PS, PB = (0, 2, 3, 4, 6) of the 7x7 tables,
    each 7-level consequent k in {-3..3} mapped to round(2k/3) in {-2..2}.
    """
    tables = np.stack([_parse_table(_PAPER_RULES_7[name]) for name in ("dkp", "dki", "dkd")])
    if n_sets == 7:
        return tables
    if n_sets == 5:
        keep = np.array([0, 2, 3, 4, 6])
        level = tables[:, keep][:, :, keep] - 3
        return np.round(2 * level / 3).astype(int) + 2
    raise ValueError(f"paper_rule_indices n_sets is {n_sets!r}; expected 5 or 7")


def paper_system(
    family: str = "triangular",
    n_sets: int = 7,
    tnorm: str = "min",
    defuzz: str = "centroid",
    resolution: int = 101,
) -> FuzzySystem:
    """The paper's fuzzy gain scheduler, SPEC §5 (Tables 2–5).

    Universes [reconstructed]: e [-0.3, 0.3], ec [-1.5, 1.5], dkp [0, 3],
    dki [-0.005, 0.005], dkd [-1, 4]. ``n_sets`` centres evenly spaced from each universe's
    lower to its upper end; one-hot rules from the SPEC's tables (rows e, columns ec).

    Args:
        family: ``"triangular"`` (the paper's TMF) or ``"gaussian"`` (its "7-valued GMF";
            the widths are unprinted, so [choice] sigma = spacing / (2 sqrt(2 ln 2)):
            neighbouring sets cross at grade 0.5, as the triangles do).
        n_sets: 7 (NB, NM, NS, ZE, PS, PM, PB) or 5 (NB, NS, ZE, PS, PB; the "5-valued TMF",
            whose table is unprinted: [choice] see :func:`paper_rule_indices`).
        tnorm, defuzz, resolution: as in :class:`FuzzySystem`.

    The Gaussian and 5-set variants cannot reproduce the paper's Table 5 columns, since
    the paper prints neither the widths nor the 5x5 table.
    """
    if isinstance(n_sets, bool) or n_sets not in (5, 7):
        raise ValueError(f"paper_system n_sets is {n_sets!r}; expected 5 or 7")
    _check_choice("paper_system family", family, FAMILIES)
    n = int(n_sets)
    input_universe = np.array(_PAPER_INPUT_UNIVERSE)
    output_universe = np.array(_PAPER_OUTPUT_UNIVERSE)
    fractions = np.linspace(0.0, 1.0, n)

    def centres_of(universe: np.ndarray) -> np.ndarray:
        lo, hi = universe[:, :1], universe[:, 1:]
        return lo + (hi - lo) * fractions

    def widths_of(universe: np.ndarray) -> np.ndarray | None:
        if family != "gaussian":
            return None
        spacing = (universe[:, 1:] - universe[:, :1]) / (n - 1)
        return np.broadcast_to(spacing / (2 * math.sqrt(2 * math.log(2))), (len(universe), n))

    def as_leaf(value: np.ndarray | None) -> jax.Array | None:
        return None if value is None else jnp.asarray(value, dtype=float)

    rules = np.eye(n)[paper_rule_indices(n)]  # (3, n, n, n) one-hot
    return FuzzySystem(
        input_universe=as_leaf(input_universe),
        input_centres=as_leaf(centres_of(input_universe)),
        input_widths=as_leaf(widths_of(input_universe)),
        output_universe=as_leaf(output_universe),
        output_centres=as_leaf(centres_of(output_universe)),
        output_widths=as_leaf(widths_of(output_universe)),
        rules=as_leaf(rules),
        family=family,
        tnorm=tnorm,
        defuzz=defuzz,
        resolution=resolution,
        rule_support=_as_nested_tuple(paper_rule_indices(n)),
    )


def _as_nested_tuple(table: np.ndarray) -> tuple:
    return tuple(tuple(tuple(int(k) for k in row) for row in out) for out in table)
