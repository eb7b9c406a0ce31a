"""Reference paths p_p(s) and their path-frame angles (paper §2, eqs. 5–6).

A path is any PyTree with ``__call__(s) -> (3,)`` position in the NED frame. The tangent is
never written by hand: ``point_and_tangent`` takes it from ``jax.jvp`` of the position, so a
user-defined path needs only its position. The protocol and the batch-lane rules a path
must keep are ``jaxauv.interfaces.Path``.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxauv._pytree import pytree_dataclass, static_field


@pytree_dataclass
class TanhPath:
    """x = s, y = amplitude·tanh(rate·(s − offset)), z = depth (the paper's Example 1)."""

    amplitude: jax.Array = 50.0
    rate: jax.Array = 0.02
    offset: jax.Array = 2.0
    depth: jax.Array = 0.0

    def __call__(self, s: jax.Array) -> jax.Array:
        return jnp.stack(
            [s, self.amplitude * jnp.tanh(self.rate * (s - self.offset)), self.depth + 0.0 * s]
        )


@pytree_dataclass
class EllipsePath:
    """x = R cos(ωs), y = R sin(ωs), z = a sin(ωs) + depth (the paper's Example 2).

    A circle in the horizontal projection whose depth oscillates: a tilted ellipse in 3D.
    """

    radius: jax.Array = 60.0
    rate: jax.Array = 0.2618
    depth_amplitude: jax.Array = 1.0
    depth: jax.Array = 5.0

    def __call__(self, s: jax.Array) -> jax.Array:
        c, sn = jnp.cos(self.rate * s), jnp.sin(self.rate * s)
        z = self.depth_amplitude * sn + self.depth
        return jnp.stack([self.radius * c, self.radius * sn, z])


@pytree_dataclass
class LinePath:
    """p = start + s·direction."""

    start: jax.Array = (0.0, 0.0, 0.0)
    direction: jax.Array = (1.0, 0.0, 0.0)

    def __call__(self, s: jax.Array) -> jax.Array:
        return jnp.asarray(self.start) + s * jnp.asarray(self.direction)


@pytree_dataclass
class HelixPath:
    """x = R cos(ωs), y = R sin(ωs), z = depth + climb·s (climb is dz/ds; z points down)."""

    radius: jax.Array = 30.0
    rate: jax.Array = 0.05
    climb: jax.Array = 0.1
    depth: jax.Array = 0.0

    def __call__(self, s: jax.Array) -> jax.Array:
        return jnp.stack(
            [
                self.radius * jnp.cos(self.rate * s),
                self.radius * jnp.sin(self.rate * s),
                self.depth + self.climb * s,
            ]
        )


@pytree_dataclass
class CustomPath:
    """A user function ``s -> (x, y, z)``; the function is static (part of the tree structure)."""

    fn: Callable[[jax.Array], jax.Array] = static_field()

    def __call__(self, s: jax.Array) -> jax.Array:
        xyz = jnp.broadcast_arrays(s, *self.fn(s))[1:]
        return jnp.stack(xyz).reshape((3,) + jnp.shape(s))


def point_and_tangent(path, s: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Position p_p(s) (3,) and derivative p'(s) = dp_p/ds (3,), the latter by ``jax.jvp``."""
    s = jnp.asarray(s, dtype=jnp.result_type(float))
    return jax.jvp(path, (s,), (jnp.ones_like(s),))


def path_angles(tangent: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Path azimuth ψp = atan2(y', x') and elevation θp = atan(−z'/√(x'² + y'²)), eq. (5)."""
    xp, yp, zp = tangent
    return jnp.arctan2(yp, xp), jnp.arctan2(-zp, jnp.hypot(xp, yp))
