"""The ``[montecarlo]`` table of a scenario file: its keys as ``Field``s (default, allowed
values, check), its default study and its validator.

Every key is optional. A model table (``disturbance``, ``current``, ``model_error``,
``initial``) switches that uncertainty model on; the study of a file without any is
``DEFAULT_TABLE``'s.

No key depends on another, so a check here is called with its own ``Field`` in place of a
scenario's ``Context`` (the field's default and allowed values are what its messages need).
"""

from __future__ import annotations

import copy
import math
from typing import Any

from jaxauv.config._field import Field
from jaxauv.config._problems import (
    BAD,
    Problems,
    is_integer,
    is_number,
    per_axis,
    range_pair,
    show,
    unknown_keys,
)
from jaxauv.config._schema import scenario_defaults

STATE_LABELS = ("x", "y", "z", "theta", "psi", "u", "v", "w", "q", "r")
AXIS_LABELS = ("u", "v", "w", "q", "r")
DISTRIBUTIONS = ("uniform", "normal")
DISTURBANCE_FIELDS = ("amplitude", "omega", "phase", "onset", "duration", "scale")

DEFAULT_N = 1024
DEFAULT_SEED = 0
DEFAULT_SETTLE_THRESHOLD = 1.0  # m: the settling band on ‖ε‖
# A seed is 32 bits: jax.random.key keeps only the low 32 bits without x64, so larger seeds
# would alias.
MAX_SEED = 2**32 - 1
# Realisations of one study: each keeps its metrics, draws and a downsampled ||e|| on the host.
MAX_N = 10_000_000


class _Count:
    """An integer in ``minimum`` ... ``maximum`` (``None``: unbounded)."""

    def __init__(self, minimum: int, maximum: int | None = None) -> None:
        self.minimum, self.maximum = minimum, maximum

    def __call__(self, p: Problems, key: str, value: Any, field: Field) -> Any:
        if not is_integer(value) or value < self.minimum or (
            self.maximum is not None and value > self.maximum
        ):
            p.fail(f"{key} is {show(value)}; expected {field.allowed}")
            return BAD
        return int(value)


def _settle_threshold(p: Problems, key: str, value: Any, field: Field) -> Any:
    if not is_number(value) or not math.isfinite(value) or not value > 0:
        p.fail(f"{key} is {show(value)}; expected a finite number > 0 [m]")
        return BAD
    return float(value)


class _Model:
    """A model table with the keys ``keys``, checked by ``check(p, prefix, table)``."""

    def __init__(self, keys: tuple[str, ...], check) -> None:
        self.keys, self.check = keys, check

    def __call__(self, p: Problems, key: str, value: Any, field: Field) -> Any:
        if not isinstance(value, dict):
            p.fail(f"{key} is {show(value)}; expected {field.allowed}")
            return BAD
        unknown_keys(p, value, list(self.keys), f"{key}.")
        return self.check(p, f"{key}.", value, field)


def _disturbance(p: Problems, prefix: str, sub: dict, field: Field) -> dict:
    return {
        name: range_pair(p, prefix + name, sub[name],
                         0.0 if name in ("onset", "duration", "scale") else None)
        for name in DISTURBANCE_FIELDS if name in sub
    }


def _current(p: Problems, prefix: str, sub: dict, field: Field) -> dict:
    for name in ("time_constant", "intensity"):
        if name not in sub:
            p.fail(f"{prefix}{name} is missing; expected {field.allowed}")
    checked = {}
    for name, positive in (("time_constant", True), ("intensity", False)):
        if name in sub:
            checked[name] = per_axis(p, prefix + name, sub[name], AXIS_LABELS, positive)
    return checked


def _model_error(p: Problems, prefix: str, sub: dict, field: Field) -> dict:
    checked = {"range": range_pair(
        p, prefix + "range", sub.get("range", field.default["range"]), 0.0, strict=True,
        why="a model parameter times 0 is a massless or undamped model",
    )}
    per = sub.get("per_parameter", field.default["per_parameter"])
    if not isinstance(per, bool):
        p.fail(f"{prefix}per_parameter is {show(per)}; expected true or false")
    checked["per_parameter"] = per
    return checked


def _initial(p: Problems, prefix: str, sub: dict, field: Field) -> dict:
    checked = {}
    spread = sub.get("spread", field.default["spread"])
    if is_number(spread):
        p.fail(f"{prefix}spread is {show(spread)}; expected 10 numbers ({', '.join(STATE_LABELS)})")
    else:
        checked["spread"] = per_axis(p, prefix + "spread", spread, STATE_LABELS, False)
    distribution = sub.get("distribution", field.default["distribution"])
    if distribution not in DISTRIBUTIONS:
        p.fail(f"{prefix}distribution is {show(distribution)}; expected one of "
               f"{', '.join(repr(d) for d in DISTRIBUTIONS)}")
    checked["distribution"] = distribution
    return checked


class _Compare:
    """``[[montecarlo.compare]]``: tables of a unique ``label`` and controller keys (checked
    when the merged scenario is validated)."""

    def __init__(self, controller_keys: tuple[str, ...]) -> None:
        self.controller_keys = controller_keys

    def __call__(self, p: Problems, key: str, value: Any, field: Field) -> Any:
        if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
            p.fail(f"{key} is {show(value)}; expected a non-empty array of tables "
                   f"[[montecarlo.compare]], each a label and controller keys")
            return BAD
        labels = []
        for i, entry in enumerate(value):
            prefix = f"{key}[{i}]."
            unknown_keys(p, entry, ["label", *self.controller_keys], prefix,
                         "in a [[montecarlo.compare]] table")
            label = entry.get("label")
            if not isinstance(label, str) or not label:
                p.fail(f"{prefix}label is {show(label)}; expected a non-empty string")
            elif label in labels:
                p.fail(f"{prefix}label is {label!r}; expected a label not used before")
            labels.append(label)
        return copy.deepcopy(value)


def _fields(controller_keys: tuple[str, ...]) -> tuple[Field, ...]:
    """The ``[montecarlo]`` keys; ``controller_keys``: what a compared variant may set."""

    def field(key, default, check, allowed):
        return Field(f"montecarlo.{key}", default, check, allowed=allowed, type="")

    return (
        field("n", DEFAULT_N, _Count(1, MAX_N), f"a positive integer <= {MAX_N:,} (realisations)"),
        field("seed", DEFAULT_SEED, _Count(0, MAX_SEED),
              f"an integer in 0 ... {MAX_SEED} (32 bits)"),
        field("chunk_size", None, _Count(1),
              "a positive integer (realisations per compiled batch)"),
        field("settle_threshold", DEFAULT_SETTLE_THRESHOLD, _settle_threshold, "a number > 0 [m]"),
        field("downsample", None, _Count(1), "a positive integer (keep every k-th sample of ‖ε‖)"),
        field("disturbance",
              {"amplitude": [0.0, 0.3], "phase": [0.0, 2 * math.pi], "scale": [0.5, 1.5]},
              _Model(DISTURBANCE_FIELDS, _disturbance),
              "a table (amplitude, omega, phase, onset, duration, scale)"),
        field("current", None, _Model(("time_constant", "intensity"), _current),
              "a table (time_constant, intensity)"),
        field("model_error", {"range": [0.9, 1.1], "per_parameter": True},
              _Model(("range", "per_parameter"), _model_error), "a table (range, per_parameter)"),
        field("initial", {"spread": [1.0, 1.0, 0.5, 0.0, 0.05, 0.1, 0.0, 0.0, 0.0, 0.0],
                          "distribution": "uniform"},
              _Model(("spread", "distribution"), _initial), "a table (spread, distribution)"),
        field("compare", None, _Compare(controller_keys),
              "an array of tables [[montecarlo.compare]] (label and controller keys)"),
    )


MONTECARLO_FIELDS = _fields(tuple(scenario_defaults()["controller"]))
# Used when a scenario file has no [montecarlo] table (and for keys a table leaves out of a
# model it names). The disturbance part applies only when the scenario has a paper
# disturbance.
DEFAULT_TABLE: dict[str, Any] = {
    f.name: copy.deepcopy(f.default) for f in MONTECARLO_FIELDS if f.default is not None
}
MODEL_TABLES = tuple(f.name for f in MONTECARLO_FIELDS if isinstance(f.check, _Model))


def validate_montecarlo(table: Any, source: str = "<scenario>") -> dict:
    """Check a scenario file's ``[montecarlo]`` table; return it normalised.

    Keys (all optional): ``n`` (int ≥ 1), ``seed`` (int ≥ 0), ``chunk_size`` (int ≥ 1),
    ``settle_threshold`` (> 0 m), ``downsample`` (int ≥ 1), and the model tables
    ``disturbance`` (ranges ``amplitude, omega, phase, onset, duration, scale``; onset,
    duration, scale ≥ 0), ``current`` (``time_constant`` > 0 s, ``intensity`` ≥ 0, a number or
    5 per axis; both required), ``model_error`` (``range`` of factors > 0, ``per_parameter``
    bool), ``initial`` (``spread`` ≥ 0, 10 per state component; ``distribution`` "uniform" |
    "normal"), and ``compare``: an array of tables, each a ``label`` (string) and controller
    keys that replace the scenario's ``[controller]`` ones (their values are checked when the
    merged scenario is validated).

    Returns:
        A new table: numbers as floats (integers as int), ranges as [lo, hi] lists, per-axis
        values as 5- or 10-lists, missing keys of a named model filled from ``DEFAULT_TABLE``
        where it has them. Models the table does not name stay off.

    Raises:
        ValueError: ``"{source}: montecarlo.<key> is <value>; expected <what>"``, every
        problem listed.
    """
    if not isinstance(table, dict):
        raise ValueError(f"{source}: montecarlo is {show(table)}; expected a table [montecarlo]")
    p = Problems(" in [montecarlo]")
    unknown_keys(p, table, [f.name for f in MONTECARLO_FIELDS], "montecarlo.")
    out: dict[str, Any] = {}
    for f in MONTECARLO_FIELDS:
        if f.name in table:
            value = f.check(p, f.key, table[f.name], f)
            if value is not BAD:
                out[f.name] = value
    p.raise_if_any(source)
    return out
