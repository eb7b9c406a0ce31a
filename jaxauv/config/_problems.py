"""The one error collector of configuration files and the primitive checks it records into.

A check records a one-line problem (the dotted key, the value as given, what was expected) and
returns the normalised value, or ``BAD`` when the value failed; the caller goes on, so every
problem of a file is reported in one pass.
"""

from __future__ import annotations

import difflib
import math
import numbers
from typing import Any


class Problems:
    """Every problem of one configuration, so a user fixes a file in one pass.

    ``where`` (e.g. ``" in [montecarlo]"``) is added to the count line of several problems.
    """

    def __init__(self, where: str = "") -> None:
        self.messages: list[str] = []
        self.where = where

    def fail(self, message: str) -> None:
        self.messages.append(message)

    def __len__(self) -> int:
        return len(self.messages)

    def raise_if_any(self, source: str) -> None:
        """Raise one ``ValueError`` starting with ``source`` that lists every problem."""
        if len(self.messages) == 1:
            raise ValueError(f"{source}: {self.messages[0]}")
        if self.messages:
            listed = "\n".join(f"  - {p}" for p in self.messages)
            raise ValueError(f"{source}: {len(self.messages)} problems{self.where}:\n{listed}")


class _Bad:
    """Marks a value that failed its check (its problem is already recorded)."""

    def __repr__(self) -> str:
        return "BAD"


BAD = _Bad()


def show(value: Any) -> str:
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


def is_number(value: Any) -> bool:
    """A real number and not a boolean (TOML's ``true`` is no number)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    """An integer and not a boolean."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def number(p: Problems, key: str, value: Any, bound: str = "", why: str = "") -> float | _Bad:
    """A finite real number, optionally with ``bound`` in ("> 0", ">= 0") (``why``: the
    reason for the bound, for the message)."""
    if not is_number(value):
        p.fail(f"{key} is {show(value)}; expected a number")
        return BAD
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        x = math.inf
    if not math.isfinite(x):
        p.fail(f"{key} is {show(value)}; expected a finite number")
        return BAD
    if (bound == "> 0" and not x > 0) or (bound == ">= 0" and not x >= 0):
        reason = f" ({why})" if why else ""
        p.fail(f"{key} is {x!r}; expected a number {bound}{reason}")
        return BAD
    return x


def integer(
    p: Problems, key: str, value: Any, minimum: int, what: str, maximum: int | None = None
) -> int | _Bad:
    """An integer in ``minimum`` ... ``maximum``; ``what`` is the expectation in the message."""
    if not is_integer(value) or value < minimum or (maximum is not None and value > maximum):
        p.fail(f"{key} is {show(value)}; expected {what}")
        return BAD
    return int(value)


def choice(p: Problems, key: str, value: Any, allowed: tuple[str, ...]) -> str | _Bad:
    """One of the strings ``allowed``."""
    if not isinstance(value, str) or value not in allowed:
        listed = ", ".join(repr(a) for a in allowed)
        p.fail(f"{key} is {show(value)}; expected one of {listed}")
        return BAD
    return value


def vector(
    p: Problems, key: str, value: Any, labels: tuple[str, ...], bound: str = "", why: str = ""
) -> list | _Bad:
    """A list of ``len(labels)`` finite numbers (each with ``bound``, as :func:`number`);
    ``labels`` name the entries in messages."""
    n, names = len(labels), ", ".join(labels)
    if not isinstance(value, list):
        p.fail(f"{key} is {show(value)}; expected a list of {n} numbers ({names})")
        return BAD
    if len(value) != n:
        p.fail(f"{key} has {len(value)} entries; expected {n} ({names}); got {show(value)}")
        return BAD
    out = [number(p, f"{key}[{i}]", v, bound, why) for i, v in enumerate(value)]
    return BAD if any(x is BAD for x in out) else out


def matrix(
    p: Problems,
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
        p.fail(f"{key} is {show(value)}; expected {shape}")
        return BAD
    if len(value) != len(rows):
        p.fail(f"{key} has {len(value)} rows; expected {shape}; got {show(value)}")
        return BAD
    out = [vector(p, f"{key}[{i}]", row, cols, bound, why) for i, row in enumerate(value)]
    return BAD if any(x is BAD for x in out) else out


def suggest(key: str, valid: list[str]) -> str:
    """`` (did you mean 'kp0'?)`` for the closest of ``valid`` (case-blind), else ``""``."""
    by_lower = {v.lower(): v for v in valid}
    match = difflib.get_close_matches(key.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {by_lower[match[0]]!r}?)" if match else ""


def unknown_keys(p: Problems, table: dict, valid: list[str], prefix: str, what: str = "") -> None:
    """Record every key of ``table`` not in ``valid`` (``prefix``: the table's dotted name and
    a dot; ``what``: where the valid keys are, for the message), with the closest valid key."""
    for k in table:
        if not isinstance(k, str):
            p.fail(f"{prefix}{k!r} is not a key: keys are strings")
        elif k not in valid:
            where = what or (f"in [{prefix[:-1]}]" if prefix else "at the top level")
            p.fail(
                f"{prefix}{k} is not a known key{suggest(k, valid)}; "
                f"expected {where} one of: {', '.join(valid)}"
            )


def range_pair(
    p: Problems,
    key: str,
    value: Any,
    lower: float | None = None,
    strict: bool = False,
    why: str = "",
) -> list | None:
    """A finite (lo, hi) pair with lo <= hi and lo >= ``lower`` (lo > ``lower`` if ``strict``;
    ``why`` says why, in the message); returns floats or None."""
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(map(is_number, value)):
        p.fail(f"{key} is {show(value)}; expected a range [lo, hi] of two numbers")
        return None
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        p.fail(f"{key} is {[lo, hi]!r}; expected finite numbers")
        return None
    if lo > hi:
        p.fail(f"{key} is {[lo, hi]!r}; expected lo <= hi")
        return None
    if lower is not None and (lo <= lower if strict else lo < lower):
        reason = f" ({why})" if why else ""
        p.fail(f"{key} is {[lo, hi]!r}; expected lo {'>' if strict else '>='} {lower!r}{reason}")
        return None
    return [lo, hi]


def per_axis(p: Problems, key: str, value: Any, labels: tuple[str, ...], positive: bool):
    """A number (the same on every axis) or one number per label; finite, >= 0 or > 0."""
    what = "> 0" if positive else ">= 0"
    if is_number(value):
        values = [float(value)] * len(labels)
    elif isinstance(value, (list, tuple)) and all(is_number(v) for v in value):
        if len(value) != len(labels):
            p.fail(
                f"{key} has {len(value)} entries; expected {len(labels)} ({', '.join(labels)}) "
                f"or one number for all"
            )
            return None
        values = [float(v) for v in value]
    else:
        p.fail(
            f"{key} is {show(value)}; expected a number or {len(labels)} numbers "
            f"({', '.join(labels)})"
        )
        return None
    bad = [v for v in values if not math.isfinite(v) or (v <= 0 if positive else v < 0)]
    if bad:
        p.fail(f"{key} is {show(value)}; expected finite numbers {what}")
        return None
    return values
