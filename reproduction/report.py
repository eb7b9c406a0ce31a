"""``REPORT.md``: the template ``report_template.md`` filled with the blocks of
:mod:`reproduction.sections`.

The template is the report's text with a ``${name}`` placeholder for every number, row or
paragraph that depends on the results. :func:`fill` substitutes them; a block that is None (an
absent section: no calibrations, a full run's quick-mode warning) leaves out the line of its
placeholder together with the blank line after it, so it leaves no gap.

The report reads, beside ``tables.json``, the studies committed in a folder of their own
(``studies``): the Monte Carlo robustness studies' summaries (:data:`ROBUSTNESS_DIRS`) and the
calibrations (``calibration/<name>/calibrated.json`` and ``candidates.json``).
"""

from __future__ import annotations

import json
import pathlib
import re
import string
from collections.abc import Mapping

from reproduction import sections
from reproduction.figures import FIGURE_CAPTIONS
from reproduction.study import EXAMPLES, STEADY_WINDOW, TRANSIENT
from reproduction.tables import screened_backstepping

TEMPLATE = pathlib.Path(__file__).with_name("report_template.md")
# Where the Monte Carlo studies' summaries are looked for under the studies' folder: the
# robustness studies and their rerun on a seed the calibration never saw.
ROBUSTNESS_DIRS = {"": "robustness", ", fresh seed": "calibration/fresh_seed"}
_PLACEHOLDER = re.compile(r"\$\{(\w+)\}")


def _read_json(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def robustness_results(studies: pathlib.Path) -> dict:
    """The Monte Carlo studies' summaries found under ``studies/<ROBUSTNESS_DIRS>/<example>/``,
    by example (``"tanh"``, ``"ellipse, fresh seed"``)."""
    found = {}
    for suffix, folder in ROBUSTNESS_DIRS.items():
        for ex in EXAMPLES:
            summary = _read_json(studies / folder / ex / "summary.json")
            if summary is not None:
                found[ex + suffix] = summary
    return found


def calibration_results(studies: pathlib.Path) -> tuple[dict, dict]:
    """The calibrations found under ``studies/calibration/<name>/`` (``calibrated.json``) by
    name, and their backstepping screening (``screened_backstepping`` of ``candidates.json``).
    A quick calibration is left out."""
    found, screened = {}, {}
    for path in sorted((studies / "calibration").glob("*/calibrated.json")):
        summary = _read_json(path)
        if summary is None or summary.get("quick"):
            continue
        found[path.parent.name] = summary
        candidates = _read_json(path.parent / "candidates.json")
        if candidates is not None:
            screened[path.parent.name] = screened_backstepping(candidates)
    return found, screened


def fill(template: str, blocks: Mapping[str, str | None]) -> str:
    """``template`` with every ``${name}`` replaced by ``blocks[name]``.

    A block that is None must stand alone on its line: that line is dropped, and so is the
    blank line after it. An empty string is substituted like any other text.

    Raises:
        KeyError: a placeholder has no block, or a block no placeholder.
        ValueError: a None block shares its line with other text.
    """
    names = set(_PLACEHOLDER.findall(template))
    if names != set(blocks):
        raise KeyError(f"template and blocks differ: {sorted(names ^ set(blocks))}")
    lines, drop_blank = [], False
    for line in template.split("\n"):
        if drop_blank and line == "":
            drop_blank = False
            continue
        drop_blank = False
        absent = [name for name in _PLACEHOLDER.findall(line) if blocks[name] is None]
        if absent:
            if _PLACEHOLDER.fullmatch(line) is None:
                raise ValueError(f"block {absent[0]} is absent but shares its line: {line!r}")
            drop_blank = True
            continue
        lines.append(line)
    text = {name: block for name, block in blocks.items() if block is not None}
    return string.Template("\n".join(lines)).substitute(text)


def _results_blocks(tables: dict) -> dict[str, str | None]:
    """The blocks of the header, the summary and Tables 5, 7, 8."""
    meta = tables["meta"]
    quick = meta["mode"] == "quick"
    return {
        "command": "jaxauv reproduce" + (" --quick" if quick else ""),
        "quick_note": sections.quick_note(meta),
        "run_line": sections.run_line(meta),
        "summary": sections.summary(tables),
        "table5": sections.table5(tables["table5"]),
        "table7_setting": sections.error_setting(tables["table7"]),
        "table7": sections.error_table(tables["table7"]),
        "table8_setting": sections.error_setting(tables["table8"]),
        "table8": sections.error_table(tables["table8"]),
    }


def _claims_blocks(tables: dict, studies: pathlib.Path | None) -> dict[str, str | None]:
    """The blocks of the claims, the calibrations, the backstepping rows, the steady state."""
    robustness = {} if studies is None else robustness_results(studies)
    calibrations, screened = ({}, {}) if studies is None else calibration_results(studies)
    ss = tables["steady_state"]
    quick = tables["meta"]["mode"] == "quick"
    return {
        "claims": sections.claims(tables, robustness),
        "calibration": sections.calibration(calibrations),
        "transient": f"{TRANSIENT:g}",
        "backstepping": sections.backstepping(tables["backstepping"]),
        "backstepping_reading": sections.backstepping_reading(tables["backstepping"]),
        "screened_backstepping": sections.screened_backstepping(screened),
        "steady_window": f"{STEADY_WINDOW:g}",
        "steady_from": f"{ss['window_s'][0]:g}",
        "steady_to": f"{ss['window_s'][1]:g}",
        "steady_quick": " **Quick mode: the run is too short to have settled; not comparable.**"
        if quick
        else "",
        "steady_state": sections.steady_state(ss),
        "ordering_claims": sections.ordering_claims(tables),
        "fuzzy_vs_pid1": sections.fuzzy_vs_pid1(tables),
        "fluctuation": sections.fluctuation(tables),
        "qualitative_claims": sections.qualitative_claims(tables),
    }


def _extras_blocks(tables: dict) -> dict[str, str | None]:
    """The blocks of PID 2, the differences, the sensitivity, the figures and the run times."""
    p2, sens, meta = tables["pid2"], tables["sensitivity"], tables["meta"]
    return {
        "pid2_heading": "PID 2 diverges with the default gains"
        if sections.pid2_diverged(p2)
        else "PID 2: converging with the calibrated gains, diverging with the previous ones",
        "pid2_runs": sections.pid2_runs(p2),
        "attribution": sections.attribution(p2),
        "pid2_reading": sections.pid2_reading(p2),
        "kd_sweep": sections.kd_sweep(p2),
        "kd_smallest": sections.kd_smallest(p2),
        "differences": sections.differences(tables),
        "transient_note": sections.transient_note(tables),
        "fuzzy_variants": sections.fuzzy_variants(sens),
        "model_error_sweep": sections.model_error_sweep(sens),
        "model_error_reading": sections.model_error_reading(sens),
        "figures": sections.figures(FIGURE_CAPTIONS),
        "run_times": sections.run_times(meta),
        "total_time": sections.total_time(meta),
    }


def render_report(tables: dict, studies: str | pathlib.Path | None = None) -> str:
    """The text of ``REPORT.md`` for ``tables`` (the content of ``tables.json``).

    Args:
        tables: the content of ``tables.json``.
        studies: the folder holding the robustness and calibration studies (``robustness/``,
            ``calibration/``); None, or a folder without them, leaves their claims and the
            calibration section out.
    """
    studies = None if studies is None else pathlib.Path(studies)
    blocks = {
        **_results_blocks(tables),
        **_claims_blocks(tables, studies),
        **_extras_blocks(tables),
    }
    return fill(TEMPLATE.read_text(encoding="utf-8"), blocks)
