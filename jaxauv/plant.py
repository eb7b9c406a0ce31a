"""5-DOF AUV plant: kinematics and kinetics, paper eqs. (2)–(3).

State ``X = (x, y, z, θ, ψ, u, v, w, q, r)`` (shape (10,)), input ``τ = (τu, τq, τr)``,
disturbance ``τw = (τwu, τwv, τww, τwq, τwr)``. Roll is neglected. NED frame: z is down.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxauv.params import PlantParams

STATE_NAMES = ("x", "y", "z", "theta", "psi", "u", "v", "w", "q", "r")


def inertial_velocity(X: jax.Array) -> jax.Array:
    """(ẋ, ẏ, ż) of the vehicle in the inertial frame, eq. (2), shape (3,)."""
    _, _, _, theta, psi, u, v, w, _, _ = X
    cth, sth, cps, sps = jnp.cos(theta), jnp.sin(theta), jnp.cos(psi), jnp.sin(psi)
    horizontal = u * cth + w * sth  # velocity component along the heading in the horizontal plane
    return jnp.stack([horizontal * cps - v * sps, horizontal * sps + v * cps, -u * sth + w * cth])


def dynamics(params: PlantParams, X: jax.Array, tau: jax.Array, tau_w: jax.Array) -> jax.Array:
    """Time derivative Ẋ (10,) of the state, eqs. (2)–(3).

    Args:
        params: the plant's parameters (Table 6).
        X: state (10,), SI units, angles in rad.
        tau: control (τu [N], τq [N m], τr [N m]), shape (3,).
        tau_w: disturbance (τwu, τwv, τww [N], τwq, τwr [N m]), shape (5,).
    """
    p = params
    _, _, _, theta, _, u, v, w, q, r = X
    tau_u, tau_q, tau_r = tau
    twu, twv, tww, twq, twr = tau_w
    xdot, ydot, zdot = inertial_velocity(X)
    u_dot = (p.m22 * v * r - p.m33 * w * q - p.d11 * u + tau_u + twu) / p.m11
    v_dot = (-p.m11 * u * r - p.d22 * v + twv) / p.m22
    w_dot = (p.m11 * u * q - p.d33 * w + tww) / p.m33
    q_dot = (
        (p.m33 - p.m11) * u * w - p.d55 * q - p.W * p.GML * jnp.sin(theta) + tau_q + twq
    ) / p.m55
    r_dot = ((p.m11 - p.m22) * u * v - p.d66 * r + tau_r + twr) / p.m66
    return jnp.stack(
        [xdot, ydot, zdot, q, r / jnp.cos(theta), u_dot, v_dot, w_dot, q_dot, r_dot]
    )


def flow_angles(X: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Course χ = atan2(ẏ, ẋ), flight-path elevation υ = atan(−ż/√(ẋ²+ẏ²)), speed U."""
    xdot, ydot, zdot = inertial_velocity(X)
    u, v, w = X[5], X[6], X[7]
    return (
        jnp.arctan2(ydot, xdot),
        jnp.arctan2(-zdot, jnp.hypot(xdot, ydot)),
        jnp.sqrt(u * u + v * v + w * w),
    )
