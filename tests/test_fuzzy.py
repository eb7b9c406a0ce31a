"""Tests of the Mamdani fuzzy gain scheduler (SPEC §5) against the paper and scikit-fuzzy."""

from __future__ import annotations

from dataclasses import replace
from decimal import Decimal

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import skfuzzy as fuzz
from conftest import tree_allclose

from jaxauv.fuzzy import (
    FuzzySystem,
    aggregated_output,
    firing_strengths,
    infer,
    membership,
    output_set_strengths,
    paper_system,
)

# SPEC §5 rule tables, rows = e, columns = ec, typed in again here so that a transcription or
# orientation slip in jaxauv.fuzzy shows up against scikit-fuzzy.
LABELS = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
SPEC_TABLES = [
    """PB PB PM PM PS ZE ZE / PB PB PM PS PS ZE NS / PB PM PM PS ZE NS NS /
       PB PM PS ZE NS NM NM / PS PS ZE NS NS NM NM / PS ZE NS NM NM NM NB /
       ZE ZE NM NM NM NB NB""",
    """NB NB NM NM NS ZE ZE / NB NB NM NS NS ZE ZE / NB NM NS NS ZE PS PS /
       NM NM NS ZE PS PM PM / NM NS ZE PS PS PM PB / ZE ZE PS PS PM PB PB /
       ZE ZE PS PM PM PB PB""",
    """PS NS NB NB NB NM PS / PS NS NB NM NM NS ZE / ZE NS NM NM NS NS ZE /
       ZE NS NS NS NS NS ZE / ZE ZE ZE ZE ZE ZE ZE / PS NS PS PS PS PB PB /
       PS PM PM PM PS PS PB""",
]
RULE_INDEX = np.array(
    [[[LABELS.index(c) for c in row.split()] for row in t.split("/")] for t in SPEC_TABLES]
)
E_UNIVERSE, EC_UNIVERSE = (-0.3, 0.3), (-1.5, 1.5)
OUT_UNIVERSES = [(0.0, 3.0), (-0.005, 0.005), (-1.0, 4.0)]
WIDTHS = np.array([hi - lo for lo, hi in OUT_UNIVERSES])
WEIGHTS = 1.0 / WIDTHS  # puts the three outputs on one scale in scalar losses

# Module-level jitted entry points, so tests with equal shapes share one compilation.
jit_infer = jax.jit(infer)
jit_firing_strengths = jax.jit(firing_strengths)
jit_output_set_strengths = jax.jit(output_set_strengths)
jit_aggregated_output = jax.jit(aggregated_output)
jit_membership = jax.jit(membership, static_argnums=0)

TABLE5 = [
    ((0.07, -0.1), ("1.31", "0.00062", "1.22")),
    ((-0.07, -0.1), ("1.96", "-0.00111", "0.113")),
    ((-0.07, 0.1), ("1.69", "-0.00062", "0.113")),
    ((0.07, 0.1), ("1.17", "0.00111", "1.22")),
]


# ---------------------------------------------------------------------------------------
# numpy / scikit-fuzzy reference


def centres(lo, hi, n=7):
    return np.linspace(lo, hi, n)


def tri_abc(c, j):
    """scikit-fuzzy trimf parameters of set j: feet at the neighbours, half triangles at ends."""
    return [c[max(j - 1, 0)], c[j], c[min(j + 1, len(c) - 1)]]


def ref_input_grades(e, ec):
    """(N, 7) grades of clipped e and ec, via fuzz.trimf evaluated at the points."""
    grades = []
    for x, (lo, hi) in ((e, E_UNIVERSE), (ec, EC_UNIVERSE)):
        x = np.clip(x, lo, hi)
        c = centres(lo, hi)
        grades.append(np.stack([fuzz.trimf(x, tri_abc(c, j)) for j in range(7)], axis=-1))
    return grades


def ref_activations(e, ec):
    mu_e, mu_ec = ref_input_grades(e, ec)
    return np.fmin(mu_e[:, :, None], mu_ec[:, None, :])


def ref_output_sets(o, y):
    c = centres(*OUT_UNIVERSES[o])
    return np.stack([fuzz.trimf(y, tri_abc(c, j)) for j in range(7)])  # (7, m)


def ref_aggregated_by_rules(act, o, y):
    """Mamdani aggregation rule by rule: max over rules of min(activation, consequent)."""
    sets = ref_output_sets(o, y)
    mu = np.zeros((act.shape[0], len(y)))
    for a in range(7):
        for b in range(7):
            consequent = sets[RULE_INDEX[o, a, b]]
            mu = np.fmax(mu, np.fmin(act[:, a, b, None], consequent[None, :]))
    return mu


def ref_aggregated_by_sets(set_grades, strengths):
    """max_j min(W_j, mu_j(y)) for strengths (N, n) and set grades (n, m)."""
    mu = np.zeros((strengths.shape[0], set_grades.shape[1]))
    for j in range(set_grades.shape[0]):
        mu = np.fmax(mu, np.fmin(strengths[:, j, None], set_grades[j][None, :]))
    return mu


def ref_strengths(act, o):
    """(N, 7) W_j: max activation over the rules whose consequent is set j."""
    w = np.zeros((act.shape[0], 7))
    for a in range(7):
        for b in range(7):
            j = RULE_INDEX[o, a, b]
            w[:, j] = np.fmax(w[:, j], act[:, a, b])
    return w


def linear_centroid(y, mu):
    """Centroid of the linear interpolant of (y, mu): fuzz.defuzz "centroid", vectorised."""
    y1, y2, f1, f2 = y[:-1], y[1:], mu[..., :-1], mu[..., 1:]
    dy = y2 - y1
    area = np.sum(0.5 * dy * (f1 + f2), axis=-1)
    moment = np.sum(dy / 6 * ((2 * y1 + y2) * f1 + (y1 + 2 * y2) * f2), axis=-1)
    return moment / area


def random_inputs(seed, n, spread=(0.5, 2.5)):
    """e, ec uniform on intervals wider than the universes, so clipping is exercised."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-spread[0], spread[0], n), rng.uniform(-spread[1], spread[1], n)


# ---------------------------------------------------------------------------------------
# 1. The paper's Table 5


def test_table5_seven_valued_tmf():
    e, ec = np.array([inputs for inputs, _ in TABLE5]).T
    out = np.asarray(jit_infer(paper_system(), e, ec))
    for (inputs, printed), row in zip(TABLE5, out, strict=True):
        for value, text in zip(row, printed, strict=True):
            # Agreement to the printed digits: within half a unit of the last printed digit.
            half_unit = 0.5 * 10.0 ** Decimal(text).as_tuple().exponent
            assert abs(value - float(text)) <= half_unit, (inputs, value, text)


# ---------------------------------------------------------------------------------------
# 2. Against scikit-fuzzy


def test_membership_and_activations_match_skfuzzy():
    e, ec = random_inputs(0, 10_000)
    system = paper_system()
    act = np.asarray(jit_firing_strengths(system, e, ec))
    mu_e = np.asarray(
        jit_membership("triangular", system.input_centres[0], None, np.clip(e, *E_UNIVERSE))
    )
    ref_mu_e, _ = ref_input_grades(e, ec)
    # Same piecewise-linear formula, different operation order: round-off only.
    np.testing.assert_allclose(mu_e, ref_mu_e, rtol=0, atol=1e-12)
    np.testing.assert_allclose(act, ref_activations(e, ec), rtol=0, atol=1e-12)
    # interp_membership on a 601-point grid holding every centre is exact for triangles.
    grid = np.linspace(*E_UNIVERSE, 601)
    c = centres(*E_UNIVERSE)
    for j in range(7):
        mf = fuzz.trimf(grid, tri_abc(c, j))
        interp = fuzz.interp_membership(grid, mf, np.clip(e, *E_UNIVERSE))
        np.testing.assert_allclose(mu_e[:, j], interp, rtol=0, atol=1e-12)  # round-off only


def test_centroid_matches_skfuzzy_mamdani():
    e, ec = random_inputs(1, 10_000)
    out = np.asarray(jit_infer(paper_system(), e, ec))
    act = ref_activations(e, ec)
    for o, (lo, hi) in enumerate(OUT_UNIVERSES):
        y = np.linspace(lo, hi, 101)
        mu = ref_aggregated_by_rules(act, o, y)
        expected = np.sum(mu * y, axis=1) / np.sum(mu, axis=1)
        # Identical arithmetic up to summation order: differences are round-off (~1e-15).
        np.testing.assert_allclose(out[:, o], expected, rtol=0, atol=1e-9)


def test_aggregated_output_and_set_strengths_match_reference():
    e, ec = random_inputs(2, 500)
    system = paper_system()
    y = np.stack([np.linspace(lo, hi, 101) for lo, hi in OUT_UNIVERSES])
    agg = np.asarray(jit_aggregated_output(system, e, ec, y))
    strengths = np.asarray(jit_output_set_strengths(system, e, ec))
    act = ref_activations(e, ec)
    for o in range(3):
        # Both are exact max/min compositions of the same grades: round-off only.
        np.testing.assert_allclose(agg[:, o], ref_aggregated_by_rules(act, o, y[o]), atol=1e-12)
        np.testing.assert_allclose(strengths[:, o], ref_strengths(act, o), atol=1e-12)


# ---------------------------------------------------------------------------------------
# 3. The exact centroid


def test_linear_centroid_helper_is_skfuzzy_centroid():
    y = np.linspace(0.0, 3.0, 2001)
    mu = ref_aggregated_by_rules(ref_activations(*random_inputs(3, 3)), 0, y)
    for row in mu:
        # Same formula, vectorised: round-off only.
        assert abs(linear_centroid(y, row) - fuzz.defuzz(y, row, "centroid")) < 1e-12


def test_exact_triangular_matches_fine_grid():
    e, ec = random_inputs(4, 300)
    out = np.asarray(jit_infer(paper_system(defuzz="exact"), e, ec))
    act = ref_activations(e, ec)
    for o, (lo, hi) in enumerate(OUT_UNIVERSES):
        y = np.linspace(lo, hi, 20_001)
        mu = ref_aggregated_by_sets(ref_output_sets(o, y), ref_strengths(act, o))
        # The brief's 1e-6, made relative to each width (dki's is 0.01): the 20,001-point
        # interpolant misses kinks by O(h^2), measured 7e-9 of the width.
        np.testing.assert_allclose(out[:, o], linear_centroid(y, mu), rtol=0, atol=1e-6 * WIDTHS[o])


def test_exact_gaussian_matches_fine_grid():
    e, ec = random_inputs(5, 40)
    system = paper_system(family="gaussian", defuzz="exact")
    out = np.asarray(jit_infer(system, e, ec))
    strengths = np.asarray(jit_output_set_strengths(system, e, ec))
    for o, (lo, hi) in enumerate(OUT_UNIVERSES):
        y = np.linspace(lo, hi, 100_001)
        c, s = np.asarray(system.output_centres[o]), np.asarray(system.output_widths[o])
        sets = np.stack([fuzz.gaussmf(y, c[j], s[j]) for j in range(7)])
        expected = linear_centroid(y, ref_aggregated_by_sets(sets, strengths[:, o]))
        # 2001-point Simpson is only O(h^2) at the kinks min/max put in the set: measured
        # 4e-7 of the width against this (converged) reference.
        np.testing.assert_allclose(out[:, o], expected, rtol=0, atol=1e-6 * WIDTHS[o])


def test_exact_handles_centres_inside_and_beyond_universe():
    """Shoulders inside the universe and sets that overhang it, against a fine grid."""
    system = shifted_exact_system()
    e, ec = random_inputs(6, 50)
    out = np.asarray(jit_infer(system, e, ec))
    y = np.stack([np.linspace(lo, hi, 20_001) for lo, hi in OUT_UNIVERSES])
    mu = np.asarray(jit_aggregated_output(system, e, ec, y))
    for o in range(3):
        # Fine-grid linear interpolant, as above: O(h^2) at kinks.
        np.testing.assert_allclose(
            out[:, o], linear_centroid(y[o], mu[:, o]), rtol=0, atol=1e-6 * WIDTHS[o]
        )


# ---------------------------------------------------------------------------------------
# 4. Gradients


# Gaussian + product + centre_of_sets is covered by the finite-difference test below.
GRAD_CASES = [
    ("triangular", "min", "centroid"),
    ("triangular", "min", "exact"),
    ("triangular", "min", "centre_of_sets"),
    ("gaussian", "product", "exact"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("family", "tnorm", "defuzz"), GRAD_CASES)
def test_gradients_are_finite(family, tnorm, defuzz):
    system = paper_system(family=family, tnorm=tnorm, defuzz=defuzz)
    e, ec = random_inputs(7, 64)

    def loss(s):
        return jnp.sum(infer(s, e, ec) * WEIGHTS)

    grads = jax.jit(jax.grad(loss))(system)
    for name in ("output_centres", "input_centres", "rules", "output_universe"):
        g = np.asarray(getattr(grads, name))
        assert np.all(np.isfinite(g)), name
    # A test that cannot fail is a defect: the gradient must actually reach these leaves.
    assert np.any(np.asarray(grads.output_centres) != 0)
    assert np.any(np.asarray(grads.input_centres) != 0)
    assert np.any(np.asarray(grads.rules) != 0)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("family", "tnorm", "defuzz"),
    [("triangular", "min", "exact"), ("triangular", "product", "centroid"),
     ("gaussian", "product", "exact")],
)
def test_rule_table_path_equals_the_dense_max(family, tnorm, defuzz):
    """The static rule table's unrolled maxima (with their hand-written JVP) against the
    dense max over every (rule, output set) product: equal values and gradients. Where no rule
    of a set fires, its strength is a max of products tied at zero, whose derivative the dense
    max spreads over all 49 products and the table over the set's own; that differs only where
    a zero activation moves (inputs clipped onto an end centre, a foot of a triangle) and for
    the weights off the table. So the inputs stay inside the universes, and the rule weights
    are compared on the table."""
    table = paper_system(family=family, tnorm=tnorm, defuzz=defuzz)
    dense = replace(table, rule_support=None)
    e, ec = random_inputs(11, 256, spread=(0.29, 1.45))

    def loss(s):
        return jnp.sum(infer(s, e, ec) * WEIGHTS)

    np.testing.assert_array_equal(
        jit_output_set_strengths(table, e, ec), jit_output_set_strengths(dense, e, ec)
    )
    grad = jax.jit(jax.grad(loss))
    g_table, g_dense = grad(table), grad(dense)
    on_table = np.asarray(table.rules) > 0
    np.testing.assert_allclose(np.asarray(g_table.rules)[on_table],
                               np.asarray(g_dense.rules)[on_table], rtol=1e-12, atol=1e-15)
    assert np.all(np.asarray(g_table.rules)[~on_table] == 0)
    for name in ("input_centres", "output_centres", "output_universe", "input_universe"):
        a, b = np.asarray(getattr(g_table, name)), np.asarray(getattr(g_dense, name))
        assert np.any(a != 0) or name == "input_universe", name  # not vacuous
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=name)


def random_direction(system, seed, rules_on_support=False):
    """A random direction in the system's leaves, each row in proportion to its own scale (so
    the e and dki rows move alike)."""
    leaves, treedef = jax.tree_util.tree_flatten(system)
    rng = np.random.default_rng(seed)
    direction = [
        rng.standard_normal(np.shape(x)) * np.sqrt(np.mean(np.square(x), axis=-1, keepdims=True))
        for x in leaves
    ]
    direction = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(d) for d in direction])
    if rules_on_support:
        # Moving a zero weight off zero is a kink of the max in W_j = max(a * rule): keep the
        # perturbation on the table's non-zero weights, where the map is smooth.
        direction = replace(direction, rules=direction.rules * system.rules)
    return direction


def directional_check(system, e, ec, seed, eps, rules_on_support=False):
    """Return (autodiff, central-difference) directional derivatives of every output."""
    direction = random_direction(system, seed, rules_on_support)

    def f(s):
        return infer(s, e, ec) * WEIGHTS

    _, tangent = jax.jit(lambda s, d: jax.jvp(f, (s,), (d,)))(system, direction)
    shifted = jax.jit(
        lambda k: f(jax.tree_util.tree_map(lambda x, d: x + k * eps * d, system, direction))
    )
    fd = (shifted(1.0) - shifted(-1.0)) / (2 * eps)
    return np.asarray(tangent), np.asarray(fd)


def test_centre_of_sets_gradient_matches_finite_differences():
    system = paper_system(family="gaussian", tnorm="product", defuzz="centre_of_sets")
    e, ec = random_inputs(8, 32, spread=(0.3, 1.5))
    tangent, fd = directional_check(system, e, ec, seed=9, eps=1e-6)
    assert np.all(np.isfinite(tangent))
    # Central differences of a smooth map: O(eps^2) truncation plus ~1e-10 round-off.
    np.testing.assert_allclose(tangent, fd, rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(tangent)) > 1e-3  # the check is not vacuous


def test_exact_triangular_gradient_matches_finite_differences():
    """The analytic piecewise integration differentiates correctly at generic points."""
    system = paper_system(defuzz="exact")
    e, ec = random_inputs(10, 32, spread=(0.3, 1.5))
    tangent, fd = directional_check(system, e, ec, seed=11, eps=1e-7, rules_on_support=True)
    # Piecewise smooth; generic points sit away from the kinks, so FD is O(eps^2) accurate.
    np.testing.assert_allclose(tangent, fd, rtol=1e-5, atol=1e-8)


def shifted_exact_system(n_sets=7):
    """Output sets moved so that universe ends cut intervals and shoulders lie inside."""
    base = paper_system(defuzz="exact", n_sets=n_sets)
    shifted = np.asarray(base.output_centres) * np.array([[0.8], [1.3], [0.9]]) + np.array(
        [[0.3], [0.0], [0.2]]
    )
    return replace(base, output_centres=jnp.asarray(shifted))


def test_exact_gradient_with_universe_cuts_is_a_one_sided_derivative():
    """The exact centroid's derivative through the universe limits (t_lo, t_hi inside an
    interval), which the paper's own layout never exercises. Some of these points sit on a
    kink (min/max ties), where one-sided differences disagree."""
    system = shifted_exact_system()
    e, ec = random_inputs(13, 32, spread=(0.3, 1.5))
    eps = 1e-7
    tangent, _ = directional_check(system, e, ec, seed=14, eps=eps, rules_on_support=True)
    direction = random_direction(system, 14, rules_on_support=True)  # the one checked above
    moved = jax.jit(
        lambda k: infer(jax.tree_util.tree_map(lambda x, d: x + k * d, system, direction), e, ec)
        * WEIGHTS
    )
    at = np.asarray(moved(0.0))
    right = (np.asarray(moved(eps)) - at) / eps
    left = (at - np.asarray(moved(-eps))) / eps
    tol = 1e-5 * np.abs(tangent) + 1e-7
    # Equal rule terms share a set's derivative alike (as jnp.max's derivative does), which at
    # such a tie is the mean of the one-sided derivatives; other kinks take one side.
    candidates = np.stack([right, left, 0.5 * (right + left)])
    assert np.all(np.min(np.abs(tangent - candidates), axis=0) <= tol)
    smooth = np.abs(right - left) <= tol
    assert smooth.mean() > 0.5 and np.max(np.abs(tangent)) > 1e-3  # mostly smooth, not vacuous


@pytest.mark.parametrize("defuzz", ["exact", "centroid", "centre_of_sets"])
def test_reverse_mode_is_the_transpose_of_forward_mode(defuzz):
    """<grad, d> = jvp(d) for every leaf at once: the hand-written derivatives (set strengths,
    interval integrals, sums over rows) give the same map forwards and backwards."""
    # Five sets (75 rule terms, not 147): the same code, compiled in half the time.
    system = replace(shifted_exact_system(n_sets=5), defuzz=defuzz)
    e, ec = (jnp.asarray(x) for x in random_inputs(15, 32, spread=(0.3, 1.5)))
    rng = np.random.default_rng(16)
    leaves, treedef = jax.tree_util.tree_flatten((system, e, ec))
    direction = jax.tree_util.tree_unflatten(
        treedef, [jnp.asarray(rng.standard_normal(np.shape(x))) for x in leaves]
    )
    cotangent = jnp.asarray(rng.standard_normal((32, 3)))

    def both(args, d, c):
        # One linearisation for both directions: the map has kinks (ties in min and max), and
        # two separately compiled programs may round a tie differently and take other sides.
        _, linear = jax.linearize(lambda a: infer(*a), args)
        (pulled,) = jax.linear_transpose(linear, args)(c)
        return linear(d), pulled

    forward, backward = jax.jit(both)((system, e, ec), direction, cotangent)
    lhs = float(jnp.sum(forward * cotangent))
    rhs = sum(
        float(jnp.sum(g * d))
        for g, d in zip(jax.tree_util.tree_leaves(backward), jax.tree_util.tree_leaves(direction),
                        strict=True)
    )
    assert abs(lhs) > 1e-3  # not vacuous
    np.testing.assert_allclose(rhs, lhs, rtol=1e-10)


FIXED_SYSTEM_CASES = [
    # The written-out partials (exact centroid, triangles, rule table), both t-norms, and the
    # universe cutting intervals; forward-mode partials for the other defuzzifiers and families.
    ("triangular", "min", "exact", False),
    ("triangular", "product", "exact", False),
    ("triangular", "min", "exact", True),
    ("triangular", "min", "centroid", False),
    ("triangular", "min", "centre_of_sets", False),
    ("gaussian", "product", "exact", False),
]


def kinked_inputs(system, seed, n):
    """Random e, ec with a third of them on kinks: beyond the universes (clipped), exactly on
    input centres (the grades' corners) and on the universe ends."""
    e, ec = random_inputs(seed, n)
    rng = np.random.default_rng(seed + 1)
    centres = np.asarray(system.input_centres)
    universe = np.asarray(system.input_universe)
    for x, row in ((e, 0), (ec, 1)):
        spots = np.concatenate([centres[row], universe[row]])
        pick = rng.random(n) < 0.35
        x[pick] = rng.choice(spots, pick.sum())
    return jnp.asarray(e), jnp.asarray(ec)


@pytest.mark.parametrize(("family", "tnorm", "defuzz", "shifted"), FIXED_SYSTEM_CASES)
def test_fixed_system_input_derivatives_equal_the_general_rules(family, tnorm, defuzz, shifted):
    """With the fuzzy system a constant, the increments' derivatives with respect to e and ec
    come from partials computed in the forward pass (``_scheduled_jvp``); where the system is
    differentiated too, from the set strengths' and intervals' JVP rules. Both must give the
    same input gradients, kinks and ties included."""
    system = shifted_exact_system() if shifted else paper_system(family, tnorm=tnorm)
    system = replace(system, defuzz=defuzz)
    e, ec = kinked_inputs(system, 21, 256)
    cotangent = jnp.asarray(np.random.default_rng(22).standard_normal((256, 3)))

    def loss(s, e, ec):
        return jnp.sum(infer(s, e, ec) * WEIGHTS * cotangent)

    fixed = jax.jit(jax.grad(lambda e, ec: loss(system, e, ec), argnums=(0, 1)))(e, ec)
    general = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))(system, e, ec)[1:]
    for a, b, name in zip(fixed, general, ("e", "ec"), strict=True):
        assert np.any(np.asarray(b) != 0), name  # not vacuous
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12,
                                   err_msg=name)


@pytest.mark.slow
def test_fixed_system_input_derivatives_match_finite_differences():
    """The written-out partials against central differences in e and ec, at generic points."""
    system = paper_system(defuzz="exact")
    e, ec = (jnp.asarray(x) for x in random_inputs(23, 64, spread=(0.3, 1.5)))
    f = jax.jit(lambda e, ec: infer(system, e, ec) * WEIGHTS)
    eps = 1e-7
    slopes = jax.jit(lambda e, ec, de, dec: jax.jvp(f, (e, ec), (de, dec))[1])
    for de, dec in ((1.0, 0.0), (0.0, 1.0)):
        tangent = slopes(e, ec, de * jnp.ones_like(e), dec * jnp.ones_like(ec))
        fd = (f(e + eps * de, ec + eps * dec) - f(e - eps * de, ec - eps * dec)) / (2 * eps)
        assert np.max(np.abs(np.asarray(tangent))) > 1e-2  # not vacuous
        np.testing.assert_allclose(np.asarray(tangent), np.asarray(fd), rtol=1e-5, atol=1e-7)


@pytest.mark.slow
def test_zero_membership_returns_midpoint_with_finite_gradient():
    base = paper_system(family="gaussian", tnorm="product", defuzz="centroid")
    # Sigmas so narrow that a point between centres has exp(-huge) = 0 in every set.
    narrow = replace(base, input_widths=base.input_widths * 1e-3)
    midpoint = np.mean(np.asarray(base.output_universe), axis=1)
    assert float(jnp.max(jit_firing_strengths(narrow, 0.05, 0.25))) == 0.0
    value_and_grad = jax.jit(jax.value_and_grad(lambda s: jnp.sum(infer(s, 0.05, 0.25) * WEIGHTS)))
    for defuzz in ("centroid", "exact", "centre_of_sets"):
        system = replace(narrow, defuzz=defuzz)
        # The defined fallback, exactly: the midpoint of each output universe.
        np.testing.assert_array_equal(jit_infer(system, 0.05, 0.25), midpoint)
        value, grads = value_and_grad(system)
        assert np.isfinite(value)
        assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(grads))


# ---------------------------------------------------------------------------------------
# 5. Transformations


@pytest.mark.slow
@pytest.mark.parametrize(
    ("family", "defuzz"),
    [
        ("triangular", "centroid"),
        ("triangular", "exact"),
        ("triangular", "centre_of_sets"),
        ("gaussian", "exact"),
    ],
)
def test_vmap_and_broadcasting_agree_with_scalar_calls(family, defuzz):
    system = paper_system(family=family, defuzz=defuzz)
    e, ec = (jnp.asarray(x) for x in random_inputs(12, 100))
    looped = np.stack([np.asarray(jit_infer(system, e[i], ec[i])) for i in range(100)])
    batched = jax.jit(jax.vmap(infer, in_axes=(None, 0, 0)))(system, e, ec)
    # Same computation, possibly fused differently by XLA: round-off only.
    assert tree_allclose(batched, looped, rtol=1e-12, atol=1e-15)
    assert tree_allclose(jit_infer(system, e, ec), looped, rtol=1e-12, atol=1e-15)


@pytest.mark.slow
def test_jit_and_scan_equal_eager():
    # One mode only: an eager run compiles every primitive separately, which is slow; the
    # exact centroid has the most intricate code path.
    system = paper_system(defuzz="exact")
    e, ec = (jnp.asarray(x) for x in random_inputs(14, 100))
    eager = infer(system, e, ec)
    scan = jax.jit(lambda s, e, ec: jax.lax.scan(lambda c, x: (c, infer(s, *x)), None, (e, ec))[1])
    # Same computation, possibly fused differently by XLA: round-off only.
    assert tree_allclose(jit_infer(system, e, ec), eager, rtol=1e-12, atol=1e-15)
    assert tree_allclose(scan(system, e, ec), eager, rtol=1e-12, atol=1e-15)


def test_vmap_over_systems():
    """Batched membership parameters (as a tuner would use) vmap like a batch of inputs."""
    base = paper_system(defuzz="exact")
    scales = jnp.linspace(0.8, 1.2, 5)

    def scaled(k):
        return replace(base, output_centres=base.output_centres * k)

    batched = jax.jit(jax.vmap(lambda k: infer(scaled(k), 0.07, -0.1)))(scales)
    scalar = jax.jit(lambda k: infer(scaled(k), 0.07, -0.1))
    looped = jnp.stack([scalar(k) for k in scales])
    assert tree_allclose(batched, looped, rtol=1e-12, atol=1e-15)  # round-off only
    assert float(jnp.ptp(batched[:, 0])) > 0.1  # the systems really differ


def test_broadcasting_inputs():
    system = paper_system()
    e = jnp.linspace(-0.3, 0.3, 4)[:, None]
    ec = jnp.linspace(-1.5, 1.5, 3)[None, :]
    out = jit_infer(system, e, ec)
    assert out.shape == (4, 3, 3)
    assert out.dtype == jnp.float64
    # Each broadcast entry is the scalar result: round-off only.
    np.testing.assert_allclose(out[2, 1], jit_infer(system, e[2, 0], ec[0, 1]), atol=1e-15)


# ---------------------------------------------------------------------------------------
# 6. Variants, 7. validation


@pytest.mark.slow
@pytest.mark.parametrize("defuzz", ["centroid", "exact", "centre_of_sets"])
@pytest.mark.parametrize(
    "variant", [dict(family="gaussian"), dict(n_sets=5), dict(family="gaussian", tnorm="product")]
)
def test_variants_are_finite_and_inside_universes(variant, defuzz):
    system = paper_system(defuzz=defuzz, **variant)
    e, ec = random_inputs(13, 2000)
    out = np.asarray(jit_infer(system, e, ec))
    lo, hi = np.asarray(system.output_universe).T
    assert np.all(np.isfinite(out))
    # A centroid of a set on [lo, hi] lies in [lo, hi]; allow round-off at the ends.
    assert np.all(out >= lo - 1e-12 * (hi - lo)) and np.all(out <= hi + 1e-12 * (hi - lo))
    # Not a constant map: the scheduler responds to its inputs.
    assert np.all(np.ptp(out, axis=0) > 0.1 * (hi - lo))


def test_five_set_rules_derived_from_seven():
    system = paper_system(n_sets=5)
    rules = np.asarray(system.rules)
    assert rules.shape == (3, 5, 5, 5)
    keep = [0, 2, 3, 4, 6]
    expected = np.round(2 * (RULE_INDEX[:, keep][:, :, keep] - 3) / 3).astype(int) + 2
    np.testing.assert_array_equal(np.argmax(rules, axis=-1), expected)  # exact integers
    np.testing.assert_array_equal(rules.sum(axis=-1), 1.0)  # one-hot


def test_paper_system_layout():
    system = paper_system(family="gaussian")
    np.testing.assert_array_equal(np.argmax(np.asarray(system.rules), axis=-1), RULE_INDEX)
    # Neighbouring Gaussians cross at grade 0.5 halfway between centres (the [choice]).
    c, s = np.asarray(system.input_centres[0]), np.asarray(system.input_widths[0])
    mid = 0.5 * (c[2] + c[3])
    np.testing.assert_allclose(np.exp(-0.5 * ((mid - c[2]) / s[2]) ** 2), 0.5, rtol=1e-12)


def test_n_sets_6_is_refused():
    with pytest.raises(ValueError, match="6"):
        paper_system(n_sets=6)


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="family"):
        paper_system(family="trapezoid")
    with pytest.raises(ValueError, match="defuzz"):
        paper_system(defuzz="bisector")
    with pytest.raises(ValueError, match="tnorm"):
        paper_system(tnorm="lukasiewicz")
    gaussian = paper_system(family="gaussian")
    with pytest.raises(ValueError, match="input_widths"):
        infer(replace(gaussian, input_widths=None), 0.0, 0.0)
    with pytest.raises(ValueError, match="rules"):
        infer(replace(gaussian, rules=gaussian.rules[:, :5]), 0.0, 0.0)


def test_system_is_a_pytree_with_static_choices():
    system = paper_system(family="gaussian", tnorm="product", defuzz="exact")
    leaves = jax.tree_util.tree_leaves(system)
    assert len(leaves) == 7  # every array field is a traced leaf
    rebuilt = jax.tree_util.tree_map(lambda x: x, system)
    assert isinstance(rebuilt, FuzzySystem) and rebuilt.defuzz == "exact"
    assert tree_allclose(rebuilt, system)
