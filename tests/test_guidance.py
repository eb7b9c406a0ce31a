"""LOS guidance (SPEC §2–§3): a vehicle on the path, moving along its tangent at Ud, is on
course — zero error, commanded angles equal to the path's, ṡ = Ud/‖p'(s)‖ — for every kind
of path, the user-defined one included."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxauv import CustomPath, EllipsePath, GuidanceParams, HelixPath, LinePath, TanhPath
from jaxauv.controllers import Measurement, tracking_errors
from jaxauv.guidance import desired_surge, guidance, wrap_angle
from jaxauv.paths import path_angles, point_and_tangent
from jaxauv.plant import flow_angles

PATHS = {
    "tanh": TanhPath(),
    "ellipse": EllipsePath(),
    "line": LinePath(jnp.array([1.0, -2.0, 3.0]), jnp.array([0.6, 0.3, -0.2])),
    "helix": HelixPath(),
    "custom": CustomPath(lambda s: (3.0 * s, 10.0 * jnp.sin(0.05 * s), 0.02 * s**1.5 + 1.0)),
}


def _on_path_state(path, s, speed):
    point, tangent = point_and_tangent(path, s)
    psi_p, theta_p = path_angles(tangent)
    X = jnp.concatenate([point, jnp.stack([theta_p, psi_p, speed]), jnp.zeros(4)])
    return X, psi_p, theta_p, jnp.linalg.norm(tangent)


@pytest.mark.parametrize("kind", PATHS)
@settings(max_examples=25, deadline=None)
@given(s=st.floats(0.5, 200.0), speed=st.floats(0.5, 3.0))
def test_on_path_vehicle_is_on_course(kind, s, speed):
    path = PATHS[kind]
    params = GuidanceParams(speed=speed)
    X, psi_p, theta_p, norm = _on_path_state(path, jnp.asarray(s), speed)
    g = guidance(path, params, X[:3], jnp.asarray(s))
    chi, upsilon, U = flow_angles(X)
    # Everything here is a handful of float64 operations on O(100) numbers: 1e-12 absolute.
    np.testing.assert_allclose(g.error, 0.0, atol=1e-11)
    np.testing.assert_allclose(wrap_angle(g.chi_d - psi_p), 0.0, atol=1e-12)
    np.testing.assert_allclose(g.upsilon_d, theta_p, atol=1e-12)
    np.testing.assert_allclose(g.s_dot, speed / norm, rtol=1e-12)
    # ... and the controllers see zero tracking error (flow angles = path angles, ud = u).
    e = tracking_errors(
        Measurement(X, desired_surge(params.speed, X), g.upsilon_d, g.chi_d, upsilon, chi)
    )
    np.testing.assert_allclose(e, 0.0, atol=1e-12)
    np.testing.assert_allclose(U, speed, rtol=1e-15)


def test_errors_are_in_the_path_frame():
    """On the straight line along x, a point 1 m to starboard (+y) and 2 m deeper (+z) has
    ye = 1, ze = 2; the LOS angles steer back: ψr < 0 (turn to port), υd > 0 (climb)."""
    path = LinePath(jnp.zeros(3), jnp.array([1.0, 0.0, 0.0]))
    g = guidance(path, GuidanceParams(), jnp.array([5.0, 1.0, 2.0]), jnp.asarray(5.0))
    np.testing.assert_allclose(g.error, [0.0, 1.0, 2.0], atol=1e-15)
    assert g.chi_d < 0.0 and g.upsilon_d > 0.0
    np.testing.assert_allclose(g.chi_d, np.arctan(-0.1), rtol=1e-14)  # ψr = atan(−ky ye/Δy)
    np.testing.assert_allclose(g.upsilon_d, np.arctan(0.2), rtol=1e-14)  # θr = atan(kz ze/Δz)


def test_wrap_angle_range():
    a = jnp.linspace(-20.0, 20.0, 4001)
    w = wrap_angle(a)
    assert jnp.all(w > -jnp.pi) and jnp.all(w <= jnp.pi)
    np.testing.assert_allclose(jnp.sin(w), jnp.sin(a), atol=1e-12)
    np.testing.assert_allclose(jnp.cos(w), jnp.cos(a), atol=1e-12)
    assert float(wrap_angle(jnp.asarray(-jnp.pi))) == pytest.approx(np.pi)


def _reference_guidance(path, params, position, s):
    """Eqs. (5)–(13) as the model states them, written independently of ``jaxauv.guidance``:
    the path angles ψp, θp and R_F = Rz(ψp) Ry(θp) as matrices, the LOS angles by arctan, the
    commanded angles by atan2 and arcsin of the desired direction. One realisation."""
    point, tangent = jax.jvp(path, (s,), (jnp.ones_like(s),))
    psi_p = jnp.arctan2(tangent[1], tangent[0])
    theta_p = jnp.arctan2(-tangent[2], jnp.hypot(tangent[0], tangent[1]))
    c, z, o = jnp.cos, jnp.zeros_like(s), jnp.ones_like(s)
    Rz = jnp.array([[c(psi_p), -jnp.sin(psi_p), z], [jnp.sin(psi_p), c(psi_p), z], [z, z, o]])
    Ry = jnp.array([[c(theta_p), z, jnp.sin(theta_p)], [z, o, z],
                    [-jnp.sin(theta_p), z, c(theta_p)]])
    R = Rz @ Ry
    error = R.T @ (position - point)
    psi_r = jnp.arctan(-params.ky * error[1] / params.delta_y)
    theta_r = jnp.arctan(params.kz * error[2] / params.delta_z)
    d = R @ jnp.stack([c(theta_r) * c(psi_r), c(theta_r) * jnp.sin(psi_r), -jnp.sin(theta_r)])
    s_dot = (params.speed * c(psi_r) * c(theta_r) + params.kx * error[0]) / jnp.linalg.norm(tangent)
    return error, jnp.arctan2(d[1], d[0]), jnp.arcsin(-d[2]), s_dot


def _guidance_points(kind, seed, n=6):
    """n vehicle positions a few metres off the path near random s, and random tangents of the
    position, s and the guidance parameters (one realisation each, batched by vmap)."""
    rng = np.random.default_rng(seed)
    path = PATHS[kind]
    s = jnp.asarray(rng.uniform(1.0, 150.0, n))
    points = jax.vmap(lambda a: point_and_tangent(path, a)[0])(s)
    position = points + jnp.asarray(rng.normal(scale=4.0, size=(n, 3)))
    params = GuidanceParams(speed=1.7, kx=0.8, ky=1.3, kz=0.9, delta_y=7.0, delta_z=12.0)
    d_params = jax.tree_util.tree_map(lambda x: jnp.asarray(rng.normal(size=np.shape(x))),
                                      params)
    d_position = jnp.asarray(rng.normal(size=(n, 3)))
    d_s = jnp.asarray(rng.normal(size=n))
    return path, params, (position, s), (d_position, d_s), d_params


def _close(a, b, rtol):
    """Each output agrees to ``rtol`` of that output's scale over the points (at least 1e-6:
    on the straight line some derivatives are zero, and rounding leaves 1e-18 there)."""
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        assert np.shape(x) == np.shape(y)
        assert np.abs(np.asarray(x) - np.asarray(y)).max() <= rtol * max(np.abs(y).max(), 1e-6)


@pytest.mark.parametrize("kind", PATHS)
def test_guidance_derivatives_equal_autodiff_of_the_equations(kind):
    """The guidance's written-out derivative rule against JAX's autodiff of eqs. (5)–(13)
    written independently (``_reference_guidance``): forward mode in the position and s, in
    each alone (the rule's other paths), with the guidance parameters moving too (their part
    by ``jax.jvp``), and reverse mode. The two sides are different formulas of the same
    quantities, so they agree to rounding: 1e-10 of each output's scale."""
    path, params, primals, tangents, d_params = _guidance_points(kind, seed=3)
    ours = jax.jit(jax.vmap(lambda p, t: jax.jvp(
        lambda x, s: tuple(guidance(path, params, x, s)), p, t)))
    ref = jax.vmap(lambda p, t: jax.jvp(
        lambda x, s: _reference_guidance(path, params, x, s), p, t))
    zero_s, zero_x = (tangents[0], jnp.zeros_like(tangents[1])), (jnp.zeros_like(tangents[0]),
                                                                  tangents[1])
    for t in (tangents, zero_s, zero_x):
        (out, d_out), (out_ref, d_ref) = ours(primals, t), ref(primals, t)
        _close(out, out_ref, 1e-12)
        _close(d_out, d_ref, 1e-10)
    position_only = jax.vmap(lambda x, s, dx: jax.jvp(
        lambda y: tuple(guidance(path, params, y, s)), (x,), (dx,))[1])
    position_ref = jax.vmap(lambda x, s, dx: jax.jvp(
        lambda y: _reference_guidance(path, params, y, s), (x,), (dx,))[1])
    _close(position_only(*primals, tangents[0]), position_ref(*primals, tangents[0]), 1e-10)

    with_params = jax.vmap(lambda p, t: jax.jvp(
        lambda g, x, s: tuple(guidance(path, g, x, s)), (params, *p), (d_params, *t))[1])
    params_ref = jax.vmap(lambda p, t: jax.jvp(
        lambda g, x, s: _reference_guidance(path, g, x, s), (params, *p), (d_params, *t))[1])
    _close(with_params(primals, tangents), params_ref(primals, tangents), 1e-10)

    cotangent = jax.tree_util.tree_map(
        lambda x: jnp.asarray(np.random.default_rng(4).normal(size=x.shape)), out_ref)
    grads = jax.vmap(lambda p, c: jax.vjp(
        lambda x, s: tuple(guidance(path, params, x, s)), *p)[1](c))(primals, cotangent)
    grads_ref = jax.vmap(lambda p, c: jax.vjp(
        lambda x, s: _reference_guidance(path, params, x, s), *p)[1](c))(primals, cotangent)
    _close(grads, grads_ref, 1e-10)


@pytest.mark.parametrize("kind", ["ellipse", "custom"])
def test_guidance_derivative_matches_central_differences(kind):
    """The JVP along a random direction of (position, s) against a central difference of the
    guidance: h = 1e-5 leaves truncation O(h²) and rounding ~1e-16/h, under 1e-7 of each
    output's scale."""
    path, params, (x, s), (dx, ds), _ = _guidance_points(kind, seed=5)
    f = jax.vmap(lambda a, b: tuple(guidance(path, params, a, b)))
    _, d_out = jax.vmap(lambda p, t: jax.jvp(
        lambda a, b: tuple(guidance(path, params, a, b)), p, t))((x, s), (dx, ds))
    h = 1e-5
    up, down = f(x + h * dx, s + h * ds), f(x - h * dx, s - h * ds)
    fd = jax.tree_util.tree_map(lambda a, b: (a - b) / (2 * h), up, down)
    _close(d_out, fd, 1e-7)
