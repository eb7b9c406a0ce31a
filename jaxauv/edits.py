"""The common edits of a built ``Scenario`` in one call: duration, PID gains, initial state.

``with_settings(scenario, duration=60.0, kp0=[1.0, 2.0, 2.0])`` stands for the nested
``dataclasses.replace`` of the controller's gains and a rebuilt sample count. Concrete values
are checked by the scenario-file validator (``scenario_file.validate``), so a bad value is
refused with the same message a file would get; traced values (inside ``jax.grad``, ``vmap``)
are checked for shape only, so the gains and the initial state can be differentiated::

    def loss(kp0):
        return jaxauv.metrics.mse(jaxauv.simulate(jaxauv.with_settings(scenario, kp0=kp0)))

For a file, ``jaxauv.load_scenario(name, duration=..., overrides={...})`` does the same before
the scenario is built, for any key of the file.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv.scenario import Scenario
from jaxauv.scenario_file import validate

SOURCE = "with_settings"
_GAINS = {"kp0": "kp", "ki0": "ki", "kd0": "kd"}
# Slices of the initial state (x, y, z, θ, ψ, u, v, w, q, r) and their scenario-file keys.
_INITIAL = {"position": slice(0, 3), "attitude": slice(3, 5), "velocity": slice(5, 10)}


def _is_traced(x: Any) -> bool:
    return isinstance(x, jax.core.Tracer)


def _checked(table: str, key: str, value: Any, old: jax.Array) -> jax.Array:
    """``value`` checked as ``[table] key`` of a scenario file and shaped like ``old``."""
    n = old.shape[-1]
    if not _is_traced(value):
        rows = np.asarray(value, dtype=float) if _is_numeric(value) else None
        if rows is None or rows.ndim == 0 or rows.shape[-1] != n:
            validate({table: {key: value}}, source=SOURCE)  # raises with the file's message
            raise ValueError(f"{SOURCE}: {table}.{key} is {value!r}; expected {n} numbers")
        for row in np.unique(rows.reshape(-1, n), axis=0):
            validate({table: {key: row.tolist()}}, source=SOURCE)
    x = jnp.asarray(value).astype(old.dtype)
    try:
        return jnp.broadcast_to(x, old.shape)
    except ValueError:
        raise ValueError(
            f"{SOURCE}: {table}.{key} has shape {tuple(x.shape)}; expected ({n},) or the "
            f"scenario's own shape {tuple(old.shape)}"
        ) from None


def _is_numeric(value: Any) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _samples(scenario: Scenario, duration: Any) -> int:
    if _is_traced(duration) or not isinstance(duration, numbers.Real | np.ndarray | jax.Array):
        raise TypeError(
            f"{SOURCE}: duration is {duration!r}; expected a number of seconds (a concrete "
            f"value: it sets the static sample count)"
        )
    periods = np.unique(np.asarray(scenario.control_period, dtype=float))
    if periods.size != 1:
        raise ValueError(f"{SOURCE}: the batch has several control periods; set duration per run")
    period = float(periods[0])
    config = validate({"duration": float(duration), "control_period": period}, source=SOURCE)
    return int(round(config["duration"] / period))


def with_settings(
    scenario: Scenario,
    *,
    duration: float | None = None,
    kp0: Any = None,
    ki0: Any = None,
    kd0: Any = None,
    position: Any = None,
    attitude: Any = None,
    velocity: Any = None,
    path: Any = None,
    name: str | None = None,
) -> Scenario:
    """``scenario`` with the given settings replaced; the others are kept.

    Args:
        scenario: a single scenario or a batch (``jaxauv.stack_scenarios``).
        duration: the run's length [s], a whole number of control periods; sets the static
            ``n_samples`` (a new duration compiles a new program).
        kp0, ki0, kd0: the PID (or fuzzy PID base) gains per channel (u, θ, ψ), shape (3,) or
            the batch's (B, 3).
        position: initial (x, y, z) [m]; attitude: initial (θ, ψ) [rad], |θ| < π/2;
            velocity: initial (u, v, w, q, r) [m/s, rad/s]; each as one run's or the batch's.
        path: the path to follow, a callable ``s -> (3,)`` array such as
            ``jaxauv.CustomPath(fn)`` or ``jaxauv.HelixPath(...)`` (a new kind compiles anew).
        name: the scenario's name.

    Raises:
        ValueError: a value fails the scenario-file check (the message names its key, as
            ``controller.kp0`` or ``initial.attitude[0]``), or a gain is given for a
            controller without PID gains.
        TypeError: ``duration`` is traced or not a number.
    """
    changes: dict[str, Any] = {}
    if duration is not None:
        changes["n_samples"] = _samples(scenario, duration)
    gains = {k: v for k, v in (("kp0", kp0), ("ki0", ki0), ("kd0", kd0)) if v is not None}
    if gains:
        controller = scenario.controller
        if not hasattr(controller, "gains"):
            raise ValueError(
                f"{SOURCE}: {', '.join(gains)} given, but the controller is "
                f"{type(controller).__name__}, which has no PID gains"
            )
        old = controller.gains
        new = {
            _GAINS[k]: _checked("controller", k, v, getattr(old, _GAINS[k]))
            for k, v in gains.items()
        }
        changes["controller"] = dataclasses.replace(
            controller, gains=dataclasses.replace(old, **new)
        )
    initial = {
        k: v
        for k, v in (("position", position), ("attitude", attitude), ("velocity", velocity))
        if v is not None
    }
    if initial:
        state = jnp.asarray(scenario.initial_state)
        for key, value in initial.items():
            part = _INITIAL[key]
            state = state.at[..., part].set(_checked("initial", key, value, state[..., part]))
        changes["initial_state"] = state
    if path is not None:
        if not callable(path):
            raise TypeError(f"{SOURCE}: path is {path!r}; expected a path, s -> (x, y, z)")
        changes["path"] = path
    if name is not None:
        validate({"name": name}, source=SOURCE)
        changes["name"] = name
    return dataclasses.replace(scenario, **changes)
