"""The scenario files shipped inside the package: the paper's ten runs, loaded by name.

``jaxauv.load_scenario("ellipse_fuzzy")`` and ``jaxauv simulate ellipse_fuzzy --out DIR`` find
``jaxauv/scenarios/ellipse_fuzzy.toml`` from any working directory; an argument that names an
existing file is always that file. ``jaxauv scenarios`` lists the names with the one-line
``description`` each file gives. ``previous/<name>`` is the same run with the defaults
before the calibration (``jaxauv/scenarios/previous/``).
"""

from __future__ import annotations

import os
import pathlib
from importlib import resources

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, packaged separately.
    import tomli as tomllib

SUFFIX = ".toml"
# The shipped files with the defaults before the calibration
# (experiments/calibration/paper.toml), by name
# ``previous/<name>`` (e.g. ``jaxauv simulate previous/tanh_pid2 --out DIR``).
PREVIOUS = "previous"


def _directory():
    return resources.files("jaxauv") / "scenarios"


def shipped_names() -> tuple[str, ...]:
    """The names of the shipped scenarios (file stems), sorted."""
    return tuple(
        sorted(p.name[: -len(SUFFIX)] for p in _directory().iterdir() if p.name.endswith(SUFFIX))
    )


def shipped_path(name: str):
    """The shipped file of scenario ``name`` (a ``pathlib.Path`` for an installed package).

    Raises:
        FileNotFoundError: ``name`` is not a shipped scenario; the message lists them.
    """
    if name not in shipped_names():
        raise FileNotFoundError(f"{name}: not a shipped scenario; {_listing()}")
    return _directory() / f"{name}{SUFFIX}"


def shipped_descriptions() -> dict[str, str]:
    """``{name: description}`` of every shipped scenario, from its ``description`` key."""
    out = {}
    for name in shipped_names():
        raw = tomllib.loads((_directory() / f"{name}{SUFFIX}").read_text(encoding="utf-8"))
        out[name] = str(raw.get("description", ""))
    return out


def _listing() -> str:
    return f"shipped scenarios: {', '.join(shipped_names())}"


def resolve(path_or_name: str | os.PathLike):
    """The file a scenario argument means: an existing path as given, else a shipped name.

    Raises:
        FileNotFoundError: neither a file nor a shipped scenario, in one line that lists the
            shipped names (and suggests one whose name the missing file's stem is).
    """
    p = pathlib.Path(path_or_name)
    if p.exists():
        return p
    names = shipped_names()
    if str(path_or_name) in names:
        return _directory() / f"{path_or_name}{SUFFIX}"
    previous = _directory() / PREVIOUS / f"{p.name}{SUFFIX}"
    if p.parent == pathlib.Path(PREVIOUS) and p.name in names and previous.is_file():
        return previous
    hint = f" (did you mean the shipped scenario {p.stem!r}?)" if p.stem in names else ""
    raise FileNotFoundError(
        f"{p}: no such scenario file, nor a shipped scenario{hint}; {_listing()}"
    )
