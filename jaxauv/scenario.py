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
import numpy as np

from jaxauv import disturbance as dist
from jaxauv import fuzzy
from jaxauv._pytree import pytree_dataclass, static_field
from jaxauv.controllers import (
    BacksteppingController,
    FuzzyPIDController,
    PIDController,
    PIDGains,
)
from jaxauv.guidance import GuidanceParams
from jaxauv.interfaces import Controller, Disturbance, Path
from jaxauv.params import PlantParams, model_params, nominal
from jaxauv.paths import PATH_KINDS

# |θ| [rad] at which a run counts as diverged (``Scenario.theta_limit``, the file's
# ``theta_limit``): ψ̇ = r/cos θ is singular at π/2, and cos θ = 0.07 at 1.5 rad.
DEFAULT_THETA_LIMIT = 1.5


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
# docs/scenario-file.md). Path-kind parameters have per-kind defaults below.
DEFAULTS: dict[str, Any] = {
    "name": "scenario",
    "description": "",  # one line, listed by `jaxauv scenarios`; does not change the run
    "duration": 450.0,
    "control_period": 0.05,
    "substeps": 1,
    "theta_limit": DEFAULT_THETA_LIMIT,
    "path": {"kind": "tanh"},
    "initial": {
        "position": [-8.0, 2.0, 4.0],
        "attitude": [0.0, math.pi / 16],
        "velocity": [1.5, 0.0, 0.0, 0.0, 0.0],
        "s": 0.0,
    },
    "guidance": {"speed": 2.0, "kx": 1.0, "ky": 1.0, "kz": 1.0, "delta_y": 10.0, "delta_z": 10.0},
    "controller": {
        "kind": "fuzzy_pid",
        "model": "case1",
        # Initial gains and backstepping gains: calibrated to the paper's printed numbers
        # (experiments/calibration/paper.toml; kp0 and ki0 refitted by paper_robust.toml with
        # a larger Monte Carlo term); the gains chosen before the calibration are
        # PREVIOUS_CONTROLLER.
        "kp0": [0.7438, 1.288, 3.805],
        "ki0": [0.004348, 0.004062, 0.0004879],
        "kd0": [0.1584, 4.644, 2.038],
        "input_scale": [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]],
        "output_scale": [[0.05, 0.05, 0.05], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]],
        "backstepping": {
            "c_theta": 0.6204, "c_psi": 0.855, "k": [2327.0, 2126.0, 1856.0, 9543.0, 1696.0]
        },
    },
    "fuzzy": {
        "family": "triangular", "sets": 7, "tnorm": "min", "defuzz": "centroid", "resolution": 101
    },
    "plant": {"params": "nominal"},
    "disturbance": {
        "kind": "paper",
        "coefficients": list(dist.EXAMPLE1_COEFFICIENTS),
        "window": list(dist.EXAMPLE1_WINDOW),
        "amplitude": 0.1,
        "omega": 0.2,
        "phase": 0.0,
    },
}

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

PATH_DEFAULTS: dict[str, dict[str, Any]] = {
    "tanh": {"amplitude": 50.0, "rate": 0.02, "offset": 2.0, "depth": 0.0},
    "ellipse": {"radius": 60.0, "rate": 0.2618, "depth_amplitude": 1.0, "depth": 5.0},
    "line": {"start": [0.0, 0.0, 0.0], "direction": [1.0, 0.0, 0.0]},
    "helix": {"radius": 30.0, "rate": 0.05, "climb": 0.1, "depth": 0.0},
}

CONTROLLER_KINDS = ("pid", "fuzzy_pid", "backstepping")
# Optional [fuzzy] keys: membership parameters and rule weights that replace the paper's
# (its §3.3), e.g. as written by ``jaxauv tune``. Absent keys keep the paper's values, so they
# have no entry in DEFAULTS. Shapes are those of the ``FuzzySystem`` fields of the same name.
FUZZY_PARAMETER_KEYS = (
    "input_centres", "input_widths", "output_centres", "output_widths", "rules",
)
DISTURBANCE_KINDS = ("none", "paper")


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


def _array(x) -> jax.Array:
    return jnp.asarray(np.asarray(x, dtype=float))


def _params(spec: str | dict) -> PlantParams:
    if isinstance(spec, str):
        return model_params(spec)
    values = {k: spec.get(k, v) for k, v in nominal().as_dict().items()}
    return PlantParams.from_dict(values)


def _rule_support(rules: np.ndarray) -> tuple | None:
    """The (3, n, n) consequent table of one-hot ``rules`` as nested tuples, else ``None``."""
    if not np.all((rules == 0) | (rules == 1)) or not np.all(rules.sum(axis=-1) == 1):
        return None
    return tuple(tuple(tuple(int(k) for k in row) for row in out) for out in rules.argmax(-1))


def build_scenario(config: dict) -> Scenario:
    """A ``Scenario`` from a configuration laid out like a scenario file (docs/scenario-file.md).

    Missing fields take the reference defaults (``DEFAULTS``). The configuration is assumed valid:
    ``jaxauv.load_scenario`` / ``jaxauv.scenario_file.validate`` check it first.
    """
    c = merge_defaults(config)
    T = float(c["control_period"])
    n_samples = int(round(float(c["duration"]) / T))

    path_cfg = dict(c["path"])
    kind = path_cfg.pop("kind")
    path = PATH_KINDS[kind](**{k: _array(v) for k, v in path_cfg.items()})

    init = c["initial"]
    initial_state = _array([*init["position"], *init["attitude"], *init["velocity"]])

    ctrl = c["controller"]
    model = _params(ctrl["model"])
    gains = PIDGains(_array(ctrl["kp0"]), _array(ctrl["ki0"]), _array(ctrl["kd0"]))
    if ctrl["kind"] == "pid":
        controller = PIDController(gains, model)
    elif ctrl["kind"] == "fuzzy_pid":
        fz = c["fuzzy"]
        system = fuzzy.paper_system(
            family=fz["family"],
            n_sets=int(fz["sets"]),
            tnorm=fz["tnorm"],
            defuzz=fz["defuzz"],
            resolution=int(fz["resolution"]),
        )
        given = {k: _array(fz[k]) for k in FUZZY_PARAMETER_KEYS if k in fz}
        if "rules" in given:
            # The paper's static rule_support would ignore weights off its table: keep it only
            # for a one-hot table (as its own support), go dense for soft rules.
            given["rule_support"] = _rule_support(np.asarray(fz["rules"], dtype=float))
        if given:
            system = dataclasses.replace(system, **given)
        controller = FuzzyPIDController(
            gains, model, system, _array(ctrl["input_scale"]), _array(ctrl["output_scale"])
        )
    elif ctrl["kind"] == "backstepping":
        bs = ctrl["backstepping"]
        controller = BacksteppingController(
            model, _array(bs["c_theta"]), _array(bs["c_psi"]), _array(bs["k"])
        )
    else:
        raise ValueError(f"controller.kind is {ctrl['kind']!r}; expected one of {CONTROLLER_KINDS}")

    d = c["disturbance"]
    if d["kind"] == "none":
        disturbance = dist.NoDisturbance()
    elif d["kind"] == "paper":
        disturbance = dist.PaperDisturbance(
            _array(d["coefficients"]),
            _array(d["window"]),
            _array(d["amplitude"]),
            _array(d["omega"]),
            _array(d["phase"]),
        )
    else:
        raise ValueError(f"disturbance.kind is {d['kind']!r}; expected one of {DISTURBANCE_KINDS}")

    return Scenario(
        path=path,
        guidance=GuidanceParams(**{k: _array(v) for k, v in c["guidance"].items()}),
        controller=controller,
        plant=_params(c["plant"]["params"]),
        disturbance=disturbance,
        initial_state=initial_state,
        initial_s=_array(init["s"]),
        control_period=_array(T),
        n_samples=n_samples,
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
