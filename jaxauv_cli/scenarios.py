"""``jaxauv scenarios``: the shipped scenarios, which every command accepts by name."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add the ``scenarios`` command to ``jaxauv``'s subparsers."""
    p = subparsers.add_parser(
        "scenarios",
        help="list the shipped scenarios, which every command accepts by name",
        description="List the scenario files shipped with jaxauv. Every command that takes "
        "a scenario file also takes one of these names, from any directory.",
    )
    p.set_defaults(func=scenarios_command)


def scenarios_command(args: argparse.Namespace) -> int:
    """``jaxauv scenarios``: the shipped scenarios, one line each."""
    from jaxauv.shipped import shipped_descriptions

    described = shipped_descriptions()
    width = max(map(len, described))
    for name, description in described.items():
        print(f"{name:<{width}}  {description}".rstrip())
    return 0
