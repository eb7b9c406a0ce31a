"""Calibration files: which scenario files to fit, to which targets, by which shared parameters.

A calibration file is TOML::

    name = "paper"

    [[run]]                       # one per scenario file; at least one target each
    name = "tanh_pid2"            # default: the scenario file's stem
    scenario = "../scenarios/tanh_pid2.toml"   # relative to the calibration file
    mse = 1.0425                  # target MSE [m²]
    mae = 0.4416                  # target MAE [m]
    converges = true              # the run must not diverge

    [parameters.kp0]              # one shared parameter (tied across its runs)
    leaf = "kp0"                  # default: the table's name
    runs = ["tanh_pid1", "tanh_pid2"]   # default: every run whose controller has the leaf
    bounds = [0.05, 20.0]         # one [lower, upper] for every entry, or one pair per entry
    scale = "log"                 # "log" (default) or "linear"
    start = [0.5, 1.0, 1.0]       # default: the value in the first of its runs

    [[seed]]                      # optional starting points of the global stage
    kp0 = [0.629, 0.878, 3.355]

    [choices]
    control_period = [0.05, 0.1]  # T is static: a listed set of choices, each searched

    [loss]      divergence_penalty, failure_weight, cvar_weight, cvar_fraction
    [montecarlo] size, seed       (realisations of each run for the robustness term)
    [global]    candidates, batch, local_fraction, local_radius, keep, seed
    [gradient]  steps, learning_rate, checkpoint_every
    [quick]     duration, size, candidates, keep, steps   (what ``--quick`` uses)

``load_calibration`` checks everything where it enters, before anything is compiled, and
raises one ``ValueError`` whose message names the file and the dotted key of each problem.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re
from typing import Any

from jaxauv.config import Problems, suggest, unknown_keys
from jaxauv.scenario_file import load_config, read_toml

# Leaf → (controller kinds that have it, its dotted key in a scenario file).
LEAVES: dict[str, tuple[tuple[str, ...], str]] = {
    "kp0": (("pid", "fuzzy_pid"), "controller.kp0"),
    "ki0": (("pid", "fuzzy_pid"), "controller.ki0"),
    "kd0": (("pid", "fuzzy_pid"), "controller.kd0"),
    "input_scale": (("fuzzy_pid",), "controller.input_scale"),
    "output_scale": (("fuzzy_pid",), "controller.output_scale"),
    "input_centres": (("fuzzy_pid",), "fuzzy.input_centres"),
    "output_centres": (("fuzzy_pid",), "fuzzy.output_centres"),
    "c_theta": (("backstepping",), "controller.backstepping.c_theta"),
    "c_psi": (("backstepping",), "controller.backstepping.c_psi"),
    "k": (("backstepping",), "controller.backstepping.k"),
    **{g: (("pid", "fuzzy_pid", "backstepping"), f"guidance.{g}")
       for g in ("delta_y", "delta_z", "kx", "ky", "kz")},
}
MEMBERSHIP = ("input_centres", "output_centres")
SCALES = ("log", "linear")
# Membership centres are calibrated as the gaps between neighbouring centres relative to the
# scenario's own gaps; these are the default bounds of those ratios.
MEMBERSHIP_BOUNDS = (0.5, 2.0)
# Default bounds of other leaves, relative to the start value: [start / f, start · f].
DEFAULT_SPREAD = 10.0

RUN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")  # scenarios/<name>.toml in the output
TOP_KEYS = ("name", "run", "parameters", "seed", "choices", "loss", "montecarlo", "global",
            "gradient", "quick")
RUN_KEYS = ("name", "scenario", "mse", "mae", "converges")
PARAMETER_KEYS = ("leaf", "runs", "bounds", "scale", "start")
SETTINGS: dict[str, dict[str, tuple[Any, str]]] = {
    # table → key → (default, check)
    "loss": {
        "divergence_penalty": (5.0, ">0"),
        "failure_weight": (10.0, ">=0"),
        "cvar_weight": (1.0, ">=0"),
        "cvar_fraction": (0.1, "fraction"),
    },
    "montecarlo": {"size": (32, "int>=0"), "seed": (1, "int>=0")},
    "global": {
        "candidates": (256, "int>=0"),
        "batch": (64, "int>0"),
        "local_fraction": (0.5, "fraction0"),
        "local_radius": (0.1, "fraction"),
        "keep": (8, "int>0"),
        "seed": (0, "int>=0"),
    },
    "gradient": {
        "steps": (30, "int>=0"),
        "learning_rate": (0.05, ">0"),
        "checkpoint_every": (5, "int>0"),
    },
    "quick": {
        "duration": (10.0, ">0"),
        "size": (4, "int>=0"),
        "candidates": (16, "int>=0"),
        "keep": (2, "int>0"),
        "steps": (2, "int>=0"),
    },
}


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One scenario file and its targets (``None``: no target on that metric)."""

    name: str
    path: pathlib.Path
    config: dict  # the scenario file's checked configuration, every default filled in
    mse: float | None
    mae: float | None
    converges: bool

    @property
    def kind(self) -> str:
        return self.config["controller"]["kind"]


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One shared parameter: a leaf tied across ``runs``, its bounds and scale.

    ``lower``, ``upper`` and ``start`` are nested lists shaped like the calibrated entries
    (a membership leaf's entries are its gap ratios, (rows, n − 1)).
    """

    name: str
    leaf: str
    runs: tuple[str, ...]
    lower: Any
    upper: Any
    scale: str
    start: Any


@dataclasses.dataclass(frozen=True)
class CalibrationSpec:
    """A checked calibration file."""

    name: str
    source: pathlib.Path
    runs: tuple[RunSpec, ...]
    parameters: tuple[ParameterSpec, ...]
    seeds: tuple[dict, ...]
    control_periods: tuple[float, ...] | None
    settings: dict  # table → key → value, every default filled in
    raw: dict  # the file as read, for the fingerprint of a resumed run


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _check_setting(problems: Problems, key: str, value: Any, check: str) -> Any:
    is_int = isinstance(value, int) and not isinstance(value, bool)
    is_num = (is_int or isinstance(value, float)) and math.isfinite(value)
    ok = {
        ">0": is_num and value > 0,
        ">=0": is_num and value >= 0,
        "fraction": is_num and 0 < value <= 1,
        "fraction0": is_num and 0 <= value <= 1,
        "int>0": is_int and value > 0,
        "int>=0": is_int and value >= 0,
    }[check]
    if not ok:
        what = {">0": "a number > 0", ">=0": "a number >= 0", "fraction": "a number in (0, 1]",
                "fraction0": "a number in [0, 1]", "int>0": "a positive integer",
                "int>=0": "an integer >= 0"}[check]
        problems.fail(f"{key} is {value!r}; expected {what}")
    return float(value) if check in (">0", ">=0", "fraction", "fraction0") and ok else value


def _settings(problems: Problems, raw: dict) -> dict:
    out = {}
    for table, keys in SETTINGS.items():
        given = raw.get(table, {})
        if not isinstance(given, dict):
            problems.fail(f"{table} is {given!r}; expected a table [{table}]")
            given = {}
        unknown_keys(problems, given, list(keys), f"{table}.")
        out[table] = {k: _check_setting(problems, f"{table}.{k}", given.get(k, default), check)
                      for k, (default, check) in keys.items()}
    return out


def _runs(problems: Problems, raw: Any, base: pathlib.Path) -> list[RunSpec]:
    if not isinstance(raw, list) or not raw or not all(isinstance(r, dict) for r in raw):
        problems.fail("run is missing or not an array of tables; expected at least one "
                        "[[run]] with a scenario and a target (mse, mae or converges)")
        return []
    runs, names = [], set()
    for i, r in enumerate(raw):
        where = f"run[{i}]"
        unknown_keys(problems, r, RUN_KEYS, f"{where}.")
        scenario = r.get("scenario")
        if not isinstance(scenario, str):
            problems.fail(f"{where}.scenario is {scenario!r}; expected the path of a "
                            "scenario file")
            continue
        path = (base / scenario).resolve()
        try:
            config = load_config(path)
        except FileNotFoundError:
            problems.fail(f"{where}.scenario {scenario!r}: no such scenario file ({path})")
            continue
        except ValueError as err:
            problems.fail(f"{where}.scenario {scenario!r}: {str(err).splitlines()[0]}")
            continue
        name = r.get("name", path.stem)
        if not isinstance(name, str) or name in names or not RUN_NAME.fullmatch(name):
            problems.fail(f"{where}.name is {name!r}; expected a name no other run has, of "
                            "letters, digits, '_', '-' and '.' (it names the run's output file)")
            continue
        names.add(name)
        targets = {}
        for metric in ("mse", "mae"):
            value = r.get(metric)
            if value is not None and not _positive(value):
                problems.fail(f"{where}.{metric} is {value!r}; expected a number > 0")
            targets[metric] = float(value) if _positive(value) else None
        converges = r.get("converges", False)
        if not isinstance(converges, bool):
            problems.fail(f"{where}.converges is {converges!r}; expected true or false")
            converges = False
        if targets["mse"] is None and targets["mae"] is None and not converges:
            problems.fail(f"{where} ({name}) has no target; expected mse, mae or "
                            "converges = true")
        runs.append(RunSpec(name, path, config, targets["mse"], targets["mae"], converges))
    return runs


def _leaf_value(config: dict, leaf: str):
    """The leaf's value in a checked scenario configuration (centres: their gap ratios, 1)."""
    if leaf in MEMBERSHIP:
        from jaxauv.scenario import build_scenario

        system = build_scenario(config).controller.system
        import numpy as np

        centres = np.asarray(getattr(system, leaf))
        return np.ones((centres.shape[0], centres.shape[1] - 1)).tolist()
    node = config
    for part in LEAVES[leaf][1].split("."):
        node = node[part]
    return node


def _shape(value) -> tuple:
    import numpy as np

    return np.shape(np.asarray(value, dtype=float))


def _bounds(problems: Problems, where, given, start, scale, leaf):
    import numpy as np

    start_a = np.asarray(start, dtype=float)
    if given is None:
        if leaf in MEMBERSHIP:
            lo, hi = np.full_like(start_a, MEMBERSHIP_BOUNDS[0]), np.full_like(start_a,
                                                                                MEMBERSHIP_BOUNDS[1])
        elif scale == "log":
            lo, hi = start_a / DEFAULT_SPREAD, start_a * DEFAULT_SPREAD
        else:
            width = np.maximum(np.abs(start_a), 1.0) * DEFAULT_SPREAD
            lo, hi = start_a - width, start_a + width
        return lo, hi
    try:
        b = np.asarray(given, dtype=float)
    except (TypeError, ValueError):
        b = None
    if b is None or b.shape[-1:] != (2,) or not (b.ndim == 1 or b.shape[:-1] == start_a.shape):
        problems.fail(f"{where}.bounds is {given!r}; expected [lower, upper] or one pair per "
                        f"entry (entries of shape {list(start_a.shape)})")
        return None
    lo = np.broadcast_to(b[..., 0], start_a.shape)
    hi = np.broadcast_to(b[..., 1], start_a.shape)
    if not (np.all(np.isfinite(b)) and np.all(lo < hi)):
        problems.fail(f"{where}.bounds is {given!r}; expected finite lower < upper")
        return None
    if scale == "log" and not np.all(lo > 0):
        problems.fail(f"{where}.bounds is {given!r}; a log-scale parameter needs lower > 0")
        return None
    return lo, hi


def _parameters(problems: Problems, raw: Any, runs: list[RunSpec]) -> list[ParameterSpec]:
    import numpy as np

    if not isinstance(raw, dict) or not raw:
        problems.fail("parameters is missing or empty; expected at least one "
                        "[parameters.NAME] table")
        return []
    by_name = {r.name: r for r in runs}
    out, owner = [], {}
    for name, table in raw.items():
        where = f"parameters.{name}"
        if not isinstance(table, dict):
            problems.fail(f"{where} is {table!r}; expected a table")
            continue
        unknown_keys(problems, table, PARAMETER_KEYS, f"{where}.")
        leaf = table.get("leaf", name)
        if leaf == "control_period":
            problems.fail(f"{where}: control_period is static; list its choices in "
                            "[choices] control_period instead")
            continue
        if leaf not in LEAVES:
            problems.fail(f"{where}.leaf {leaf!r} is not a calibratable leaf"
                            f"{suggest(str(leaf), LEAVES)}; expected one of: "
                            f"{', '.join(LEAVES)}")
            continue
        kinds = LEAVES[leaf][0]
        chosen = table.get("runs")
        if chosen is None:
            chosen = [r.name for r in runs if r.kind in kinds]
        if not isinstance(chosen, list) or not all(isinstance(c, str) for c in chosen):
            problems.fail(f"{where}.runs is {chosen!r}; expected a list of run names")
            continue
        bad_runs = False
        for c in chosen:
            if c not in by_name:
                problems.fail(f"{where}.runs names {c!r}, not a run of this file"
                                f"{suggest(c, by_name)}; runs: {', '.join(by_name)}")
                bad_runs = True
            elif by_name[c].kind not in kinds:
                problems.fail(f"{where}.runs names {c!r}, whose controller "
                                f"({by_name[c].kind}) has no {leaf}")
                bad_runs = True
            elif (c, leaf) in owner:
                problems.fail(f"{where}: {leaf} of run {c!r} is already calibrated by "
                                f"parameters.{owner[(c, leaf)]}")
                bad_runs = True
            else:
                owner[(c, leaf)] = name
        if bad_runs:
            continue
        if not chosen:
            problems.fail(f"{where}: no run has a controller with {leaf}")
            continue
        scale = table.get("scale", "linear" if leaf in ("kx", "ky", "kz") else "log")
        if scale not in SCALES:
            problems.fail(f"{where}.scale is {scale!r}; expected one of {', '.join(SCALES)}")
            continue
        if leaf in MEMBERSHIP and scale != "log":
            problems.fail(f"{where}.scale is {scale!r}; membership gap ratios are log-scale")
            continue
        default_start = _leaf_value(by_name[chosen[0]].config, leaf)
        start = table.get("start", default_start)
        try:
            start_a = np.asarray(start, dtype=float)
        except (TypeError, ValueError):
            start_a = None
        if start_a is None or start_a.shape != _shape(default_start) or not np.all(
            np.isfinite(start_a)
        ):
            problems.fail(f"{where}.start is {start!r}; expected finite numbers of shape "
                            f"{list(_shape(default_start))}")
            continue
        bounds = _bounds(problems, where, table.get("bounds"), start_a, scale, leaf)
        if bounds is None:
            continue
        lo, hi = bounds
        if not np.all((lo <= start_a) & (start_a <= hi)):
            problems.fail(f"{where}.start {start_a.tolist()!r} is outside its bounds "
                            f"[{lo.tolist()!r}, {hi.tolist()!r}]")
            continue
        out.append(ParameterSpec(name, leaf, tuple(chosen), lo.tolist(), hi.tolist(), scale,
                                 start_a.tolist()))
    return out


def _seeds(problems: Problems, raw: Any, parameters: list[ParameterSpec]) -> list[dict]:
    import numpy as np

    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(s, dict) for s in raw):
        problems.fail(f"seed is {raw!r}; expected an array of tables [[seed]]")
        return []
    by_name = {p.name: p for p in parameters}
    out = []
    for i, seed in enumerate(raw):
        unknown_keys(problems, seed, list(by_name), f"seed[{i}].")
        values = {}
        for name, value in seed.items():
            if name not in by_name:
                continue
            p = by_name[name]
            try:
                v = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                v = None
            if v is None or v.shape != _shape(p.start):
                problems.fail(f"seed[{i}].{name} is {value!r}; expected numbers of shape "
                                f"{list(_shape(p.start))}")
            elif not np.all((np.asarray(p.lower) <= v) & (v <= np.asarray(p.upper))):
                problems.fail(f"seed[{i}].{name} {v.tolist()!r} is outside the bounds of "
                                f"parameters.{name}")
            else:
                values[name] = v.tolist()
        out.append(values)
    return out


def _choices(problems: Problems, raw: Any, runs: list[RunSpec]) -> tuple[float, ...] | None:
    if raw is None:
        return None
    if not isinstance(raw, dict):
        problems.fail(f"choices is {raw!r}; expected a table [choices]")
        return None
    unknown_keys(problems, raw, ["control_period"], "choices.")
    periods = raw.get("control_period")
    if periods is None:
        return None
    if not isinstance(periods, list) or not periods or not all(_positive(t) for t in periods):
        problems.fail(f"choices.control_period is {periods!r}; expected a list of periods "
                        "> 0 [s]")
        return None
    for t in periods:
        for r in runs:
            n = r.config["duration"] / t
            if abs(n - round(n)) > 1e-9 * n:
                problems.fail(f"choices.control_period {t!r} s does not divide the "
                                f"{r.config['duration']!r} s of run {r.name!r}")
    return tuple(float(t) for t in periods)


def read_calibration(path: str | pathlib.Path) -> dict:
    """The calibration file as TOML (no checks beyond the syntax)."""
    # Bounded like a scenario file: no FIFO or device, no huge or deeply nested file.
    return read_toml(path, what="calibration file")


def load_calibration(path: str | pathlib.Path) -> CalibrationSpec:
    """Read and check a calibration file.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: ``"<path>: <dotted key> ..."``, one line per problem (an unknown scenario,
            run, parameter, leaf, target or setting is named).
    """
    p = pathlib.Path(path)
    raw = read_calibration(p)
    return check_calibration(raw, p)


def check_calibration(raw: dict, source: pathlib.Path) -> CalibrationSpec:
    """Check a calibration table read from ``source`` (scenario paths are relative to its
    directory); see ``load_calibration``."""
    problems = Problems()
    unknown_keys(problems, raw, TOP_KEYS, "")
    name = raw.get("name", source.stem)
    if not isinstance(name, str):
        problems.fail(f"name is {name!r}; expected a string")
    runs = _runs(problems, raw.get("run"), source.parent)
    parameters = _parameters(problems, raw.get("parameters"), runs) if runs else []
    seeds = _seeds(problems, raw.get("seed"), parameters)
    periods = _choices(problems, raw.get("choices"), runs)
    settings = _settings(problems, raw)
    problems.raise_if_any(str(source))
    return CalibrationSpec(str(name), source, tuple(runs), tuple(parameters), tuple(seeds),
                           periods, settings, raw)
