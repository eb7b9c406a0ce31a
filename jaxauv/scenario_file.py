"""Scenario files (docs/scenario-file.md): read, check and write the TOML that describes one run.

A scenario file names only what differs from the reference defaults (``scenario.DEFAULTS``).
Every key is declared once in the schema (``jaxauv.config``: default, check, unit, meaning);
this module is the file's boundary. ``validate`` applies the schema's checks and refuses a
bad configuration where it enters, before anything is built or compiled: unknown keys (a typo
is never silently ignored), wrong types and lengths, non-finite numbers and physically
impossible values, each with a message that names the file, the dotted key, the value given
and what was expected. ``dump_config`` writes a configuration back as TOML so that reading it
again gives exactly the same configuration (floats are written with ``repr``); the tuning code
saves its result with ``save_scenario``.
"""

from __future__ import annotations

import copy
import math
import numbers
import os
import pathlib
import re
import stat
from typing import Any

import numpy as np

from jaxauv import config as schema
from jaxauv import shipped

# The bounds a file is read and checked with, declared with the schema (``jaxauv.config``).
from jaxauv.config import MAX_FILE_BYTES as MAX_FILE_BYTES
from jaxauv.config import MAX_FUZZY_RESOLUTION as MAX_FUZZY_RESOLUTION
from jaxauv.config import MAX_FUZZY_WORKING_BYTES as MAX_FUZZY_WORKING_BYTES
from jaxauv.config import MAX_NESTING as MAX_NESTING
from jaxauv.config import MAX_SAMPLES as MAX_SAMPLES
from jaxauv.config import MAX_SUBSTEPS as MAX_SUBSTEPS
from jaxauv.config import MAX_TRAJECTORY_BYTES as MAX_TRAJECTORY_BYTES
from jaxauv.config import MIN_FUZZY_RESOLUTION as MIN_FUZZY_RESOLUTION
from jaxauv.config import MODEL_NAMES as MODEL_NAMES
from jaxauv.config import TRAJECTORY_BYTES_PER_SAMPLE as TRAJECTORY_BYTES_PER_SAMPLE
from jaxauv.config import TRAJECTORY_VALUES_PER_SAMPLE as TRAJECTORY_VALUES_PER_SAMPLE
from jaxauv.config import WHOLE_SAMPLES_RTOL as WHOLE_SAMPLES_RTOL
from jaxauv.config import check_samples as check_samples
from jaxauv.config import format_bytes as format_bytes
from jaxauv.config import samples_problem as samples_problem
from jaxauv.config import validate_montecarlo
from jaxauv.scenario import Scenario, build_scenario, merge_defaults

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, packaged separately.
    import tomli as tomllib


# --------------------------------------------------------------------------------------------
# Checking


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
    problems = schema.Problems()
    if _table_depth(config) > MAX_NESTING:
        raise ValueError(
            f"{source}: the configuration nests tables and arrays more than {MAX_NESTING} deep; "
            f"expected at most {MAX_NESTING} (a scenario needs 6)"
        )
    config = _to_plain(config)
    if not isinstance(config, dict):
        raise ValueError(f"{source}: the configuration is {schema.show(config)}; expected a table")
    # A Monte Carlo study's [montecarlo] table is checked on its own and kept as given
    # (normalised); it does not change the scenario that build_scenario makes.
    montecarlo = config.pop("montecarlo", None)
    schema.check_structure(problems, config)
    problems.raise_if_any(source)  # merging needs the tables to be tables
    out = schema.check_values(problems, merge_defaults(config))
    problems.raise_if_any(source)
    if montecarlo is not None:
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

# Trailing comments that make a written file readable on its own (declared with the keys).
_COMMENTS = schema.writer_comments()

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
