"""The scenario-file reference (``jaxauv.scenario_reference``) against the code it documents:
every key of the defaults has an entry, no entry names a key that does not exist, and each
stated bound and choice is the one the validator enforces; and the schema it is read from
(``jaxauv.config``): every key has a meaning, the defaults are the fields', and every
registered kind validates, builds and writes back."""

from __future__ import annotations

import copy
import re

import pytest

from jaxauv import config
from jaxauv import scenario_reference as ref
from jaxauv.interfaces import Controller, Disturbance, Path
from jaxauv.scenario import DEFAULTS, PATH_DEFAULTS, build_scenario
from jaxauv.scenario_file import dump_config, validate

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

KEYS = dict(ref.documented_keys())


def test_every_key_is_documented_and_every_entry_is_a_key():
    assert set(KEYS) == set(ref.KEY_DOCS)
    assert set(ref.ALLOWED) <= set(KEYS)
    text = ref.reference_markdown()
    for dotted in KEYS:
        assert re.search(rf"[`.]{re.escape(dotted.split('.')[-1])}[` ]", text), dotted


def _config(dotted: str, value) -> dict:
    """A minimal file setting ``dotted`` (path-kind keys with their kind) to ``value``."""
    parts = dotted.split(".")
    if parts[0] == "path" and len(parts) == 3:
        return {"path": {"kind": parts[1], parts[2]: value}}
    config: dict = {}
    table = config
    for part in parts[:-1]:
        table = table.setdefault(part, {})
    table[parts[-1]] = value
    return config


def _refused(config: dict, dotted: str) -> bool:
    try:
        validate(config)
    except ValueError as err:
        return dotted.split(".")[-1] in str(err)
    return False


@pytest.mark.parametrize("dotted", [k for k, v in ref.ALLOWED.items() if v.startswith(">")])
def test_stated_bounds_are_the_validators(dotted):
    default = KEYS[dotted]
    strict = ref.ALLOWED[dotted].startswith("> 0")
    bad, edge = (0.0, 1.0) if strict else (-1.0, 0.0)
    if isinstance(default, list):
        rows = copy.deepcopy(default)
        target = rows[0] if isinstance(rows[0], list) else rows
        target[0] = bad
        assert _refused(_config(dotted, rows), dotted), dotted
        target[0] = edge
        validate(_config(dotted, rows))
    else:
        assert _refused(_config(dotted, bad), dotted), dotted
        validate(_config(dotted, edge))


@pytest.mark.parametrize("dotted", [k for k, v in ref.ALLOWED.items() if '"' in v
                                    and k != "plant.params"])
def test_stated_choices_are_the_validators(dotted):
    choices = [c.split('"')[1] for c in ref.ALLOWED[dotted].split("\\|")]
    for choice in choices:
        validate(_config(dotted, choice))
    assert _refused(_config(dotted, "no_such_choice"), dotted)


def test_every_key_has_a_meaning_and_a_type():
    # The page's rows are read from the schema's fields: a field declared without its meaning
    # would render an empty cell.
    for dotted, field in config.documented_fields():
        assert field.doc, dotted
        assert field.type_text, dotted
    for field in config.MONTECARLO_FIELDS:
        assert field.allowed_text, field.key


@pytest.mark.parametrize(
    ("table", "registry", "interface"),
    [("path", config.PATH_KINDS, Path), ("controller", config.CONTROLLER_KINDS, Controller),
     ("disturbance", config.DISTURBANCE_KINDS, Disturbance)],
)
def test_every_registered_kind_validates_builds_and_round_trips(table, registry, interface):
    # A kind is registered once (jaxauv.config): its defaults must pass its own checks, its
    # builder must make a component of the scenario's interface, and the writer must write the
    # configuration back exactly.
    for kind in registry:
        checked = validate({table: {"kind": kind}, "duration": 1.0})
        assert checked[table]["kind"] == kind
        assert isinstance(getattr(build_scenario(checked), table), interface), kind
        assert validate(tomllib.loads(dump_config(checked))) == checked


def test_defaults_are_the_fields_defaults():
    # scenario.DEFAULTS and PATH_DEFAULTS are derived from the fields, not kept beside them.
    for dotted, field in config.documented_fields():
        parts = dotted.split(".")
        if field.default is None:
            continue
        node = PATH_DEFAULTS[parts[1]] if parts[0] == "path" and len(parts) == 3 else DEFAULTS
        for part in parts[2:] if node is not DEFAULTS else parts:
            node = node[part]
        assert node == field.default, dotted


def test_stated_plant_parameter_bounds_are_the_validators():
    # plant.params states "W, m.. > 0; d.. >= 0"; read the bounds off the page and check each
    # against the validator, at the edge and past it.
    stated = ref.ALLOWED["plant.params"].split("(")[-1].rstrip(")")
    positive, non_negative = (part.split(" >")[0].split(", ") for part in stated.split("; "))
    for name in positive:
        assert _refused({"plant": {"params": {name: 0.0}}}, name), name
        validate({"plant": {"params": {name: 1.0}}})
    for name in non_negative:
        assert _refused({"plant": {"params": {name: -1.0}}}, name), name
        validate({"plant": {"params": {name: 0.0}}})
