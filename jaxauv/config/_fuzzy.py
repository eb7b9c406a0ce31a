"""The ``[fuzzy]`` table of a scenario file (the fuzzy PID's scheduler): its keys as ``Field``s,
the checks of the tuned membership parameters and rules, and the ``FuzzySystem`` it describes.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxauv import fuzzy
from jaxauv.config._bounds import (
    MAX_FUZZY_RESOLUTION,
    MAX_FUZZY_WORKING_BYTES,
    MIN_FUZZY_RESOLUTION,
    format_bytes,
)
from jaxauv.config._field import Choice, Context, Field, Integer
from jaxauv.config._problems import BAD, Problems, is_integer, is_number, matrix, show


def _resolution_what(value: Any) -> str:
    here = format_bytes(3 * 49 * 8 * value) if is_number(value) else ""
    return (
        f"an integer >= {MIN_FUZZY_RESOLUTION} and <= {MAX_FUZZY_RESOLUTION} (each evaluation "
        f"samples the 3 outputs' sets of all 49 rules at that many points: "
        f"{here} a realisation at this value, {format_bytes(MAX_FUZZY_WORKING_BYTES)} at the limit)"
    )


@dataclasses.dataclass(frozen=True)
class _Sets:
    """fuzzy.sets: 5 or 7."""

    type = "integer"
    allowed = "5 \\| 7"

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        if not is_integer(value) or value not in (5, 7):
            p.fail(f"{key} is {show(value)}; expected the integer 5 or 7")
            return BAD
        return int(value)


_FUZZY_INPUTS = ("e", "ec")
_FUZZY_OUTPUTS = ("dkp", "dki", "dkd")
# The universes are the paper's scheduler's (reconstructed; docs/model.md, 'Fuzzy gain
# scheduler'), fixed: tuned centres must stay inside them.
_UNIVERSES = {"input": fuzzy.PAPER_INPUT_UNIVERSE, "output": fuzzy.PAPER_OUTPUT_UNIVERSE}
_ROWS = {"input": _FUZZY_INPUTS, "output": _FUZZY_OUTPUTS}


def _set_labels(context: Context) -> tuple[str, ...] | None:
    """The set labels of fuzzy.sets once it passed its check, else ``None`` (the tuned keys
    wait for it)."""
    sets = context.value("fuzzy.sets")
    if not (isinstance(sets, int) and sets in (5, 7)):
        return None
    return fuzzy.LABELS_7 if sets == 7 else fuzzy.LABELS_5


@dataclasses.dataclass(frozen=True)
class _Centres:
    """Tuned membership centres: rows (e, ec) or (dkp, dki, dkd), one column per set,
    strictly ascending (a triangle's feet are its neighbours' centres) and inside the
    variable's universe (docs/model.md, 'Fuzzy gain scheduler')."""

    side: str
    type = "array"
    allowed = ""

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        labels = _set_labels(context)
        if labels is None:
            return value
        rows = _ROWS[self.side]
        centres = matrix(p, key, value, rows, labels)
        if centres is BAD:
            return BAD
        for name, row, (lo, hi) in zip(rows, centres, _UNIVERSES[self.side], strict=True):
            if not all(a < b for a, b in zip(row[:-1], row[1:], strict=True)):
                p.fail(f"{key} row {name} is {row!r}; expected strictly ascending centres "
                       f"({', '.join(labels)})")
            elif not (lo <= row[0] and row[-1] <= hi):
                p.fail(f"{key} row {name} is {row!r}; expected centres inside the universe "
                       f"[{lo!r}, {hi!r}] of {name}")
        return centres


@dataclasses.dataclass(frozen=True)
class _Widths:
    """Tuned Gaussian sigmas (> 0, family "gaussian" only), shaped as the centres."""

    side: str
    type = "array"
    allowed = ""

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        labels = _set_labels(context)
        if labels is None:
            return value
        family = context.value("fuzzy.family", checked=False)
        if family != "gaussian":
            p.fail(f"{key} is given but fuzzy.family is {family!r}; widths are the sigmas of "
                   f"the 'gaussian' family (a triangle's feet are its neighbours' centres)")
            return value
        widths = matrix(p, key, value, _ROWS[self.side], labels)
        if widths is not BAD and not all(w > 0 for row in widths for w in row):
            p.fail(f"{key} is {show(widths)}; expected widths > 0")
        return widths


def _first_boolean(value: Any) -> str | None:
    """The index path (``"[0][1]"``) of the first boolean in a nested list, iteratively."""
    stack = [(value, "")]
    while stack:
        item, at = stack.pop()
        if isinstance(item, bool):
            return at
        if isinstance(item, (list, tuple)):
            stack.extend((v, f"{at}[{i}]") for i, v in reversed(list(enumerate(item))))
    return None


@dataclasses.dataclass(frozen=True)
class _Rules:
    """Tuned rule consequent weights in [0, 1], indexed [output, e-set, ec-set, output-set]."""

    type = "array"
    allowed = ""

    def __call__(self, p: Problems, key: str, value: Any, context: Context) -> Any:
        labels = _set_labels(context)
        if labels is None:
            return value
        n = len(labels)
        expected = (len(_FUZZY_OUTPUTS), n, n, n)
        what = (f"an array of shape {expected} [output (dkp, dki, dkd), e-set, ec-set, "
                f"output-set] of consequent weights in [0, 1]")
        try:
            rules = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            p.fail(f"{key} is {show(value)}; expected {what}")
            return BAD
        boolean = _first_boolean(value)
        if boolean is not None:
            p.fail(f"{key}{boolean} is a boolean; expected {what} (booleans are not numbers in "
                   f"a scenario file)")
        elif is_number(value) or rules.shape != expected:
            p.fail(f"{key} has shape {rules.shape}; expected {what}")
        elif not (np.all(np.isfinite(rules)) and np.all((rules >= 0) & (rules <= 1))):
            p.fail(f"{key} has entries outside [0, 1]; expected {what}")
        else:
            return rules.tolist()
        return BAD


# Optional [fuzzy] keys (default None): membership parameters and rule weights that replace
# the paper's (its §3.3), e.g. as written by ``jaxauv tune``; absent, the paper's are kept.
# Shapes are those of the ``FuzzySystem`` fields of the same name.
FUZZY_FIELDS = (
    Field("fuzzy.family", "triangular", Choice(fuzzy.FAMILIES), "", "membership function shape"),
    Field("fuzzy.sets", 7, _Sets(), "", "sets per variable"),
    Field("fuzzy.tnorm", "min", Choice(fuzzy.TNORMS), "", "the rules' AND (and implication)"),
    Field("fuzzy.defuzz", "centroid", Choice(fuzzy.DEFUZZ_METHODS), "", "defuzzification"),
    Field("fuzzy.resolution", 101,
          Integer(MIN_FUZZY_RESOLUTION, MAX_FUZZY_RESOLUTION, _resolution_what), "",
          "points of the discrete centroid"),
    Field("fuzzy.input_centres", None, _Centres("input"), "",
          "membership centres of (e, ec), replacing the paper's"),
    Field("fuzzy.input_widths", None, _Widths("input"), "", "Gaussian widths of (e, ec)"),
    Field("fuzzy.output_centres", None, _Centres("output"), "",
          "membership centres of (Δkp, Δki, Δkd)"),
    Field("fuzzy.output_widths", None, _Widths("output"), "", "Gaussian widths of the outputs"),
    Field("fuzzy.rules", None, _Rules(), "",
          "rule consequent weights, replacing the paper's tables"),
)
FUZZY_PARAMETER_KEYS = tuple(f.name for f in FUZZY_FIELDS if f.default is None)


def _rule_support(rules: np.ndarray) -> tuple | None:
    """The (3, n, n) consequent table of one-hot ``rules`` as nested tuples, else ``None``."""
    if not np.all((rules == 0) | (rules == 1)) or not np.all(rules.sum(axis=-1) == 1):
        return None
    return tuple(tuple(tuple(int(k) for k in row) for row in out) for out in rules.argmax(-1))


def fuzzy_system(fz: dict) -> fuzzy.FuzzySystem:
    """The scheduler of a checked ``[fuzzy]`` table: the paper's, with the tuned parameters
    and rules the table gives."""
    system = fuzzy.paper_system(
        family=fz["family"],
        n_sets=int(fz["sets"]),
        tnorm=fz["tnorm"],
        defuzz=fz["defuzz"],
        resolution=int(fz["resolution"]),
    )
    given = {
        k: jnp.asarray(np.asarray(fz[k], dtype=float)) for k in FUZZY_PARAMETER_KEYS if k in fz
    }
    if "rules" in given:
        # The paper's static rule_support would ignore weights off its table: keep it only for
        # a one-hot table (as its own support), go dense for soft rules.
        given["rule_support"] = _rule_support(np.asarray(fz["rules"], dtype=float))
    return dataclasses.replace(system, **given) if given else system
