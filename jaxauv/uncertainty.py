"""Uncertainty models for Monte Carlo studies: random disturbances, model error, initial state.

An :class:`UncertaintySpec` says what is random and how; :func:`realise` turns a base
``Scenario`` and one PRNG key into one realisation (a ``Scenario`` of the same structure whose
traced values differ), and :func:`sample_scenarios` stacks n of them. Realisation i is drawn
from ``jax.random.fold_in(key, i)`` alone, so it is the same whatever batch or chunk it is
computed in. The uniform draws of all models come from one block of uniform numbers with a
fixed layout and the current from its own ``fold_in`` of that key, so switching one model on
or off leaves the draws of the others unchanged. (Few PRNG calls: each one is a threefry
hash that XLA compiles separately, and a dozen of them would triple the compile time.)

The models (each optional, ``None`` = off):

- :class:`PaperDisturbanceUncertainty`: the paper's disturbance (eq. 21) with uniform
  random amplitude a, frequency ω, phase φ, onset t_on, duration t_off − t_on and an overall
  scale of the coefficients c;
- :class:`CurrentUncertainty`: an added first-order Gauss–Markov ocean-current load
  (``disturbance.GaussMarkovCurrent``), per-axis time constant and intensity, its path drawn
  from the realisation's key;
- :class:`ModelErrorUncertainty`: every parameter of the controller's model (m̃, d̃, W̃, G̃ML)
  multiplied by a uniform factor, one per parameter or one for all;
- :class:`InitialStateUncertainty`: the initial state displaced per component, uniformly in
  ±spread or normally with standard deviation spread.

Ranges are ``(lo, hi)`` pairs, uniform draws. The specs are PyTrees with traced ranges, so a
compiled Monte Carlo program serves any range; their choices (per parameter or global,
uniform or normal) are static.

``validate_montecarlo`` checks a scenario file's ``[montecarlo]`` table (its keys are declared
with the scenario file's, in ``jaxauv.config``) and ``spec_from_table`` builds the spec it
describes.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import disturbance as dist
from jaxauv._pytree import pytree_dataclass, static_field

# The [montecarlo] table of a scenario file: its keys, defaults and check are declared with the
# scenario file's (``jaxauv.config``).
from jaxauv.config import AXIS_LABELS as AXIS_LABELS
from jaxauv.config import DEFAULT_N as DEFAULT_N
from jaxauv.config import DEFAULT_SEED as DEFAULT_SEED
from jaxauv.config import DEFAULT_SETTLE_THRESHOLD as DEFAULT_SETTLE_THRESHOLD
from jaxauv.config import DEFAULT_TABLE as DEFAULT_TABLE
from jaxauv.config import DISTRIBUTIONS as DISTRIBUTIONS
from jaxauv.config import DISTURBANCE_FIELDS, MODEL_TABLES
from jaxauv.config import MAX_N as MAX_N
from jaxauv.config import MAX_SEED as MAX_SEED
from jaxauv.config import STATE_LABELS as STATE_LABELS
from jaxauv.config import validate_montecarlo as validate_montecarlo
from jaxauv.params import PARAM_NAMES
from jaxauv.scenario import Scenario

# fold_in tags: the streams drawn from a realisation's key.
_TAG_UNIFORM, _TAG_CURRENT, _TAG_NORMAL_INITIAL = 1, 2, 3
# Layout of the block of uniform numbers in [0, 1) of one realisation.
_UNIFORM_SLICES = {
    "disturbance": slice(0, 6),
    "model_error": slice(6, 6 + len(PARAM_NAMES)),
    "initial_state": slice(6 + len(PARAM_NAMES), 16 + len(PARAM_NAMES)),
}
_N_UNIFORM = 16 + len(PARAM_NAMES)


def _range(value) -> jax.Array | None:
    return None if value is None else jnp.asarray(np.asarray(value, dtype=float))


def _scaled(unit: jax.Array, bounds: jax.Array) -> jax.Array:
    """``unit`` in [0, 1) mapped onto [lo, hi)."""
    return bounds[0] + (bounds[1] - bounds[0]) * unit


@pytree_dataclass
class PaperDisturbanceUncertainty:
    """Uniform random parameters of the paper's disturbance, eq. (21).

    Each field is a range ``(lo, hi)`` or ``None`` (keep the scenario's value):
    ``amplitude`` a [-]; ``omega`` ω [rad/s]; ``phase`` φ [rad]; ``onset`` t_on [s];
    ``duration`` t_off − t_on [s]; ``scale`` a factor on every coefficient c* [-].
    It applies to every ``PaperDisturbance`` of the scenario (all parts of a sum get the
    same draws); a scenario without one is refused.
    """

    amplitude: jax.Array | None = None
    omega: jax.Array | None = None
    phase: jax.Array | None = None
    onset: jax.Array | None = None
    duration: jax.Array | None = None
    scale: jax.Array | None = None

    def draw(self, unit: jax.Array, base: dist.PaperDisturbance) -> dict[str, jax.Array]:
        """The realised (amplitude, omega, phase, onset, duration, scale), scalars, from
        ``unit`` (6,) uniform in [0, 1)."""
        nominal = {
            "amplitude": base.amplitude,
            "omega": base.omega,
            "phase": base.phase,
            "onset": base.window[0],
            "duration": base.window[1] - base.window[0],
            "scale": 1.0,
        }
        out = {}
        for i, name in enumerate(DISTURBANCE_FIELDS):
            bounds = getattr(self, name)
            if bounds is not None:
                value = _scaled(unit[i], bounds)
            else:
                value = nominal[name]
            out[name] = jnp.asarray(value, dtype=jnp.result_type(float))
        return out

    @staticmethod
    def apply(base: dist.PaperDisturbance, draws: dict[str, jax.Array]) -> dist.PaperDisturbance:
        return dist.PaperDisturbance(
            coefficients=base.coefficients * draws["scale"],
            window=jnp.stack([draws["onset"], draws["onset"] + draws["duration"]]),
            amplitude=draws["amplitude"],
            omega=draws["omega"],
            phase=draws["phase"],
        )


@pytree_dataclass
class CurrentUncertainty:
    """An added Gauss–Markov ocean-current load (``disturbance.GaussMarkovCurrent``).

    ``time_constant`` (5,) τ > 0 [s] and ``intensity`` (5,) stationary standard deviation σ ≥ 0
    [N, N, N, N m, N m] per axis (u, v, w, q, r). Its sample path is drawn from the
    realisation's key.
    """

    time_constant: jax.Array
    intensity: jax.Array

    def current(self, key: jax.Array) -> dist.GaussMarkovCurrent:
        dtype = jnp.result_type(float)
        return dist.GaussMarkovCurrent(
            time_constant=jnp.broadcast_to(jnp.asarray(self.time_constant, dtype), (5,)),
            intensity=jnp.broadcast_to(jnp.asarray(self.intensity, dtype), (5,)),
            key=jax.random.key_data(key),
        )


@pytree_dataclass
class ModelErrorUncertainty:
    """The controller's model parameters each multiplied by a uniform factor in ``bounds``.

    ``bounds`` (lo, hi) [-], applied on top of the controller's own model (e.g. case 2);
    ``per_parameter`` draws one factor per parameter (12), else one for all (static).
    """

    bounds: jax.Array
    per_parameter: bool = static_field(default=True)

    def draw(self, unit: jax.Array) -> jax.Array:
        """Factors (12,), in the order of ``params.PARAM_NAMES``, from ``unit`` (12,)
        uniform in [0, 1) (the first one only when global)."""
        if self.per_parameter:
            return _scaled(unit, self.bounds)
        return jnp.full(len(PARAM_NAMES), _scaled(unit[0], self.bounds))


@pytree_dataclass
class InitialStateUncertainty:
    """The initial state (x, y, z, θ, ψ, u, v, w, q, r) displaced per component.

    ``spread`` (10,) ≥ 0 [m, rad, m/s, rad/s]: the half-width of a uniform displacement or
    the standard deviation of a normal one, per ``distribution`` ("uniform" | "normal",
    static). A displaced pitch near ±π/2 is flagged diverged by the loop, not refused.
    """

    spread: jax.Array
    distribution: str = static_field(default="uniform")

    def draw(self, unit: jax.Array, key: jax.Array) -> jax.Array:
        """Displacement (10,): from ``unit`` (10,) uniform in [0, 1), or for the normal
        distribution from ``key``."""
        spread = jnp.asarray(self.spread)
        if self.distribution == "normal":
            return spread * jax.random.normal(key, (10,), spread.dtype)
        return spread * (2.0 * unit - 1.0)


@pytree_dataclass
class UncertaintySpec:
    """What is random in a Monte Carlo study; each model ``None`` when off."""

    disturbance: PaperDisturbanceUncertainty | None = None
    current: CurrentUncertainty | None = None
    model_error: ModelErrorUncertainty | None = None
    initial_state: InitialStateUncertainty | None = None


def _paper_parts(disturbance) -> list[int] | None:
    """``None`` for a bare ``PaperDisturbance``; else the indices of the ``PaperDisturbance``
    parts of a ``SumDisturbance`` (``[]`` when there are none, or for any other kind)."""
    if isinstance(disturbance, dist.PaperDisturbance):
        return None
    if isinstance(disturbance, dist.SumDisturbance):
        return [i for i, p in enumerate(disturbance.parts) if isinstance(p, dist.PaperDisturbance)]
    return []


def check_applicable(base: Scenario, spec: UncertaintySpec) -> None:
    """Refuse a spec that cannot apply to ``base``, before anything is compiled.

    Raises:
        ValueError: the spec randomises the paper disturbance of a scenario without one.
    """
    if spec.disturbance is not None and _paper_parts(base.disturbance) == []:
        kind = type(base.disturbance).__name__
        raise ValueError(
            f"montecarlo.disturbance randomises the paper disturbance, but the scenario's "
            f"disturbance is {kind}; expected disturbance.kind = 'paper' (or drop "
            f"montecarlo.disturbance)"
        )


def realise(base: Scenario, spec: UncertaintySpec, key: jax.Array) -> tuple[Scenario, dict]:
    """One realisation of ``base`` under ``spec`` from ``key`` (traceable).

    Returns ``(scenario, draws)``: the scenario, of the structure of ``base`` (with a
    ``SumDisturbance`` when a current is added), and the realised random values by name:
    ``amplitude, omega, phase, onset, duration, scale`` (paper disturbance), ``model_factors``
    (12,), ``initial_offset`` (10,), present for the models that are on.
    """
    draws: dict[str, jax.Array] = {}
    scenario = base
    unit = None
    if any(m is not None for m in (spec.disturbance, spec.model_error, spec.initial_state)):
        key_u = jax.random.fold_in(key, _TAG_UNIFORM)
        unit = jax.random.uniform(key_u, (_N_UNIFORM,), jnp.result_type(float))

    if spec.disturbance is not None:
        parts = _paper_parts(base.disturbance)
        if parts is None:
            d = spec.disturbance.draw(unit[_UNIFORM_SLICES["disturbance"]], base.disturbance)
            disturbance = spec.disturbance.apply(base.disturbance, d)
        else:
            first = base.disturbance.parts[parts[0]]
            d = spec.disturbance.draw(unit[_UNIFORM_SLICES["disturbance"]], first)
            disturbance = dist.SumDisturbance(
                tuple(
                    spec.disturbance.apply(p, d) if i in parts else p
                    for i, p in enumerate(base.disturbance.parts)
                )
            )
        draws |= d
        scenario = dataclasses.replace(scenario, disturbance=disturbance)

    if spec.current is not None:
        current = spec.current.current(jax.random.fold_in(key, _TAG_CURRENT))
        d = scenario.disturbance
        if isinstance(d, dist.NoDisturbance):
            combined = current
        elif isinstance(d, dist.SumDisturbance):
            combined = dist.SumDisturbance((*d.parts, current))
        else:
            combined = dist.SumDisturbance((d, current))
        scenario = dataclasses.replace(scenario, disturbance=combined)

    if spec.model_error is not None:
        factors = spec.model_error.draw(unit[_UNIFORM_SLICES["model_error"]])
        controller = scenario.controller
        model = controller.model.scaled(dict(zip(PARAM_NAMES, factors, strict=True)))
        scenario = dataclasses.replace(
            scenario, controller=dataclasses.replace(controller, model=model)
        )
        draws["model_factors"] = factors

    if spec.initial_state is not None:
        offset = spec.initial_state.draw(
            unit[_UNIFORM_SLICES["initial_state"]], jax.random.fold_in(key, _TAG_NORMAL_INITIAL)
        )
        scenario = dataclasses.replace(scenario, initial_state=scenario.initial_state + offset)
        draws["initial_offset"] = offset

    return scenario, draws


def as_key(key: jax.Array | int) -> jax.Array:
    """A typed PRNG key from an int seed, raw key data (uint32) or a typed key."""
    if isinstance(key, numbers.Integral):
        return jax.random.key(int(key))
    if isinstance(key, jax.Array) and jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    return jax.random.wrap_key_data(jnp.asarray(key, dtype=jnp.uint32))


def realisation_key(key: jax.Array, index: jax.Array) -> jax.Array:
    """The key of realisation ``index``: ``fold_in(key, index)``, independent of batching."""
    return jax.random.fold_in(key, index)


def sample_scenarios(
    base: Scenario,
    spec: UncertaintySpec,
    key: jax.Array | int,
    n: int,
    start: int = 0,
) -> tuple[Scenario, dict]:
    """Realisations ``start … start+n−1`` of ``base`` as one batched ``Scenario`` (axis n).

    Members differ only in traced values (one structure, one compile). Realisation i comes
    from ``realisation_key(key, i)`` alone. Returns ``(batch, draws)``, draws with leading
    axis n (see :func:`realise`).
    """
    check_applicable(base, spec)
    key_data = jax.random.key_data(as_key(key))
    return _sample(base, spec, key_data, jnp.asarray(start, jnp.uint32), n)


@functools.partial(jax.jit, static_argnames="n")
def _sample(base, spec, key_data, start, n):
    key = jax.random.wrap_key_data(key_data)
    indices = start + jnp.arange(n, dtype=jnp.uint32)
    return jax.vmap(lambda i: realise(base, spec, realisation_key(key, i)))(indices)


# --------------------------------------------------------------------------------------------
# The study a [montecarlo] table describes


def spec_from_table(table: dict | None, base: Scenario | None = None) -> UncertaintySpec:
    """The ``UncertaintySpec`` of a validated ``[montecarlo]`` table.

    ``table=None`` (a file without the table), or a table that names none of the models
    (``disturbance``, ``current``, ``model_error``, ``initial``), gives ``DEFAULT_TABLE``'s
    models; then the disturbance model is used only if ``base`` has a paper disturbance.
    """
    if table is None or not any(name in table for name in MODEL_TABLES):
        table = DEFAULT_TABLE
        if base is not None and _paper_parts(base.disturbance) == []:
            table = {k: v for k, v in table.items() if k != "disturbance"}
    disturbance = current = model_error = initial = None
    if "disturbance" in table:
        d = table["disturbance"]
        disturbance = PaperDisturbanceUncertainty(
            **{f: _range(d.get(f)) for f in DISTURBANCE_FIELDS}
        )
    if "current" in table:
        c = table["current"]
        current = CurrentUncertainty(_range(c["time_constant"]), _range(c["intensity"]))
    if "model_error" in table:
        m = table["model_error"]
        model_error = ModelErrorUncertainty(_range(m["range"]), bool(m["per_parameter"]))
    if "initial" in table:
        s = table["initial"]
        initial = InitialStateUncertainty(_range(s["spread"]), s["distribution"])
    return UncertaintySpec(disturbance, current, model_error, initial)


def default_uncertainty(base: Scenario) -> UncertaintySpec:
    """The documented default study of ``DEFAULT_TABLE`` for ``base``."""
    return spec_from_table(None, base)
