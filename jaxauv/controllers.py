"""Dynamics-stage controllers: PID and fuzzy PID with feedback linearisation, backstepping.

Each controller is a PyTree with ``init() -> memory`` and
``step(memory, measurement, T) -> (memory, tau (3,), gains (3, 3))``, called once per sample.
``gains`` are the PID gains actually applied, [channel u/θ/ψ, (kp, ki, kd)] (zeros for
backstepping, which has none). The controller's ``model`` holds the m̃, d̃, W̃, G̃ML it
believes in: the nominal parameters ("PID 1", "Backstepping 1") or an inaccurate case.
The protocol and the batch-lane rules a controller must keep are
``jaxauv.interfaces.Controller``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxauv import fuzzy
from jaxauv._pytree import pytree_dataclass
from jaxauv.guidance import wrap_angle
from jaxauv.params import PlantParams


class Measurement(NamedTuple):
    """What a controller sees at a sample: the state and the guidance commands."""

    X: jax.Array  # state (10,)
    u_d: jax.Array  # desired surge [m/s], eq. (15)
    upsilon_d: jax.Array  # desired elevation [rad]
    chi_d: jax.Array  # desired course [rad]
    upsilon: jax.Array  # measured elevation [rad]
    chi: jax.Array  # measured course [rad]


def tracking_errors(m: Measurement) -> jax.Array:
    """e = (ud − u, υd − υ, wrap(χd − χ)), eq. (16), shape (3,)."""
    return jnp.stack([m.u_d - m.X[5], m.upsilon_d - m.upsilon, wrap_angle(m.chi_d - m.chi)])


@pytree_dataclass
class PIDGains:
    """Per-channel (u, θ, ψ) PID gains, each shape (3,)."""

    kp: jax.Array
    ki: jax.Array
    kd: jax.Array

    def matrix(self) -> jax.Array:
        """Gains as (3, 3) [channel, (kp, ki, kd)] (then any batch lanes)."""
        return jnp.stack(jnp.broadcast_arrays(self.kp, self.ki, self.kd), axis=1)


class PIDMemory(NamedTuple):
    e_prev: jax.Array  # e(k−1), (3,)
    e_sum: jax.Array  # Σ_{j<k} e(j), (3,)
    started: jax.Array  # False at k = 0, where ec(0) = 0


def _pid_init() -> PIDMemory:
    zeros = jnp.zeros(3, dtype=jnp.result_type(float))
    return PIDMemory(zeros, zeros, jnp.asarray(False))


def _pid_terms(memory: PIDMemory, e: jax.Array, T: jax.Array):
    """ec(k) = (e(k) − e(k−1))/T with ec(0) = 0 (eq. 17); Σe includes e(k), not times T."""
    ec = jnp.where(memory.started, (e - memory.e_prev) / T, 0.0)
    e_sum = memory.e_sum + e
    return ec, e_sum, PIDMemory(e, e_sum, jnp.ones_like(memory.started))


def feedback_linearised_torque(model: PlantParams, X: jax.Array, a: jax.Array) -> jax.Array:
    """τ of eq. (23)/(18): model terms cancelled, plus m̃·(PID output ``a``) per channel."""
    m = model
    _, _, _, theta, _, u, v, w, q, r = X
    return jnp.stack(
        [
            -m.m22 * v * r + m.m33 * w * q + m.d11 * u + m.m11 * a[0],
            -(m.m33 - m.m11) * u * w + m.d55 * q + m.W * m.GML * jnp.sin(theta) + m.m55 * a[1],
            (m.m22 - m.m11) * u * v + m.d66 * r + m.m66 * a[2],
        ]
    )


def _pid_output(gains: jax.Array, e, e_sum, ec) -> jax.Array:
    return gains[:, 0] * e + gains[:, 1] * e_sum + gains[:, 2] * ec


@pytree_dataclass
class PIDController:
    """PID with feedback linearisation, eq. (23) ("PID 1") / eq. (24) ("PID 2")."""

    gains: PIDGains
    model: PlantParams

    def init(self) -> PIDMemory:
        return _pid_init()

    def step(self, memory: PIDMemory, m: Measurement, T: jax.Array):
        e = tracking_errors(m)
        ec, e_sum, memory = _pid_terms(memory, e, T)
        k = self.gains.matrix()
        return memory, feedback_linearised_torque(self.model, m.X, _pid_output(k, e, e_sum, ec)), k


@pytree_dataclass
class FuzzyPIDController:
    """Fuzzy self-tuning PID, eqs. (18)–(19): k = k0 + h ⊙ Δk(g_e·e, g_ec·ec) per channel.

    ``input_scale`` (3, 2) = (g_e, g_ec) per channel and ``output_scale`` (3, 3) =
    (h_p, h_i, h_d) per channel (chosen: the paper prints none; see docs/model.md, 'Every
    reconstructed or chosen setting'); ``system`` is the fuzzy scheduler.
    """

    gains: PIDGains
    model: PlantParams
    system: fuzzy.FuzzySystem
    input_scale: jax.Array
    output_scale: jax.Array

    def init(self) -> PIDMemory:
        return _pid_init()

    def scheduled_gains(self, e: jax.Array, ec: jax.Array) -> jax.Array:
        """Gains (3, 3) [channel, (kp, ki, kd)] for errors e (3,) and rates ec (3,)."""
        # (output, channel) -> (channel, output); any batch lanes stay last.
        increments = fuzzy.increments(
            self.system, self.input_scale[:, 0] * e, self.input_scale[:, 1] * ec
        )
        return self.gains.matrix() + self.output_scale * jnp.swapaxes(increments, 0, 1)

    def step(self, memory: PIDMemory, m: Measurement, T: jax.Array):
        e = tracking_errors(m)
        ec, e_sum, memory = _pid_terms(memory, e, T)
        k = self.scheduled_gains(e, ec)
        return memory, feedback_linearised_torque(self.model, m.X, _pid_output(k, e, e_sum, ec)), k


class BacksteppingMemory(NamedTuple):
    previous: jax.Array  # (ud, υd, χd, qd, rd) at k − 1
    started: jax.Array


@pytree_dataclass
class BacksteppingController:
    """Backstepping, eqs. (25)–(26) with reconstructed virtual controls (the paper prints
    the torque laws only; see docs/model.md, 'Backstepping').

    qd = υ̇d + cθ(υd − υ), rd = cosθ (χ̇d + cψ wrap(χd − χ)); command derivatives are backward
    differences over one sample, zero at k = 0. ``k`` (5,) = (k1 … k5).
    """

    model: PlantParams
    c_theta: jax.Array
    c_psi: jax.Array
    k: jax.Array

    def init(self) -> BacksteppingMemory:
        return BacksteppingMemory(jnp.zeros(5, dtype=jnp.result_type(float)), jnp.asarray(False))

    def step(self, memory: BacksteppingMemory, m: Measurement, T: jax.Array):
        md = self.model
        _, _, _, theta, _, u, v, w, q, r = m.X
        k1, k2, k3, k4, k5 = self.k
        cos_theta = jnp.cos(theta)
        u_d, ups_d, chi_d = m.u_d, m.upsilon_d, m.chi_d
        u_d_prev, ups_d_prev, chi_d_prev, q_d_prev, r_d_prev = memory.previous

        def rate(now, before):
            return jnp.where(memory.started, (now - before) / T, 0.0)

        ups_d_dot = rate(ups_d, ups_d_prev)
        chi_d_dot = jnp.where(memory.started, wrap_angle(chi_d - chi_d_prev) / T, 0.0)
        q_d = ups_d_dot + self.c_theta * (ups_d - m.upsilon)
        r_d = cos_theta * (chi_d_dot + self.c_psi * wrap_angle(chi_d - m.chi))
        u_d_dot, q_d_dot, r_d_dot = rate(u_d, u_d_prev), rate(q_d, q_d_prev), rate(r_d, r_d_prev)

        tau = jnp.stack(
            [
                md.m11 * u_d_dot + md.m33 * w * q_d - md.m22 * v * r_d + md.d11 * u_d
                - k1 * (u - u_d),
                md.m55 * q_d_dot - md.m33 * w * u_d + md.m11 * u * w + md.d55 * q_d
                + md.W * md.GML * jnp.sin(theta) - k2 * (m.upsilon - ups_d) - k3 * (q - q_d),
                md.m66 * r_d_dot + md.m22 * v * u_d - md.m11 * u * v + md.d66 * r_d
                - k4 * wrap_angle(m.chi - chi_d) / cos_theta - k5 * (r - r_d),
            ]
        )
        previous = jnp.stack(jnp.broadcast_arrays(u_d, ups_d, chi_d, q_d, r_d))
        memory = BacksteppingMemory(previous, jnp.ones_like(memory.started))
        return memory, tau, jnp.zeros((3, 3) + tau.shape[1:], dtype=tau.dtype)
