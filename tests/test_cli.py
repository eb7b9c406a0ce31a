"""The ``jaxauv`` command line and the figures it draws.

The simulate test runs a shortened ellipse / fuzzy PID scenario file (SPEC §8 Example 2, 20 s,
with the disturbance window moved inside the run) through ``main`` in-process and checks its
outputs against a direct ``simulate`` of the same run built with ``paper_scenario``, without
the scenario-file loader.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import pathlib
import re
import subprocess
import sys
import textwrap
import types

import numpy as np
import pytest

import jaxauv
import jaxauv_cli as cli
from jaxauv import metrics, plots
from jaxauv_cli import app
from jaxauv_cli.simulate import FIGURES

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]

DURATION = 20.0
T = 0.05
N = round(DURATION / T)
WINDOW = [10.0, 15.0]
COEFFICIENTS = [-0.5, 0.02, 0.02, -0.15, -0.15]

# The file says 30 s; the test runs it with --duration 20, which exercises the override.
SCENARIO_TOML = textwrap.dedent(
    f"""\
    name = "ellipse_fuzzy_short"
    duration = 30.0
    control_period = {T}

    [path]
    kind = "ellipse"

    [initial]
    position = [64.0, 3.0, 0.0]
    attitude = [0.0, {3 * math.pi / 4!r}]

    [controller]
    kind = "fuzzy_pid"
    model = "case2"

    [disturbance]
    kind = "paper"
    coefficients = {COEFFICIENTS}
    window = {WINDOW}
    """
)


def _one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("jaxauv simulate: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> pathlib.Path:
    path = tmp_path_factory.mktemp("scenario") / "ellipse_fuzzy_short.toml"
    path.write_text(SCENARIO_TOML)
    return path


@pytest.fixture(scope="module")
def simulated(scenario_file, tmp_path_factory):
    """``(exit code, stdout, out dir)`` of one in-process ``jaxauv simulate``."""
    out = tmp_path_factory.mktemp("run") / "out" / "nested"  # created by the command
    stdout = io.StringIO()  # capsys is function-scoped; this fixture runs once per module
    with contextlib.redirect_stdout(stdout):
        code = cli.main(
            ["simulate", str(scenario_file), "--out", str(out), "--duration", str(DURATION)]
        )
    return code, stdout.getvalue(), out


@pytest.fixture(scope="module")
def direct():
    scenario = jaxauv.paper_scenario(
        "ellipse",
        "fuzzy",
        duration=DURATION,
        disturbance={"kind": "paper", "coefficients": COEFFICIENTS, "window": WINDOW},
    )
    return scenario, jaxauv.simulate(scenario)


@pytest.mark.slow
def test_simulate_writes_every_output(simulated):
    code, stdout, out = simulated
    assert code == 0
    expected = {"trajectory.npz", "metrics.json", "manifest.json"} | {
        f"{f}.png" for f in FIGURES
    }
    assert expected == {
        "trajectory.npz", "metrics.json", "manifest.json", "path_3d.png", "path_xy.png",
        "errors.png", "control_inputs.png", "speeds.png", "gains.png",
    }
    # No temporaries, no staging folder; the lock file of the one run writing it.
    assert {p.name for p in out.iterdir()} == expected | {".jaxauv.lock"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "simulate" and set(manifest["files"]) == expected - {
        "manifest.json"
    }
    for name in expected:
        assert (out / name).stat().st_size > 0, name
    for name in FIGURES:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "MSE" in stdout and "MAE" in stdout and "status: ok" in stdout and str(out) in stdout


def test_trajectory_npz_matches_a_direct_simulation(simulated, direct):
    _, _, out = simulated
    _, trajectory = direct
    with np.load(out / "trajectory.npz") as npz:
        data = {k: npz[k] for k in npz.files}
    assert set(data) == {
        "t", "state", "s", "error", "tau", "gains", "status_diverged", "status_first_bad"
    }
    shapes = {"t": (N,), "state": (N, 10), "s": (N,), "error": (N, 3), "tau": (N, 3),
              "gains": (N, 3, 3), "status_diverged": (), "status_first_bad": ()}
    assert {k: v.shape for k, v in data.items()} == shapes
    assert not data["status_diverged"] and data["status_first_bad"] == -1
    np.testing.assert_allclose(data["t"], np.arange(N) * T, rtol=0, atol=1e-12)
    # Same configuration, same compiled program: agreement to rounding.
    for name in ("state", "error", "tau", "gains"):
        np.testing.assert_allclose(data[name], getattr(trajectory, name), rtol=1e-12, atol=1e-12)


def test_metrics_json_matches_jaxauv_metrics(simulated, direct):
    _, _, out = simulated
    scenario, trajectory = direct
    m = json.loads((out / "metrics.json").read_text())
    assert m["name"] == "ellipse_fuzzy_short"
    assert m["n_samples"] == N and m["duration"] == pytest.approx(DURATION)
    assert m["diverged"] is False and m["first_bad_sample"] is None
    numbers = [m["mse"], m["mae"], m["max_error"], m["compile_time"], m["run_time"],
               *m["final_speeds"].values(), *m["mean_speeds_last_10_percent"].values()]
    assert all(isinstance(x, float) and math.isfinite(x) for x in numbers)
    assert m["mse"] == pytest.approx(float(metrics.mse(trajectory)), rel=1e-12, abs=1e-12)
    assert m["mae"] == pytest.approx(float(metrics.mae(trajectory)), rel=1e-12, abs=1e-12)
    norms = np.linalg.norm(np.asarray(trajectory.error), axis=-1)
    assert m["max_error"] == pytest.approx(norms.max(), rel=1e-12)
    # The max error here is the initial offset from p(0): √(4² + 3² + 5²).
    assert m["max_error"] == pytest.approx(math.sqrt(50.0), rel=1e-9)
    final = np.asarray(trajectory.state)[-1, 5:10]
    got = m["final_speeds"]
    np.testing.assert_allclose([got[k] for k in "uvwqr"], final, rtol=1e-12)
    assert got["U"] == pytest.approx(np.linalg.norm(final[:3]), rel=1e-12)
    last = np.asarray(trajectory.state)[-N // 10 :, 5]
    assert m["mean_speeds_last_10_percent"]["u"] == pytest.approx(last.mean(), rel=1e-12)


def test_missing_file_is_one_line_exit_2(tmp_path, capsys):
    missing = tmp_path / "missing.toml"
    out = tmp_path / "out"
    assert cli.main(["simulate", str(missing), "--out", str(out)]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "not found" in line and str(missing) in line
    assert not out.exists()  # nothing is created before the input is known to be good


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('name = "x"\n[controler]\nkind = "pid"\n', "controler"),  # typo of a table
        ('name = "x\n', "not valid TOML"),
        ('[controller]\nkp0 = [1.0, 2.0]\n', "controller.kp0"),
    ],
)
def test_bad_file_is_one_line_exit_2(tmp_path, capsys, text, expected):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert cli.main(["simulate", str(bad), "--out", str(tmp_path / "out")]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert expected in line and str(bad) in line


def test_several_problems_stay_on_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = -1.0\n[controller]\nkp0 = [1.0]\n")
    assert cli.main(["simulate", str(bad), "--out", str(tmp_path / "out")]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "duration" in line and "controller.kp0" in line


def test_unwritable_out_dir_is_one_line_exit_2(scenario_file, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    out = blocker / "out"  # under a regular file: cannot be created, even as root
    assert cli.main(["simulate", str(scenario_file), "--out", str(out)]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "cannot write to output directory" in line and str(out) in line


@pytest.mark.parametrize("duration", ["0", "nan", "1.234"])
def test_bad_duration_is_one_line_exit_2(scenario_file, tmp_path, capsys, duration):
    args = ["simulate", str(scenario_file), "--out", str(tmp_path), "--duration", duration]
    assert cli.main(args) == 2
    assert "duration" in _one_line_error(capsys.readouterr().err)


def test_simulate_a_shipped_scenario_by_name_from_any_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # outside the repository: no scenario file here
    assert cli.main(["simulate", "ellipse_pid1", "--out", "run", "--duration", "1"]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert (m["name"], m["n_samples"]) == ("ellipse_pid1", 20)
    captured = capsys.readouterr()
    assert "ellipse_pid1: 20 samples" in captured.out
    # Progress on stderr: the compile announced, then its time, the run's, the figures'.
    assert re.fullmatch(
        r"jaxauv simulate: compiling ellipse_pid1 \(20 samples\) \.\.\. compiled in \d+\.\d s; "
        r"running \.\.\. \d+\.\d\d s\njaxauv simulate: writing 6 figures \.\.\. \d+\.\d s\n",
        captured.err,
    ), captured.err


def test_unknown_scenario_name_is_one_line_listing_the_shipped(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["simulate", "elipse_fuzzy", "--out", "run"]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "not found" in line and "elipse_fuzzy" in line
    assert "shipped scenarios: ellipse_bs1, ellipse_bs2, ellipse_fuzzy," in line
    assert not (tmp_path / "run").exists()


def test_scenarios_lists_every_shipped_scenario_with_its_description(capsys):
    from jaxauv.shipped import shipped_descriptions

    assert cli.main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    described = shipped_descriptions()
    assert len(lines) == len(described) == 10
    for line, (name, text) in zip(lines, described.items(), strict=True):
        assert line.startswith(name + " ") and line.endswith(text), line


def test_no_command_prints_usage_exit_2(capsys):
    assert cli.main([]) == 2
    assert "simulate" in capsys.readouterr().err


def test_help_subprocess_lists_simulate():
    # cwd = the repository, so the package imports from the checkout under test.
    result = subprocess.run(
        [sys.executable, "-m", "jaxauv_cli", "--help"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "simulate" in result.stdout
    assert "Traceback" not in result.stderr


# ----------------------------------------------------------------------------- registry

PLUGIN = textwrap.dedent(
    """\
    from jaxauv_cli import CommandError

    def register(subparsers):
        p = subparsers.add_parser("{name}", help="test command")
        p.add_argument("--fail", action="store_true")
        p.set_defaults(func=run)

    def run(args):
        if args.fail:
            raise CommandError("it failed\\n  - on two lines")
        print("ran {name}")
        return 7
    """
)


def _write_module(directory: pathlib.Path, name: str, source: str) -> None:
    (directory / f"{name}.py").write_text(source)


def test_builtin_command_modules(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(tmp_path))
    _write_module(tmp_path, "jaxauv_test_builtin", PLUGIN.format(name="hello"))
    modules = ("jaxauv_test_not_written_yet", "jaxauv_test_builtin")
    monkeypatch.setattr(app, "BUILTIN_COMMAND_MODULES", modules)
    assert cli.main(["hello"]) == 7
    assert capsys.readouterr().out.strip() == "ran hello"
    assert cli.main(["hello", "--fail"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "jaxauv hello: error: it failed on two lines"


def test_builtin_module_with_a_broken_import_is_not_hidden(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    _write_module(tmp_path, "jaxauv_test_broken", "import jaxauv_test_no_such_dependency\n")
    monkeypatch.setattr(app, "BUILTIN_COMMAND_MODULES", ("jaxauv_test_broken",))
    with pytest.raises(ModuleNotFoundError, match="jaxauv_test_no_such_dependency"):
        cli.build_parser()


def test_entry_point_commands(tmp_path, monkeypatch, capsys):
    import importlib.metadata as md

    monkeypatch.syspath_prepend(str(tmp_path))
    _write_module(tmp_path, "jaxauv_test_plugin", PLUGIN.format(name="tune"))
    _write_module(tmp_path, "jaxauv_test_bad_plugin", "raise RuntimeError('boom')\n")
    points = [
        md.EntryPoint("tune", "jaxauv_test_plugin:register", app.ENTRY_POINT_GROUP),
        md.EntryPoint("bad", "jaxauv_test_bad_plugin:register", app.ENTRY_POINT_GROUP),
    ]
    seen = {}

    def entry_points(group):
        seen["group"] = group
        return points

    monkeypatch.setattr(app, "BUILTIN_COMMAND_MODULES", ())
    monkeypatch.setattr(app.importlib.metadata, "entry_points", entry_points)
    assert cli.main(["tune"]) == 7
    captured = capsys.readouterr()
    assert seen["group"] == "jaxauv.commands"
    assert captured.out.strip() == "ran tune"
    # The broken plugin is reported on one line and left out; the others still work.
    warning = captured.err.strip().splitlines()
    assert len(warning) == 1 and "'bad'" in warning[0] and "RuntimeError: boom" in warning[0]


# ----------------------------------------------------------------------------- figures


def _fake_run(n: int, first_bad: int = -1, gains: float = 1.0):
    t = np.arange(n) * 0.5
    status = types.SimpleNamespace(diverged=np.asarray(first_bad >= 0), first_bad=first_bad)
    return types.SimpleNamespace(
        t=t, state=np.ones((n, 10)) * t[:, None], s=t.copy(), error=np.ones((n, 3)),
        tau=np.ones((n, 3)), gains=np.full((n, 3, 3), gains), status=status,
    )


def test_diverged_run_is_drawn_up_to_its_first_bad_sample():
    runs = [("ok", _fake_run(10)), ("bad", _fake_run(10, first_bad=4))]
    fig = plots.errors(runs, windows=[(1.0, 2.0), (100.0, 200.0)])
    ax = fig.axes[0]
    curves = {line.get_label(): line for line in ax.lines if not line.get_label().startswith("_")}
    assert set(curves) == {"ok", "bad (diverged at t = 2.00 s)"}
    assert len(curves["ok"].get_xdata()) == 10
    assert len(curves["bad (diverged at t = 2.00 s)"].get_xdata()) == 4  # samples 0..3
    # One shaded window inside the run, the one past its end is left out; labelled once.
    assert [p.get_label() for p in ax.patches] == ["disturbance"]
    assert ax.get_xlim() == (0.0, 4.5)


def test_backstepping_runs_are_left_out_of_gain_figures():
    runs = [("pid", _fake_run(6)), ("bs", _fake_run(6, gains=0.0))]
    for fig in (plots.gains(runs), plots.gain_channel(runs, "theta")):
        labels = {line.get_label() for ax in fig.axes for line in ax.lines}
        assert "pid" in labels and "bs" not in labels
    with pytest.raises(ValueError, match="channel"):
        plots.gain_channel(runs, "roll")


def test_disturbance_windows():
    assert plots.disturbance_windows(jaxauv.paper_scenario("ellipse", "pid1")) == [(70.0, 140.0)]
    none = jaxauv.paper_scenario("tanh", "pid1", disturbance={"kind": "none"})
    assert plots.disturbance_windows(none) == []
