"""What a path, a controller, a disturbance and an observer must provide.

These are the extension points of the closed loop (``jaxauv.closed_loop``): a ``Scenario``
holds one path, controller and disturbance, and any object that satisfies the protocol below
can take the place of a built-in one (``jaxauv.LinePath``, ``jaxauv.PIDController``,
``jaxauv.PaperDisturbance``, …). The protocols are structural (``typing.Protocol``): nothing
needs to inherit from them, and ``isinstance(obj, jaxauv.Controller)`` checks that the methods
exist (not their signatures).

The plant
---------
The plant's equations are fixed: ``jaxauv.plant.dynamics`` (eqs. 2–3) is what the loop
integrates, and it reads the twelve fields of ``jaxauv.PlantParams`` (Table 6). So the plant's
extension point is its parameters, not a protocol: another vehicle is a ``PlantParams`` with
its own values (``PlantParams.from_dict``, ``jaxauv.params.nominal().scaled(...)``), a batch of
vehicles one whose fields have a leading batch axis (as ``jaxauv.stack_scenarios`` builds), and
the same type is a controller's believed ``model``. A plant with other equations (roll,
nonlinear damping) is a change of ``jaxauv.plant.dynamics`` and of ``PlantParams``, which
``tests/test_plant.py`` checks against SciPy's ``solve_ivp``.

PyTrees
-------
Every component is a PyTree, in practice a frozen dataclass registered as a custom node
(``jaxauv.pytree_dataclass`` does both; ``equinox.Module`` works too). Not with
``jax.tree_util.register_dataclass`` (nor ``flax.struct.dataclass``, which uses it): in jax
0.10 the tree structures of two such types with as many fields compare equal, and ``jit``
may then run the program compiled for one on the other. A component's *traced leaves* are the
numbers a batch may vary and ``jax.grad`` may differentiate (gains, coefficients,
geometry); its *static fields* (``jaxauv.static_field()``, i.e. ``dataclasses.field(
metadata={"static": True})``) are choices that fix the compiled program (a method name, a
size, a Python function). Two members of one batch must have the same static fields and
leaf shapes.

Units are SI throughout; angles in rad. The state is ``X = (x, y, z, θ, ψ, u, v, w, q, r)``
(10,) in the NED frame (z down); the control is ``τ = (τu [N], τq [N m], τr [N m])`` (3,);
the disturbance is ``τw = (τwu, τwv, τww [N], τwq, τwr [N m])`` (5,).

The lane layout (batches)
-------------------------
Components are written for **one** realisation, but the batch entry points
(``simulate_batch`` and ``montecarlo``) run them on a whole batch at once without ``vmap``:
each leaf's batch axis is moved to the **end** ("lanes", ``closed_loop.to_lanes``), and a
leaf equal across the batch is kept once with a trailing axis of size 1. So inside a batched
run a leaf documented as shape ``(5,)`` has shape ``(5, B)`` or ``(5, 1)``, a scalar leaf has
shape ``(B,)`` or ``(1,)``, and the arguments a component receives (``s``, ``t``, ``X``,
``Measurement`` fields, ``held``) carry the same trailing lane axis. The loop's outputs are
moved back (``closed_loop.from_lanes``) to a leading batch axis. A component stays correct
under this layout when it keeps these invariants:

1. **Own axes first.** Index, slice, unpack and stack along the *leading* axes only:
   ``x[0]``, ``a, b, c = x``, ``jnp.stack([...])`` (axis 0), ``x[:, 0]`` on an (n, m) leaf.
   Never ``x[-1]``, ``x[..., i]``, ``axis=-1`` or ``x.T`` for a component axis.
2. **Never reduce over the last axis**, nor over ``axis=None``: ``jnp.sum(x)``,
   ``jnp.linalg.norm(x)``, ``x.mean()`` without an axis mix the realisations of a batch.
   Reduce over a named leading axis (``jnp.sum(x, axis=0)``).
3. **Broadcast, don't reshape.** Combine leaves by broadcasting (a shared leaf's lane axis
   is 1, a batched one's is B); never ``reshape(-1)``, ``ravel`` or ``flatten``, and never
   test ``ndim`` or ``shape`` to decide what a value means. Build arrays of several leaves
   with ``jnp.stack(jnp.broadcast_arrays(...))`` when their lane sizes may differ.
4. **Return what the protocol says, lanes last.** Outputs have the documented leading shape
   followed by whatever trailing lane axis the inputs had (or one that broadcasts to it).
   Memory returned by ``Controller.step`` must keep the shape of the memory it was given
   (it is a ``lax.scan`` carry).
5. **Per-realisation setup is not laned.** ``Controller.init()`` and
   ``Disturbance.sequence(n, T)`` are called for one realisation (the batch entry points
   ``vmap`` ``sequence`` over members and broadcast ``init``'s result to the lanes), so they
   return shapes without a lane axis.

``tests/test_extensions.py`` checks components written outside the package against these
rules, and ``tests/test_components.py`` checks every built-in one: a batch of B equals B
single runs.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax

from jaxauv.controllers import Measurement
from jaxauv.params import PlantParams


@runtime_checkable
class Path(Protocol):
    """A reference path p_p(s): the NED position [m] of the virtual point at parameter s.

    Required: ``__call__(s) -> (3,)``, the position (x, y, z) at ``s`` (a scalar; with lanes,
    ``s`` has shape (B,) or (1,) and the result (3, B)). ``s`` is a length-like parameter
    [m] whose rate ṡ the guidance law sets (eq. 13); it need not be arc length, but
    ‖dp_p/ds‖ must not vanish and the tangent must not be vertical (the path-frame azimuth
    is atan2(y', x')).

    The tangent is never asked for: guidance takes dp_p/ds from ``jax.jvp`` of
    ``__call__``, so the position must be differentiable in ``s`` (twice, for gradients
    of a run) and written with ``jax.numpy``. Leaves (geometry, coefficients) are traced;
    a Python function held by the path must be a static field (``jaxauv.CustomPath``).
    """

    def __call__(self, s: jax.Array) -> jax.Array: ...


@runtime_checkable
class Controller(Protocol):
    """A dynamics-stage controller, called once per control sample (period T).

    Required:

    - ``init() -> memory``: the controller's memory at sample 0, any PyTree of arrays for
      one realisation (no lanes; e.g. the previous error and the error sum of a PID).
    - ``step(memory, measurement, T) -> (memory, tau, gains)``: ``measurement`` is a
      ``jaxauv.controllers.Measurement`` (state X (10,), desired surge u_d [m/s], desired
      elevation υd and course χd [rad] from the guidance law, measured elevation υ and
      course χ [rad]); ``T`` the control period [s]. Returns the next memory (same tree
      and shapes), the control ``tau`` (3,) = (τu [N], τq [N m], τr [N m]), held over the
      sample, and ``gains`` (3, 3), the PID gains applied [channel u/θ/ψ, (kp, ki, kd)],
      recorded in ``Trajectory.gains`` (zeros for a controller that has none).

    Optional: a ``model`` dataclass field holding the ``PlantParams`` the controller
    believes in. ``ModelErrorUncertainty`` (Monte Carlo model error) scales it, so a
    controller without one can be run by ``montecarlo`` only with ``model_error=None``.

    Gains are traced leaves (so ``jax.grad`` and ``optimize`` tune them); choices of
    method are static fields.
    """

    def init(self) -> Any: ...

    def step(
        self, memory: Any, measurement: Measurement, T: jax.Array
    ) -> tuple[Any, jax.Array, jax.Array]: ...


@runtime_checkable
class Disturbance(Protocol):
    """An environmental load τw on the plant (eq. 21).

    Required:

    - ``sequence(n_samples, T) -> held``: data computed once before the loop for one
      realisation, a PyTree whose leaves have leading axis ``n_samples`` (e.g. a random
      process sampled at the control instants), or ``None``. ``n_samples`` is a Python int.
    - ``force(t, plant, held) -> (5,)``: τw = (τwu, τwv, τww [N], τwq, τwr [N m]) at time
      ``t`` [s] for a plant with parameters ``plant`` (``jaxauv.PlantParams``), ``held`` being
      sample k's slice of the sequence (``None`` when ``sequence`` returned ``None``). It is
      evaluated at every RK4 stage time within a sample, so ``held`` is a zero-order hold
      and ``t`` varies continuously.

    ``force`` must be differentiable in its leaves; integer leaves (a PRNG key, as in
    ``GaussMarkovCurrent``) are allowed but not differentiated.
    """

    def sequence(self, n_samples: int, T: jax.Array) -> Any: ...

    def force(self, t: jax.Array, plant: PlantParams, held: Any = None) -> jax.Array: ...


@runtime_checkable
class Observer(Protocol):
    """A statistic folded into the loop sample by sample (``closed_loop.observe``).

    - ``init(scenario) -> state``: the observer's state before sample 0, for one
      realisation (no lanes; the batch entry points broadcast it).
    - ``update(state, k, record, carry) -> state``: after sample k (an int32 index), with
      its ``SampleRecord`` (t, state at kT, s, error, τ, gains) and the ``LoopCarry`` after
      the step (``carry.diverged`` included). The state keeps its tree and shapes.
    """

    def init(self, scenario: Any) -> Any: ...

    def update(self, state: Any, k: jax.Array, record: Any, carry: Any) -> Any: ...
