"""Path-frame errors and 3D line-of-sight guidance, paper eqs. (7)–(15)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxauv._pytree import pytree_dataclass
from jaxauv.paths import point_and_tangent


@pytree_dataclass
class GuidanceParams:
    """LOS guidance parameters: desired speed ``speed`` = Ud [m/s], gains kx, ky, kz and
    look-ahead distances Δy, Δz [m] (eqs. 11, 13)."""

    speed: jax.Array = 2.0
    kx: jax.Array = 1.0
    ky: jax.Array = 1.0
    kz: jax.Array = 1.0
    delta_y: jax.Array = 10.0
    delta_z: jax.Array = 10.0


class PathFrame(NamedTuple):
    """cos/sin of the path azimuth ψp and elevation θp, and ‖p'(s)‖.

    The angles are never formed: they follow from the tangent directly
    (cos ψp = x'/h, sin ψp = y'/h, cos θp = h/‖p'‖, sin θp = −z'/‖p'‖ with h = √(x'²+y'²)),
    which is exact and needs no trigonometry.
    """

    cos_psi: jax.Array
    sin_psi: jax.Array
    cos_theta: jax.Array
    sin_theta: jax.Array
    tangent_norm: jax.Array


class GuidanceOutput(NamedTuple):
    """Everything the controllers and the integrator need from the guidance law."""

    error: jax.Array  # (xe, ye, ze) [m], eq. (7)
    chi_d: jax.Array  # desired course [rad], eq. (12)
    upsilon_d: jax.Array  # desired flight-path elevation [rad], eq. (12)
    s_dot: jax.Array  # virtual point rate [1/s], eq. (13)


def path_frame(tangent: jax.Array) -> PathFrame:
    """The path frame's rotation R_F = Rz(ψp)·Ry(θp) from the tangent p'(s), eq. (5)."""
    xp, yp, zp = tangent
    h = jnp.hypot(xp, yp)
    norm = jnp.sqrt(h * h + zp * zp)
    return PathFrame(xp / h, yp / h, h / norm, -zp / norm, norm)


def path_frame_errors(position: jax.Array, reference: jax.Array, frame: PathFrame) -> jax.Array:
    """Path-following error ε = R_Fᵀ (p − p_p(s)) = (xe, ye, ze), eq. (7)."""
    dx, dy, dz = position - reference
    cps, sps, cth, sth = frame.cos_psi, frame.sin_psi, frame.cos_theta, frame.sin_theta
    along = cps * dx + sps * dy  # horizontal component along the path azimuth
    return jnp.stack([cth * along - sth * dz, -sps * dx + cps * dy, sth * along + cth * dz])


def los_angles(error: jax.Array, params: GuidanceParams) -> tuple[jax.Array, jax.Array]:
    """Tangents of the LOS angles: tan ψr = −ky·ye/Δy, tan θr = kz·ze/Δz, eq. (11)."""
    return -params.ky * error[1] / params.delta_y, params.kz * error[2] / params.delta_z


def guidance(path, params: GuidanceParams, position: jax.Array, s: jax.Array) -> GuidanceOutput:
    """LOS guidance for a vehicle at ``position`` (3,) with virtual point parameter ``s``.

    ψr, θr from eq. (11); desired direction d = R_F (cosθr cosψr, cosθr sinψr, −sinθr),
    χd = atan2(d_y, d_x), υd = asin(−d_z) (eq. 12, whose χd is garbled in the available text
    and reconstructed here; see docs/model.md, 'Line-of-sight guidance and the virtual point');
    ṡ = (Ud cosψr cosθr + kx xe)/‖p'‖ (eq. 13). cos(atan x) = 1/√(1+x²) and
    sin(atan x) = x/√(1+x²), so no trigonometry.
    """
    reference, tangent = point_and_tangent(path, s)
    frame = path_frame(tangent)
    error = path_frame_errors(position, reference, frame)
    tan_psi_r, tan_theta_r = los_angles(error, params)
    inv_psi = 1.0 / jnp.sqrt(1.0 + tan_psi_r * tan_psi_r)
    inv_theta = 1.0 / jnp.sqrt(1.0 + tan_theta_r * tan_theta_r)
    cos_psi_r, sin_psi_r = inv_psi, tan_psi_r * inv_psi
    cos_theta_r, sin_theta_r = inv_theta, tan_theta_r * inv_theta

    # Desired direction in {F}, then rotated to {I} by Rz(ψp) Ry(θp).
    fx, fy, fz = cos_theta_r * cos_psi_r, cos_theta_r * sin_psi_r, -sin_theta_r
    cps, sps, cth, sth = frame.cos_psi, frame.sin_psi, frame.cos_theta, frame.sin_theta
    rx = cth * fx + sth * fz  # after Ry(θp)
    rz = -sth * fx + cth * fz
    dx, dy, dz = cps * rx - sps * fy, sps * rx + cps * fy, rz
    chi_d = jnp.arctan2(dy, dx)
    upsilon_d = jnp.arcsin(jnp.clip(-dz, -1.0, 1.0))
    s_dot = (params.speed * cos_psi_r * cos_theta_r + params.kx * error[0]) / frame.tangent_norm
    return GuidanceOutput(error, chi_d, upsilon_d, s_dot)


def desired_surge(speed: jax.Array, X: jax.Array) -> jax.Array:
    """u_d = Ud·u/U, eq. (15)."""
    u, v, w = X[5], X[6], X[7]
    return speed * u / jnp.sqrt(u * u + v * v + w * w)


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap an angle to (−π, π]."""
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)
