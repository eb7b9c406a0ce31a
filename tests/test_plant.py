"""The plant and the reference discretisation (SPEC §1, §6) against SciPy's ``solve_ivp``."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _private import _state_rate
from scipy.integrate import solve_ivp

from jaxauv.closed_loop import rk4_hold
from jaxauv.scenario import paper_scenario

HOLD = 0.05  # s, the zero-order-hold interval of the input sequence (the paper's T)
N_HOLDS = 200  # 10 s
START = 2000  # sample of the closed-loop run the replay starts from (t = 100 s)


def _scenario():
    """The ellipse example with the nominal PID. Its disturbance window is [70, 140] s, so the
    replay below (t = 100 … 110 s) runs under a disturbance that is smooth in t."""
    return paper_scenario("ellipse", "pid1")


def _replay(scenario):
    """A fixed input sequence in the vehicle's normal regime: the τ the nominal PID applied in
    closed loop from t = 100 s, with the state it started from. Replayed open loop, it keeps
    the vehicle turning and diving (the open-loop plant is unstable in pitch, so a replay from
    the initial transient would tumble through θ = −π/2 and compare nothing)."""
    from jaxauv import simulate

    closed = simulate(scenario.__class__(**{**scenario.__dict__, "n_samples": START + N_HOLDS}))
    X0, s0 = np.asarray(closed.state[START]), float(closed.s[START])
    return (X0, s0), np.asarray(closed.tau[START:])


def _rk4_run(scenario, start, taus, substeps):
    """Our RK4-with-hold, ``substeps`` steps per hold interval; (X, s) at each boundary."""
    h = HOLD / substeps

    @jax.jit
    def hold_step(X, s, t0, tau):
        for j in range(substeps):
            X, s = rk4_hold(scenario, tau, None, t0 + j * h, X, s, h)
        return X, s

    X, s = map(jnp.asarray, start)
    out = [np.append(np.asarray(X), float(s))]
    for k, tau in enumerate(taus):
        X, s = hold_step(X, s, (START + k) * HOLD, jnp.asarray(tau))
        out.append(np.append(np.asarray(X), float(s)))
    return np.array(out)


def _scipy_run(scenario, start, taus):
    """solve_ivp (DOP853, tight tolerances), restarted at every hold boundary where τ jumps."""
    rate = jax.jit(lambda tau, t, X, s: _state_rate(scenario, tau, None, t, X, s))

    def f(t, y, tau):
        Xdot, sdot = rate(tau, t, y[:10], y[10])
        return np.append(np.asarray(Xdot), float(sdot))

    y = np.append(*start)
    out = [y]
    for k, tau in enumerate(taus):
        sol = solve_ivp(
            f, ((START + k) * HOLD, (START + k + 1) * HOLD), y,
            method="DOP853", rtol=1e-12, atol=1e-12,
            args=(jnp.asarray(tau),),
        )
        y = sol.y[:, -1]
        out.append(y)
    return np.array(out)


@pytest.fixture(scope="module")
def runs():
    scenario = _scenario()
    start, taus = _replay(scenario)
    reference = _scipy_run(scenario, start, taus)
    ours = {n: _rk4_run(scenario, start, taus, n) for n in (1, 2, 4, 8)}
    return reference, ours


def test_plant_matches_solve_ivp(runs):
    reference, ours = runs
    scale = np.maximum(np.abs(reference).max(axis=0), 1.0)
    err = np.abs(ours[8] - reference).max(axis=0) / scale
    print("max relative error per component, RK4 h = T/8:", err)
    # RK4 at h = T/8 on dynamics with time constants of seconds: local error ~h^5 gives
    # ~1e-11 relative over 10 s; 1e-9 leaves margin for the solve_ivp tolerance (1e-12).
    assert err.max() < 1e-9, err


def test_rk4_is_fourth_order(runs):
    reference, ours = runs
    errors = {n: np.abs(ours[n][-1] - reference[-1]).max() for n in (1, 2, 4)}
    orders = [np.log2(errors[1] / errors[2]), np.log2(errors[2] / errors[4])]
    # Halving h must shrink the global error ~16x: measured order 4 ± 0.3 (issue 2).
    for order in orders:
        assert abs(order - 4.0) < 0.3, (errors, orders)


def test_unforced_vehicle_decelerates_and_keeps_heading():
    """A sanity check independent of SciPy: with τ = τw = 0 and level flight, surge decays
    as u' = −(d11/m11) u exactly (v = w = q = r = 0 stay 0)."""
    scenario = paper_scenario("tanh", "pid1")
    p = scenario.plant
    X = jnp.array([0.0, 0.0, 0.0, 0.0, 0.3, 2.0, 0.0, 0.0, 0.0, 0.0])
    zero = jnp.zeros(3)
    from jaxauv.plant import dynamics

    Xdot = dynamics(p, X, zero, jnp.zeros(5))
    np.testing.assert_allclose(Xdot[5], -p.d11 / p.m11 * 2.0, rtol=1e-15)
    np.testing.assert_allclose(Xdot[6:], 0.0, atol=0.0)
    np.testing.assert_allclose(Xdot[:2], 2.0 * np.array([np.cos(0.3), np.sin(0.3)]), rtol=1e-15)


def _reference_rates(p, X, tau, tau_w):
    """Eqs. (2)–(3) once more, written independently of ``jaxauv.plant`` (no hand-written
    derivative), for JAX's own autodiff to differentiate."""
    _, _, _, th, ps, u, v, w, q, r = (X[i] for i in range(10))
    c, s = jnp.cos(th), jnp.sin(th)
    hor = u * c + w * s
    return jnp.stack([
        hor * jnp.cos(ps) - v * jnp.sin(ps), hor * jnp.sin(ps) + v * jnp.cos(ps), -u * s + w * c,
        q, r / c,
        (p.m22 * v * r - p.m33 * w * q - p.d11 * u + tau[0] + tau_w[0]) / p.m11,
        (-p.m11 * u * r - p.d22 * v + tau_w[1]) / p.m22,
        (p.m11 * u * q - p.d33 * w + tau_w[2]) / p.m33,
        ((p.m33 - p.m11) * u * w - p.d55 * q - p.W * p.GML * s + tau[1] + tau_w[3]) / p.m55,
        ((p.m11 - p.m22) * u * v - p.d66 * r + tau[2] + tau_w[4]) / p.m66,
    ])


def _plant_point(lanes=5, seed=0):
    """A state, τ and τw in the batch-last layout (10, lanes), with the plant's parameters
    shared across the lanes (a lane axis of 1), as the batch loop holds them; and random
    tangents of each, the parameters' included."""
    from jaxauv.params import nominal

    rng = np.random.default_rng(seed)
    X = jnp.asarray(rng.normal(size=(10, lanes)) * [[10], [10], [5], [0.4], [3], [2], [0.3],
                                                     [0.3], [0.1], [0.1]])
    tau = jnp.asarray(rng.normal(size=(3, lanes)) * 50)
    tau_w = jnp.asarray(rng.normal(size=(5, lanes)))
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], nominal())
    primals = (p, X, tau, tau_w)
    tangents = jax.tree_util.tree_map(lambda x: jnp.asarray(rng.normal(size=x.shape)), primals)
    return primals, tangents


@pytest.mark.slow
def test_dynamics_derivatives_equal_autodiff_of_the_equations():
    """The plant's written-out JVP rule against JAX's autodiff of eqs. (2)–(3) written
    independently: forward mode in every input at once (parameters included), reverse mode
    (the transpose a gradient runs), and with the parameters' tangent absent (the rule's
    other path). Both sides are the same products in another order, so they agree to
    rounding: 1e-13 relative to each output row's scale."""
    from jaxauv.plant import dynamics

    primals, tangents = _plant_point()
    out, d_out = jax.jit(lambda p, t: jax.jvp(dynamics, p, t))(primals, tangents)
    ref, d_ref = jax.jvp(_reference_rates, primals, tangents)
    np.testing.assert_allclose(out, ref, rtol=1e-14, atol=0)
    scale = np.abs(d_ref).max(axis=1, keepdims=True)
    assert np.abs(d_out - d_ref).max() <= 1e-13 * scale.max()
    assert np.all(np.abs(d_out - d_ref) <= 1e-13 * scale)

    p, X, tau, tau_w = primals
    state_only = jax.jvp(lambda x: dynamics(p, x, tau, tau_w), (X,), (tangents[1],))[1]
    state_ref = jax.jvp(lambda x: _reference_rates(p, x, tau, tau_w), (X,), (tangents[1],))[1]
    assert np.all(np.abs(state_only - state_ref) <= 1e-13 * np.abs(state_ref).max(1, keepdims=True))

    cotangent = jnp.asarray(np.random.default_rng(1).normal(size=out.shape))
    grads = jax.vjp(dynamics, *primals)[1](cotangent)
    grads_ref = jax.vjp(_reference_rates, *primals)[1](cotangent)
    for g, r in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(grads_ref),
                    strict=True):
        assert g.shape == r.shape
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-13 * np.abs(r).max())


def test_dynamics_derivative_matches_central_differences():
    """The JVP along a random direction of (state, τ, τw) against a central difference of the
    rates: h = 1e-5 relative leaves truncation O(h²) and rounding ~1e-16/h, both under 1e-8
    of the tangent's scale."""
    from jaxauv.plant import dynamics

    (p, X, tau, tau_w), (_, dX, d_tau, d_tau_w) = _plant_point(lanes=3, seed=2)
    _, d_out = jax.jvp(lambda *a: dynamics(p, *a), (X, tau, tau_w), (dX, d_tau, d_tau_w))
    h = 1e-5
    at = lambda k: dynamics(p, X + k * h * dX, tau + k * h * d_tau, tau_w + k * h * d_tau_w)  # noqa: E731
    fd = (at(1) - at(-1)) / (2 * h)
    assert np.abs(d_out - fd).max() <= 1e-8 * np.abs(fd).max()
