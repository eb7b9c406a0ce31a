"""LOS guidance (SPEC §2–§3): a vehicle on the path, moving along its tangent at Ud, is on
course — zero error, commanded angles equal to the path's, ṡ = Ud/‖p'(s)‖ — for every kind
of path, the user-defined one included."""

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
