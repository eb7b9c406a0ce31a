"""Tuned values back into a scenario file (``tuned.toml``) that ``jaxauv simulate`` loads.

Gains and scales go to ``[controller]``, guidance gains to ``[guidance]``, membership
parameters and rule weights to the optional ``[fuzzy]`` keys (``input_centres``,
``output_centres``, ``input_widths``, ``output_widths``, ``rules``); the file's other values,
its ``[montecarlo]`` table included, are kept. Floats are written with ``repr``, so loading the
file gives back exactly the tuned values.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping

import numpy as np

from jaxauv.scenario_file import save_scenario, validate
from optimize.targets import GAIN_LEAVES, GUIDANCE_LEAVES, MEMBERSHIP_LEAVES, SCALE_LEAVES


def tuned_config(config: dict, values: Mapping[str, np.ndarray], defuzz: str | None = None,
                 name: str | None = None) -> dict:
    """``config`` (a scenario configuration) with the tuned ``values`` written in.

    Args:
        config: the configuration tuning started from (e.g. ``jaxauv.load_config(path)``).
        values: tuned leaf values by name (``TuneResult.values()``).
        defuzz: the defuzzifier the values were tuned with, written to ``fuzzy.defuzz``
            (``None`` keeps the file's).
        name: the new scenario's ``name`` (default: the old one with ``_tuned``).

    Returns:
        The checked configuration (``jaxauv.scenario_file.validate``), every default filled in.
    """
    out = copy.deepcopy(config)
    montecarlo = out.pop("montecarlo", None)
    for leaf, value in values.items():
        value = np.asarray(value, dtype=float).tolist()
        if leaf in (*GAIN_LEAVES, *SCALE_LEAVES):
            out.setdefault("controller", {})[leaf] = value
        elif leaf in GUIDANCE_LEAVES:
            out.setdefault("guidance", {})[leaf] = value
        elif leaf in (*MEMBERSHIP_LEAVES, "rules"):
            out.setdefault("fuzzy", {})[leaf] = value
        else:
            raise ValueError(f"tuned leaf {leaf!r} has no place in a scenario file")
    if defuzz is not None:
        out.setdefault("fuzzy", {})["defuzz"] = defuzz
    out["name"] = name if name is not None else f"{config.get('name', 'scenario')}_tuned"
    if montecarlo is not None:
        out["montecarlo"] = montecarlo
    return validate(out, source="tuned configuration")


def save_tuned(config: dict, values: Mapping[str, np.ndarray], path: str | os.PathLike,
               defuzz: str | None = None, header: str | None = None,
               name: str | None = None) -> dict:
    """Write ``tuned_config(config, values, defuzz, name)`` to ``path``; returns it."""
    full = tuned_config(config, values, defuzz, name)
    save_scenario(full, path, header)
    return full
