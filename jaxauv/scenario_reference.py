"""The scenario-file reference: every key, its type, default, unit and allowed values.

Every row is read from the key's declaration in the schema (``jaxauv.config``: its default,
unit, meaning and check), the one the validator (``scenario_file.validate``) checks with, so
the rendered page follows the code; ``tests/test_scenario_reference.py`` checks the stated
bounds and choices against the validator. The documentation site renders
:func:`reference_markdown` into ``docs/scenario-file.md`` when it is built
(``docs/_hooks/scenario_reference.py``).
"""

from __future__ import annotations

import math
from typing import Any

from jaxauv import config as schema

# dotted key -> (unit, meaning). Path-kind keys are "path.<kind>.<key>".
KEY_DOCS: dict[str, tuple[str, str]] = {
    dotted: (f.unit, f.doc) for dotted, f in schema.documented_fields()
}
# dotted key -> the allowed values, where the key has a bound or a choice.
ALLOWED: dict[str, str] = {
    dotted: f.allowed_text for dotted, f in schema.documented_fields() if f.allowed_text
}


def documented_keys() -> list[tuple[str, Any]]:
    """Every key of a scenario file with its default (``None``: no default), in file order;
    path-kind keys as ``path.<kind>.<key>``."""
    return [(dotted, f.default) for dotted, f in schema.documented_fields()]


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
    for dotted, field in schema.documented_fields():
        default = field.default
        if _section(dotted) != section:
            section = _section(dotted)
            lines += ["", f"### {section}", "",
                      "| key | type | default | unit | allowed | meaning |",
                      "|---|---|---|---|---|---|"]
        unit, meaning = field.unit, field.doc
        key = dotted if "." not in dotted else dotted.split(".", 1)[1]
        if dotted.startswith("path.") and dotted != "path.kind":
            kind, name = dotted.split(".")[1:]
            key = f"{name} (kind = \"{kind}\")"
        lines.append(f"| `{key}` | {field.type_text} | `{_show(default)}` | {unit} | "
                     f"{field.allowed_text} | {meaning} |")
    lines += ["", "### [montecarlo]", "",
              "Optional: the study `jaxauv montecarlo` runs on the file (its uncertainty; "
              "see the Monte Carlo page). Defaults: the study below.", "",
              "| key | allowed | default |", "|---|---|---|"]
    for field in schema.MONTECARLO_FIELDS:
        key, allowed, default = field.name, field.allowed_text, field.default
        if default is None:
            shown = ""
        elif isinstance(default, dict):
            shown = ", ".join(f"`{k} = {_show(v)}`" for k, v in default.items())
        else:
            shown = f"`{_show(default)}`"
        lines.append(f"| `{key}` | {allowed} | {shown} |")
    return "\n".join(lines).lstrip("\n") + "\n"
