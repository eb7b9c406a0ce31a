"""The scenario-file reference: every key, its type, default, unit and allowed values.

The defaults come from ``scenario.DEFAULTS`` and ``scenario.PATH_DEFAULTS`` and the allowed
values from the constants the validator (``scenario_file.validate``) checks against, so the
rendered page follows the code; ``KEY_DOCS`` adds each key's unit and meaning, and
``tests/test_scenario_reference.py`` fails when a key of the defaults has no entry there (or an
entry names no key). The documentation site renders :func:`reference_markdown` into
``docs/scenario-file.md`` when it is built (``docs/_hooks/scenario_reference.py``).
"""

from __future__ import annotations

import math
from typing import Any

from jaxauv import uncertainty
from jaxauv.fuzzy import DEFUZZ_METHODS, FAMILIES, TNORMS
from jaxauv.params import PARAM_NAMES
from jaxauv.paths import PATH_KINDS
from jaxauv.scenario import (
    CONTROLLER_KINDS,
    DEFAULTS,
    DISTURBANCE_KINDS,
    FUZZY_PARAMETER_KEYS,
    PATH_DEFAULTS,
)
from jaxauv.scenario_file import (
    MAX_FUZZY_RESOLUTION,
    MAX_SUBSTEPS,
    MIN_FUZZY_RESOLUTION,
    MODEL_NAMES,
)

# dotted key -> (unit, meaning). Path-kind keys are "path.<kind>.<key>".
KEY_DOCS: dict[str, tuple[str, str]] = {
    "name": ("", "the run's name, used in outputs and figures"),
    "description": ("", "one line, listed by `jaxauv scenarios`; does not change the run"),
    "duration": ("s", "simulated time; a whole number of control periods"),
    "control_period": ("s", "T, the controller's sampling period (zero-order hold)"),
    "substeps": ("", "equal RK4 steps per control sample"),
    "theta_limit": ("rad", "the pitch magnitude at which a run counts as diverged"),
    "path.kind": ("", "the path family; its own keys below"),
    "path.tanh.amplitude": ("m", "y = amplitude · tanh(rate (s − offset))"),
    "path.tanh.rate": ("1/m", "tanh's rate"),
    "path.tanh.offset": ("m", "tanh's offset in s"),
    "path.tanh.depth": ("m", "constant z (down positive)"),
    "path.ellipse.radius": ("m", "x = radius cos(rate s), y = radius sin(rate s)"),
    "path.ellipse.rate": ("rad/m", "angular rate per unit of s"),
    "path.ellipse.depth_amplitude": ("m", "z = depth_amplitude sin(rate s) + depth"),
    "path.ellipse.depth": ("m", "mean depth"),
    "path.line.start": ("m", "a point of the line (x, y, z)"),
    "path.line.direction": ("", "its direction (not vertical, not zero)"),
    "path.helix.radius": ("m", "horizontal radius"),
    "path.helix.rate": ("rad/m", "angular rate per unit of s"),
    "path.helix.climb": ("", "dz/ds"),
    "path.helix.depth": ("m", "z at s = 0"),
    "initial.position": ("m", "(x, y, z) at t = 0, north-east-down"),
    "initial.attitude": ("rad", "(θ, ψ) at t = 0"),
    "initial.velocity": ("m/s, rad/s", "(u, v, w, q, r) at t = 0"),
    "initial.s": ("", "the virtual point's path parameter at t = 0"),
    "guidance.speed": ("m/s", "Ud, the desired total speed"),
    "guidance.kx": ("1/s", "along-track gain of the virtual point's law"),
    "guidance.ky": ("", "cross-track LOS gain"),
    "guidance.kz": ("", "vertical LOS gain"),
    "guidance.delta_y": ("m", "Δy, the horizontal look-ahead distance"),
    "guidance.delta_z": ("m", "Δz, the vertical look-ahead distance"),
    "controller.kind": ("", "the control law"),
    "controller.model": ("", "the parameter set in the controller's model terms"),
    "controller.kp0": ("", "initial proportional gains (u, θ, ψ)"),
    "controller.ki0": ("", "initial integral gains (u, θ, ψ); the sum is not multiplied by T"),
    "controller.kd0": ("", "initial derivative gains (u, θ, ψ)"),
    "controller.input_scale": ("", "per channel (g_e, g_ec): fuzzy inputs scaled before clipping"),
    "controller.output_scale": ("", "per channel (h_p, h_i, h_d): scales of the fuzzy increments"),
    "controller.backstepping.c_theta": ("1/s", "cθ of the pitch virtual control"),
    "controller.backstepping.c_psi": ("1/s", "cψ of the yaw virtual control"),
    "controller.backstepping.k": ("", "k1 … k5 of the backstepping torque laws"),
    "fuzzy.family": ("", "membership function shape"),
    "fuzzy.sets": ("", "sets per variable"),
    "fuzzy.tnorm": ("", "the rules' AND (and implication)"),
    "fuzzy.defuzz": ("", "defuzzification"),
    "fuzzy.resolution": ("", "points of the discrete centroid"),
    "fuzzy.input_centres": ("", "membership centres of (e, ec), replacing the paper's"),
    "fuzzy.input_widths": ("", "Gaussian widths of (e, ec)"),
    "fuzzy.output_centres": ("", "membership centres of (Δkp, Δki, Δkd)"),
    "fuzzy.output_widths": ("", "Gaussian widths of the outputs"),
    "fuzzy.rules": ("", "rule consequent weights, replacing the paper's tables"),
    "plant.params": ("", "the vehicle: \"nominal\" or a table of the twelve parameters by name"),
    "disturbance.kind": ("", "the disturbance"),
    "disturbance.coefficients": ("", "c_u, c_v, c_w, c_q, c_r: τw = c · m · d(t)"),
    "disturbance.window": ("s", "t_on, t_off"),
    "disturbance.amplitude": ("", "a in d(t) = 1 + a sin(ω t + phase)"),
    "disturbance.omega": ("rad/s", "ω"),
    "disturbance.phase": ("rad", "the sine's phase"),
}

ALLOWED: dict[str, str] = {
    "duration": "> 0",
    "control_period": "> 0",
    "substeps": f"integer 1 … {MAX_SUBSTEPS}",
    "theta_limit": "0 < x < π/2",
    "path.kind": " \\| ".join(f'"{k}"' for k in PATH_KINDS if k != "custom")
    + " (a custom path is Python, not a file)",
    "guidance.speed": "> 0",
    "guidance.kx": "> 0",
    "guidance.ky": "> 0",
    "guidance.kz": "> 0",
    "guidance.delta_y": "> 0",
    "guidance.delta_z": "> 0",
    "controller.kind": " \\| ".join(f'"{k}"' for k in CONTROLLER_KINDS),
    "controller.model": " \\| ".join(f'"{k}"' for k in MODEL_NAMES),
    "controller.kp0": ">= 0 each",
    "controller.ki0": ">= 0 each",
    "controller.kd0": ">= 0 each",
    "controller.input_scale": ">= 0 each",
    "controller.output_scale": ">= 0 each",
    "controller.backstepping.c_theta": "> 0",
    "controller.backstepping.c_psi": "> 0",
    "controller.backstepping.k": "> 0 each",
    "fuzzy.family": " \\| ".join(f'"{k}"' for k in FAMILIES),
    "fuzzy.sets": "5 \\| 7",
    "fuzzy.tnorm": " \\| ".join(f'"{k}"' for k in TNORMS),
    "fuzzy.defuzz": " \\| ".join(f'"{k}"' for k in DEFUZZ_METHODS),
    "fuzzy.resolution": f"integer {MIN_FUZZY_RESOLUTION} … {MAX_FUZZY_RESOLUTION}",
    "plant.params": '"nominal" or a table of ' + ", ".join(PARAM_NAMES) + " (each > 0)",
    "disturbance.kind": " \\| ".join(f'"{k}"' for k in DISTURBANCE_KINDS),
}


def _leaves(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and key not in ("params",):
            out += _leaves(value, dotted + ".")
        else:
            out.append((dotted, value))
    return out


def documented_keys() -> list[tuple[str, Any]]:
    """Every key of a scenario file with its default (``None``: no default), in file order;
    path-kind keys as ``path.<kind>.<key>``."""
    keys = []
    for dotted, value in _leaves(DEFAULTS):
        keys.append((dotted, value))
        if dotted == "path.kind":
            for kind, table in PATH_DEFAULTS.items():
                keys += [(f"path.{kind}.{k}", v) for k, v in table.items()]
        if dotted == "fuzzy.resolution":
            keys += [(f"fuzzy.{k}", None) for k in FUZZY_PARAMETER_KEYS]
    return keys


def _type(value: Any) -> str:
    if value is None:
        return "array"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        inner = value[0] if value else None
        if isinstance(inner, list):
            return f"{len(value)} × {len(inner)} numbers"
        return f"{len(value)} numbers"
    return type(value).__name__


def _show(value: Any) -> str:
    if value is None:
        return "the paper's"
    if isinstance(value, float):
        return f"{value:g}" if math.isfinite(value) else repr(value)
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value)


def _section(dotted: str) -> str:
    head = dotted.split(".")[0]
    return "top level" if "." not in dotted else f"[{head}]"


def reference_markdown() -> str:
    """The scenario-file reference as Markdown tables, one per TOML table."""
    lines: list[str] = []
    section = None
    for dotted, default in documented_keys():
        if _section(dotted) != section:
            section = _section(dotted)
            lines += ["", f"### {section}", "",
                      "| key | type | default | unit | allowed | meaning |",
                      "|---|---|---|---|---|---|"]
        unit, meaning = KEY_DOCS[dotted]
        key = dotted if "." not in dotted else dotted.split(".", 1)[1]
        if dotted.startswith("path.") and dotted != "path.kind":
            kind, name = dotted.split(".")[1:]
            key = f"{name} (kind = \"{kind}\")"
        lines.append(f"| `{key}` | {_type(default)} | `{_show(default)}` | {unit} | "
                     f"{ALLOWED.get(dotted, '')} | {meaning} |")
    lines += ["", "### [montecarlo]", "",
              "Optional: the study `jaxauv montecarlo` runs on the file (its uncertainty; "
              "see the Monte Carlo page). Defaults: the study below.", "",
              "| key | allowed | default |", "|---|---|---|"]
    defaults = uncertainty.DEFAULT_TABLE
    for key, allowed in uncertainty._TOP_KEYS.items():
        default = defaults.get(key)
        if default is None:
            shown = ""
        elif isinstance(default, dict):
            shown = ", ".join(f"`{k} = {_show(v)}`" for k, v in default.items())
        else:
            shown = f"`{_show(default)}`"
        lines.append(f"| `{key}` | {allowed} | {shown} |")
    return "\n".join(lines).lstrip("\n") + "\n"
