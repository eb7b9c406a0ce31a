"""5-DOF AUV plant: kinematics and kinetics, paper eqs. (2)–(3).

State ``X = (x, y, z, θ, ψ, u, v, w, q, r)`` (shape (10,)), input ``τ = (τu, τq, τr)``,
disturbance ``τw = (τwu, τwv, τww, τwq, τwr)``. Roll is neglected. NED frame: z is down.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from jaxauv._lanes import rows
from jaxauv.params import PlantParams

STATE_NAMES = ("x", "y", "z", "theta", "psi", "u", "v", "w", "q", "r")


def inertial_velocity(X: jax.Array) -> jax.Array:
    """(ẋ, ẏ, ż) of the vehicle in the inertial frame, eq. (2), shape (3,)."""
    _, _, _, theta, psi, u, v, w, _, _ = X
    cth, sth, cps, sps = jnp.cos(theta), jnp.sin(theta), jnp.cos(psi), jnp.sin(psi)
    horizontal = u * cth + w * sth  # velocity component along the heading in the horizontal plane
    return jnp.stack([horizontal * cps - v * sps, horizontal * sps + v * cps, -u * sth + w * cth])


@jax.custom_jvp
def dynamics(params: PlantParams, X: jax.Array, tau: jax.Array, tau_w: jax.Array) -> jax.Array:
    """Time derivative Ẋ (10,) of the state, eqs. (2)–(3).

    Args:
        params: the plant's parameters (Table 6).
        X: state (10,), SI units, angles in rad.
        tau: control (τu [N], τq [N m], τr [N m]), shape (3,).
        tau_w: disturbance (τwu, τwv, τww [N], τwq, τwr [N m]), shape (5,).

    Differentiated by a written-out rule (``_dynamics_jvp``), so that a gradient forms the
    state's cotangent as one array rather than one padded array per component.
    """
    return _rates(params, X, tau, tau_w)


def _rates(params: PlantParams, X: jax.Array, tau: jax.Array, tau_w: jax.Array) -> jax.Array:
    """Ẋ of eqs. (2)–(3): ``dynamics`` without its derivative rule."""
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


@functools.partial(dynamics.defjvp, symbolic_zeros=True)
def _dynamics_jvp(primals, tangents):
    """Ẋ's tangent written out row by row from the rows of the state's, the control's and the
    disturbance's tangents (each split off by one ``lax.split``, whose transpose is one
    concatenate: the reverse pass then forms each cotangent as one array, where the transposes
    of the ten component reads pad each back to the state's shape and add them). Where a plant
    parameter moves, its part is ``jax.jvp`` of the rates in the parameters."""
    params, X, tau, tau_w = primals
    d_params, dX, d_tau, d_tau_w = tangents
    is_zero = lambda t: type(t) is SymbolicZero  # noqa: E731
    out = _rates(params, X, tau, tau_w)
    p = params
    _, _, _, theta, psi, u, v, w, q, r = X
    cth, sth, cps, sps = jnp.cos(theta), jnp.sin(theta), jnp.cos(psi), jnp.sin(psi)
    horizontal = u * cth + w * sth
    xdot, ydot, zdot = horizontal * cps - v * sps, horizontal * sps + v * cps, -u * sth + w * cth
    dX = jnp.zeros_like(X) if is_zero(dX) else dX
    _, _, _, d_theta, d_psi, du, dv, dw, dq, dr = rows(dX)
    d_horizontal = du * cth + dw * sth + zdot * d_theta
    sec = 1.0 / cth
    rates = [
        d_horizontal * cps - dv * sps - ydot * d_psi,
        d_horizontal * sps + dv * cps + xdot * d_psi,
        -du * sth + dw * cth - horizontal * d_theta,
        dq,
        (dr + r * sth * sec * d_theta) * sec,
        (p.m22 * (dv * r + v * dr) - p.m33 * (dw * q + w * dq) - p.d11 * du) / p.m11,
        (-p.m11 * (du * r + u * dr) - p.d22 * dv) / p.m22,
        (p.m11 * (du * q + u * dq) - p.d33 * dw) / p.m33,
        ((p.m33 - p.m11) * (du * w + u * dw) - p.d55 * dq - p.W * p.GML * cth * d_theta)
        / p.m55,
        ((p.m11 - p.m22) * (du * v + u * dv) - p.d66 * dr) / p.m66,
    ]
    if not is_zero(d_tau):
        d_tu, d_tq, d_tr = rows(d_tau)
        rates[5] = rates[5] + d_tu / p.m11
        rates[8] = rates[8] + d_tq / p.m55
        rates[9] = rates[9] + d_tr / p.m66
    if not is_zero(d_tau_w):
        masses = (p.m11, p.m22, p.m33, p.m55, p.m66)
        for k, (row, m) in enumerate(zip(rows(d_tau_w), masses, strict=True)):
            rates[5 + k] = rates[5 + k] + row / m
    d_out = jnp.broadcast_to(jnp.stack(jnp.broadcast_arrays(*rates)), out.shape)
    param_leaves = jax.tree_util.tree_leaves(d_params, is_leaf=is_zero)
    if not all(is_zero(t) for t in param_leaves):
        d_params = jax.tree_util.tree_map(
            lambda x, t: jnp.zeros_like(x) if is_zero(t) else t, params, d_params,
            is_leaf=is_zero,
        )
        d_out = d_out + jax.jvp(lambda a: _rates(a, X, tau, tau_w), (params,), (d_params,))[1]
    return out, d_out


def flow_angles(X: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Course χ = atan2(ẏ, ẋ), flight-path elevation υ = atan(−ż/√(ẋ²+ẏ²)), speed U."""
    xdot, ydot, zdot = inertial_velocity(X)
    u, v, w = X[5], X[6], X[7]
    return (
        jnp.arctan2(ydot, xdot),
        jnp.arctan2(-zdot, jnp.hypot(xdot, ydot)),
        jnp.sqrt(u * u + v * v + w * w),
    )
