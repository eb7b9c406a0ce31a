"""``jaxauv reproduce``: the smoke run's outputs, and the committed full run's numbers.

The quick run goes through ``jaxauv_cli.main`` in-process (as a user would call it, the command
plugged in by the ``reproduction`` package's entry point) and is checked against the paper's
printed Table 5, typed in here from the paper, not taken from ``reproduction.paper``. The
committed ``experiments/results/tables.json`` is checked against a fresh computation of the
numbers that do not depend on the run's horizon (Table 5 and the ellipse steady state of the
full 200 s run), and the committed ``REPORT.md`` against the report rebuilt from it.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import pathlib
import re
import signal
import subprocess
import sys

import numpy as np
import pytest

import jaxauv_cli as cli
import reproduction.cli
import reproduction.figures
import reproduction.report
import reproduction.study
import reproduction.tables
from jaxauv import outputs, plots
from jaxauv_cli import app

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
COMMITTED = REPO_ROOT / "experiments" / "results"

# Paper, Table 5, 7-valued TMF: (e, ec) -> (dkp, dki, dkd), as printed.
PAPER_TABLE5_7TMF = {
    (0.07, -0.1): ("1.31", "0.00062", "1.22"),
    (-0.07, -0.1): ("1.96", "-0.00111", "0.113"),
    (-0.07, 0.1): ("1.69", "-0.00062", "0.113"),
    (0.07, 0.1): ("1.17", "0.00111", "1.22"),
}


def _numbers(obj, where="tables"):
    """Every number in a JSON-like object, with where it is (bools are flags, not numbers)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numbers(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{where}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield where, obj


def _matches_printed(value: float, printed: str) -> bool:
    decimals = len(printed.split(".")[1])
    return round(value, decimals) == float(printed)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    import contextlib
    import io

    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        status = cli.main(["reproduce", "--quick", "--out", str(out)])
    return status, out, stderr.getvalue()


@pytest.mark.slow  # the whole quick study, once for these tests
def test_quick_run_writes_every_output(quick_run):
    status, out, stderr = quick_run
    assert status == 0, stderr
    for name in reproduction.figures.FIGURE_FILES:
        path = out / name
        assert path.is_file(), f"missing figure {name}"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{name} is not a PNG"
    assert (out / "REPORT.md").is_file()
    tables = json.loads((out / "tables.json").read_text(encoding="utf-8"))
    numbers = list(_numbers(tables))
    assert len(numbers) > 500  # the tables are there, not an empty shell
    bad = [(where, x) for where, x in numbers if not math.isfinite(x)]
    assert not bad, f"non-finite numbers in tables.json: {bad[:5]}"
    assert tables["meta"]["mode"] == "quick"
    # The report and the JSON carry the same figures list, and the report links each one.
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    for name in tables["figures"]:
        assert f"({name})" in report


@pytest.mark.slow  # the whole quick study, once for these tests
def test_quick_run_progress_and_total_time_on_stderr(quick_run):
    _, _, stderr = quick_run
    lines = [line for line in stderr.splitlines() if line.startswith("reproduce: [")]
    assert len(lines) >= 10  # one per batch: five structures per example
    # Each batch: its compile and run times apart; the study's ETA on all but the last.
    assert all(re.search(r" compile \d+\.\d s, run \d+\.\d s", line) for line in lines)
    assert all("  ETA " in line for line in lines[:-1]) and "ETA" not in lines[-1]
    # The figure stage has its own progress line, ending at every figure written.
    n = len(reproduction.figures.FIGURE_FILES)
    figures = [line for line in stderr.splitlines() if line.startswith("reproduce: figures [")]
    assert figures[0].endswith(f" 0/{n} written") and f" {n}/{n} written " in figures[-1]
    assert "reproduce: total" in stderr.splitlines()[-1]


@pytest.mark.slow  # the whole quick study, once for these tests
def test_quick_run_table5_matches_the_paper(quick_run):
    _, out, _ = quick_run
    tables = json.loads((out / "tables.json").read_text(encoding="utf-8"))
    t5 = tables["table5"]
    variant = t5["variants"]["7-TMF"]
    for i, inputs in enumerate(t5["inputs"]):
        printed = PAPER_TABLE5_7TMF[tuple(inputs)]
        for k in range(3):
            assert _matches_printed(variant["ours"][i][k], printed[k]), (
                inputs,
                k,
                variant["ours"][i][k],
            )
            assert variant["match"][i][k] is True


@pytest.mark.slow  # the whole quick study, once for these tests
def test_quick_run_reports_divergence_as_divergence(quick_run):
    """PID 2 with the previous defaults (SPEC §8's gains) diverges at ~11 s, inside the 40 s
    quick horizon: it must be reported as diverged with its time, never as a number."""
    _, out, _ = quick_run
    tables = json.loads((out / "tables.json").read_text(encoding="utf-8"))
    for table in ("table7", "table8"):
        pid2 = tables[table]["rows"]["pid2"]["previous"]
        assert pid2["diverged"] is True
        assert pid2["mse"] is None and pid2["mae"] is None
        assert 5.0 < pid2["diverged_at_s"] < 20.0
        assert tables[table]["fit_L"]["previous"] >= 2 * reproduction.tables.DIVERGED_TERM
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    assert "**diverged** at t = " in report


@pytest.mark.slow  # the whole quick study, once for these tests
def test_quick_run_lists_every_claim(quick_run):
    """Each claim of the paper is a row of REPORT.md with its status and numbers."""
    _, out, _ = quick_run
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    section = report.split("## Every claim of the paper")[1].split("\n## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) >= 1 + 2 + 5 + 3 + 2  # header, PID 2 converges x2, orderings, smoother, sweeps
    statuses = {"**holds**", "**does not hold**", "**not testable**"}
    assert all(any(s in row for s in statuses) for row in rows[1:])


@pytest.mark.skipif(not (COMMITTED / "tables.json").is_file(), reason="no committed full run")
def test_committed_tables_match_a_fresh_computation():
    committed = json.loads((COMMITTED / "tables.json").read_text(encoding="utf-8"))
    assert committed["meta"]["mode"] == "full"
    assert committed["meta"]["durations_s"] == {"tanh": 450.0, "ellipse": 200.0}

    # Table 5 is pure fuzzy inference: it must agree to rounding.
    fresh = reproduction.tables.table5()
    for name, variant in fresh.items():
        np.testing.assert_allclose(
            committed["table5"]["variants"][name]["ours"],
            variant["ours"],
            rtol=1e-12,
            atol=1e-15,
            err_msg=name,
        )

    # The steady state: the committed number comes from a vmapped batch, the fresh one from a
    # single run; they differ only in floating-point evaluation order, which a converging loop
    # does not amplify. 1e-6 relative is far below the paper's printed digits.
    steady = reproduction.study.ellipse_steady_state()
    assert steady["window_s"] == committed["steady_state"]["window_s"]
    for k, v in steady["mean"].items():
        assert committed["steady_state"]["mean"][k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    # With the previous defaults (SPEC §8's gains) it is the paper's §4.2 steady state to its
    # printed digits (v, r, U) / within 0.5 % (τr, which SPEC §8 also puts at about -1008); the
    # calibrated defaults were fitted to Tables 7/8 only, and REPORT.md lists the claim for them.
    mean = reproduction.study.ellipse_steady_state("previous")["mean"]
    assert round(mean["v"], 2) == -0.52
    assert round(mean["r"], 2) == 0.03
    assert round(mean["U"], 1) == 2.0
    assert mean["tau_r"] == pytest.approx(-1007.0, rel=5e-3)
    assert mean["u"] < mean["U"]


@pytest.mark.skipif(not (COMMITTED / "REPORT.md").is_file(), reason="no committed full run")
def test_the_committed_report_is_rebuilt_from_the_committed_tables():
    """REPORT.md is a function of tables.json and the studies committed beside it (the
    robustness and calibration folders): rebuilt, it is the committed file to the byte, so a
    change of the template or of a table function that changes the report shows here."""
    committed = json.loads((COMMITTED / "tables.json").read_text(encoding="utf-8"))
    rebuilt = reproduction.report.render_report(committed, COMMITTED)
    expected = (COMMITTED / "REPORT.md").read_text(encoding="utf-8")
    assert rebuilt.splitlines() == expected.splitlines()  # a readable diff on failure
    assert rebuilt == expected
    # The studies come from the folder given, not from where the report goes: without them
    # the Monte Carlo claims and the calibration section are left out, nothing else.
    alone = reproduction.report.render_report(committed, None)
    assert "## Calibration of the unprinted settings" in rebuilt
    assert "## Calibration of the unprinted settings" not in alone
    assert "Monte Carlo study (n = " in rebuilt and "Monte Carlo study (n = " not in alone
    assert alone.split("## Every claim of the paper")[0] == rebuilt.split("## Every claim")[0]


def test_fill_leaves_out_an_absent_block_with_its_blank_line():
    fill = reproduction.report.fill
    template = "# ${title}\n\n${note}\n\ntext ${n} s.${tail}\n\n${rows}\n"
    blocks = {"title": "T", "note": None, "n": "3", "tail": "", "rows": "| a |\n| b |"}
    assert fill(template, blocks) == "# T\n\ntext 3 s.\n\n| a |\n| b |\n"
    assert fill(template, blocks | {"note": "> quick"}) == (
        "# T\n\n> quick\n\ntext 3 s.\n\n| a |\n| b |\n"
    )
    with pytest.raises(ValueError, match="tail is absent but shares its line"):
        fill(template, blocks | {"tail": None})
    with pytest.raises(KeyError, match="rows"):
        fill(template, {k: v for k, v in blocks.items() if k != "rows"})
    with pytest.raises(KeyError, match="unused"):
        fill(template, blocks | {"unused": "x"})


def test_the_command_is_plugged_in_and_the_core_never_imports_the_package():
    """``jaxauv reproduce`` comes from the ``jaxauv.commands`` entry point, as ``tune`` does;
    importing every module of ``jaxauv`` loads neither ``reproduction`` nor ``optimize``."""
    assert not any("reproduce" in m for m in app.BUILTIN_COMMAND_MODULES)
    args = cli.build_parser().parse_args(["reproduce", "--out", "somewhere", "--quick"])
    assert args.func is reproduction.cli.run_command
    assert (args.out, args.quick) == ("somewhere", True)
    default = cli.build_parser().parse_args(["reproduce"])
    assert (default.out, default.quick) == ("results/paper", False)
    code = (
        "import importlib, pkgutil, sys, jaxauv\n"
        "for m in pkgutil.iter_modules(jaxauv.__path__):\n"
        "    importlib.import_module('jaxauv.' + m.name)\n"
        "print(sorted({k.split('.')[0] for k in sys.modules} & {'reproduction', 'optimize'}))\n"
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


@pytest.mark.slow  # the whole quick study, once for these tests
def test_quick_run_commits_a_manifest_of_every_file(quick_run):
    status, out, stderr = quick_run
    assert status == 0, stderr
    manifest = outputs.read_manifest(out)
    assert manifest["command"] == "reproduce" and manifest["settings"] == {"quick": True}
    assert set(manifest["files"]) == set(reproduction.cli.run_files())
    for name, entry in manifest["files"].items():
        assert _digest(out / name) == entry["sha256"], name
    assert not [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != outputs.LOCK]


# ----------------------------------------------------------------------------- one committed set
# The writing code of ``reproduce`` with the study, the tables and the report's text replaced by
# tiny stand-ins (two small figures), so that each case runs in well under a second.

TINY_FIGURES = ("fig_a.png", "fig_b.png")
_KILL = "JAXAUV_TEST_KILL_REPRODUCE_AT"  # the stage at which the child SIGKILLs itself


def _digest(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def install_tiny_study(set_attr, label: str = "run") -> None:
    """Replace the study, the tables, the figures' content and the report's text with tiny
    stand-ins that go through the command's own writing code; ``set_attr`` is
    ``monkeypatch.setattr`` (or ``setattr`` in a child process)."""

    def fake_figures(results, content, out, log=None, stream=None):
        for i, name in enumerate(reproduction.figures.FIGURE_FILES):
            fig = plots.figure(1.0, 1.0)
            fig.suptitle(f"{label} {i}")
            reproduction.figures.save(fig, out, name)
            if os.environ.get(_KILL) == "figure":
                os.kill(os.getpid(), signal.SIGKILL)

    def fake_render(content, studies):
        # As render_report does: the studies are read from the folder it is given (the output
        # directory, where they are committed beside the report).
        seen = sorted(reproduction.report.robustness_results(studies))
        if os.environ.get(_KILL) == "report":
            os.kill(os.getpid(), signal.SIGKILL)
        if os.environ.get(_KILL) == "full-disk":
            raise OSError(errno.ENOSPC, "No space left on device")
        return f"# {label}\nrobustness: {seen}\n"

    set_attr(reproduction.figures, "FIGURE_FILES", TINY_FIGURES)
    set_attr(reproduction.study, "run_study", lambda quick, log=None: None)
    set_attr(
        reproduction.tables, "build_tables", lambda study: {"meta": {"mode": "quick"}, "run": label}
    )
    set_attr(reproduction.figures, "write_figures", fake_figures)
    set_attr(reproduction.report, "render_report", fake_render)


def _studies_beside(out: pathlib.Path) -> dict[str, str]:
    """Committed files reproduce does not write, in the directory and below it."""
    files = {
        "benchmark.json": '{"bench": 1}\n',
        "benchmark-previous-run.log": "log\n",
        "robustness/tanh/summary.json": '{"n": 4}\n',
        "robustness/tanh/metrics.png": "png",
        "tuning/tuned.toml": "[gains]\n",
        "calibration/c/calibrated.json": "{}\n",
        "tables": "a file named like no output",
    }
    for name, text in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    return files


def _assert_one_set(out: pathlib.Path, label: str, beside: dict[str, str]) -> dict:
    """``out`` (recovered) holds the run ``label``'s complete set, named by its manifest, and
    every file beside it unchanged; no staging folder, link or temporary."""
    outputs.recover(out)
    manifest = outputs.read_manifest(out)
    assert manifest["command"] == "reproduce" and manifest["settings"] == {"quick": True}
    assert set(manifest["files"]) == {"REPORT.md", "tables.json", *TINY_FIGURES}
    for name, entry in manifest["files"].items():
        assert _digest(out / name) == entry["sha256"], name
    assert json.loads((out / "tables.json").read_text())["run"] == label
    assert (out / "REPORT.md").read_text() == f"# {label}\nrobustness: ['tanh']\n"
    for name, text in beside.items():
        assert (out / name).read_text() == text, name
    left = sorted(p.name for p in out.iterdir())
    assert left == sorted(
        {outputs.LOCK, outputs.MANIFEST, *manifest["files"], *(n.split("/")[0] for n in beside)}
    )
    assert not [p for p in out.rglob("*") if p.is_symlink()]
    return manifest


def test_reproduce_commits_one_set_and_leaves_the_studies_beside_it(tmp_path, monkeypatch):
    out = tmp_path / "results"
    out.mkdir()
    beside = _studies_beside(out)
    (out / "REPORT.md").write_text("a report of no run\n")  # replaced: it is one of the set's
    install_tiny_study(monkeypatch.setattr, "first")
    reproduction.cli.reproduce(out, quick=True)
    first = _assert_one_set(out, "first", beside)
    assert set(first["files"]) == set(reproduction.cli.run_files())
    install_tiny_study(monkeypatch.setattr, "second")
    monkeypatch.setattr(reproduction.figures, "FIGURE_FILES", TINY_FIGURES[:1])  # one figure fewer
    reproduction.cli.reproduce(out, quick=True)
    manifest = outputs.read_manifest(out)
    assert manifest["run"] != first["run"] and set(manifest["files"]) == {
        "REPORT.md", "tables.json", "fig_a.png"
    }
    assert not (out / "fig_b.png").exists()  # the earlier set's file the new set lacks
    for name, text in beside.items():  # but nothing that no run of reproduce wrote
        assert (out / name).read_text() == text, name
    # A directory holding another command's run is refused before the study runs.
    with outputs.RunOutputs(tmp_path / "sim", "simulate", {}) as run:
        run.write_text("metrics.json", "{}")
        run.commit()
    with pytest.raises(cli.CommandError, match="holds the outputs of `jaxauv simulate`"):
        reproduction.cli.reproduce(tmp_path / "sim", quick=True)


def test_a_failed_or_interrupted_reproduce_write_keeps_the_previous_set(tmp_path, monkeypatch):
    out = tmp_path / "results"
    out.mkdir()
    beside = _studies_beside(out)
    install_tiny_study(monkeypatch.setattr, "first")
    reproduction.cli.reproduce(out, quick=True)
    first = _assert_one_set(out, "first", beside)

    install_tiny_study(monkeypatch.setattr, "second")
    monkeypatch.setenv(_KILL, "full-disk")  # the report cannot be written
    with pytest.raises(cli.OutputFailure, match="No space left on device; .* keeps the outputs"):
        reproduction.cli.reproduce(out, quick=True)
    assert _assert_one_set(out, "first", beside)["run"] == first["run"]

    monkeypatch.delenv(_KILL)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduction.report, "render_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        reproduction.cli.reproduce(out, quick=True)
    assert _assert_one_set(out, "first", beside)["run"] == first["run"]


_CHILD = """
import os, sys
sys.path.insert(0, {tests!r})
import test_reproduce
import reproduction.cli
test_reproduce.install_tiny_study(setattr, sys.argv[2])
reproduction.cli.reproduce(sys.argv[1], quick=True)
"""


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["figure", "report"])
def test_kill_9_during_a_reproduce_write_keeps_the_previous_set(tmp_path, stage):
    """A real SIGKILL while a figure is staged, or while the report is rendered from the studies
    beside the output: the next start finds the earlier set whole and the studies beside it
    untouched."""
    out = tmp_path / "results"
    out.mkdir()
    beside = _studies_beside(out)
    script = tmp_path / "child.py"
    script.write_text(_CHILD.format(tests=str(REPO_ROOT / "tests")))
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), JAX_PLATFORMS="cpu")
    done = subprocess.run([sys.executable, str(script), str(out), "first"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    first = _assert_one_set(out, "first", beside)
    killed = subprocess.run([sys.executable, str(script), str(out), "second"],
                            env=env | {_KILL: stage}, capture_output=True, text=True,
                            timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert any(p.name.startswith(".staging-") for p in out.iterdir())  # killed mid-write
    assert _assert_one_set(out, "first", beside)["run"] == first["run"]
