"""A researcher's own controller, path and disturbance, written outside the package from
``jaxauv.interfaces`` alone, run single, batched, under ``jit`` and ``grad``, and through
``jaxauv.montecarlo``."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxauv
from jaxauv.controllers import Measurement
from jaxauv.scenario import stack

N_SAMPLES = 300  # 15 s at T = 0.05 s


# The public helpers a researcher's component is written with (any PyTree registered as a
# custom node works too; not register_dataclass, see jaxauv.interfaces, "PyTrees").
pytree, static = jaxauv.pytree_dataclass, jaxauv.static_field


def wrap(a):
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)


@pytree
class SlidingModeController:
    """Sliding-mode control of surge, pitch and yaw with a boundary layer.

    Surfaces: σu = eu + λu·∫eu dt; σθ = λθ·(υd − υ) − q; σψ = λψ·cos θ·wrap(χd − χ) − r.
    Each channel's model terms are cancelled with the believed ``model`` and the surface is
    driven by m̃·k·tanh(σ/φ), so u̇, q̇, ṙ ≈ k·tanh(σ/φ). ``slope`` λ (3,) [1/s], ``gain`` k
    (3,) [m/s², rad/s², rad/s²], ``boundary`` φ (3,) [m/s, rad/s, rad/s].
    """

    model: jaxauv.PlantParams
    slope: jax.Array
    gain: jax.Array
    boundary: jax.Array

    def init(self):
        return jnp.zeros(())  # ∫ eu dt [m]

    def step(self, memory, m: Measurement, T):
        md = self.model
        _, _, _, theta, _, u, v, w, q, r = m.X
        lam_u, lam_t, lam_p = self.slope
        e_u = m.u_d - u
        integral = memory + e_u * T
        sigma = jnp.stack(
            jnp.broadcast_arrays(
                e_u + lam_u * integral,
                lam_t * (m.upsilon_d - m.upsilon) - q,
                lam_p * jnp.cos(theta) * wrap(m.chi_d - m.chi) - r,
            )
        )
        drive = self.gain * jnp.tanh(sigma / self.boundary)
        tau = jnp.stack(
            [
                -md.m22 * v * r + md.m33 * w * q + md.d11 * u + md.m11 * drive[0],
                -(md.m33 - md.m11) * u * w + md.d55 * q + md.W * md.GML * jnp.sin(theta)
                + md.m55 * drive[1],
                (md.m22 - md.m11) * u * v + md.d66 * r + md.m66 * drive[2],
            ]
        )
        return integral, tau, jnp.zeros((3, 3) + tau.shape[1:], tau.dtype)


@pytree
class CatmullRomPath:
    """x = s; y(s), z(s) Catmull–Rom splines through waypoints every ``spacing`` metres.

    ``y_knots``, ``z_knots`` (K,) [m] are traced; ``spacing`` [m] is static. Knots are
    gathered by a one-hot sum over the knot axis (axis 0), which keeps any lanes apart.
    """

    y_knots: jax.Array
    z_knots: jax.Array
    spacing: float = static(default=20.0)

    def _spline(self, knots, i, u):
        K = knots.shape[0]
        ids = jnp.arange(K).reshape((K,) + (1,) * jnp.ndim(i))

        def pick(j):
            return jnp.sum(jnp.where(ids == jnp.clip(j, 0, K - 1), knots, 0.0), axis=0)

        p0, p1, p2, p3 = pick(i - 1), pick(i), pick(i + 1), pick(i + 2)
        return 0.5 * (
            2.0 * p1
            + (p2 - p0) * u
            + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u**2
            + (3.0 * p1 - p0 - 3.0 * p2 + p3) * u**3
        )

    def __call__(self, s):
        K = self.y_knots.shape[0]
        x = s / self.spacing
        i = jnp.clip(jnp.floor(jax.lax.stop_gradient(x)), 0, K - 2).astype(jnp.int32)
        u = x - i
        y, z = self._spline(self.y_knots, i, u), self._spline(self.z_knots, i, u)
        return jnp.stack(jnp.broadcast_arrays(s, y, z))


@pytree
class RampedWaveLoad:
    """τw = c ⊙ m* · ρ_k · sin(ωt + φ): a wave load per unit inertia (c (5,) [m/s², rad/s²]),
    switched on by a ramp ρ_k = min(1, kT/ramp) held over each sample (``sequence``)."""

    coefficients: jax.Array
    omega: jax.Array
    phase: jax.Array
    ramp: jax.Array

    def sequence(self, n_samples, T):
        k = jnp.arange(n_samples, dtype=jnp.result_type(float))
        return jnp.minimum(1.0, k * T / self.ramp)

    def force(self, t, plant, held=None):
        masses = jnp.stack(
            jnp.broadcast_arrays(plant.m11, plant.m22, plant.m33, plant.m55, plant.m66)
        )
        return self.coefficients * masses * held * jnp.sin(self.omega * t + self.phase)


def own_scenario(gain_scale=1.0, knot_shift=0.0, wave_scale=1.0, ramp=5.0, n_samples=N_SAMPLES):
    base = jaxauv.paper_scenario("tanh", "pid1")
    f64 = lambda x: jnp.asarray(x, dtype=float)  # noqa: E731
    controller = SlidingModeController(
        model=base.controller.model,
        slope=f64([0.05, 0.5, 0.5]),
        gain=f64([0.3, 0.05, 0.05]) * gain_scale,
        boundary=f64([0.2, 0.05, 0.05]),
    )
    path = CatmullRomPath(
        y_knots=f64([0.0, 3.0, 8.0, 10.0, 9.0, 6.0]) + knot_shift,
        z_knots=f64([0.0, 1.0, 2.0, 2.0, 1.5, 1.0]),
    )
    disturbance = RampedWaveLoad(
        coefficients=f64([0.005, 0.01, 0.005, 0.001, 0.002]) * wave_scale,
        omega=f64(0.5),
        phase=f64(0.3),
        ramp=f64(ramp),
    )
    return dataclasses.replace(
        base,
        path=path,
        controller=controller,
        disturbance=disturbance,
        initial_state=f64([-2.0, 1.0, 0.5, 0.0, 0.2, 1.5, 0.0, 0.0, 0.0, 0.0]),
        n_samples=n_samples,
        name="own",
    )


def test_components_satisfy_the_protocols():
    s = own_scenario()
    assert isinstance(s.controller, jaxauv.Controller)
    assert isinstance(s.path, jaxauv.Path)
    assert isinstance(s.disturbance, jaxauv.Disturbance)
    assert isinstance(s.plant, jaxauv.PlantParams)
    assert not isinstance(s.path, jaxauv.Controller)


def test_single_run_is_physically_sensible():
    traj = jaxauv.simulate(own_scenario())
    assert not bool(traj.status.diverged)
    assert np.all(np.isfinite(traj.state))
    surge_error = 2.0 - np.asarray(traj.state[:, 5])  # Ud = 2 m/s on a straight-ish path
    # The surge surface drives u from 1.5 m/s to about Ud within the 15 s.
    assert abs(surge_error[0]) == pytest.approx(0.5)
    assert abs(surge_error[-1]) < 0.05
    # The vehicle closes on the spline: the path-frame error shrinks.
    err = np.linalg.norm(np.asarray(traj.error), axis=1)
    assert err[-1] < 0.5 * err[0]


def _batch():
    # Members differ in every component's leaves; the plant and guidance stay shared, so
    # the batch holds both lane sizes (B and 1).
    return [
        own_scenario(gain_scale=g, knot_shift=k, wave_scale=w, ramp=r)
        for g, k, w, r in [(1.0, 0.0, 1.0, 5.0), (0.8, 0.5, 2.0, 3.0), (1.3, -0.7, 0.5, 8.0)]
    ]


def test_batch_equals_single_runs():
    members = _batch()
    batch = jaxauv.simulate_batch(stack(members))
    for i, scenario in enumerate(members):
        single = jaxauv.simulate(scenario)
        for name in ("state", "s", "error", "tau"):
            ours, ref = np.asarray(getattr(batch, name)[i]), np.asarray(getattr(single, name))
            # Rounding level relative to each field's scale: the batch layout changes only
            # XLA's vectorisation (as in test_closed_loop.test_vmap_equals_separate_runs).
            assert np.abs(ours - ref).max() <= 1e-12 * np.abs(ref).max(), name


@pytest.mark.slow
def test_jit_equals_eager():
    scenario = own_scenario(n_samples=5)
    compiled = jaxauv.simulate(scenario)
    with jax.disable_jit():
        eager = jaxauv.simulate(scenario)
    for name in ("state", "error", "tau"):
        np.testing.assert_allclose(
            getattr(compiled, name), getattr(eager, name), rtol=1e-10, atol=1e-12
        )


def _with_parameters(scenario, x):
    """``scenario`` with one traced leaf of each own component set from ``x`` (3,)."""
    c, p, d = scenario.controller, scenario.path, scenario.disturbance
    return dataclasses.replace(
        scenario,
        controller=dataclasses.replace(c, gain=c.gain.at[2].set(x[0])),
        path=dataclasses.replace(p, y_knots=p.y_knots.at[2].set(x[1])),
        disturbance=dataclasses.replace(d, omega=x[2]),
    )


@pytest.mark.slow
def test_gradient_matches_central_differences():
    """d MSE / d (controller yaw gain k_ψ, waypoint y_2, wave frequency ω), one grad."""
    base = own_scenario(n_samples=200)

    def loss(x):
        return jaxauv.summarize(_with_parameters(base, x)).mse

    x0 = jnp.asarray([0.05, 8.0, 0.5])
    g = jax.jit(jax.grad(loss))(x0)
    assert np.all(np.isfinite(g)) and np.all(g != 0.0)
    for j in range(3):
        h = 1e-5 * max(1.0, abs(float(x0[j])))
        step = jnp.zeros(3).at[j].set(h)
        fd = (loss(x0 + step) - loss(x0 - step)) / (2.0 * h)
        # Central differences are O(h²) ≈ 1e-10 relative here; rounding of the two runs'
        # MSE (≈ 1e-15 relative) over 2h adds ≈ 1e-10: 1e-6 leaves a wide margin.
        np.testing.assert_allclose(g[j], fd, rtol=1e-6, err_msg=f"parameter {j}")


@pytest.mark.slow
def test_through_montecarlo():
    base = own_scenario(n_samples=200)
    spec = jaxauv.UncertaintySpec(
        current=jaxauv.CurrentUncertainty(
            time_constant=(20.0, 20.0, 20.0, 20.0, 20.0),
            intensity=(20.0, 20.0, 20.0, 50.0, 50.0),
        ),
        model_error=jaxauv.ModelErrorUncertainty(bounds=jnp.asarray([0.9, 1.1])),
        initial_state=jaxauv.InitialStateUncertainty(
            spread=jnp.asarray([1.0, 1.0, 0.5, 0.0, 0.05, 0.1, 0.0, 0.0, 0.0, 0.0])
        ),
    )
    result = jaxauv.montecarlo(base, 4, 7, uncertainty=spec, chunk_size=2)
    assert result.failures == 0
    members, _ = jaxauv.sample_scenarios(base, spec, 7, 4)
    # Each realisation is the single run of its sampled scenario (a SumDisturbance of the
    # wave load and the current): the custom parts hold their lanes inside a sum too.
    for i in range(4):
        member = jax.tree_util.tree_map(lambda x: x[i], members)  # noqa: B023
        alone = jaxauv.summarize(member)
        np.testing.assert_allclose(result.mse[i], alone.mse, rtol=1e-10)
        np.testing.assert_allclose(result.max_error[i], alone.max_error, rtol=1e-10)
    assert len(set(np.round(result.mse, 12))) == 4  # the realisations differ


@pytest.mark.slow
def test_own_driver_of_the_public_step_equals_rollout():
    """A researcher's own loop: ``jaxauv.step`` scanned from ``jaxauv.init`` over
    ``jaxauv.sample_inputs`` is the library's loop, and ``truncate`` leaves the forward run
    unchanged."""
    scenario = own_scenario(n_samples=100)

    @jax.jit
    def own_loop(scenario):
        carry, records = jax.lax.scan(
            lambda c, x: jaxauv.step(scenario, c, x),
            jaxauv.init(scenario),
            jaxauv.sample_inputs(scenario),
        )
        return jaxauv.summary_of(scenario, carry), records

    ours, records = own_loop(scenario)
    carry, ref_records = jax.jit(lambda s: jaxauv.rollout(s))(scenario)
    cut, cut_records = jax.jit(lambda s: jaxauv.rollout(s, truncate=25))(scenario)
    ref = jaxauv.summary_of(scenario, carry)
    for name in ("mse", "mae", "max_error", "control_effort"):
        # The same step in the same scan: equal to rounding (the programs may fuse apart).
        np.testing.assert_allclose(getattr(ours, name), getattr(ref, name), rtol=1e-13)
        np.testing.assert_allclose(
            getattr(jaxauv.summary_of(scenario, cut), name), getattr(ref, name), rtol=1e-13
        )
    np.testing.assert_allclose(records.state, ref_records.state, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(cut_records.state, ref_records.state, rtol=1e-13, atol=1e-13)
    with pytest.raises(ValueError, match="divisor"):
        jaxauv.rollout(scenario, truncate=30)
