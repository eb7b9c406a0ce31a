"""Environmental disturbances τw acting on the plant (paper eq. 21; docs/model.md, 'Disturbances').

A disturbance is a PyTree with two methods:

- ``sequence(n_samples, T)``: per-sample data computed once before the loop (a PyTree with
  leading axis n, or ``None``), e.g. a random process sampled at the control instants;
- ``force(t, plant, held)``: (τwu, τwv, τww [N], τwq, τwr [N m]) at time ``t`` for a plant with
  parameters ``plant``, ``held`` being this sample's slice of the sequence (zero-order hold).

``force`` is evaluated at every RK4 stage time. The protocol and the batch-lane rules a
disturbance must keep are ``jaxauv.interfaces.Disturbance``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxauv._pytree import pytree_dataclass
from jaxauv.params import PlantParams


def plant_masses(plant: PlantParams) -> jax.Array:
    """(m11, m22, m33, m55, m66), the inertia each disturbance channel scales with."""
    # broadcast: in a batch, one mass may vary while the others are shared (lane axis 1)
    return jnp.stack(jnp.broadcast_arrays(plant.m11, plant.m22, plant.m33, plant.m55, plant.m66))


@pytree_dataclass
class NoDisturbance:
    """τw = 0."""

    def sequence(self, n_samples: int, T: jax.Array):
        return None

    def force(self, t: jax.Array, plant: PlantParams, held=None) -> jax.Array:
        return jnp.zeros(5, dtype=jnp.result_type(t, float))


@pytree_dataclass
class PaperDisturbance:
    """τw* = c*·m*·d(t), d(t) = (1 + a sin(ωt + φ))·1[t_on ≤ t ≤ t_off], eq. (21).

    ``coefficients`` (5,) = (c_u, c_v, c_w, c_q, c_r); ``window`` (2,) = (t_on, t_off) [s];
    ``amplitude`` a; ``omega`` ω [rad/s]; ``phase`` φ [rad] (0 in the paper); m* are the
    plant's m11, m22, m33, m55, m66.
    """

    coefficients: jax.Array
    window: jax.Array
    amplitude: jax.Array = 0.1
    omega: jax.Array = 0.2
    phase: jax.Array = 0.0

    def envelope(self, t: jax.Array) -> jax.Array:
        """d(t), the common time profile."""
        on = (t >= self.window[0]) & (t <= self.window[1])
        return jnp.where(on, 1.0 + self.amplitude * jnp.sin(self.omega * t + self.phase), 0.0)

    def sequence(self, n_samples: int, T: jax.Array):
        return None

    def force(self, t: jax.Array, plant: PlantParams, held=None) -> jax.Array:
        return self.coefficients * plant_masses(plant) * self.envelope(t)


@pytree_dataclass
class SumDisturbance:
    """The sum of several disturbances (e.g. the paper's plus an ocean current)."""

    parts: tuple

    def sequence(self, n_samples: int, T: jax.Array):
        return tuple(p.sequence(n_samples, T) for p in self.parts)

    def force(self, t: jax.Array, plant: PlantParams, held=None) -> jax.Array:
        held = held if held is not None else (None,) * len(self.parts)
        return sum(p.force(t, plant, h) for p, h in zip(self.parts, held, strict=True))


EXAMPLE1_COEFFICIENTS = (0.02, 0.05, 0.05, 0.02, 0.2)
EXAMPLE1_WINDOW = (160.0, 350.0)
EXAMPLE2_COEFFICIENTS = (-0.5, 0.02, 0.02, -0.15, -0.15)
EXAMPLE2_WINDOW = (70.0, 140.0)


@pytree_dataclass
class GaussMarkovCurrent:
    """First-order Gauss–Markov ocean-current load, sampled exactly at the control instants.

    Per axis j of (u, v, w, q, r) the load x_j [N or N m] is an Ornstein–Uhlenbeck process with
    time constant τ_j [s] and stationary standard deviation σ_j (``intensity``). Its exact
    discretisation over one control period T is

        x_{k+1} = e^{−T/τ} x_k + σ √(1 − e^{−2T/τ}) ξ_k,   ξ_k ~ N(0, 1),

    started from the stationary law x_0 ~ N(0, σ²); ``sequence`` draws x_0 … x_{n−1} from
    ``key`` and ``force`` holds x_k over [kT, (k+1)T) (zero-order hold, like τ).

    ``time_constant`` (5,) τ > 0 [s]; ``intensity`` (5,) σ ≥ 0 [N, N, N, N m, N m];
    ``key`` raw PRNG key data (``jax.random.key_data``, uint32), so a batch of currents is a
    stack of keys. The key is an integer leaf: differentiate with respect to other fields.
    """

    time_constant: jax.Array
    intensity: jax.Array
    key: jax.Array

    def sequence(self, n_samples: int, T: jax.Array) -> jax.Array:
        """x_k for k = 0 … n−1, shape (n, 5)."""
        dtype = jnp.result_type(self.intensity, float)
        decay = jnp.exp(-T / self.time_constant)
        drive = self.intensity * jnp.sqrt(-jnp.expm1(-2.0 * T / self.time_constant))
        # One PRNG call for x_0's and every ξ_k's normal numbers.
        z = jax.random.normal(jax.random.wrap_key_data(self.key), (n_samples, 5), dtype)
        x0, xi = self.intensity * z[0], z[1:]

        def step(x, xi_k):
            x_next = decay * x + drive * xi_k
            return x_next, x_next

        _, rest = jax.lax.scan(step, x0, xi)
        return jnp.concatenate([x0[None], rest], axis=0)

    def force(self, t: jax.Array, plant: PlantParams, held=None) -> jax.Array:
        return held
