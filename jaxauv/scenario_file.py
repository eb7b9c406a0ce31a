"""Scenario files (docs/scenario-file.md): read, check and write the TOML that describes one run.

A scenario file names only what differs from the reference defaults (``scenario.DEFAULTS``).
``validate`` refuses a bad configuration where it enters, before anything is built or
compiled: unknown keys (a typo is never silently ignored), wrong types and lengths,
non-finite numbers and physically impossible values, each with a message that names the file,
the dotted key, the value given and what was expected. ``dump_config`` writes a configuration
back as TOML so that reading it again gives exactly the same configuration (floats are written
with ``repr``); the tuning code saves its result with ``save_scenario``.
"""

from __future__ import annotations

import copy
import difflib
import math
import numbers
import os
import pathlib
import re
import stat
from typing import Any

import numpy as np

from jaxauv import shipped

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, packaged separately.
    import tomli as tomllib

# The universes are the paper's scheduler's (reconstructed; docs/model.md, 'Fuzzy gain
# scheduler'), fixed: tuned centres must stay inside them.
from jaxauv.fuzzy import (
    DEFUZZ_METHODS,
    FAMILIES,
    LABELS_5,
    LABELS_7,
    PAPER_INPUT_UNIVERSE,
    PAPER_OUTPUT_UNIVERSE,
    TNORMS,
)
from jaxauv.params import CASE_FACTORS, NOMINAL_VALUES, PARAM_NAMES
from jaxauv.paths import PATH_KINDS
from jaxauv.scenario import (
    CONTROLLER_KINDS,
    DEFAULTS,
    DISTURBANCE_KINDS,
    FUZZY_PARAMETER_KEYS,
    PATH_DEFAULTS,
    Scenario,
    build_scenario,
    merge_defaults,
)

MODEL_NAMES = ("nominal", *CASE_FACTORS)
MIN_FUZZY_RESOLUTION = 3
# Bounds on sizes, checked before anything is built or compiled (each message gives the
# estimate it is checked against).
# A scenario file is a page of text: a tuned file with a 7-set rule table is ~30 kB.
MAX_FILE_BYTES = 1 << 20
# Arrays, inline tables and tables nested deeper than this are refused (a scenario file needs 4).
MAX_NESTING = 32
# One run's recorded trajectory (``closed_loop.Trajectory``): t, state (10), s, error (3),
# tau (3), gains (9) per sample, float64.
TRAJECTORY_VALUES_PER_SAMPLE = 27
TRAJECTORY_BYTES_PER_SAMPLE = 8 * TRAJECTORY_VALUES_PER_SAMPLE
MAX_TRAJECTORY_BYTES = 2 << 30
MAX_SAMPLES = MAX_TRAJECTORY_BYTES // TRAJECTORY_BYTES_PER_SAMPLE
# The RK4 substeps are unrolled in the compiled loop body: compile time grows with each.
MAX_SUBSTEPS = 100
# The discrete centroid samples each output's aggregated set at ``resolution`` points for every
# rule: 3 outputs x sets^2 rules x resolution values per evaluation.
MAX_FUZZY_RESOLUTION = 10_001
MAX_FUZZY_WORKING_BYTES = 3 * 7 * 7 * MAX_FUZZY_RESOLUTION * 8
# Relative tolerance on duration / control_period being a whole number: float division of a
# duration written as n*T is off by a few ulps, a real mismatch by far more.
WHOLE_SAMPLES_RTOL = 1e-9

_MASSES = ("m11", "m22", "m33", "m55", "m66")
_DAMPING = ("d11", "d22", "d33", "d55", "d66")
_CHANNELS = "u, theta, psi"


# --------------------------------------------------------------------------------------------
# Checking


class _Checks:
    """Collects every problem of one configuration, so a user fixes a file in one pass."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def fail(self, message: str) -> None:
        self.problems.append(message)

    def raise_if_any(self, source: str) -> None:
        if len(self.problems) == 1:
            raise ValueError(f"{source}: {self.problems[0]}")
        if self.problems:
            listed = "\n".join(f"  - {p}" for p in self.problems)
            raise ValueError(f"{source}: {len(self.problems)} problems:\n{listed}")


class _Bad:
    """Marks a value that failed its check (its problem is already recorded)."""


_BAD = _Bad()


def _show(value: Any) -> str:
    """The value as a user wrote it, with its kind where the kind is the problem."""
    if isinstance(value, bool):
        return f"{value!r} (a boolean)"
    if isinstance(value, str):
        return f"{value!r} (a string)"
    if isinstance(value, dict):
        text = repr(value)
        return f"{text if len(text) <= 60 else text[:57] + '...'} (a table)"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _number(
    checks: _Checks, key: str, value: Any, bound: str = "", why: str = ""
) -> float | _Bad:
    """A finite real number, optionally with ``bound`` in ("> 0", ">= 0") (``why``: the
    reason for the bound, for the message)."""
    if not _is_number(value):
        checks.fail(f"{key} is {_show(value)}; expected a number")
        return _BAD
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        x = math.inf
    if not math.isfinite(x):
        checks.fail(f"{key} is {_show(value)}; expected a finite number")
        return _BAD
    if (bound == "> 0" and not x > 0) or (bound == ">= 0" and not x >= 0):
        reason = f" ({why})" if why else ""
        checks.fail(f"{key} is {x!r}; expected a number {bound}{reason}")
        return _BAD
    return x


def _integer(
    checks: _Checks, key: str, value: Any, minimum: int, what: str, maximum: int | None = None
) -> int | _Bad:
    if (
        not isinstance(value, numbers.Integral)
        or isinstance(value, bool)
        or value < minimum
        or (maximum is not None and value > maximum)
    ):
        checks.fail(f"{key} is {_show(value)}; expected {what}")
        return _BAD
    return int(value)


def _choice(checks: _Checks, key: str, value: Any, allowed: tuple[str, ...]) -> str | _Bad:
    if not isinstance(value, str) or value not in allowed:
        listed = ", ".join(repr(a) for a in allowed)
        checks.fail(f"{key} is {_show(value)}; expected one of {listed}")
        return _BAD
    return value


def _vector(
    checks: _Checks,
    key: str,
    value: Any,
    labels: tuple[str, ...],
    bound: str = "",
    why: str = "",
) -> list | _Bad:
    """A list of ``len(labels)`` finite numbers (each with ``bound``, as ``_number``);
    ``labels`` name the entries in messages."""
    n, names = len(labels), ", ".join(labels)
    if not isinstance(value, list):
        checks.fail(f"{key} is {_show(value)}; expected a list of {n} numbers ({names})")
        return _BAD
    if len(value) != n:
        checks.fail(f"{key} has {len(value)} entries; expected {n} ({names}); got {_show(value)}")
        return _BAD
    out = [_number(checks, f"{key}[{i}]", v, bound, why) for i, v in enumerate(value)]
    return _BAD if any(x is _BAD for x in out) else out


def _matrix(
    checks: _Checks,
    key: str,
    value: Any,
    rows: tuple[str, ...],
    cols: tuple[str, ...],
    bound: str = "",
    why: str = "",
) -> list | _Bad:
    """A list of ``len(rows)`` lists of ``len(cols)`` finite numbers."""
    shape = f"{len(rows)} rows ({', '.join(rows)}) of {len(cols)} numbers ({', '.join(cols)})"
    if not isinstance(value, list):
        checks.fail(f"{key} is {_show(value)}; expected {shape}")
        return _BAD
    if len(value) != len(rows):
        checks.fail(f"{key} has {len(value)} rows; expected {shape}; got {_show(value)}")
        return _BAD
    out = [_vector(checks, f"{key}[{i}]", row, cols, bound, why) for i, row in enumerate(value)]
    return _BAD if any(x is _BAD for x in out) else out


def _suggest(key: str, valid: list[str]) -> str:
    by_lower = {v.lower(): v for v in valid}
    match = difflib.get_close_matches(key.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {by_lower[match[0]]!r}?)" if match else ""


def _unknown_keys(
    checks: _Checks, table: dict, valid: list[str], prefix: str, what: str = ""
) -> None:
    for k in table:
        if not isinstance(k, str):
            checks.fail(f"{prefix}{k!r} is not a key: keys are strings")
        elif k not in valid:
            where = what or (f"in [{prefix[:-1]}]" if prefix else "at the top level")
            checks.fail(
                f"{prefix}{k} is not a known key{_suggest(k, valid)}; "
                f"expected {where} one of: {', '.join(valid)}"
            )


def _parameters(checks: _Checks, key: str, value: Any) -> str | dict | _Bad:
    """A model name, or a table of plant parameters completed from the nominal values."""
    names = ", ".join(repr(m) for m in MODEL_NAMES)
    if isinstance(value, str):
        return _choice(checks, key, value, MODEL_NAMES)
    if not isinstance(value, dict):
        checks.fail(
            f"{key} is {_show(value)}; expected a model name ({names}) "
            f"or a table of parameters ({', '.join(PARAM_NAMES)})"
        )
        return _BAD
    _unknown_keys(checks, value, list(PARAM_NAMES), f"{key}.", "a parameter name,")
    out: dict[str, Any] = {}
    for name in PARAM_NAMES:
        given = value.get(name, NOMINAL_VALUES[name])
        bound = "> 0" if name in (*_MASSES, "W") else ">= 0" if name in _DAMPING else ""
        out[name] = _number(checks, f"{key}.{name}", given, bound)
    return _BAD if any(x is _BAD for x in out.values()) else out


def _to_plain(value: Any) -> Any:
    """Python lists, floats, ints in place of tuples, NumPy and JAX arrays and scalars."""
    if isinstance(value, dict):
        return {k: _to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "__array__") and hasattr(value, "shape"):  # np.ndarray, jax.Array
        return np.asarray(value).tolist()
    return value


def _check_structure(checks: _Checks, config: dict) -> None:
    """Tables are tables and every key is known (before defaults are merged in)."""
    _unknown_keys(checks, config, list(DEFAULTS), "")
    for table, default in DEFAULTS.items():
        if table not in config or not isinstance(default, dict):
            continue
        given = config[table]
        if not isinstance(given, dict):
            checks.fail(f"{table} is {_show(given)}; expected a table [{table}]")
            continue
        if table == "path":
            _check_path_keys(checks, given)
            continue
        optional = list(FUZZY_PARAMETER_KEYS) if table == "fuzzy" else []
        _unknown_keys(checks, given, [*default, *optional], f"{table}.")
        for sub, sub_default in default.items():
            if isinstance(sub_default, dict) and sub in given:
                if not isinstance(given[sub], dict):
                    checks.fail(
                        f"{table}.{sub} is {_show(given[sub])}; expected a table "
                        f"({', '.join(sub_default)})"
                    )
                else:
                    _unknown_keys(checks, given[sub], list(sub_default), f"{table}.{sub}.")


def _check_path_keys(checks: _Checks, path: dict) -> None:
    kind = path.get("kind", DEFAULTS["path"]["kind"])
    valid_kinds = ", ".join(repr(k) for k in PATH_DEFAULTS)
    if kind == "custom":
        checks.fail(
            "path.kind is 'custom': a custom path is a Python function and cannot come from a "
            "scenario file; load a file with another kind and replace its path in Python "
            "(dataclasses.replace(scenario, path=jaxauv.CustomPath(fn))), or use one of "
            f"{valid_kinds}"
        )
        return
    if not isinstance(kind, str) or kind not in PATH_DEFAULTS or kind not in PATH_KINDS:
        checks.fail(f"path.kind is {_show(kind)}; expected one of {valid_kinds}")
        return
    valid = ["kind", *PATH_DEFAULTS[kind]]
    for key in path:
        if key in valid:
            continue
        owners = [repr(k) for k, keys in PATH_DEFAULTS.items() if key in keys]
        if owners:  # a parameter of another kind: say so rather than suggest a typo fix
            checks.fail(
                f"path.{key} is not a parameter of path kind {kind!r} (it belongs to "
                f"{', '.join(owners)}); expected one of: {', '.join(valid)}"
            )
        else:
            _unknown_keys(checks, {key: path[key]}, valid, "path.", f"for path kind {kind!r}")


def _check_values(checks: _Checks, c: dict) -> dict:
    """Every value of the merged configuration ``c``; returns it normalised (floats, lists)."""
    out = copy.deepcopy(c)
    for key in ("name", "description"):
        if not isinstance(c[key], str):
            checks.fail(f"{key} is {_show(c[key])}; expected a string")

    duration = out["duration"] = _number(checks, "duration", c["duration"], "> 0")
    period = out["control_period"] = _number(checks, "control_period", c["control_period"], "> 0")
    out["substeps"] = _integer(
        checks,
        "substeps",
        c["substeps"],
        1,
        f"a positive integer <= {MAX_SUBSTEPS} (the RK4 substeps are unrolled in the compiled "
        "loop, so compile time and program size grow with each)",
        MAX_SUBSTEPS,
    )
    limit = out["theta_limit"] = _number(checks, "theta_limit", c["theta_limit"], "> 0")
    if limit is not _BAD and not limit < math.pi / 2:
        checks.fail(
            f"theta_limit is {limit!r}; expected 0 < theta_limit < pi/2 ({math.pi / 2!r}): "
            "the kinematics divide by cos(theta)"
        )
    if duration is not _BAD and period is not _BAD:
        n = duration / period
        if n > MAX_SAMPLES:
            checks.fail(samples_problem("duration", duration, period))
        elif abs(n - round(n)) > WHOLE_SAMPLES_RTOL * n:
            whole = float(f"{max(round(n), 1) * period:.12g}")  # drop the division's ulps
            checks.fail(
                f"duration is {duration!r} s, which is {n:.6g} control periods of {period!r} s; "
                f"expected a whole number of samples (e.g. duration = {whole!r})"
            )

    path = c["path"]
    for key, value in path.items():
        if key == "kind":
            continue
        if key in ("start", "direction"):
            out["path"][key] = vec = _vector(checks, f"path.{key}", value, ("x", "y", "z"))
            if key == "direction" and vec is not _BAD and not any(vec):
                checks.fail(f"path.direction is {vec!r}; expected a non-zero vector")
        else:
            out["path"][key] = _number(checks, f"path.{key}", value)

    init = c["initial"]
    out["initial"]["position"] = _vector(
        checks, "initial.position", init["position"], ("x", "y", "z")
    )
    attitude = out["initial"]["attitude"] = _vector(
        checks, "initial.attitude", init["attitude"], ("theta", "psi")
    )
    if attitude is not _BAD and not abs(attitude[0]) < math.pi / 2:
        checks.fail(
            f"initial.attitude[0] (theta) is {attitude[0]!r}; expected |theta| < pi/2 "
            f"({math.pi / 2!r}): the kinematics divide by cos(theta)"
        )
    out["initial"]["velocity"] = _vector(
        checks, "initial.velocity", init["velocity"], ("u", "v", "w", "q", "r")
    )
    out["initial"]["s"] = _number(checks, "initial.s", init["s"])

    for key, value in c["guidance"].items():
        # Eqs. 11 and 13: with kx, ky, kz <= 0 the law drives the virtual point and the line of
        # sight away from the path instead of towards it.
        why = "the LOS law converges only for positive gains" if key in "kx ky kz" else ""
        out["guidance"][key] = _number(checks, f"guidance.{key}", value, "> 0", why)

    ctrl, octrl = c["controller"], out["controller"]
    _choice(checks, "controller.kind", ctrl["kind"], CONTROLLER_KINDS)
    octrl["model"] = _parameters(checks, "controller.model", ctrl["model"])
    channels = tuple(_CHANNELS.split(", "))
    # Eqs. 23-24: the PID laws feed back -k·e; a negative gain is positive feedback. Zero is a
    # legal choice (a PD or PI controller); so is a zero fuzzy scale (no scheduling).
    pid_why = "a negative PID gain is positive feedback"
    for key in ("kp0", "ki0", "kd0"):
        octrl[key] = _vector(checks, f"controller.{key}", ctrl[key], channels, ">= 0", pid_why)
    scale_why = "a negative scale turns the fuzzy table upside down"
    octrl["input_scale"] = _matrix(
        checks, "controller.input_scale", ctrl["input_scale"], channels, ("g_e", "g_ec"),
        ">= 0", scale_why,
    )
    octrl["output_scale"] = _matrix(
        checks, "controller.output_scale", ctrl["output_scale"], channels, ("h_p", "h_i", "h_d"),
        ">= 0", scale_why,
    )
    # Eqs. 25-26: the backstepping's Lyapunov argument needs every gain positive.
    bs_why = "the backstepping law is stable only for positive gains"
    bs = ctrl["backstepping"]
    for key in ("c_theta", "c_psi"):
        octrl["backstepping"][key] = _number(
            checks, f"controller.backstepping.{key}", bs[key], "> 0", bs_why
        )
    octrl["backstepping"]["k"] = _vector(
        checks, "controller.backstepping.k", bs["k"], ("k1", "k2", "k3", "k4", "k5"), "> 0",
        bs_why,
    )

    fz = c["fuzzy"]
    _choice(checks, "fuzzy.family", fz["family"], FAMILIES)
    sets = fz["sets"]
    if isinstance(sets, bool) or not isinstance(sets, numbers.Integral) or sets not in (5, 7):
        checks.fail(f"fuzzy.sets is {_show(sets)}; expected the integer 5 or 7")
    else:
        out["fuzzy"]["sets"] = int(sets)
    _choice(checks, "fuzzy.tnorm", fz["tnorm"], TNORMS)
    _choice(checks, "fuzzy.defuzz", fz["defuzz"], DEFUZZ_METHODS)
    out["fuzzy"]["resolution"] = _integer(
        checks,
        "fuzzy.resolution",
        fz["resolution"],
        MIN_FUZZY_RESOLUTION,
        f"an integer >= {MIN_FUZZY_RESOLUTION} and <= {MAX_FUZZY_RESOLUTION} (each evaluation "
        f"samples the 3 outputs' sets of all 49 rules at that many points: "
        f"{format_bytes(3 * 49 * 8 * fz['resolution']) if _is_number(fz['resolution']) else ''} "
        f"a realisation at this value, {format_bytes(MAX_FUZZY_WORKING_BYTES)} at the limit)",
        MAX_FUZZY_RESOLUTION,
    )
    if any(k in fz for k in FUZZY_PARAMETER_KEYS) and "sets" in out["fuzzy"]:
        if isinstance(out["fuzzy"]["sets"], int) and out["fuzzy"]["sets"] in (5, 7):
            _check_fuzzy_parameters(checks, fz, out["fuzzy"])

    out["plant"]["params"] = _parameters(checks, "plant.params", c["plant"]["params"])

    d, od = c["disturbance"], out["disturbance"]
    _choice(checks, "disturbance.kind", d["kind"], DISTURBANCE_KINDS)
    od["coefficients"] = _vector(
        checks, "disturbance.coefficients", d["coefficients"], ("c_u", "c_v", "c_w", "c_q", "c_r")
    )
    window = od["window"] = _vector(checks, "disturbance.window", d["window"], ("t_on", "t_off"))
    if window is not _BAD and not window[0] <= window[1]:
        checks.fail(f"disturbance.window is {window!r}; expected t_on <= t_off")
    for key in ("amplitude", "omega", "phase"):
        od[key] = _number(checks, f"disturbance.{key}", d[key])
    if not checks.problems:
        _check_path_tangent(checks, out)
    return out


# Points of the path at which the tangent is checked, over the parameter range a run can reach.
TANGENT_CHECK_POINTS = 2001
# A tangent this close to vertical, relative to its length, has no azimuth to speak of.
VERTICAL_TOLERANCE = 1e-9
MAX_TANGENT_SPAN = 1e15


def _check_path_tangent(checks: _Checks, c: dict) -> None:
    """The guidance needs ||p'(s)|| > 0 and a non-vertical tangent (the path frame's
    ψp = atan2(y', x'), eqs. 5-7, and ṡ, eq. 13, divides by ||p'||), checked numerically on
    the path (its tangent from ``jax.jvp``, as the loop takes it) at ``TANGENT_CHECK_POINTS``
    values of s from initial.s - 1 to the farthest a virtual point moving at the desired speed,
    on a path of unit speed, gets in the run, and at least one revolution of the periodic
    paths."""
    import jax
    import jax.numpy as jnp

    from jaxauv.paths import point_and_tangent

    config = dict(c["path"])
    kind = config.pop("kind")
    with jax.ensure_compile_time_eval():
        path = PATH_KINDS[kind](**{k: jnp.asarray(np.asarray(v, float)) for k, v in config.items()})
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
        checks.fail(
            f"path ({kind!r}: {given}) has a non-finite tangent p'(s) at s = {float(s[i]):.6g}; "
            "expected a path whose numbers stay finite"
        )
    elif not np.all(norm > 0):
        i = int(np.argmin(norm))
        checks.fail(
            f"path ({kind!r}: {given}) has a zero tangent p'(s) at s = {float(s[i]):.6g} (a "
            "point, not a path); the guidance needs ||p'(s)|| > 0"
        )
    elif not np.all(horizontal > VERTICAL_TOLERANCE * norm):
        i = int(np.argmin(horizontal / norm))
        shown = ", ".join(f"{x:.3g}" for x in tangent[:, i])
        checks.fail(
            f"path ({kind!r}: {given}) has a vertical tangent p'(s) = ({shown}) at s = "
            f"{float(s[i]):.6g}; the guidance needs a tangent with a horizontal part (the path "
            "azimuth atan2(y', x') is undefined on a vertical one)"
        )


def format_bytes(n: float) -> str:
    """A byte count for a message: ``"2.0 GiB"``."""
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1024:.3g} KiB" if n >= 1024 else f"{int(n)} bytes"


def samples_problem(key: str, duration: float, period: float) -> str:
    """The message for a horizon over ``MAX_SAMPLES``: its samples and trajectory memory."""
    n = duration / period
    longest = float(f"{MAX_SAMPLES * period:.6g}")
    return (
        f"{key} is {duration!r} s, {n:.3g} samples of {period!r} s, whose trajectory would take "
        f"{format_bytes(n * TRAJECTORY_BYTES_PER_SAMPLE)} ({TRAJECTORY_VALUES_PER_SAMPLE} float64 "
        f"values a sample); expected at most {format_bytes(MAX_TRAJECTORY_BYTES)}: {key} <= "
        f"{longest!r} s at this control period"
    )


def check_samples(key: str, duration: float, period: float) -> None:
    """Raise ``ValueError`` naming ``key`` if ``duration / period`` exceeds ``MAX_SAMPLES``."""
    if duration / period > MAX_SAMPLES:
        raise ValueError(samples_problem(key, duration, period))


def _booleans(value: Any, where: str = "") -> list[str]:
    """The index paths (``"[0][1]"``) of booleans in a nested list, iteratively."""
    found, stack = [], [(value, where)]
    while stack and len(found) < 1:
        item, at = stack.pop()
        if isinstance(item, bool):
            found.append(at)
        elif isinstance(item, (list, tuple)):
            stack.extend((v, f"{at}[{i}]") for i, v in reversed(list(enumerate(item))))
    return found


_FUZZY_INPUTS = ("e", "ec")
_FUZZY_OUTPUTS = ("dkp", "dki", "dkd")


def _check_fuzzy_parameters(checks: _Checks, fz: dict, out: dict) -> None:
    """The optional tuned membership parameters and rules of [fuzzy] (``FUZZY_PARAMETER_KEYS``).

    Centres (rows e, ec / dkp, dki, dkd; one column per set) must ascend strictly, since a
    triangle's feet are its neighbours' centres, and lie inside the variable's universe
    (docs/model.md, 'Fuzzy gain scheduler'); widths are Gaussian sigmas (> 0, family "gaussian"
    only); rules are consequent weights in [0, 1], indexed [output, e-set, ec-set, output-set].
    """
    n = out["sets"]
    labels = LABELS_7 if n == 7 else LABELS_5
    family = fz["family"]
    universes = {"input": PAPER_INPUT_UNIVERSE, "output": PAPER_OUTPUT_UNIVERSE}
    rows_of = {"input": _FUZZY_INPUTS, "output": _FUZZY_OUTPUTS}
    for side in ("input", "output"):
        rows = rows_of[side]
        key = f"{side}_centres"
        if key in fz:
            centres = out[key] = _matrix(checks, f"fuzzy.{key}", fz[key], rows, labels)
            if centres is not _BAD:
                for name, row, (lo, hi) in zip(rows, centres, universes[side], strict=True):
                    if not all(a < b for a, b in zip(row[:-1], row[1:], strict=True)):
                        checks.fail(
                            f"fuzzy.{key} row {name} is {row!r}; expected strictly ascending "
                            f"centres ({', '.join(labels)})"
                        )
                    elif not (lo <= row[0] and row[-1] <= hi):
                        checks.fail(
                            f"fuzzy.{key} row {name} is {row!r}; expected centres inside the "
                            f"universe [{lo!r}, {hi!r}] of {name}"
                        )
        key = f"{side}_widths"
        if key in fz:
            if family != "gaussian":
                checks.fail(
                    f"fuzzy.{key} is given but fuzzy.family is {family!r}; widths are the "
                    f"sigmas of the 'gaussian' family (a triangle's feet are its neighbours' "
                    f"centres)"
                )
                continue
            widths = out[key] = _matrix(checks, f"fuzzy.{key}", fz[key], rows, labels)
            if widths is not _BAD and not all(w > 0 for row in widths for w in row):
                checks.fail(f"fuzzy.{key} is {_show(widths)}; expected widths > 0")
    if "rules" in fz:
        expected = (len(_FUZZY_OUTPUTS), n, n, n)
        what = (
            f"an array of shape {expected} [output (dkp, dki, dkd), e-set, ec-set, output-set] "
            f"of consequent weights in [0, 1]"
        )
        try:
            rules = np.asarray(fz["rules"], dtype=float)
        except (TypeError, ValueError):
            checks.fail(f"fuzzy.rules is {_show(fz['rules'])}; expected {what}")
            return
        booleans = _booleans(fz["rules"])
        if booleans:
            checks.fail(
                f"fuzzy.rules{booleans[0]} is a boolean; expected {what} (booleans are not "
                f"numbers in a scenario file)"
            )
        elif _is_number(fz["rules"]) or rules.shape != expected:
            checks.fail(f"fuzzy.rules has shape {rules.shape}; expected {what}")
        elif not (np.all(np.isfinite(rules)) and np.all((rules >= 0) & (rules <= 1))):
            checks.fail(f"fuzzy.rules has entries outside [0, 1]; expected {what}")
        else:
            out["rules"] = rules.tolist()


def validate(config: dict, source: str = "<scenario>") -> dict:
    """Check a scenario configuration and return it with every default filled in.

    Args:
        config: a table as read from a scenario file; tuples and NumPy/JAX arrays are accepted
            in place of lists (so tuned gains can be saved directly).
        source: where ``config`` came from (a file path), the start of every message.

    Returns:
        A new dictionary laid out like ``scenario.DEFAULTS``: numbers as Python floats
        (``substeps``, ``fuzzy.sets``, ``fuzzy.resolution`` as ints), arrays as nested lists,
        a parameter table completed from the nominal values.

    Raises:
        ValueError: naming each offending dotted key, its value and what was expected.
    """
    checks = _Checks()
    if _table_depth(config) > MAX_NESTING:
        raise ValueError(
            f"{source}: the configuration nests tables and arrays more than {MAX_NESTING} deep; "
            f"expected at most {MAX_NESTING} (a scenario needs 6)"
        )
    config = _to_plain(config)
    if not isinstance(config, dict):
        raise ValueError(f"{source}: the configuration is {_show(config)}; expected a table")
    # A Monte Carlo study's [montecarlo] table is checked by its own module and kept as given
    # (normalised); it does not change the scenario that build_scenario makes.
    montecarlo = config.pop("montecarlo", None)
    _check_structure(checks, config)
    checks.raise_if_any(source)  # merging needs the tables to be tables
    out = _check_values(checks, merge_defaults(config))
    checks.raise_if_any(source)
    if montecarlo is not None:
        from jaxauv.uncertainty import validate_montecarlo

        out["montecarlo"] = validate_montecarlo(montecarlo, source)
    return out


# --------------------------------------------------------------------------------------------
# Reading


_FILE_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind_of(mode: int) -> str:
    return next((what for test, what in _FILE_KINDS if test(mode)), "not a regular file")


def _read_bounded(p: pathlib.Path, what: str = "scenario file") -> bytes:
    """The bytes of regular file ``p``, at most ``MAX_FILE_BYTES``; never blocks on a FIFO or
    a device: those are refused from ``stat`` before they are opened."""
    try:
        before = os.stat(p)
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such {what}") from None
    if not stat.S_ISREG(before.st_mode):
        raise ValueError(
            f"{p}: is {_kind_of(before.st_mode)}; expected a {what} (a regular .toml file)"
        )
    limit = f"expected a {what} of at most {format_bytes(MAX_FILE_BYTES)}"
    if before.st_size > MAX_FILE_BYTES:
        raise ValueError(f"{p}: is {format_bytes(before.st_size)}; {limit}")
    # O_NONBLOCK: should the path have become a FIFO since stat, open must not wait for a writer.
    fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ValueError(f"{p}: is not a regular file; expected a {what} (.toml)")
        data = f.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ValueError(f"{p}: is over {format_bytes(MAX_FILE_BYTES)}; {limit}")
    return data


_STRING_DELIMITERS = ('"""', "'''", '"', "'")


def _bracket_depth(text: str) -> tuple[int, int]:
    """The deepest nesting of arrays and inline tables in TOML ``text`` and its line, outside
    strings and comments; a linear scan, so it bounds what the recursive parser would face."""
    depth = deepest = line = where = 0
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch == "\n":
            line += 1
        elif ch == "#":
            end = text.find("\n", i)
            i = n if end < 0 else end
            continue
        elif ch in "\"'":
            quote = next(q for q in _STRING_DELIMITERS if text.startswith(q, i))
            j = i + len(quote)
            while j < n and not text.startswith(quote, j):
                if text[j] == "\\" and quote[0] == '"':
                    j += 1
                elif text[j] == "\n" and len(quote) == 1:
                    break  # an unterminated string: the parser will say so
                j += 1
            line += text.count("\n", i, j)
            i = j + len(quote)
            continue
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest, where = depth, line + 1
        elif ch in "]}":
            depth = max(0, depth - 1)
        i += 1
    return deepest, where


def _table_depth(value: Any) -> int:
    """How deeply tables and arrays nest in ``value``, iteratively (no recursion limit)."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_NESTING:
            break
        stack.extend((v, depth + 1) for v in children)
    return deepest


def read_toml(path: str | os.PathLike, what: str = "scenario file") -> dict:
    """A TOML file read within bounds: a regular file (never a FIFO or device), at most
    ``MAX_FILE_BYTES``, UTF-8, nested at most ``MAX_NESTING`` deep.

    Args:
        path: the file.
        what: what the file is, for the messages (``"calibration file"``).

    Raises:
        FileNotFoundError: no such file.
        ValueError: any other problem, one line starting with the path.
    """
    p = pathlib.Path(path)
    data = _read_bounded(p, what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{p}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    depth, line = _bracket_depth(text)
    if depth > MAX_NESTING:
        raise ValueError(
            f"{p}: arrays or inline tables nest {depth} deep (line {line}); expected at most "
            f"{MAX_NESTING}"
        )
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{p}: not valid TOML: {_one_line_text(str(err))}") from None
    except RecursionError:  # the scan above bounds what recursion the parser needs; belt too
        raise ValueError(f"{p}: nested too deeply; expected at most {MAX_NESTING}") from None
    if _table_depth(raw) > MAX_NESTING:
        raise ValueError(
            f"{p}: tables and arrays (dotted keys, headers) nest more than {MAX_NESTING} deep; "
            f"expected at most {MAX_NESTING} (a scenario file needs 6)"
        )
    return raw


def _one_line_text(text: str) -> str:
    return " ".join(text.split())


def apply_overrides(config: dict, overrides: dict | None = None, **top_level: Any) -> dict:
    """``config`` with ``overrides`` written into it (a new dictionary; nothing is checked).

    ``overrides`` maps dotted keys (``"controller.kp0"``, ``"initial.position"``) or table
    names (``"controller": {"kp0": ...}``, merged into the table) to values; ``top_level``
    keywords that are not ``None`` (``duration=60.0``) are top-level keys.
    """
    out = copy.deepcopy(config)
    items = [*(overrides or {}).items(), *((k, v) for k, v in top_level.items() if v is not None)]
    for dotted, value in items:
        if not isinstance(dotted, str) or not dotted:
            raise ValueError(f"override key {dotted!r} is not a (dotted) key string")
        *tables, last = dotted.split(".")
        node = out
        for i, name in enumerate(tables):
            child = node.setdefault(name, {})
            if not isinstance(child, dict):
                where = ".".join(tables[: i + 1])
                raise ValueError(f"override {dotted!r}: {where} is not a table")
            node = child
        if isinstance(value, dict) and isinstance(node.get(last), dict):
            node[last] = apply_overrides(node[last], value)
        else:
            node[last] = copy.deepcopy(value)
    return out


def load_config(
    path: str | os.PathLike, *, duration: float | None = None, overrides: dict | None = None
) -> dict:
    """The checked configuration of a scenario file, every default filled in.

    ``path`` is a file, or the name of a shipped scenario (``"ellipse_fuzzy"``; see
    ``jaxauv scenarios``) where no file of that name exists. A file that gives no ``name`` is
    named after the file (its stem).

    Args:
        path: the file or shipped name.
        duration: the run's duration [s] in place of the file's (a whole number of control
            periods: the sample count is static).
        overrides: values in place of the file's, by dotted key, e.g.
            ``{"controller.kp0": [1.0, 2.0, 2.0], "initial.position": [60.0, 0.0, 0.0]}``
            (see :func:`apply_overrides`); checked with the file, like the file's own.

    Raises:
        FileNotFoundError: neither a file nor a shipped scenario (the message lists them).
        ValueError: the file is not TOML, or fails ``validate`` (messages start with the path).
    """
    source = str(path)  # as given: a shipped scenario's messages start with its name
    path = shipped.resolve(path)
    raw = read_toml(path)
    if isinstance(raw, dict) and "name" not in raw:
        raw["name"] = pathlib.Path(path).stem
    if isinstance(raw, dict) and (overrides or duration is not None):
        raw = apply_overrides(raw, overrides, duration=duration)
        given = [*(overrides or {}), *(["duration"] if duration is not None else [])]
        source += f" with {', '.join(given)} given"
    return validate(raw, source=source)


def load_scenario(
    path: str | os.PathLike, *, duration: float | None = None, overrides: dict | None = None
) -> Scenario:
    """Read, check and build the ``Scenario`` of a scenario file (docs/scenario-file.md) or of
    a shipped scenario's name: ``load_scenario("ellipse_fuzzy", duration=60.0,
    overrides={"controller.kp0": [1.0, 2.0, 2.0]})``. Arguments as :func:`load_config`."""
    return build_scenario(load_config(path, duration=duration, overrides=overrides))


# --------------------------------------------------------------------------------------------
# Writing: a small TOML emitter for what scenario files hold (tables, arrays, numbers,
# strings, booleans), so that the project needs no TOML-writing dependency.

# Trailing comments that make a written file readable on its own.
_COMMENTS = {
    "duration": "s",
    "control_period": "s, T",
    "substeps": "RK4 steps per sample",
    "theta_limit": "rad, |theta| past it flags the run diverged",
    "initial.attitude": "theta, psi [rad]",
    "initial.velocity": "u, v, w, q, r",
    "guidance.speed": "Ud [m/s]",
    "controller.kp0": "(u, theta, psi)",
    "controller.ki0": "(u, theta, psi)",
    "controller.kd0": "(u, theta, psi)",
    "controller.input_scale": "per channel (g_e, g_ec)",
    "controller.output_scale": "per channel (h_p, h_i, h_d)",
    "controller.backstepping.k": "k1 ... k5",
    "disturbance.coefficients": "c_u, c_v, c_w, c_q, c_r",
    "disturbance.window": "t_on, t_off [s]",
}

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_string(s: str) -> str:
    escapes = {
        '"': '\\"',
        "\\": "\\\\",
        "\b": "\\b",
        "\t": "\\t",
        "\n": "\\n",
        "\f": "\\f",
        "\r": "\\r",
    }
    out = []
    for ch in s:
        if ch in escapes:
            out.append(escapes[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:  # TOML forbids raw control characters
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: Any) -> str:
    if not isinstance(key, str):
        raise TypeError(f"TOML keys are strings; got {key!r}")
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value: Any, key: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if math.isnan(x):
            return "nan"
        return repr(x)  # shortest string that reads back as the same float ("inf" too)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v, key) for v in value) + "]"
    if isinstance(value, dict):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(v, key)}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    raise TypeError(f"{key} is {value!r} ({type(value).__name__}); TOML cannot hold it")


def _emit_table(lines: list[str], table: dict, prefix: tuple[str, ...]) -> None:
    # TOML: a table's own key/value pairs come before its sub-tables' headers.
    for k, v in table.items():
        if not isinstance(v, dict):
            dotted = ".".join((*prefix, str(k)))
            line = f"{_toml_key(k)} = {_toml_value(v, dotted)}"
            if dotted in _COMMENTS:
                line += f"  # {_COMMENTS[dotted]}"
            lines.append(line)
    for k, v in table.items():
        if isinstance(v, dict):
            name = (*prefix, _toml_key(k))
            if lines:
                lines.append("")
            lines.append(f"[{'.'.join(name)}]")
            _emit_table(lines, v, name)


def dump_config(config: dict, header: str | None = None) -> str:
    """``config`` as TOML text; ``tomllib.loads`` of it gives ``config`` back exactly.

    Tuples and NumPy/JAX arrays are written as arrays. ``header`` (may span lines) is written
    first as ``#`` comments. The configuration is written as given: pass it through
    ``validate`` first to write out every default.
    """
    plain = _to_plain(config)
    if not isinstance(plain, dict):
        raise TypeError(f"a configuration is a dict; got {type(config).__name__}")
    lines: list[str] = []
    if header:
        lines += [f"# {line}".rstrip() for line in header.splitlines()]
        lines.append("")
    _emit_table(lines, plain, ())
    return "\n".join(lines) + "\n"


def save_scenario(config: dict, path: str | os.PathLike, header: str | None = None) -> None:
    """Check ``config`` and write it, every default filled in, as a scenario file at ``path``.

    The file is written atomically (``jaxauv.outputs.write_text``).

    Raises:
        ValueError: ``config`` fails ``validate`` (nothing is written).
        jaxauv.outputs.OutputError: the file could not be written (``path`` is as it was).
    """
    from jaxauv import outputs

    full = validate(config, source=str(path))
    text = dump_config(full, header)
    outputs.write_text(path, text)
