"""``jaxauv reproduce [--out DIR] [--quick]``: the study, its tables, figures and report.

Plugged into the ``jaxauv`` command line through the ``jaxauv.commands`` entry point
(``pyproject.toml``), so ``jaxauv`` never imports this package. Writes into ``DIR`` (default
``results/paper``) ``REPORT.md``, ``tables.json``, the figures of
:data:`reproduction.figures.FIGURE_FILES` and ``manifest.json``, committed as one set
(:class:`jaxauv.outputs.RunOutputs`): a run killed or failed before the commit leaves ``DIR``
as the earlier run left it; files and folders of ``DIR`` that no run of ``reproduce`` wrote
(the robustness, tuning and calibration studies the report reads) are left alone.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

from jaxauv import outputs
from reproduction import figures, report, study, tables

COMMAND = "reproduce"
DEFAULT_OUT = "results/paper"


def run_files() -> tuple[str, ...]:
    """The files of one run of ``jaxauv reproduce``, as its manifest names them."""
    return ("REPORT.md", "tables.json", *figures.FIGURE_FILES)


def save_outputs(
    run: outputs.RunOutputs,
    results: study.Study,
    content: dict,
    studies: pathlib.Path,
    start: float,
    log=study.log_line,
) -> dict:
    """Stage the figures, ``tables.json`` and ``REPORT.md`` in ``run`` and commit them as one
    set; returns the manifest.

    Args:
        run: the run's outputs, staged until the commit.
        results: the study that ran.
        content: the content of ``tables.json`` (its total time is set here).
        studies: the folder of the robustness and calibration studies the report reads.
        start: the command's ``perf_counter`` at its start (for the total time).
        log: where progress lines go.

    Raises:
        OSError: a file could not be written; the output directory keeps its earlier run.
    """
    figures.write_figures(results, content, run, log)
    content["meta"]["total_time_s"] = time.perf_counter() - start
    tables.check_finite(content)
    run.write_text("tables.json", json.dumps(content, indent=1) + "\n")
    run.write_text("REPORT.md", report.render_report(content, studies))
    return run.commit()


def reproduce(out: str | pathlib.Path, quick: bool = False, log=study.log_line) -> dict:
    """Run the study and write figures, ``tables.json`` and ``REPORT.md`` into ``out``, as one
    committed set; returns the content of ``tables.json``. The report reads the robustness and
    calibration studies found in ``out``.

    Raises:
        jaxauv_cli.CommandError: ``out`` cannot be written, holds another command's run, or is
            being written by another run (checked before the study runs).
        jaxauv_cli.OutputFailure: a file could not be written; ``out`` keeps its earlier run.
    """
    from jaxauv_cli import output_failure, start_outputs

    start = time.perf_counter()
    out = pathlib.Path(out)
    with start_outputs(out, COMMAND, {"quick": bool(quick)}) as run:
        results = study.run_study(quick, log)
        content = tables.build_tables(results)
        try:
            save_outputs(run, results, content, out, start, log)
        except OSError as err:
            raise output_failure(err, out) from None
    return content


def run_command(args: argparse.Namespace) -> int:
    """``jaxauv reproduce``: 0 on success; a bad output directory is a one-line error."""
    out = pathlib.Path(args.out)
    content = reproduce(out, quick=args.quick)
    total = content["meta"]["total_time_s"]
    study.log_line(
        f"reproduce: total {total:.1f} s; wrote REPORT.md, tables.json, "
        f"{len(figures.FIGURE_FILES)} figures and {outputs.MANIFEST} to {out}"
    )
    return 0


def register(subparsers) -> None:
    """Add the ``reproduce`` command to ``jaxauv``'s subparsers (the ``jaxauv.commands``
    entry point)."""
    p = subparsers.add_parser(
        COMMAND,
        help="rerun the paper's study: every figure and table, beside the printed numbers",
        description="Run both examples of the paper with all five controllers, the sensitivity "
        "analysis and the PID 2 extras, and write REPORT.md, tables.json and the figures.",
    )
    p.add_argument(
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output directory (created; default {DEFAULT_OUT})",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke test: {study.QUICK_DURATION['tanh']:g} s horizons, disturbance on "
        f"{study.QUICK_WINDOW[0]:g}-{study.QUICK_WINDOW[1]:g} s (numbers not comparable with "
        "the paper)",
    )
    p.set_defaults(func=run_command)
