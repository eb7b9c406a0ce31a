"""The ``jaxauv`` command line: ``jaxauv simulate SCENARIO --out DIR`` and the other commands.

Commands: ``simulate`` (:mod:`jaxauv_cli.simulate`), ``scenarios``
(:mod:`jaxauv_cli.scenarios`), ``montecarlo`` (:mod:`jaxauv_cli.montecarlo`), and every
command a package plugs in.

Adding a command
----------------
Every command registers itself. A command module defines ``register``, which adds one parser
to argparse's subparsers and sets ``func`` to a function ``(args: argparse.Namespace) -> int``
(the exit code)::

    def register(subparsers):
        p = subparsers.add_parser("reproduce", help="rerun the paper's Tables 7 and 8")
        p.add_argument("--out", required=True, help="output directory")
        p.set_defaults(func=run_command)

    def run_command(args) -> int:
        scenario = jaxauv_cli.load_scenario_file(args.scenario)  # one-line errors, exit 2
        run = jaxauv_cli.start_outputs(args.out, "reproduce", settings)  # checked, atomic
        ...
        return 0

``register`` is looked up in two places:

- the built-in command modules ``jaxauv_cli.app.BUILTIN_COMMAND_MODULES``; one that does not
  exist is skipped, but any other import error in it is raised, so a broken module is never
  silently missing;
- every entry point of the group ``jaxauv.commands``, each naming a ``register`` function.
  This is how a package that depends on jaxauv (``optimize``'s ``tune``) adds a command
  without jaxauv importing it. In its ``pyproject.toml``::

      [project.entry-points."jaxauv.commands"]
      tune = "optimize.cli:register"

  An entry point that fails to load or register is reported on stderr as a one-line warning
  and left out, so a broken third-party plugin cannot disable ``jaxauv simulate``.

A command reports a user's mistake (a missing or bad file, a bad option) by raising
:class:`CommandError`: :func:`main` prints ``jaxauv <command>: error: <message>`` on one line
of stderr and exits with status 2 (1 for an :class:`OutputFailure`, from
:func:`output_failure`), without a traceback. Other exceptions are bugs and propagate. Its
JSON files go through :func:`write_json` (NaN and infinity as null), its progress to stderr
through :func:`stderr_log`.
"""

# First, before JAX is imported: the `jaxauv` command ends at SIGINT/SIGTERM while it starts.
import sys as _sys  # noqa: I001

from jaxauv_cli.interrupts import guard_start as _guard_start

_guard_start(_sys.argv[0] if _sys.argv else "")

from jaxauv_cli.app import build_parser as build_parser  # noqa: E402
from jaxauv_cli.app import main as main  # noqa: E402
from jaxauv_cli.common import CommandError as CommandError  # noqa: E402
from jaxauv_cli.common import OutputFailure as OutputFailure  # noqa: E402
from jaxauv_cli.common import json_safe as json_safe  # noqa: E402
from jaxauv_cli.common import load_config_file as load_config_file  # noqa: E402
from jaxauv_cli.common import load_scenario_file as load_scenario_file  # noqa: E402
from jaxauv_cli.common import output_failure as output_failure  # noqa: E402
from jaxauv_cli.common import resume_command as resume_command  # noqa: E402
from jaxauv_cli.common import start_outputs as start_outputs  # noqa: E402
from jaxauv_cli.common import write_json as write_json  # noqa: E402
from jaxauv_cli.progress import ProgressBar as ProgressBar  # noqa: E402
from jaxauv_cli.progress import close_open_line as close_open_line  # noqa: E402
from jaxauv_cli.progress import stderr_log as stderr_log  # noqa: E402
