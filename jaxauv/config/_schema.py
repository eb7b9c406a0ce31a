"""The scenario-file schema: every key of a scenario file as one ``Field``, and what is derived
from it: the reference defaults, the writer's comments, the reference page's rows, and the
validator (``check_structure``, then ``check_values`` on the defaults-merged configuration).

Top-level, ``[initial]``, ``[guidance]`` and ``[plant]`` keys are declared here; the keys of a
path, controller or disturbance kind with the kind (``_registry``).
"""

from __future__ import annotations

import copy
import math
from typing import Any

from jaxauv.config._bounds import (
    MAX_SAMPLES,
    MAX_SUBSTEPS,
    WHOLE_SAMPLES_RTOL,
    samples_problem,
)
from jaxauv.config._field import Choice, Context, Field, Integer, Number, Text, Vector
from jaxauv.config._problems import BAD, Problems, choice, number, show, unknown_keys
from jaxauv.config._registry import (
    CONTROLLER_KINDS,
    DISTURBANCE_KINDS,
    PATH_KINDS,
    check_path_tangent,
)
from jaxauv.params import CASE_FACTORS, NOMINAL_VALUES, PARAM_NAMES

MODEL_NAMES = ("nominal", *CASE_FACTORS)
# |θ| [rad] at which a run counts as diverged (``Scenario.theta_limit``, the file's
# ``theta_limit``): ψ̇ = r/cos θ is singular at π/2, and cos θ = 0.07 at 1.5 rad.
DEFAULT_THETA_LIMIT = 1.5

_MASSES = ("m11", "m22", "m33", "m55", "m66")
_DAMPING = ("d11", "d22", "d33", "d55", "d66")
_POSITIVE = ("W", *_MASSES)
_HALF_PI = f"pi/2 ({math.pi / 2!r}): the kinematics divide by cos(theta)"


def _whole_samples(p: Problems, key: str, period: float, context: Context) -> None:
    duration = context.value("duration")
    if duration is BAD:
        return
    n = duration / period
    if n > MAX_SAMPLES:
        p.fail(samples_problem("duration", duration, period))
    elif abs(n - round(n)) > WHOLE_SAMPLES_RTOL * n:
        whole = float(f"{max(round(n), 1) * period:.12g}")  # drop the division's ulps
        p.fail(
            f"duration is {duration!r} s, which is {n:.6g} control periods of {period!r} s; "
            f"expected a whole number of samples (e.g. duration = {whole!r})"
        )


def _below_half_pi(p: Problems, key: str, limit: float, context: Context) -> None:
    if not limit < math.pi / 2:
        p.fail(f"{key} is {limit!r}; expected 0 < theta_limit < {_HALF_PI}")


def _pitch_below_half_pi(p: Problems, key: str, attitude: list, context: Context) -> None:
    if not abs(attitude[0]) < math.pi / 2:
        p.fail(f"{key}[0] (theta) is {attitude[0]!r}; expected |theta| < {_HALF_PI}")


class _Parameters:
    """A model name, or a table of plant parameters completed from the nominal values."""

    type = "string"

    def __init__(self, allowed: str) -> None:
        self.allowed = allowed

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        if isinstance(value, str):
            return choice(p, key, value, MODEL_NAMES)
        if not isinstance(value, dict):
            names = ", ".join(repr(m) for m in MODEL_NAMES)
            p.fail(f"{key} is {show(value)}; expected a model name ({names}) "
                   f"or a table of parameters ({', '.join(PARAM_NAMES)})")
            return BAD
        unknown_keys(p, value, list(PARAM_NAMES), f"{key}.", "a parameter name,")
        out: dict[str, Any] = {}
        for name in PARAM_NAMES:
            given = value.get(name, NOMINAL_VALUES[name])
            bound = "> 0" if name in _POSITIVE else ">= 0" if name in _DAMPING else ""
            out[name] = number(p, f"{key}.{name}", given, bound)
        return BAD if any(x is BAD for x in out.values()) else out


# Eqs. 11 and 13: with kx, ky, kz <= 0 the law drives the virtual point and the line of sight
# away from the path instead of towards it.
_LOS_WHY = "the LOS law converges only for positive gains"
_LOS_GAIN = Number("> 0", _LOS_WHY)

_OWN_FIELDS = (
    Field("name", "scenario", Text(), "", "the run's name, used in outputs and figures"),
    Field("description", "", Text(), "",
          "one line, listed by `jaxauv scenarios`; does not change the run"),
    Field("duration", 450.0, Number("> 0"), "s",
          "simulated time; a whole number of control periods", "s"),
    Field("control_period", 0.05, Number("> 0", then=_whole_samples), "s",
          "T, the controller's sampling period (zero-order hold)", "s, T"),
    Field("substeps", 1, Integer(1, MAX_SUBSTEPS, (
        f"a positive integer <= {MAX_SUBSTEPS} (the RK4 substeps are unrolled in the compiled "
        "loop, so compile time and program size grow with each)")), "",
        "equal RK4 steps per control sample", "RK4 steps per sample"),
    Field("theta_limit", DEFAULT_THETA_LIMIT, Number("> 0", then=_below_half_pi), "rad",
          "the pitch magnitude at which a run counts as diverged",
          "rad, |theta| past it flags the run diverged", allowed="0 < x < π/2"),
    Field("path.kind", "tanh", Choice(tuple(PATH_KINDS)), "", "the path family; its own keys below",
          allowed=" \\| ".join(f'"{k}"' for k in PATH_KINDS)
          + " (a custom path is Python, not a file)"),
    Field("initial.position", [-8.0, 2.0, 4.0], Vector(("x", "y", "z")), "m",
          "(x, y, z) at t = 0, north-east-down"),
    Field("initial.attitude", [0.0, math.pi / 16],
          Vector(("theta", "psi"), then=_pitch_below_half_pi), "rad", "(θ, ψ) at t = 0",
          "theta, psi [rad]"),
    Field("initial.velocity", [1.5, 0.0, 0.0, 0.0, 0.0], Vector(("u", "v", "w", "q", "r")),
          "m/s, rad/s", "(u, v, w, q, r) at t = 0", "u, v, w, q, r"),
    Field("initial.s", 0.0, Number(), "", "the virtual point's path parameter at t = 0"),
    Field("guidance.speed", 2.0, Number("> 0"), "m/s", "Ud, the desired total speed", "Ud [m/s]"),
    Field("guidance.kx", 1.0, _LOS_GAIN, "1/s", "along-track gain of the virtual point's law"),
    Field("guidance.ky", 1.0, _LOS_GAIN, "", "cross-track LOS gain"),
    Field("guidance.kz", 1.0, _LOS_GAIN, "", "vertical LOS gain"),
    Field("guidance.delta_y", 10.0, Number("> 0"), "m", "Δy, the horizontal look-ahead distance"),
    Field("guidance.delta_z", 10.0, Number("> 0"), "m", "Δz, the vertical look-ahead distance"),
    Field("controller.kind", "fuzzy_pid", Choice(tuple(CONTROLLER_KINDS)), "", "the control law"),
    Field("controller.model", "case1", _Parameters(Choice(MODEL_NAMES).allowed), "",
          "the parameter set in the controller's model terms"),
    Field("plant.params", "nominal",
          _Parameters('"nominal" or a table of ' + ", ".join(PARAM_NAMES)
                      + f" ({', '.join(_POSITIVE)} > 0; {', '.join(_DAMPING)} >= 0)"), "",
          'the vehicle: "nominal" or a table of the twelve parameters by name'),
    Field("disturbance.kind", "paper", Choice(tuple(DISTURBANCE_KINDS)), "", "the disturbance"),
)

# The tables of a scenario file, in file order ("" is the top level).
TABLES = ("", "path", "initial", "guidance", "controller", "fuzzy", "plant", "disturbance")


def _table(field: Field) -> str:
    return field.key.split(".")[0] if "." in field.key else ""


def _assemble() -> tuple[Field, ...]:
    """The shared keys and every controller and disturbance kind's own, each once, grouped by
    table in file order (a path kind's keys are allowed only with that kind: ``PATH_KINDS``)."""
    fields: dict[str, Field] = {}
    kinds = (*CONTROLLER_KINDS.values(), *DISTURBANCE_KINDS.values())
    for field in (*_OWN_FIELDS, *(f for kind in kinds for f in kind.fields)):
        fields.setdefault(field.key, field)
    return tuple(sorted(fields.values(), key=lambda f: TABLES.index(_table(f))))


SCENARIO_FIELDS = _assemble()


def _nested(pairs) -> dict:
    out: dict = {}
    for dotted, value in pairs:
        *tables, last = dotted.split(".")
        node = out
        for name in tables:
            node = node.setdefault(name, {})
        node[last] = copy.deepcopy(value)
    return out


def scenario_defaults() -> dict:
    """The reference defaults, laid out like a scenario file (a path kind's own keys apart:
    :func:`path_defaults`)."""
    return _nested((f.key, f.default) for f in SCENARIO_FIELDS if f.default is not None)


def path_defaults() -> dict[str, dict]:
    """Each path kind's own keys and defaults."""
    return {name: {f.name: copy.deepcopy(f.default) for f in kind.fields}
            for name, kind in PATH_KINDS.items()}


def writer_comments() -> dict[str, str]:
    """The trailing comment the writer puts after each dotted key that has one."""
    return {f.key: f.comment for f in SCENARIO_FIELDS if f.comment}


def documented_fields() -> list[tuple[str, Field]]:
    """Every key of a scenario file with its field, in file order; a path kind's own keys as
    ``path.<kind>.<key>``, after ``path.kind``."""
    out = []
    for field in SCENARIO_FIELDS:
        out.append((field.key, field))
        if field.key == "path.kind":
            out += [(f"path.{name}.{f.name}", f) for name, kind in PATH_KINDS.items()
                    for f in kind.fields]
    return out


# --------------------------------------------------------------------------------------------
# The validator

_DEFAULTS = scenario_defaults()


def _check_path_keys(p: Problems, path: dict) -> None:
    kind = path.get("kind", _DEFAULTS["path"]["kind"])
    valid_kinds = ", ".join(repr(k) for k in PATH_KINDS)
    if kind == "custom":
        p.fail(
            "path.kind is 'custom': a custom path is a Python function and cannot come from a "
            "scenario file; load a file with another kind and replace its path in Python "
            "(dataclasses.replace(scenario, path=jaxauv.CustomPath(fn))), or use one of "
            f"{valid_kinds}"
        )
        return
    if not isinstance(kind, str) or kind not in PATH_KINDS:
        p.fail(f"path.kind is {show(kind)}; expected one of {valid_kinds}")
        return
    valid = ["kind", *(f.name for f in PATH_KINDS[kind].fields)]
    for key in path:
        if key in valid:
            continue
        owners = [repr(name) for name, other in PATH_KINDS.items()
                  if key in (f.name for f in other.fields)]
        if owners:  # a parameter of another kind: say so rather than suggest a typo fix
            p.fail(
                f"path.{key} is not a parameter of path kind {kind!r} (it belongs to "
                f"{', '.join(owners)}); expected one of: {', '.join(valid)}"
            )
        else:
            unknown_keys(p, {key: path[key]}, valid, "path.", f"for path kind {kind!r}")


def check_structure(p: Problems, config: dict) -> None:
    """Tables are tables and every key is known (before defaults are merged in)."""
    unknown_keys(p, config, list(_DEFAULTS), "")
    for table, default in _DEFAULTS.items():
        if table not in config or not isinstance(default, dict):
            continue
        given = config[table]
        if not isinstance(given, dict):
            p.fail(f"{table} is {show(given)}; expected a table [{table}]")
            continue
        if table == "path":
            _check_path_keys(p, given)
            continue
        optional = [f.name for f in SCENARIO_FIELDS if f.default is None and _table(f) == table]
        unknown_keys(p, given, [*default, *optional], f"{table}.")
        for sub, sub_default in default.items():
            if isinstance(sub_default, dict) and sub in given:
                if not isinstance(given[sub], dict):
                    p.fail(f"{table}.{sub} is {show(given[sub])}; expected a table "
                           f"({', '.join(sub_default)})")
                else:
                    unknown_keys(p, given[sub], list(sub_default), f"{table}.{sub}.")


def _present(table: dict, dotted: str) -> tuple[bool, Any]:
    node: Any = table
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _store(table: dict, dotted: str, value: Any) -> None:
    *tables, last = dotted.split(".")
    for part in tables:
        table = table[part]
    table[last] = value


def check_values(p: Problems, c: dict) -> dict:
    """Every value of the defaults-merged configuration ``c`` (its structure checked), in file
    order, then the path's tangent; returns ``c`` normalised (floats, ints, lists)."""
    out = copy.deepcopy(c)
    context = Context(c, out)
    path_fields = PATH_KINDS[c["path"]["kind"]].fields
    for field in SCENARIO_FIELDS:
        fields = (field, *path_fields) if field.key == "path.kind" else (field,)
        for f in fields:
            given, value = _present(c, f.key)
            if given:
                _store(out, f.key, f.check(p, f.key, value, context))
    if not len(p):
        check_path_tangent(p, out)
    return out
