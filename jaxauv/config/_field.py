"""``Field``: one key of a configuration file declared once (key, type, default, unit, check,
doc), and the checks a field names.

A check is called as ``check(problems, key, value, context)`` and returns the normalised value
(floats, ints, lists) or ``BAD``; it describes itself for the reference page (``type``,
``allowed``). ``context`` holds the configuration as given (defaults merged in) and as checked
so far, for the few checks that depend on another key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from jaxauv.config._problems import (
    BAD,
    Problems,
    choice,
    integer,
    matrix,
    number,
    show,
    vector,
)


@dataclasses.dataclass
class Context:
    """The configuration being checked: ``given`` (defaults merged in) and ``checked`` (the
    normalised values so far, ``BAD`` where a value failed)."""

    given: dict
    checked: dict

    def value(self, dotted: str, checked: bool = True) -> Any:
        node = self.checked if checked else self.given
        for part in dotted.split("."):
            node = node[part]
        return node


# A relation to other keys, checked once the field's own value passed:
# ``then(problems, key, value, context)``.
Then = Callable[[Problems, str, Any, Context], None]


@dataclasses.dataclass(frozen=True)
class Text:
    """A string."""

    type = "string"
    allowed = ""

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        if not isinstance(value, str):
            p.fail(f"{key} is {show(value)}; expected a string")
            return BAD
        return value


@dataclasses.dataclass(frozen=True)
class Number:
    """A finite number, optionally ``bound`` ("> 0", ">= 0") for the reason ``why``."""

    bound: str = ""
    why: str = ""
    then: Then | None = None
    type = "number"

    @property
    def allowed(self) -> str:
        return self.bound

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        x = number(p, key, value, self.bound, self.why)
        if x is not BAD and self.then is not None:
            self.then(p, key, x, context)
        return x


@dataclasses.dataclass(frozen=True)
class Integer:
    """An integer in ``minimum`` ... ``maximum``; ``what`` (text, or a function of the value)
    says what is expected, in the message."""

    minimum: int
    maximum: int
    what: str | Callable[[Any], str]
    type = "integer"

    @property
    def allowed(self) -> str:
        return f"integer {self.minimum} … {self.maximum}"

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        what = self.what(value) if callable(self.what) else self.what
        return integer(p, key, value, self.minimum, what, self.maximum)


@dataclasses.dataclass(frozen=True)
class Choice:
    """One of the strings ``options``."""

    options: tuple[str, ...]
    type = "string"

    @property
    def allowed(self) -> str:
        return " \\| ".join(f'"{k}"' for k in self.options)

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        return choice(p, key, value, self.options)


@dataclasses.dataclass(frozen=True)
class Vector:
    """``len(labels)`` finite numbers, each ``bound`` (see :class:`Number`)."""

    labels: tuple[str, ...]
    bound: str = ""
    why: str = ""
    then: Then | None = None

    @property
    def type(self) -> str:
        return f"{len(self.labels)} numbers"

    @property
    def allowed(self) -> str:
        return f"{self.bound} each" if self.bound else ""

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        out = vector(p, key, value, self.labels, self.bound, self.why)
        if out is not BAD and self.then is not None:
            self.then(p, key, out, context)
        return out


@dataclasses.dataclass(frozen=True)
class Matrix:
    """``len(rows)`` rows of ``len(cols)`` finite numbers, each ``bound``."""

    rows: tuple[str, ...]
    cols: tuple[str, ...]
    bound: str = ""
    why: str = ""

    @property
    def type(self) -> str:
        return f"{len(self.rows)} × {len(self.cols)} numbers"

    @property
    def allowed(self) -> str:
        return f"{self.bound} each" if self.bound else ""

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        return matrix(p, key, value, self.rows, self.cols, self.bound, self.why)


@dataclasses.dataclass(frozen=True)
class Field:
    """One key of a configuration file, declared once.

    Args:
        key: the dotted key as a file writes it (``"controller.kp0"``; a path kind's own keys
            without the kind, ``"path.amplitude"``).
        default: the reference default; ``None`` for an optional key without one (absent,
            the component keeps its own value).
        check: validates and normalises a value (see the module docstring).
        unit: the unit, for the reference page.
        doc: the meaning, for the reference page.
        comment: the trailing comment the writer puts after the key (``dump_config``).
        allowed: the reference page's "allowed" column, where the check's own text does not
            say it well.
        type: the reference page's type, where the check's own does not fit.
    """

    key: str
    default: Any
    check: Any
    unit: str = ""
    doc: str = ""
    comment: str = ""
    allowed: str | None = None
    type: str | None = None

    @property
    def name(self) -> str:
        """The key within its table: ``"kp0"``."""
        return self.key.rsplit(".", 1)[-1]

    @property
    def allowed_text(self) -> str:
        return self.check.allowed if self.allowed is None else self.allowed

    @property
    def type_text(self) -> str:
        return self.check.type if self.type is None else self.type
