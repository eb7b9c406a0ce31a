"""Path-frame errors and 3D line-of-sight guidance, paper eqs. (7)–(15)."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from jaxauv._lanes import rows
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


@jax.custom_jvp
def guidance(path, params: GuidanceParams, position: jax.Array, s: jax.Array) -> GuidanceOutput:
    """LOS guidance for a vehicle at ``position`` (3,) with virtual point parameter ``s``.

    ψr, θr from eq. (11); desired direction d = R_F (cosθr cosψr, cosθr sinψr, −sinθr),
    χd = atan2(d_y, d_x), υd = asin(−d_z) (eq. 12, whose χd is garbled in the available text
    and reconstructed here; see docs/model.md, 'Line-of-sight guidance and the virtual point');
    ṡ = (Ud cosψr cosθr + kx xe)/‖p'‖ (eq. 13). cos(atan x) = 1/√(1+x²) and
    sin(atan x) = x/√(1+x²), so no trigonometry.

    Differentiated by a written-out rule (``_guidance_jvp``): each output's partials in the
    position and in ``s`` are formed with the primal, so that the tangent, and the step a
    gradient's reverse pass runs, are a few products per output.
    """
    return _guide(path, params, position, s)


def _guide(path, params: GuidanceParams, position: jax.Array, s: jax.Array) -> GuidanceOutput:
    """``guidance`` without its derivative rule."""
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


def _mul(a, b):
    """a * b, where None stands for zero."""
    return None if a is None or b is None else a * b


def _add(*terms):
    """The sum of the terms that are not None (None if none is)."""
    present = [t for t in terms if t is not None]
    return functools.reduce(jnp.add, present) if present else None


@functools.partial(guidance.defjvp, symbolic_zeros=True)
def _guidance_jvp(primals, tangents):
    """The tangent of ``guidance`` in the position and in s as a sum of products of each
    output's partials (``_guidance_partials``) with the inputs' tangents, so that a gradient
    keeps a few partials per output and its backward step is products too. Where the path or
    the guidance parameters move, their part is ``jax.jvp`` of the primal in them."""
    path, params, position, s = primals
    d_path, d_params, d_position, d_s = tangents
    is_zero = lambda t: type(t) is SymbolicZero  # noqa: E731
    s = jnp.asarray(s, dtype=jnp.result_type(float))
    out = _guide(path, params, position, s)
    moves_position, moves_s = not is_zero(d_position), not is_zero(d_s)
    inputs = []
    if moves_position:
        inputs += rows(jnp.broadcast_to(d_position, jnp.shape(position)))
    if moves_s:
        inputs.append(d_s)
    partials = _guidance_partials(path, params, position, s, out, moves_position, moves_s)
    terms = [[_mul(p[i], d) for p, d in zip(partials, inputs, strict=True)] for i in range(6)]
    summed = [_add(*t) for t in terms]
    angles = [jnp.zeros_like(o) if t is None else jnp.broadcast_to(t, jnp.shape(o))
              for t, o in zip(summed[3:], out[1:], strict=True)]
    zero = jnp.zeros_like(out.s_dot)
    d_error = jnp.stack(jnp.broadcast_arrays(*[zero if t is None else t for t in summed[:3]]))
    d_out = GuidanceOutput(jnp.broadcast_to(d_error, jnp.shape(out.error)), *angles)
    leaves = jax.tree_util.tree_leaves((d_path, d_params), is_leaf=is_zero)
    if not all(is_zero(t) for t in leaves):
        fill = lambda x, t: jnp.zeros_like(x) if is_zero(t) else t  # noqa: E731
        d_path, d_params = (
            jax.tree_util.tree_map(fill, x, t, is_leaf=is_zero)
            for x, t in ((path, d_path), (params, d_params))
        )
        extra = jax.jvp(lambda q, g: _guide(q, g, position, s), (path, params),
                        (d_path, d_params))[1]
        d_out = jax.tree_util.tree_map(jnp.add, d_out, extra)
    return out, d_out


def _guidance_partials(path, params, position, s, out, moves_position: bool, moves_s: bool):
    """The partials of (xe, ye, ze, chi_d, upsilon_d, s_dot) in x, y and z (``moves_position``)
    and in s (``moves_s``), in that order, None where one is zero: written out through the path
    frame, the path-frame error, the LOS angles and the desired direction, the frame's rate in
    s from the path's second derivative (``jax.jvp`` of ``point_and_tangent``); the commanded
    angles' last step (atan2, asin of the clipped component) differentiated as ``jax.jvp``
    does. ``out`` is the primal."""
    if moves_s:
        (reference, tangent), (_, curvature) = jax.jvp(
            lambda a: point_and_tangent(path, a), (s,), (jnp.ones_like(s),)
        )
    else:
        reference, tangent = point_and_tangent(path, s)
    xp, yp, zp = tangent
    h = jnp.hypot(xp, yp)
    norm = jnp.sqrt(h * h + zp * zp)
    inv_h, inv_norm = 1.0 / h, 1.0 / norm
    cps, sps, cth, sth = xp * inv_h, yp * inv_h, h * inv_norm, -zp * inv_norm
    dx, dy, dz = position - reference
    along = cps * dx + sps * dy
    ey, ez = -sps * dx + cps * dy, sth * along + cth * dz
    a = -(params.ky / params.delta_y) * ey
    b = (params.kz / params.delta_z) * ez
    inv_psi = 1.0 / jnp.sqrt(1.0 + a * a)
    inv_theta = 1.0 / jnp.sqrt(1.0 + b * b)
    cos_psi_r, sin_psi_r = inv_psi, a * inv_psi
    cos_theta_r, sin_theta_r = inv_theta, b * inv_theta
    fx, fy, fz = cos_theta_r * cos_psi_r, cos_theta_r * sin_psi_r, -sin_theta_r
    rx = cth * fx + sth * fz
    Dx, Dy, Dz = cps * rx - sps * fy, sps * rx + cps * fy, -sth * fx + cth * fz
    # atan2's and asin(clip(−·))'s derivatives, as jax.jvp gives them.
    ones = jnp.ones_like(Dz)
    on_dy = jax.jvp(lambda y: jnp.arctan2(y, Dx), (Dy,), (ones,))[1]
    on_dx = jax.jvp(lambda x: jnp.arctan2(Dy, x), (Dx,), (ones,))[1]
    on_dz = jax.jvp(lambda z: jnp.arcsin(jnp.clip(-z, -1.0, 1.0)), (Dz,), (ones,))[1]
    # sin ψr = a/√(1+a²) with a = −ky ye/Δy: d sin ψr / d ye = −(ky/Δy)(1/√(1+a²))³, and
    # d cos ψr = −a d sin ψr; likewise θr in ze.
    sin_psi_rate = -(params.ky / params.delta_y) * inv_psi * inv_psi * inv_psi
    sin_theta_rate = (params.kz / params.delta_z) * inv_theta * inv_theta * inv_theta
    speed_norm = params.speed * inv_norm

    def through(dex, dey, dez, frame=None):
        """(chi_d, upsilon_d, s_dot) partials from the error's (None: zero) and, for s, the
        frame's rates (dcps, dsps, dcth, dsth, dn)."""
        d_cos_psi, d_sin_psi = _mul(-a * sin_psi_rate, dey), _mul(sin_psi_rate, dey)
        d_cos_theta, d_sin_theta = _mul(-b * sin_theta_rate, dez), _mul(sin_theta_rate, dez)
        dfx = _add(_mul(cos_psi_r, d_cos_theta), _mul(cos_theta_r, d_cos_psi))
        dfy = _add(_mul(sin_psi_r, d_cos_theta), _mul(cos_theta_r, d_sin_psi))
        dfz = None if d_sin_theta is None else -d_sin_theta
        d_rx = _add(_mul(cth, dfx), _mul(sth, dfz))
        d_rz = _add(_mul(-sth, dfx), _mul(cth, dfz))
        d_num = _add(_mul(cos_theta_r, d_cos_psi), _mul(cos_psi_r, d_cos_theta))
        d_s_dot = _add(_mul(speed_norm, d_num), _mul(params.kx * inv_norm, dex))
        if frame is not None:
            dcps, dsps, dcth, dsth, dn = frame
            d_rx = _add(d_rx, dcth * fx, dsth * fz)
            d_rz = _add(d_rz, -dsth * fx, dcth * fz)
            d_s_dot = _add(d_s_dot, -out.s_dot * inv_norm * dn)
        dDx = _add(_mul(cps, d_rx), _mul(-sps, dfy))
        dDy = _add(_mul(sps, d_rx), _mul(cps, dfy))
        if frame is not None:
            dDx = _add(dDx, dcps * rx, -dsps * fy)
            dDy = _add(dDy, dsps * rx, dcps * fy)
        d_chi = _add(_mul(on_dy, dDy), _mul(on_dx, dDx))
        return d_chi, _mul(on_dz, d_rz), d_s_dot

    partials = []
    if moves_position:
        rows_of = [(cth * cps, -sps, sth * cps), (cth * sps, cps, sth * sps), (-sth, None, cth)]
        partials += [err + through(*err) for err in rows_of]
    if moves_s:
        dxp, dyp, dzp = curvature
        dh = (xp * dxp + yp * dyp) * inv_h
        dn = (h * dh + zp * dzp) * inv_norm
        dcps, dsps = (dxp - cps * dh) * inv_h, (dyp - sps * dh) * inv_h
        dcth, dsth = (dh - cth * dn) * inv_norm, (-dzp - sth * dn) * inv_norm
        # d/ds of R_Fᵀ (p − r): the frame's rate, and −R_Fᵀ p' = (−‖p'‖, 0, 0).
        err = (dcth * along + cth * (dcps * dx + dsps * dy) - dsth * dz - norm,
               -dsps * dx + dcps * dy,
               dsth * along + sth * (dcps * dx + dsps * dy) + dcth * dz)
        partials.append(err + through(*err, frame=(dcps, dsps, dcth, dsth, dn)))
    return partials

def desired_surge(speed: jax.Array, X: jax.Array) -> jax.Array:
    """u_d = Ud·u/U, eq. (15)."""
    u, v, w = X[5], X[6], X[7]
    return speed * u / jnp.sqrt(u * u + v * v + w * w)


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap an angle to (−π, π]."""
    return jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)
