"""The kinds a scenario file can name: path kinds, controller kinds and disturbance kinds, each
registered once with its own keys (``Field``s, their defaults and checks) and its builder.

To add a kind to scenario files, write the component (a PyTree dataclass, see
``jaxauv.interfaces``) and add one ``Kind`` to ``PATH_KINDS``, ``CONTROLLER_KINDS`` or
``DISTURBANCE_KINDS`` below: the validator, the defaults, the writer and the reference page
follow from it.

Builders: a path kind's ``build(table)`` takes the checked ``[path]`` table without ``kind``;
a controller kind's ``build(config)`` the whole checked configuration (a controller may read
other tables, as the fuzzy PID reads ``[fuzzy]``, whose keys are declared in ``_fuzzy`` and
registered with the fuzzy PID); a disturbance kind's ``build(table)`` the
checked ``[disturbance]`` table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import disturbance as dist
from jaxauv.config._field import Context, Field, Matrix, Number, Vector
from jaxauv.config._fuzzy import FUZZY_FIELDS, fuzzy_system
from jaxauv.config._problems import Problems
from jaxauv.controllers import (
    BacksteppingController,
    FuzzyPIDController,
    PIDController,
    PIDGains,
)
from jaxauv.params import NOMINAL_VALUES, PlantParams, model_params
from jaxauv.paths import EllipsePath, HelixPath, LinePath, TanhPath, point_and_tangent


@dataclasses.dataclass(frozen=True)
class Kind:
    """One kind of component a scenario file names: its own keys and how it is built."""

    name: str
    fields: tuple[Field, ...]
    build: Callable[[dict], Any]


def _registry(*kinds: Kind) -> dict[str, Kind]:
    return {k.name: k for k in kinds}


def array(x) -> jax.Array:
    """A checked value (number or nested list) as a float array."""
    return jnp.asarray(np.asarray(x, dtype=float))


def plant_parameters(spec: str | dict) -> PlantParams:
    """A model name (``"nominal"``, ``"case1"``, ...) or a table of parameters by name
    (missing ones nominal) as ``PlantParams``."""
    if isinstance(spec, str):
        return model_params(spec)
    return PlantParams.from_dict({k: spec.get(k, v) for k, v in NOMINAL_VALUES.items()})


# --------------------------------------------------------------------------------------------
# Path kinds


def _dataclass_path(cls) -> Callable[[dict], Any]:
    return lambda table: cls(**{k: array(v) for k, v in table.items()})


def _non_zero(p: Problems, key: str, vec: list, context: Context) -> None:
    if not any(vec):
        p.fail(f"{key} is {vec!r}; expected a non-zero vector")


_XYZ = ("x", "y", "z")

PATH_KINDS = _registry(
    Kind("tanh", (
        Field("path.amplitude", 50.0, Number(), "m", "y = amplitude · tanh(rate (s − offset))"),
        Field("path.rate", 0.02, Number(), "1/m", "tanh's rate"),
        Field("path.offset", 2.0, Number(), "m", "tanh's offset in s"),
        Field("path.depth", 0.0, Number(), "m", "constant z (down positive)"),
    ), _dataclass_path(TanhPath)),
    Kind("ellipse", (
        Field("path.radius", 60.0, Number(), "m", "x = radius cos(rate s), y = radius sin(rate s)"),
        Field("path.rate", 0.2618, Number(), "rad/m", "angular rate per unit of s"),
        Field("path.depth_amplitude", 1.0, Number(), "m",
              "z = depth_amplitude sin(rate s) + depth"),
        Field("path.depth", 5.0, Number(), "m", "mean depth"),
    ), _dataclass_path(EllipsePath)),
    Kind("line", (
        Field("path.start", [0.0, 0.0, 0.0], Vector(_XYZ), "m", "a point of the line (x, y, z)"),
        Field("path.direction", [1.0, 0.0, 0.0], Vector(_XYZ, then=_non_zero), "",
              "its direction (not vertical, not zero)"),
    ), _dataclass_path(LinePath)),
    Kind("helix", (
        Field("path.radius", 30.0, Number(), "m", "horizontal radius"),
        Field("path.rate", 0.05, Number(), "rad/m", "angular rate per unit of s"),
        Field("path.climb", 0.1, Number(), "", "dz/ds"),
        Field("path.depth", 0.0, Number(), "m", "z at s = 0"),
    ), _dataclass_path(HelixPath)),
)

# Points of the path at which the tangent is checked, over the parameter range a run can reach.
TANGENT_CHECK_POINTS = 2001
# A tangent this close to vertical, relative to its length, has no azimuth to speak of.
VERTICAL_TOLERANCE = 1e-9
MAX_TANGENT_SPAN = 1e15


def check_path_tangent(p: Problems, c: dict) -> None:
    """The guidance needs ||p'(s)|| > 0 and a non-vertical tangent (the path frame's
    ψp = atan2(y', x'), eqs. 5-7, and ṡ, eq. 13, divides by ||p'||), checked numerically on
    the path of the checked configuration ``c`` (its tangent from ``jax.jvp``, as the loop
    takes it) at ``TANGENT_CHECK_POINTS`` values of s from initial.s - 1 to the farthest a
    virtual point moving at the desired speed, on a path of unit speed, gets in the run, and
    at least one revolution of the periodic paths."""
    config = dict(c["path"])
    kind = config.pop("kind")
    with jax.ensure_compile_time_eval():
        path = PATH_KINDS[kind].build(config)
        reach = c["guidance"]["speed"] * c["duration"]
        rate = abs(float(config.get("rate", 0.0)))
        turn = 2 * math.pi / rate if rate > 0 else 0.0
        s0 = float(c["initial"]["s"])
        span = min(max(reach, turn, 1.0), MAX_TANGENT_SPAN)  # finite even for absurd inputs
        s = jnp.linspace(s0 - 1.0, s0 + span, TANGENT_CHECK_POINTS)
        _, tangent = jax.vmap(lambda si: point_and_tangent(path, si))(s)
        tangent = np.asarray(tangent, dtype=float).T  # (3, points)
    horizontal = np.hypot(tangent[0], tangent[1])
    norm = np.hypot(horizontal, tangent[2])  # hypot: no overflow for large but finite parts
    given = ", ".join(f"{k} = {v!r}" for k, v in config.items())
    if not np.all(np.isfinite(tangent)):
        i = int(np.argmin(np.all(np.isfinite(tangent), axis=0)))
        p.fail(
            f"path ({kind!r}: {given}) has a non-finite tangent p'(s) at s = {float(s[i]):.6g}; "
            "expected a path whose numbers stay finite"
        )
    elif not np.all(norm > 0):
        i = int(np.argmin(norm))
        p.fail(
            f"path ({kind!r}: {given}) has a zero tangent p'(s) at s = {float(s[i]):.6g} (a "
            "point, not a path); the guidance needs ||p'(s)|| > 0"
        )
    elif not np.all(horizontal > VERTICAL_TOLERANCE * norm):
        i = int(np.argmin(horizontal / norm))
        shown = ", ".join(f"{x:.3g}" for x in tangent[:, i])
        p.fail(
            f"path ({kind!r}: {given}) has a vertical tangent p'(s) = ({shown}) at s = "
            f"{float(s[i]):.6g}; the guidance needs a tangent with a horizontal part (the path "
            "azimuth atan2(y', x') is undefined on a vertical one)"
        )


# --------------------------------------------------------------------------------------------
# Controller kinds

_CHANNELS = ("u", "theta", "psi")
# Eqs. 23-24: the PID laws feed back -k·e; a negative gain is positive feedback. Zero is a
# legal choice (a PD or PI controller); so is a zero fuzzy scale (no scheduling).
_PID_WHY = "a negative PID gain is positive feedback"
_SCALE_WHY = "a negative scale turns the fuzzy table upside down"
# Eqs. 25-26: the backstepping's Lyapunov argument needs every gain positive.
_BS_WHY = "the backstepping law is stable only for positive gains"
_GAINS = "(u, theta, psi)"

# Initial gains and backstepping gains: calibrated to the paper's printed numbers
# (experiments/calibration/paper.toml; kp0 and ki0 refitted by paper_robust.toml with a
# larger Monte Carlo term); the gains chosen before the calibration are
# ``scenario.PREVIOUS_CONTROLLER``.
PID_FIELDS = (
    Field("controller.kp0", [0.7438, 1.288, 3.805], Vector(_CHANNELS, ">= 0", _PID_WHY), "",
          "initial proportional gains (u, θ, ψ)", _GAINS),
    Field("controller.ki0", [0.004348, 0.004062, 0.0004879], Vector(_CHANNELS, ">= 0", _PID_WHY),
          "", "initial integral gains (u, θ, ψ); the sum is not multiplied by T", _GAINS),
    Field("controller.kd0", [0.1584, 4.644, 2.038], Vector(_CHANNELS, ">= 0", _PID_WHY), "",
          "initial derivative gains (u, θ, ψ)", _GAINS),
)


def _pid_gains(ctrl: dict) -> PIDGains:
    return PIDGains(array(ctrl["kp0"]), array(ctrl["ki0"]), array(ctrl["kd0"]))


def _build_pid(c: dict) -> PIDController:
    ctrl = c["controller"]
    return PIDController(_pid_gains(ctrl), plant_parameters(ctrl["model"]))


def _build_fuzzy_pid(c: dict) -> FuzzyPIDController:
    ctrl = c["controller"]
    return FuzzyPIDController(
        _pid_gains(ctrl), plant_parameters(ctrl["model"]), fuzzy_system(c["fuzzy"]),
        array(ctrl["input_scale"]), array(ctrl["output_scale"]),
    )


def _build_backstepping(c: dict) -> BacksteppingController:
    ctrl = c["controller"]
    bs = ctrl["backstepping"]
    return BacksteppingController(
        plant_parameters(ctrl["model"]), array(bs["c_theta"]), array(bs["c_psi"]), array(bs["k"])
    )


CONTROLLER_KINDS = _registry(
    Kind("pid", PID_FIELDS, _build_pid),
    Kind("fuzzy_pid", (
        *PID_FIELDS,
        Field("controller.input_scale", [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]],
              Matrix(_CHANNELS, ("g_e", "g_ec"), ">= 0", _SCALE_WHY), "",
              "per channel (g_e, g_ec): fuzzy inputs scaled before clipping",
              "per channel (g_e, g_ec)"),
        Field("controller.output_scale", [[0.05, 0.05, 0.05], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]],
              Matrix(_CHANNELS, ("h_p", "h_i", "h_d"), ">= 0", _SCALE_WHY), "",
              "per channel (h_p, h_i, h_d): scales of the fuzzy increments",
              "per channel (h_p, h_i, h_d)"),
        *FUZZY_FIELDS,
    ), _build_fuzzy_pid),
    Kind("backstepping", (
        Field("controller.backstepping.c_theta", 0.6204, Number("> 0", _BS_WHY), "1/s",
              "cθ of the pitch virtual control"),
        Field("controller.backstepping.c_psi", 0.855, Number("> 0", _BS_WHY), "1/s",
              "cψ of the yaw virtual control"),
        Field("controller.backstepping.k", [2327.0, 2126.0, 1856.0, 9543.0, 1696.0],
              Vector(("k1", "k2", "k3", "k4", "k5"), "> 0", _BS_WHY), "",
              "k1 … k5 of the backstepping torque laws", "k1 ... k5"),
    ), _build_backstepping),
)


# --------------------------------------------------------------------------------------------
# Disturbance kinds


def _ordered_window(p: Problems, key: str, window: list, context: Context) -> None:
    if not window[0] <= window[1]:
        p.fail(f"{key} is {window!r}; expected t_on <= t_off")


def _build_paper_disturbance(d: dict) -> dist.PaperDisturbance:
    return dist.PaperDisturbance(
        array(d["coefficients"]), array(d["window"]), array(d["amplitude"]),
        array(d["omega"]), array(d["phase"]),
    )


DISTURBANCE_KINDS = _registry(
    Kind("none", (), lambda d: dist.NoDisturbance()),
    Kind("paper", (
        Field("disturbance.coefficients", list(dist.EXAMPLE1_COEFFICIENTS),
              Vector(("c_u", "c_v", "c_w", "c_q", "c_r")), "",
              "c_u, c_v, c_w, c_q, c_r: τw = c · m · d(t)", "c_u, c_v, c_w, c_q, c_r"),
        Field("disturbance.window", list(dist.EXAMPLE1_WINDOW),
              Vector(("t_on", "t_off"), then=_ordered_window), "s", "t_on, t_off",
              "t_on, t_off [s]"),
        Field("disturbance.amplitude", 0.1, Number(), "", "a in d(t) = 1 + a sin(ω t + phase)"),
        Field("disturbance.omega", 0.2, Number(), "rad/s", "ω"),
        Field("disturbance.phase", 0.0, Number(), "rad", "the sine's phase"),
    ), _build_paper_disturbance),
)
