"""The ``jaxauv`` parser: the built-in command modules and the ``jaxauv.commands`` plugins,
and :func:`main`, which runs one command and turns a ``CommandError`` into one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys
from collections.abc import Sequence

import jax

from jaxauv_cli.common import PROG, USAGE_ERROR, CommandError, one_line
from jaxauv_cli.progress import close_open_line

BUILTIN_COMMAND_MODULES = ("jaxauv_cli.simulate", "jaxauv_cli.scenarios", "jaxauv_cli.montecarlo")
ENTRY_POINT_GROUP = "jaxauv.commands"


def _register_builtin(subparsers, module_name: str) -> None:
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name == module_name:  # not written yet; a missing dependency inside it is a bug
            return
        raise
    module.register(subparsers)


def _register_entry_points(subparsers) -> None:
    for entry_point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            entry_point.load()(subparsers)
        except Exception as err:  # a broken plugin must not take the other commands down
            print(
                f"{PROG}: warning: command plugin {entry_point.name!r} ({entry_point.value}) "
                f"left out: {type(err).__name__}: {one_line(str(err))}",
                file=sys.stderr,
            )


class _Parser(argparse.ArgumentParser):
    """argparse's parser with its usage errors on one line (``prog: error: message (see
    prog --help)``), exit status 2, like every other refusal; subcommands' parsers too."""

    def error(self, message: str):
        line = f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)"
        self.exit(USAGE_ERROR, line + "\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxauv`` parser with the built-in command modules and the plugins."""
    parser = _Parser(
        prog=PROG,
        description="Differentiable AUV 3D path-following simulator (Xiang, Yu, Zhang 2017).",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in BUILTIN_COMMAND_MODULES:
        _register_builtin(subparsers, module_name)
    _register_entry_points(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxauv`` command line; returns the exit status.

    Args:
        argv: the arguments after the program name; default ``sys.argv[1:]``.
    """
    # Before any JAX array exists: the paper's numbers need double precision.
    jax.config.update("jax_enable_x64", True)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help, or a usage error argparse already printed
        return exit_.code if isinstance(exit_.code, int) else USAGE_ERROR
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return USAGE_ERROR
    args.argv = list(sys.argv[1:] if argv is None else argv)  # e.g. to print a resume command
    from jaxauv_cli.interrupts import exit_on_signal

    try:
        # From here a signal ends the command at once, whatever it is doing (a command that
        # knows more, such as tune naming its checkpoint, says so in a block of its own).
        with exit_on_signal(f"{PROG} {args.command}", lambda: "stopped"):
            return int(args.func(args))
    except CommandError as err:
        close_open_line()
        print(f"{PROG} {args.command}: error: {one_line(str(err))}", file=sys.stderr)
        return err.exit_status
    except KeyboardInterrupt:
        close_open_line()
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130
