"""Fault injection: hostile inputs, killed processes and writes, a full disk, corrupt files.

Each class of input or fault in ``docs/reliability.md`` is tried here; every outcome must be a
one-line error (exit status 2 for a refused input, 1 for an output that could not be written)
or a correct run, never a traceback, a hang, a silently accepted nonsense value or lost data.
Processes are really killed (SIGKILL, SIGINT, SIGTERM) at random moments; the random delays
come from a seeded generator, so a failure reproduces.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import random
import re
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from _private import _checked_chunk

import jaxauv_cli as cli
import jaxauv_cli.simulate
from jaxauv import outputs

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
# The tests that run the command in a child process and kill, signal or starve it: seconds
# each, and about the operating system rather than the dependencies' versions, so the
# oldest-versions CI pass leaves them to the first pass (marked slow).
SUBPROCESS = pytest.mark.slow
# Long enough for a loaded CI machine, far below a hang.
EXIT_WITHIN_S = 5.0

BASE = textwrap.dedent(
    """\
    name = "fault"
    duration = 1.0
    control_period = 0.05

    [controller]
    kind = "pid"
    model = "nominal"
    """
)


def _run_main(argv, capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _assert_one_line(err: str, command: str, *parts: str) -> str:
    """The error is stderr's last line, one line; progress lines may come before it."""
    lines = err.strip().splitlines()[-1:]
    assert [line for line in err.splitlines() if ": error: " in line] == lines, err
    assert "Traceback" not in err
    assert lines[0].startswith(f"jaxauv {command}: error: "), err
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
    return lines[0]


# --------------------------------------------------------------------------------------------
# Input boundary: scenario files


DEGENERATE_AND_OVERSIZE = [
    # (what the file adds to BASE, what the one line must name)
    ("duration = 1e12", ["duration is 1000000000000.0 s", "PiB", "expected at most 2 GiB"]),
    ("duration = 1e7", ["duration is 10000000.0 s", "GiB", "duration <="]),
    ("duration = 99999999999999999999999", ["duration is 1e+23 s", "expected at most"]),
    ("substeps = 1000000", ["substeps is 1000000", "<= 100", "unrolled"]),
    ("[fuzzy]\nresolution = 1000000000", ["fuzzy.resolution is 1000000000", "TiB", "<= 10001"]),
    ("[path]\nkind = 'ellipse'\nradius = 0", ["path ('ellipse'", "vertical tangent"]),
    (
        "[path]\nkind = 'ellipse'\nradius = 0\ndepth_amplitude = 0",
        ["path ('ellipse'", "zero tangent", "||p'(s)|| > 0"],
    ),
    ("[path]\nkind = 'line'\ndirection = [0, 0, 1]", ["path ('line'", "vertical tangent"]),
    (
        "[path]\nkind = 'helix'\nradius = 0\nrate = 0\nclimb = 0",
        ["path ('helix'", "zero tangent"],
    ),
    ("[guidance]\nkx = -5", ["guidance.kx is -5.0", "> 0"]),
    ("[guidance]\nky = 0", ["guidance.ky is 0.0", "> 0"]),
    ("[guidance]\ndelta_y = 0", ["guidance.delta_y is 0.0", "> 0"]),
    ("[controller.more]", ["controller.more is not a known key"]),
    ("kp0 = [-1.0, 1.0, 1.0]", ["controller.kp0[0] is -1.0", ">= 0", "positive feedback"]),
    (
        "[controller.backstepping]\nk = [1000.0, -4000.0, 4000.0, 4000.0, 4000.0]",
        ["controller.backstepping.k[1] is -4000.0", "> 0"],
    ),
    ("[controller.backstepping]\nc_psi = 0", ["controller.backstepping.c_psi is 0.0", "> 0"]),
    ("[plant.params]\nm22 = 0", ["plant.params.m22 is 0.0", "> 0"]),
    ("initial.position = [1e400, 0, 0]", ["initial.position[0] is inf", "finite"]),
    ("[initial]\nposition = [nan, 0, 0]", ["initial.position[0] is nan", "finite"]),
    ("kpp0 = [1, 1, 1]", ["controller.kpp0 is not a known key (did you mean 'kp0'?)"]),
]


def _with(extra: str) -> str:
    """BASE with ``extra``: a top-level key, a [controller] key, or tables of its own."""
    if extra.startswith("duration"):
        return BASE.replace("duration = 1.0", extra)
    if extra.startswith(("kp0", "kpp0")):  # a key of [controller], which BASE ends with
        return BASE + extra + "\n"
    if not extra.startswith("["):
        return extra + "\n" + BASE
    return BASE + "\n" + extra + "\n"


@pytest.mark.parametrize(("extra", "parts"), DEGENERATE_AND_OVERSIZE, ids=lambda x: str(x)[:40])
def test_bad_scenario_is_one_line_exit_2(tmp_path, capsys, monkeypatch, extra, parts):
    path = tmp_path / "bad.toml"
    path.write_text(_with(extra))

    def compile_and_run(scenario):
        raise AssertionError("a refused scenario reached the compiler")

    monkeypatch.setattr(cli.simulate, "timed_simulate", compile_and_run)
    code, _, err = _run_main(["simulate", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    _assert_one_line(err, "simulate", *parts)
    assert not (tmp_path / "o").exists()  # nothing written, not even the directory


def test_rules_of_booleans_are_refused(tmp_path, capsys):
    rules = [[[[True] + [False] * 6] * 7] * 7] * 3
    text = BASE.replace('kind = "pid"', 'kind = "fuzzy_pid"') + f"\n[fuzzy]\nrules = {rules}\n"
    path = tmp_path / "rules.toml"
    path.write_text(text.replace("True", "true").replace("False", "false"))
    code, _, err = _run_main(["simulate", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    _assert_one_line(err, "simulate", "fuzzy.rules[0][0][0][0] is a boolean")


@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("x = " + "[" * 5000 + "]" * 5000, ["nest 5000 deep", "at most 32"]),
        ("x = " + "{a = " * 5000 + "1" + "}" * 5000, ["nest 5000 deep", "at most 32"]),
        ("[" + ".".join(["a"] * 5000) + "]", ["nest more than 32 deep"]),
        (".".join(["a"] * 5000) + " = 1", ["nest more than 32 deep"]),
        ("# " + "x" * (2 << 20), ["2 MiB", "at most 1 MiB"]),
        ("name = 'a'\x00", ["not valid TOML"]),
        ("\xff\xfe", ["not UTF-8"]),
    ],
    ids=["arrays", "inline-tables", "headers", "dotted-keys", "oversize", "nul", "not-utf8"],
)
def test_deep_or_oversize_file_is_refused_before_parsing(tmp_path, capsys, text, parts):
    path = tmp_path / "deep.toml"
    path.write_bytes(text.encode("latin-1") if text.startswith("\xff") else text.encode())
    code, _, err = _run_main(["simulate", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    _assert_one_line(err, "simulate", *parts)


def test_non_regular_files_are_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # nobody writes to it: opening it for reading would block forever
    for path, kind in ((fifo, "a named pipe"), ("/dev/zero", "a character device"),
                       (tmp_path, "a directory")):
        start = time.perf_counter()
        code, _, err = _run_main(["simulate", str(path), "--out", str(tmp_path / "o")], capsys)
        assert code == 2 and time.perf_counter() - start < 2.0
        _assert_one_line(err, "simulate", str(path), kind)


def test_calibration_files_are_read_within_the_same_bounds(tmp_path, capsys):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000)
    for path, part in ((fifo, "a named pipe"), ("/dev/zero", "a character device"),
                       (deep, "nest 5000 deep")):
        argv = ["calibrate", str(path), "--out", str(tmp_path / "o")]
        code, _, err = _run_main(argv, capsys)
        assert code == 2
        _assert_one_line(err, "calibrate", str(path), part)


def test_python_entry_points_get_the_same_checks(tmp_path):
    import jaxauv
    from jaxauv.scenario_file import validate

    path = tmp_path / "bad.toml"
    path.write_text(_with("substeps = 1000000"))
    with pytest.raises(ValueError, match=r"substeps is 1000000"):
        jaxauv.load_scenario(path)
    deep: list = []
    for _ in range(5000):
        deep = [deep]
    with pytest.raises(ValueError, match="more than 32 deep"):
        validate({"controller": {"kp0": deep}})
    with pytest.raises(ValueError, match="duration is .* expected a finite number"):
        validate({"duration": 10**400})
    scenario = jaxauv.paper_scenario("tanh", "pid1", duration=1.0)
    for kwargs, match in (
        ({"n": 0}, "n is 0"),
        ({"n": 10**12}, "n is 1000000000000"),
        ({"key": 2**64}, "key is 18446744073709551616"),
        ({"memory_budget_bytes": float("inf")}, "memory_budget_bytes is inf"),
        ({"memory_budget_bytes": 10}, "one realisation needs an estimated"),
        ({"settle_threshold": float("nan")}, "settle_threshold is nan"),
        ({"n": 9_000_000, "trajectories": "state", "downsample": 1}, "GiB of host memory"),
    ):
        call = {"n": 4, "key": 0} | kwargs
        with pytest.raises(ValueError, match=match):
            jaxauv.montecarlo(scenario, call.pop("n"), call.pop("key"), **call)
    # A scenario built in Python, without a file's checks, is bounded all the same.
    endless = jaxauv.paper_scenario("tanh", "pid1", duration=1e12)
    with pytest.raises(ValueError, match="the scenario's duration is 1000000000000.0 s"):
        jaxauv.montecarlo(endless, 4, 0)
    import optimize

    with pytest.raises(ValueError, match="the scenario's duration is 1000000000000.0 s"):
        optimize.tune(endless, "gains", steps=1, batch_size=1, validation_size=1)


def test_an_explicit_chunk_is_capped_at_n():
    per_realisation = lambda: 1 << 20  # noqa: E731
    assert _checked_chunk(10**12, 4, 1, per_realisation, 1 << 30) == 4
    assert _checked_chunk(10**12, 5, 2, per_realisation, 1 << 30) == 6


@pytest.mark.slow
def test_an_overflowing_run_is_reported_as_diverged(tmp_path, capsys):
    """A start at 1e300 m keeps the state finite but overflows the error: diverged, no MSE."""
    path = tmp_path / "far.toml"
    head, rest = BASE.split("\n[controller]", 1)
    path.write_text(head + "\n[initial]\nposition = [1e300, 0, 0]\n\n[controller]" + rest)
    code, out, err = _run_main(["simulate", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err
    assert "Traceback" not in err and "DIVERGED" in out
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["mse"] is None
    assert metrics["first_bad_sample"] == 0


# --------------------------------------------------------------------------------------------
# Input boundary: command-line flags


@pytest.mark.parametrize(
    ("flags", "parts"),
    [
        (["--seed", str(2**64)], ["--seed is 18446744073709551616", "4294967295"]),
        (["--seed", "-1"], ["--seed is -1"]),
        (["--memory-budget", "inf"], ["--memory-budget is inf", "finite"]),
        (["--memory-budget", "nan"], ["--memory-budget is nan"]),
        (["--memory-budget", "0"], ["--memory-budget is 0.0"]),
        (["--n", "0"], ["--n is 0"]),
        (["--n", str(10**12)], ["--n is 1000000000000", "10000000"]),
        (["--chunk-size", "0"], ["--chunk-size is 0"]),
        (["--duration", "1e9"], ["duration is 1000000000.0 s", "expected at most 2 GiB"]),
        (["--duration", "nan"], ["duration is nan"]),
        (["--memory-budget", "0.0001"], ["one realisation needs an estimated"]),
    ],
    ids=lambda x: " ".join(x)[:30] if isinstance(x, list) else None,
)
def test_montecarlo_flags_are_range_checked(tmp_path, capsys, flags, parts):
    path = tmp_path / "s.toml"
    path.write_text(BASE)
    argv = ["montecarlo", str(path), "--out", str(tmp_path / "o"), "--n", "4", "--quiet", *flags]
    code, _, err = _run_main(argv, capsys)
    assert code == 2
    _assert_one_line(err, "montecarlo", *parts)


@pytest.mark.parametrize(
    ("argv", "command", "parts"),
    [
        (["montecarlo", "s.toml", "--out", "o", "--n", "abc"], "montecarlo",
         ["argument --n: invalid int value: 'abc'"]),
        (["simulate", "s.toml"], "simulate", ["required: --out"]),
        (["tune", "s.toml", "--out", "o", "--lr", "fast"], "tune", ["argument --lr"]),
    ],
)
def test_malformed_flags_are_one_line_exit_2(capsys, argv, command, parts):
    code, _, err = _run_main(argv, capsys)
    assert code == 2
    _assert_one_line(err, command, *parts)


def test_montecarlo_model_factor_zero_is_refused(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(BASE + "\n[montecarlo]\nn = 4\n[montecarlo.model_error]\nrange = [0, 0]\n")
    code, _, err = _run_main(["montecarlo", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    _assert_one_line(err, "montecarlo", "montecarlo.model_error.range is [0.0, 0.0]", "lo > 0")


@pytest.mark.parametrize(
    ("flags", "parts"),
    [
        (["--validation-duration", "1e9"], ["--validation-duration is 1000000000.0 s", "GiB"]),
        (["--train-duration", "1e12"], ["--train-duration is", "PiB"]),
        (["--seed", str(2**64)], ["--seed is 18446744073709551616"]),
        (["--lr", "nan"], ["--lr is nan"]),
        (["--cvar", "2"], ["--cvar is 2.0"]),
        (["--penalty", "inf"], ["--penalty is inf"]),
        (["--batch", "0"], ["--batch is 0"]),
        (["--steps", "-1"], ["--steps is -1"]),
        (["--targets", "gains", "--segment", "0"], ["--segment is 0"]),
        (["--validation-size", "9000000"], ["--validation-size is 9000000", "GiB",
                                            "--validation-size <="]),
        (["--batch", "9000000", "--validation-size", "2"], ["--batch is 9000000", "GiB"]),
    ],
    ids=lambda x: " ".join(x)[:30] if isinstance(x, list) else None,
)
def test_tune_flags_are_range_checked(tmp_path, capsys, flags, parts):
    path = tmp_path / "s.toml"
    path.write_text(BASE)
    code, _, err = _run_main(["tune", str(path), "--out", str(tmp_path / "o"), *flags], capsys)
    assert code == 2
    _assert_one_line(err, "tune", *parts)


def test_tune_refuses_a_zero_gain_it_would_tune_on_a_log_scale(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(BASE + "ki0 = [0.0, 0.002, 0.002]\n")
    argv = ["tune", str(path), "--out", str(tmp_path / "o"), "--steps", "0", "--batch", "1",
            "--validation-size", "1"]
    code, _, err = _run_main(argv, capsys)
    assert code == 2
    _assert_one_line(err, "tune", "ki0", "[0.0, 0.002, 0.002]", "> 0", "log scale")


# --------------------------------------------------------------------------------------------
# Outputs: atomic files and one set per run


def _digest(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _assert_consistent(directory: pathlib.Path, in_place: frozenset = frozenset()) -> dict | None:
    """After recovery: the manifest names exactly the files there, with their digests; with no
    manifest, nothing but the files a run writes in place while it runs (``in_place``)."""
    outputs.recover(directory)
    manifest = outputs.read_manifest(directory)
    names = {p.name for p in directory.iterdir() if not p.is_dir()}
    for folder in (p for p in directory.iterdir() if p.is_dir()):  # FOLDER/NAME files
        names |= {f"{folder.name}/{q.name}" for q in folder.iterdir()}
    names.discard(outputs.LOCK)
    assert not [n for n in names if n.rsplit("/")[-1].startswith(".")], names  # no staging,
    # no temporaries
    if manifest is None:
        assert names - in_place <= {"manifest.json"}, names
        return None
    assert names == set(manifest["files"]) | {"manifest.json"}
    for name, entry in manifest["files"].items():
        assert _digest(directory / name) == entry["sha256"], name
    return manifest


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "a.json"
    outputs.write_json(path, {"run": 1})

    def half_then_fail(f):
        f.write(b'{"run": ')
        raise OSError(28, "No space left on device")

    with pytest.raises(outputs.OutputError, match="No space left on device"):
        outputs.write_with(path, half_then_fail)
    assert json.loads(path.read_text()) == {"run": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    # One mode for every output, whatever wrote it.
    outputs.savez(tmp_path / "b.npz", x=np.arange(3))
    modes = {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()}
    assert set(modes.values()) == {outputs.file_mode()}, modes


def test_a_new_set_replaces_the_old_one_as_a_whole(tmp_path):
    with outputs.RunOutputs(tmp_path, "simulate", {"run": 1}) as run:
        run.write_text("a.txt", "1")
        run.write_text("only_in_run_1.txt", "1")
        run.commit()
    with outputs.RunOutputs(tmp_path, "simulate", {"run": 2}) as run:
        run.write_text("a.txt", "2")
        run.commit()
    manifest = _assert_consistent(tmp_path)
    assert manifest["settings"] == {"run": 2} and set(manifest["files"]) == {"a.txt"}
    # Another command's outputs are not replaced.
    with pytest.raises(FileExistsError, match="holds the outputs of `jaxauv simulate`"):
        outputs.RunOutputs(tmp_path, "montecarlo", {})
    # Nor is a directory another run is writing at the moment.
    with outputs.RunOutputs(tmp_path, "simulate", {"run": 3}) as live:
        with pytest.raises(FileExistsError, match="being written by another run"):
            outputs.RunOutputs(tmp_path, "simulate", {"run": 4})
        assert live.staging.is_dir()  # and the live run's staging folder was left alone
        live.abort()
    assert _assert_consistent(tmp_path)["settings"] == {"run": 2}


def test_a_directory_in_the_way_fails_the_commit_before_anything_moves(tmp_path):
    with outputs.RunOutputs(tmp_path, "simulate", {"run": 1}) as run:
        run.write_text("a.txt", "1")
        run.commit()
    (tmp_path / "b.txt").mkdir()
    with outputs.RunOutputs(tmp_path, "simulate", {"run": 2}) as run:
        run.write_text("a.txt", "2")
        run.write_text("b.txt", "2")
        with pytest.raises(outputs.OutputError, match=r"b\.txt: a directory is in the way"):
            run.commit()
    (tmp_path / "b.txt").rmdir()
    assert _assert_consistent(tmp_path)["settings"] == {"run": 1}
    assert (tmp_path / "a.txt").read_text() == "1"


def test_an_aborted_run_leaves_the_earlier_one(tmp_path):
    with outputs.RunOutputs(tmp_path, "simulate", {"run": 1}) as run:
        run.write_text("a.txt", "1")
        run.commit()
    with pytest.raises(RuntimeError), outputs.RunOutputs(tmp_path, "simulate", {}) as run:
        run.write_text("a.txt", "2")
        raise RuntimeError("killed")
    assert _assert_consistent(tmp_path)["settings"] == {"run": 1}
    assert (tmp_path / "a.txt").read_text() == "1"


def test_stale_temporaries_and_a_half_done_commit_are_finished_on_the_next_start(tmp_path):
    with outputs.RunOutputs(tmp_path, "tune", {"run": 1}) as run:
        run.write_text("a.txt", "1")
        run.write_text("b.txt", "1")
        run.commit()
    # A commit killed after a.txt was moved in, before b.txt and the manifest: the new run won
    # (its folder was renamed) and the next start finishes it.
    run = outputs.RunOutputs(tmp_path, "tune", {"run": 2})
    (tmp_path / ".checkpoint.npz.abcd1234.tmp").write_bytes(b"torn")
    (tmp_path / ".staging-dead").mkdir()
    run.write_text("a.txt", "2")
    run.write_text("b.txt", "2")
    outputs.write_json(run.staging / outputs.MANIFEST, {
        "format": outputs.MANIFEST_FORMAT, "run": run.run_id, "command": "tune",
        "settings": {"run": 2}, "files": {
            n: {"bytes": 1, "sha256": hashlib.sha256(b"2").hexdigest()} for n in ("a.txt", "b.txt")
        },
    })
    commit = tmp_path / f".commit-{run.run_id}"
    os.rename(run.staging, commit)
    os.replace(commit / "a.txt", tmp_path / "a.txt")
    acted = outputs.recover(tmp_path)
    assert ".checkpoint.npz.abcd1234.tmp" in acted and ".staging-dead" in acted
    manifest = _assert_consistent(tmp_path)
    assert manifest["settings"] == {"run": 2}
    assert (tmp_path / "b.txt").read_text() == "2"


_WRITER = textwrap.dedent(
    """\
    import importlib.util, itertools, sys
    import numpy as np
    spec = importlib.util.spec_from_file_location("outputs", sys.argv[1])
    outputs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(outputs)
    for i in itertools.count():
        with outputs.RunOutputs(sys.argv[2], "simulate", {"i": i}) as run:
            run.savez("metrics.npz", i=np.full(50_000, i))
            run.write_text("summary.json", '{"i": %d}' % i)
            if i % 2:
                run.write_bytes("odd.png", bytes(20_000))
            run.commit()
        print(i, flush=True)
    """
)


@SUBPROCESS
def test_kill_9_at_random_moments_of_writes_never_tears_or_mixes(tmp_path):
    """SIGKILL a process that commits one run after another, at random moments: after each
    kill, the directory (recovered) holds one complete run, the one its manifest names."""
    script = tmp_path / "writer.py"
    script.write_text(_WRITER)
    out = tmp_path / "out"
    rng = random.Random(20)
    seen = set()
    for _ in range(8):
        proc = subprocess.Popen(
            [sys.executable, str(script), str(REPO_ROOT / "jaxauv" / "outputs.py"), str(out)],
            stdout=subprocess.PIPE, text=True,
        )
        proc.stdout.readline()  # one run committed: from here on a kill can hit any moment
        time.sleep(rng.uniform(0.0, 0.15))
        proc.kill()
        proc.wait()
        manifest = _assert_consistent(out)
        i = manifest["settings"]["i"]
        with np.load(out / "metrics.npz") as f:
            assert np.all(f["i"] == i)  # the data are the manifest's run, not another's
        assert json.loads((out / "summary.json").read_text()) == {"i": i}
        assert (out / "odd.png").exists() == bool(i % 2)
        seen.add(i % 2)
    assert seen == {0, 1}  # the kills landed in both kinds of run


def _plant_earlier_run(directory: pathlib.Path, command: str) -> dict:
    with outputs.RunOutputs(directory, command, {"earlier": True}) as run:
        run.write_text("metrics.json", '{"earlier": true}\n')
        run.savez("trajectory.npz", x=np.arange(1000.0))
        return run.commit()


def _cli_env(extra: dict | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), JAX_PLATFORMS="cpu")
    return env | (extra or {})


def _jaxauv(argv: list[str], file_size_limit: int | None = None) -> list[str]:
    """A command line that runs ``jaxauv *argv`` in a fresh Python, with SIGINT's default
    action (a shell that starts a job in the background leaves it ignored) and, optionally,
    writes past ``file_size_limit`` bytes failing (EFBIG) as they would on a full disk. Both
    are set in the child itself: this threaded process is never forked."""
    code = "import resource, runpy, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    if file_size_limit is not None:
        code += (
            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN); resource.setrlimit("
            f"resource.RLIMIT_FSIZE, ({file_size_limit}, {file_size_limit})); "
        )
    code += f"sys.argv = ['jaxauv', *{argv!r}]; runpy.run_module('jaxauv_cli', run_name='__main__')"
    return [sys.executable, "-c", code]


@SUBPROCESS
def test_a_write_that_fails_midway_keeps_the_earlier_run(tmp_path):
    """simulate whose figures cannot be written (RLIMIT_FSIZE: a write past 20 kB fails, as on
    a full disk): one line, exit 1, the earlier run's files untouched, nothing left over."""
    scenario = tmp_path / "s.toml"
    scenario.write_text(BASE)
    out = tmp_path / "out"
    earlier = _plant_earlier_run(out, "simulate")
    argv = _jaxauv(["simulate", str(scenario), "--out", str(out)], file_size_limit=20_000)
    proc = subprocess.run(argv, capture_output=True, text=True, env=_cli_env(), timeout=300)
    assert proc.returncode == 1, proc.stderr
    _assert_one_line(proc.stderr, "simulate", "File too large", "keeps the outputs")
    assert _assert_consistent(out)["run"] == earlier["run"]


@contextlib.contextmanager
def _small_filesystem(path: pathlib.Path, size: str):
    path.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({mounted.stderr.strip() or 'not root'})")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=False)


@SUBPROCESS
def test_a_full_disk_keeps_the_earlier_run(tmp_path):
    """A real full filesystem (a 512 kB tmpfs; needs root, as in CI): ENOSPC in one line."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    scenario = tmp_path / "s.toml"
    scenario.write_text(BASE)
    with _small_filesystem(tmp_path / "disk", "512k") as disk:
        out = disk / "out"
        earlier = _plant_earlier_run(out, "simulate")
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        (disk / "filler").write_bytes(bytes(max(0, free - 40_000)))
        proc = subprocess.run(_jaxauv(["simulate", str(scenario), "--out", str(out)]),
                              capture_output=True, text=True, env=_cli_env(), timeout=300)
        assert proc.returncode == 1, proc.stderr
        _assert_one_line(proc.stderr, "simulate", "No space left on device", "keeps the outputs")
        assert _assert_consistent(out)["run"] == earlier["run"]


# --------------------------------------------------------------------------------------------
# Signals


def _interrupt(argv, sig, delay: float, env=None) -> tuple[int, str, float]:
    proc = subprocess.Popen(_jaxauv(argv), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_cli_env(env))
    time.sleep(delay)
    sent = time.perf_counter()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"{argv[0]} hung after {sig!r}") from None
    return proc.returncode, err, time.perf_counter() - sent


@SUBPROCESS
def test_sigint_and_sigterm_end_tune_promptly_with_its_checkpoint_named(tmp_path):
    """At a random moment (import, compile, the first steps): 130 / 143 within seconds, no
    traceback or segfault, and a checkpoint, if one was written, that resumes."""
    from optimize.checkpoint import read_meta

    scenario = tmp_path / "s.toml"
    scenario.write_text(BASE)
    rng = random.Random(4)
    for sig, status in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        out = tmp_path / f"out-{status}"
        # Far more steps than fit in the 3-9 s before the signal, whatever the machine.
        argv = ["tune", str(scenario), "--out", str(out), "--steps", "100000", "--batch", "2",
                "--validation-size", "2", "--validate-every", "1", "--no-plots"]
        code, err, took = _interrupt(argv, sig, rng.uniform(3.0, 9.0))
        assert "Traceback" not in err and "Segmentation" not in err, err
        assert code in (status, -sig), err  # -sig: the signal came during Python's start-up
        assert took < EXIT_WITHIN_S, took
        if code == status and (out / "checkpoint.npz").exists():
            assert "kept; resume with: jaxauv tune" in err and "--resume" in err
            assert read_meta(out / "checkpoint.npz")["state"]["step"] >= 0


@SUBPROCESS
def test_sigint_ends_montecarlo_promptly_and_keeps_the_earlier_run(tmp_path):
    scenario = tmp_path / "s.toml"
    # 4096 runs of 8000 samples: far more work than the 3-8 s before the signal on any machine
    # (33M realisation-steps), so the signal always finds the study running.
    scenario.write_text(BASE.replace("duration = 1.0", "duration = 400.0"))
    out = tmp_path / "out"
    earlier = _plant_earlier_run(out, "montecarlo")
    argv = ["montecarlo", str(scenario), "--out", str(out), "--n", "4096", "--quiet"]
    code, err, took = _interrupt(argv, signal.SIGINT, random.Random(5).uniform(3.0, 8.0))
    assert code in (130, -signal.SIGINT), err
    assert "Traceback" not in err and took < EXIT_WITHIN_S
    assert _assert_consistent(out)["run"] == earlier["run"]


# --------------------------------------------------------------------------------------------
# Checkpoints


def _checkpoint(path: pathlib.Path) -> None:
    from optimize import checkpoint as ckpt

    state = {"step": 2, "best_step": 2, "best_validation": 1.0, "log": [{}] * 3, "elapsed": 1.0}
    ckpt.save(path, {"trainable": {"kp0": np.ones(3)}},
              {"fingerprint": {"key": [0, 7]}, "state": state})


def _corrupt(kind: str, path: pathlib.Path) -> None:
    data = bytearray(path.read_bytes())
    if kind == "truncated":
        path.write_bytes(bytes(data[: len(data) // 2]))
    elif kind == "bit-flipped":
        # A byte inside the arrays' data (not the zip's directory): only the CRC can tell.
        i = data.index(b"\x00\x00\x00\x00\x00\x00\xf0?")  # the first 1.0 of kp0
        data[i + 7] ^= 0x10
        path.write_bytes(bytes(data))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "foreign":
        np.savez(path, weights=np.zeros(3))
    elif kind == "npy":
        with open(path, "wb") as f:
            np.save(f, np.zeros(3))
    elif kind == "noise":
        path.write_bytes(random.Random(0).randbytes(4096))
    elif kind == "nan":
        from optimize import checkpoint as ckpt

        trees, meta = ckpt.load(path, {"trainable": {"kp0": np.ones(3)}})
        ckpt.save(path, {"trainable": {"kp0": np.array([1.0, np.nan, 1.0])}}, meta)


@pytest.mark.parametrize(
    ("kind", "expected"),
    [
        ("truncated", "not a checkpoint"),
        ("bit-flipped", "damaged"),
        ("empty", "is empty"),
        ("foreign", "without the 'jaxauv-tune-checkpoint/1' mark"),
        ("npy", "single .npy array"),
        ("noise", "not a checkpoint"),
        ("nan", "non-finite values"),
    ],
)
def test_a_corrupt_checkpoint_is_refused_naming_the_file(tmp_path, kind, expected):
    from optimize import checkpoint as ckpt

    path = tmp_path / "checkpoint.npz"
    _checkpoint(path)
    _corrupt(kind, path)
    with pytest.raises(ckpt.CheckpointError) as info:
        ckpt.load(path, {"trainable": {"kp0": np.ones(3)}}, finite=("trainable",))
    message = str(info.value)
    assert message.startswith(str(path)) and expected in message, message
    assert "\n" not in message


# --------------------------------------------------------------------------------------------
# jaxauv calibrate: one committed set, resume that checks the files, signals

CALIBRATION = textwrap.dedent(
    """\
    [[run]]
    scenario = "a.toml"
    mse = 30.0

    [parameters.kp0]
    bounds = [0.1, 5.0]

    [montecarlo]
    size = 2

    [global]
    candidates = 2
    batch = 2
    keep = 1

    [gradient]
    steps = 2
    checkpoint_every = 1

    [quick]
    duration = 1.0
    size = 2
    candidates = 2
    keep = 1
    steps = 1
    """
)


def _calibration(tmp_path, text: str = CALIBRATION) -> pathlib.Path:
    (tmp_path / "a.toml").write_text(BASE)
    path = tmp_path / "cal.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_calibrate_writes_one_set_and_resume_refuses_an_edited_scenario(tmp_path, capsys):
    """calibrated.json, scenarios/a.toml, the checkpoint and the log are named in one manifest;
    a resume after the run's scenario file changed is refused naming that file's run."""
    path = _calibration(tmp_path)
    out = tmp_path / "out"
    code, _, err = _run_main(["calibrate", str(path), "--out", str(out), "--quick"], capsys)
    assert code == 0, err
    manifest = _assert_consistent(out)
    assert manifest["command"] == "calibrate"
    assert {"calibrated.json", "candidates.json", "scenarios/a.toml", "checkpoint.npz",
            "log.csv", "fit.png", "loss.png"} <= set(manifest["files"])
    (tmp_path / "a.toml").write_text(BASE.replace("name = \"fault\"", "name = \"edited\""))
    code, _, err = _run_main(["calibrate", str(path), "--out", str(out), "--quick", "--resume"],
                             capsys)
    assert code == 2
    _assert_one_line(err, "calibrate", str(out / "checkpoint.npz"),
                     "different calibration", "a.scenario_digest differs")
    assert _assert_consistent(out)["run"] == manifest["run"]  # the earlier set stands


@pytest.mark.parametrize(("kind", "expected"), [("truncated", "not a checkpoint"),
                                                ("nan", "non-finite values"),
                                                ("state", "state.step is 99")])
def test_calibrate_refuses_a_corrupt_checkpoint_naming_it(tmp_path, capsys, kind, expected):
    from optimize import checkpoint as ckpt

    path = _calibration(tmp_path)
    out = tmp_path / "out"
    assert _run_main(["calibrate", str(path), "--out", str(out), "--quick", "--no-plots"],
                     capsys)[0] == 0
    checkpoint = out / "checkpoint.npz"
    if kind == "truncated":
        checkpoint.write_bytes(checkpoint.read_bytes()[:100])
    else:
        import optax

        d = 3  # kp0's three entries
        template = {"z": np.zeros(d), "best_z": np.zeros(d),
                    "opt_state": optax.adam(0.05).init(np.zeros(d))}
        trees, meta = ckpt.load(checkpoint, template)
        if kind == "nan":
            trees["z"] = np.array([0.0, np.nan, 0.0])
        else:
            meta["state"]["step"] = 99
        ckpt.save(checkpoint, trees, meta)
    code, _, err = _run_main(["calibrate", str(path), "--out", str(out), "--quick", "--resume"],
                             capsys)
    assert code == 2
    _assert_one_line(err, "calibrate", str(checkpoint), expected)


@SUBPROCESS
def test_sigint_and_sigterm_end_calibrate_promptly_with_its_checkpoint_named(tmp_path):
    """At a random moment: 130 / 143 within seconds, no traceback, and the checkpoint (if one
    was written) named with the command that resumes it."""
    long = CALIBRATION.replace("candidates = 2\nbatch = 2", "candidates = 100000\nbatch = 4")
    path = _calibration(tmp_path, long.replace("duration = 1.0", "duration = 50.0"))
    (tmp_path / "a.toml").write_text(BASE.replace("duration = 1.0", "duration = 50.0"))
    rng = random.Random(6)
    for sig, status in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        out = tmp_path / f"out-{status}"
        argv = ["calibrate", str(path), "--out", str(out), "--no-plots"]
        code, err, took = _interrupt(argv, sig, rng.uniform(3.0, 9.0))
        assert "Traceback" not in err and "Segmentation" not in err, err
        assert code in (status, -sig), err
        assert took < EXIT_WITHIN_S, took
        if code == status and (out / "checkpoint.npz").exists():
            assert "kept; resume with: jaxauv calibrate" in err and "--resume" in err, err
        # No set committed by an interrupted run; its checkpoint and log, written in place
        # while it runs, may be there. A signal that comes before the command has made its
        # output directory (start-up takes longer on a loaded machine) leaves none at all.
        if out.exists():
            assert _assert_consistent(out, frozenset({"checkpoint.npz", "log.csv"})) is None


def test_a_set_may_hold_files_in_one_folder(tmp_path):
    """FOLDER/NAME files are committed with the set, and dropped with it (the folder too)."""
    with outputs.RunOutputs(tmp_path, "calibrate", {"run": 1}) as run:
        run.write_text("scenarios/a.toml", "a = 1\n")
        run.write_text("scenarios/b.toml", "b = 1\n")
        run.write_text("calibrated.json", "{}\n")
        run.commit()
    assert set(_assert_consistent(tmp_path)["files"]) == {
        "scenarios/a.toml", "scenarios/b.toml", "calibrated.json"}
    with outputs.RunOutputs(tmp_path, "calibrate", {"run": 2}) as run:
        run.write_text("scenarios/a.toml", "a = 2\n")
        run.commit()
    assert set(_assert_consistent(tmp_path)["files"]) == {"scenarios/a.toml"}
    assert (tmp_path / "scenarios" / "a.toml").read_text() == "a = 2\n"
    with outputs.RunOutputs(tmp_path, "calibrate", {"run": 3}) as run:
        run.write_text("c.json", "{}\n")
        run.commit()
    assert not (tmp_path / "scenarios").exists()
    with outputs.RunOutputs(tmp_path, "calibrate", {"run": 4}) as run:
        for bad in ("a/b/c", "../a", ".hidden", "a/..", "", outputs.MANIFEST):
            with pytest.raises(ValueError, match="not a file name of a run"):
                run.path(bad)


def test_a_python_built_scenario_is_bounded_where_the_loop_is_traced():
    """A ``Scenario`` built in Python (no file, so no reader's checks) with a 1e12-sample
    horizon, a million substeps or a huge fuzzy resolution, and a batch whose recorded
    trajectories would take 29 GiB: a ValueError naming the field and the bound, at once,
    from every entry point, before anything is allocated."""
    import dataclasses

    import jaxauv

    s = jaxauv.paper_scenario("ellipse", "fuzzy", duration=1.0)
    system = dataclasses.replace(s.controller.system, resolution=10**8)
    bad = [
        (dataclasses.replace(s, n_samples=10**12), "Scenario.n_samples is 1000000000000"),
        (dataclasses.replace(s, substeps=10**6), "Scenario.substeps is 1000000"),
        (dataclasses.replace(s, controller=dataclasses.replace(s.controller, system=system)),
         "Scenario.controller.system.resolution is 100000000"),
    ]
    entries = (jaxauv.simulate, jaxauv.summarize,
               lambda x: jaxauv.simulate_batch(jaxauv.stack_scenarios([x, x])),
               lambda x: jaxauv.simulate_batch(jaxauv.stack_scenarios([x, x]), record=False))
    for scenario, expected in bad:
        for entry in entries:
            started = time.perf_counter()
            with pytest.raises(ValueError, match=re.escape(expected)):
                entry(scenario)
            assert time.perf_counter() - started < 5.0  # refused, not compiled or run
    long = jaxauv.stack_scenarios([dataclasses.replace(s, n_samples=9_000_000)] * 16)
    with pytest.raises(ValueError, match=r"recording 16 runs of 9000000 samples would take "
                                         r"29 GiB; expected at most 16 GiB"):
        jaxauv.simulate_batch(long)
