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
