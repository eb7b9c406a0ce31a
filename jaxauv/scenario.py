"""The ``Scenario`` PyTree: everything one closed-loop run needs, and its construction.

A scenario's traced leaves (gains, initial state, model and plant parameters, disturbance
numbers, guidance gains, fuzzy parameters) can differ across a batch; its static fields
(path kind, controller kind, sample count, substeps, fuzzy method choices) fix the compiled
program. ``build_scenario`` turns a configuration dictionary, laid out like a scenario file
(see the scenario-file reference, docs/scenario-file.md) with every default filled in, into a
``Scenario``; ``jaxauv.load_scenario`` reads and checks the file first.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

from jaxauv import config as schema
from jaxauv import disturbance as dist
from jaxauv._pytree import pytree_dataclass, static_field
from jaxauv.config import DEFAULT_THETA_LIMIT as DEFAULT_THETA_LIMIT  # noqa: F401 (re-exported)
from jaxauv.guidance import GuidanceParams
from jaxauv.interfaces import Controller, Disturbance, Path
from jaxauv.params import PlantParams


@pytree_dataclass
class Scenario:
    """One closed-loop run.

    ``initial_state`` (10,) is (x, y, z, θ, ψ, u, v, w, q, r), ``initial_s`` the virtual point's
    parameter, ``control_period`` T [s]. ``n_samples`` (= duration/T), ``substeps`` (RK4 steps per
    sample), ``theta_limit`` (the pitch [rad] past which a run is flagged diverged) and ``name``
    are static.
    """

    path: Path
    guidance: GuidanceParams
    controller: Controller
    plant: PlantParams
    disturbance: Disturbance
    initial_state: jax.Array
    initial_s: jax.Array
    control_period: jax.Array
    n_samples: int = static_field()
    substeps: int = static_field(default=1)
    name: str = static_field(default="scenario")
    theta_limit: float = static_field(default=DEFAULT_THETA_LIMIT)

    @property
    def duration(self) -> float:
        return self.n_samples * float(self.control_period)


# The reference defaults (docs/model.md, 'The paper's two examples and the reference defaults';
# docs/scenario-file.md), derived from the schema (``jaxauv.config``), where each key is declared
# once. Path-kind parameters have per-kind defaults (``PATH_DEFAULTS``).
DEFAULTS: dict[str, Any] = schema.scenario_defaults()

# The controller settings chosen where the paper prints none: the reference defaults
# before the calibration of experiments/calibration/paper.toml. Named and kept so that earlier
# results can be rerun: ``paper_config(..., defaults="previous")``.
PREVIOUS_CONTROLLER: dict[str, Any] = {
    "kp0": [0.5, 1.0, 1.0],
    "ki0": [0.005, 0.002, 0.002],
    "kd0": [0.1, 1.0, 1.0],
    "backstepping": {"c_theta": 0.6, "c_psi": 0.6, "k": [1000.0, 4000.0, 4000.0, 4000.0, 4000.0]},
}
DEFAULT_SETS = ("calibrated", "previous")

# The kinds a scenario file can name, each registered once in ``jaxauv.config`` with its keys
# and its builder.
PATH_DEFAULTS: dict[str, dict[str, Any]] = schema.path_defaults()
CONTROLLER_KINDS = tuple(schema.CONTROLLER_KINDS)
DISTURBANCE_KINDS = tuple(schema.DISTURBANCE_KINDS)
# Optional [fuzzy] keys: membership parameters and rule weights that replace the paper's
# (its §3.3), e.g. as written by ``jaxauv tune``. Absent keys keep the paper's values, so they
# have no entry in DEFAULTS. Shapes are those of the ``FuzzySystem`` fields of the same name.
FUZZY_PARAMETER_KEYS = schema.FUZZY_PARAMETER_KEYS


def merge_defaults(config: dict) -> dict:
    """``config`` with every missing field taken from ``DEFAULTS`` (nested tables merged)."""

    def merge(default, given):
        if isinstance(default, dict) and isinstance(given, dict):
            out = copy.deepcopy(default)
            for key, value in given.items():
                out[key] = (
                    merge(default.get(key), value) if key in default else copy.deepcopy(value)
                )
            return out
        return copy.deepcopy(given)

    full = merge(DEFAULTS, config)
    kind = full["path"]["kind"]
    if kind in PATH_DEFAULTS:
        full["path"] = {"kind": kind, **PATH_DEFAULTS[kind], **config.get("path", {})}
    return full


def _kind(registry: dict, table: str, kind: str) -> schema.Kind:
    if kind not in registry:
        raise ValueError(f"{table}.kind is {kind!r}; expected one of {tuple(registry)}")
    return registry[kind]


def build_scenario(config: dict) -> Scenario:
    """A ``Scenario`` from a configuration laid out like a scenario file (docs/scenario-file.md).

    Missing fields take the reference defaults (``DEFAULTS``). The configuration is assumed valid:
    ``jaxauv.load_scenario`` / ``jaxauv.scenario_file.validate`` check it first. The path,
    controller and disturbance are built by their kinds' builders (``jaxauv.config``).
    """
    c = merge_defaults(config)
    T = float(c["control_period"])
    path_table = dict(c["path"])
    path = _kind(schema.PATH_KINDS, "path", path_table.pop("kind")).build(path_table)
    controller = _kind(schema.CONTROLLER_KINDS, "controller", c["controller"]["kind"]).build(c)
    disturbance = _kind(schema.DISTURBANCE_KINDS, "disturbance", c["disturbance"]["kind"]).build(
        c["disturbance"]
    )
    init = c["initial"]
    return Scenario(
        path=path,
        guidance=GuidanceParams(**{k: schema.array(v) for k, v in c["guidance"].items()}),
        controller=controller,
        plant=schema.plant_parameters(c["plant"]["params"]),
        disturbance=disturbance,
        initial_state=schema.array([*init["position"], *init["attitude"], *init["velocity"]]),
        initial_s=schema.array(init["s"]),
        control_period=schema.array(T),
        n_samples=int(round(float(c["duration"]) / T)),
        substeps=int(c["substeps"]),
        name=str(c["name"]),
        theta_limit=float(c["theta_limit"]),
    )


PAPER_EXAMPLES = ("tanh", "ellipse")
PAPER_CONTROLLERS = ("pid1", "pid2", "bs1", "bs2", "fuzzy")


def paper_config(example: str, controller: str, defaults: str = "calibrated") -> dict:
    """Configuration of one of the paper's runs: ``example`` in ("tanh", "ellipse"),
    ``controller`` in ("pid1", "pid2", "bs1", "bs2", "fuzzy").

    ``defaults="previous"`` writes out ``PREVIOUS_CONTROLLER`` (the gains chosen before the
    calibration) in place of the calibrated ``DEFAULTS``.
    """
    if defaults not in DEFAULT_SETS:
        raise ValueError(f"defaults is {defaults!r}; expected one of {DEFAULT_SETS}")
    if example not in PAPER_EXAMPLES:
        raise ValueError(f"example is {example!r}; expected one of {PAPER_EXAMPLES}")
    if controller not in PAPER_CONTROLLERS:
        raise ValueError(f"controller is {controller!r}; expected one of {PAPER_CONTROLLERS}")
    inaccurate = "case1" if example == "tanh" else "case2"
    kind, model = {
        "pid1": ("pid", "nominal"),
        "pid2": ("pid", inaccurate),
        "bs1": ("backstepping", "nominal"),
        "bs2": ("backstepping", inaccurate),
        "fuzzy": ("fuzzy_pid", inaccurate),
    }[controller]
    config: dict[str, Any] = {
        "name": f"{example}_{controller}",
        "controller": {"kind": kind, "model": model},
    }
    if defaults == "previous":
        config["controller"] |= copy.deepcopy(PREVIOUS_CONTROLLER)
    if example == "tanh":
        config |= {
            "duration": 450.0,
            "path": {"kind": "tanh"},
            "initial": {"position": [-8.0, 2.0, 4.0], "attitude": [0.0, math.pi / 16]},
            "disturbance": {
                "kind": "paper",
                "coefficients": list(dist.EXAMPLE1_COEFFICIENTS),
                "window": list(dist.EXAMPLE1_WINDOW),
            },
        }
    else:
        config |= {
            "duration": 200.0,
            "path": {"kind": "ellipse"},
            "initial": {"position": [64.0, 3.0, 0.0], "attitude": [0.0, 3 * math.pi / 4]},
            "disturbance": {
                "kind": "paper",
                "coefficients": list(dist.EXAMPLE2_COEFFICIENTS),
                "window": list(dist.EXAMPLE2_WINDOW),
            },
        }
    return config


def paper_scenario(example: str, controller: str, **overrides) -> Scenario:
    """``build_scenario(paper_config(example, controller))`` with top-level ``overrides``
    (e.g. ``duration=60.0``)."""
    return build_scenario(paper_config(example, controller) | overrides)


def stack(scenarios: list[Scenario]) -> Scenario:
    """Stack scenarios that share a structure into one batched ``Scenario`` (leading axis B).

    Their static fields (path and controller kind, sample count, …) must agree; the name of
    the first is kept.
    """
    first = scenarios[0]
    named = [dataclasses.replace(s, name=first.name) for s in scenarios]
    structures = {jax.tree_util.tree_structure(s) for s in named}
    if len(structures) != 1:
        raise ValueError(
            "scenarios differ in structure (path kind, controller kind, sample count, substeps, "
            "fuzzy method); only traced values may differ within a batch"
        )
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *named)
