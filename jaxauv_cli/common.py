"""What every command shares: the one usage-error type, the one output-directory check, the
one JSON writer, and reading a scenario file with one-line errors.

A command reports a user's mistake (a missing or bad file, a bad option) by raising
:class:`CommandError`; ``jaxauv_cli.main`` prints ``jaxauv <command>: error: <message>`` on one
line of stderr and exits with its ``exit_status`` (2, argparse's status for a usage error; 1
for an :class:`OutputFailure`, an output that could not be written).
"""

from __future__ import annotations

import math
import pathlib
import shlex
from collections.abc import Sequence
from typing import Any

import numpy as np

PROG = "jaxauv"
USAGE_ERROR = 2  # argparse's exit status for a usage error; used for every user mistake
OUTPUT_ERROR = 1  # the exit status when an output cannot be written (full disk, permissions)
SCENARIO_HELP = "scenario file, or the name of a shipped scenario (listed by `jaxauv scenarios`)"


class CommandError(Exception):
    """A user's mistake (missing or bad file, bad option): one line on stderr, exit status 2."""

    exit_status = USAGE_ERROR


class OutputFailure(CommandError):
    """An output could not be written (full disk, permissions): one line, exit status 1."""

    exit_status = OUTPUT_ERROR


def one_line(message: str) -> str:
    """A possibly multi-line message (a list of problems) joined onto one line."""
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    if len(lines) <= 1:
        return lines[0] if lines else ""
    return lines[0] + " " + "; ".join(line.removeprefix("- ") for line in lines[1:])


# ----------------------------------------------------------------------------- outputs


def start_outputs(path: str | pathlib.Path, command: str, settings: dict):
    """``jaxauv.outputs.RunOutputs`` for ``path``, made before anything runs: every command's
    one check of its output directory. The directory is created and checked, a half-done
    commit of a killed run finished and stale temporaries deleted; ``settings`` (recorded in
    the manifest) go through :func:`json_safe`.

    Raises:
        CommandError: the directory cannot be written, or holds another command's run.
    """
    from jaxauv import outputs

    try:
        return outputs.RunOutputs(path, command, json_safe(settings))
    except OSError as err:  # OutputError (cannot write) or FileExistsError (another command's)
        raise CommandError(err.strerror or str(err)) from None


def resume_command(args, fallback: Sequence[str]) -> str:
    """The shell command that resumes a checkpointed run: ``jaxauv`` with the arguments it
    was started with (``args.argv``, set by ``main``; else ``fallback``) and ``--resume``."""
    argv = list(getattr(args, "argv", None) or fallback)
    if "--resume" not in argv:
        argv.append("--resume")
    return shlex.join([PROG, *argv])


def output_failure(err: OSError, out) -> OutputFailure:
    """The one-line error of a failed write of a run's outputs into ``out``."""
    return OutputFailure(f"{err.strerror or err}; {out} keeps the outputs of its earlier run")


# ----------------------------------------------------------------------------- JSON


def finite_or_none(x) -> float | None:
    """JSON has no NaN or infinity: an undefined number (a diverged run's MSE) becomes null."""
    x = float(x)
    return x if math.isfinite(x) else None


def json_safe(x: Any) -> Any:
    """``x`` with every float that is not finite as ``None`` and NumPy values as Python ones
    (arrays as lists), through dicts, lists and tuples; anything else as it is."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (float, np.floating)):
        return finite_or_none(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_json(out, name: str, obj: Any, *, indent: int | None = 2) -> pathlib.Path:
    """Write ``obj`` as JSON, through :func:`json_safe`, to file ``name`` of ``out`` (a
    ``jaxauv.outputs.RunOutputs``, staged, or a directory), atomically.

    Raises:
        OSError: the file could not be written (``out`` keeps the file it had).
    """
    import json

    from jaxauv import outputs

    text = json.dumps(json_safe(obj), indent=indent, allow_nan=False) + "\n"
    if isinstance(out, outputs.RunOutputs):
        return out.write_text(name, text)
    return outputs.write_text(pathlib.Path(out) / name, text)


# ----------------------------------------------------------------------------- scenario files


def load_config_file(path: str | pathlib.Path, duration: float | None = None) -> dict:
    """The checked configuration of a scenario file, optionally with its duration replaced.

    Raises:
        CommandError: the file is missing, unreadable or invalid, or ``duration`` is.
    """
    from jaxauv.scenario_file import load_config, validate

    try:
        config = load_config(path)
        if duration is not None:
            config["duration"] = duration
            config = validate(config, source=f"{path} with --duration {duration!r}")
    except FileNotFoundError as err:  # the message lists the shipped scenarios
        raise CommandError(f"scenario file not found: {one_line(str(err))}") from None
    except ValueError as err:  # tomllib.TOMLDecodeError is a ValueError too
        raise CommandError(one_line(str(err))) from None
    except OSError as err:
        raise CommandError(f"cannot read scenario file {path}: {err.strerror or err}") from None
    return config


def load_scenario_file(path: str | pathlib.Path, duration: float | None = None):
    """``Scenario`` of a scenario file, optionally with its duration replaced.

    Raises:
        CommandError: as :func:`load_config_file`.
    """
    from jaxauv.scenario import build_scenario

    return build_scenario(load_config_file(path, duration))
