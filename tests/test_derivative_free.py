"""Derivative-free tuning: every method on the tuner's objective, realisations and validation,
its outputs through ``jaxauv tune --method``, bit-for-bit resume, and the refused flags.

Runs are a few generations of 4 candidates on 2 realisations of 10 s, on the scenario of
``test_optimize`` (the compiled validation and population programs are shared); the evosax
methods are skipped where evosax is not installed.
"""

from __future__ import annotations

import importlib.metadata
import json
import sys

import numpy as np
import pytest
from test_optimize import B, _config

import jaxauv_cli as cli
import optimize
from jaxauv.scenario import build_scenario
from jaxauv.scenario_file import dump_config, load_scenario

P = 4  # candidates per generation
EVOSAX = ("cmaes", "sep_cmaes", "snes", "openes")


def _needs(method):
    if method in EVOSAX:
        pytest.importorskip("evosax")


@pytest.fixture(scope="module")
def base():
    return build_scenario(_config())


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "scenario.toml"
    path.write_text(dump_config(_config()))
    return path


@pytest.fixture(scope="module")
def gradient_start(base):
    """The gradient tuner's validation loss of the input (key 7)."""
    return optimize.tune(base, "gains", key=7, steps=0, batch_size=B,
                         validation_size=B).log[0]["val_loss"]


class Interrupted(Exception):
    """Stands in for a kill: raised from the callback after a row is logged."""


def _search(base, method, out=None, generations=5, stop_at=None, resume=False, **changes):
    def callback(row):
        if row["step"] == stop_at:
            raise Interrupted

    kwargs = dict(method=method, generations=generations, population=P, batch_size=B,
                  validation_size=B, validation_every=2, out=out, resume=resume,
                  callback=callback) | changes
    return optimize.tune_derivative_free(base, "gains", key=7, **kwargs)


@pytest.mark.slow
@pytest.mark.parametrize("method", optimize.METHODS)
def test_every_method_spends_its_budget_on_the_tuners_realisations(base, gradient_start,
                                                                   method):
    _needs(method)
    result = _search(base, method, generations=3)
    assert [r["realisation_runs"] for r in result.log] == [0, 8, 16, 24]
    assert result.method == method
    # Same key: the same validation realisations as the gradient tuner, so the input's
    # validation loss is the gradient run's to the bit.
    assert result.log[0]["val_loss"] == gradient_start
    assert [r["step"] for r in result.log if r.get("val_loss") is not None] == [0, 2, 3]
    # The method moved: the validated point differs from the input after three generations.
    moved = result.values("final")["kp0"]
    assert not np.array_equal(moved, result.values("initial")["kp0"]), method
    # The best validation is the minimum of the validated rows, and its values are kept.
    losses = {r["step"]: r["val_loss"] for r in result.log if r.get("val_loss") is not None}
    assert result.best_validation == min(losses.values())
    assert losses[result.best_step] == result.best_validation


def test_the_csa_method_is_the_evolution_strategy(base):
    """``evolution_strategy`` (its budget in runs) is the ``csa`` method, to the bit."""
    es = optimize.evolution_strategy(base, "gains", key=7, budget=4 * P * B, population=P,
                                     realisations=B, validation_size=B, validation_every=2)
    csa = _search(base, "csa", generations=4)
    keys = ("step", "train_loss", "val_loss", "sigma")
    assert [[r.get(k) for k in keys] for r in es.log] == [[r.get(k) for k in keys]
                                                           for r in csa.log]


@pytest.mark.parametrize("method", ["csa", "cmaes", "random"])
def test_resume_gives_the_generations_of_an_uninterrupted_run(base, method, tmp_path):
    _needs(method)
    whole = _search(base, method, tmp_path / "whole")
    with pytest.raises(Interrupted):
        _search(base, method, tmp_path / "cut", stop_at=3)
    # The last checkpoint is at generation 2: the kill lost one, at most validation_every.
    _, meta = optimize.checkpoint.load(tmp_path / "cut" / "checkpoint.npz", {})
    assert meta["state"]["step"] == 2
    if method == "cmaes":  # another evosax may draw other candidates: its version is checked
        version = importlib.metadata.version("evosax")
        assert meta["fingerprint"]["method_settings"] == {"evosax": version}
    resumed = _search(base, method, tmp_path / "cut", resume=True)
    keys = ("step", "train_loss", "train_failures", "sigma", "population_loss", "val_loss",
            "val_mse", "realisation_runs")
    strip = lambda log: [{k: r.get(k) for k in keys} for r in log]  # noqa: E731
    assert strip(resumed.log) == strip(whole.log)  # bit for bit
    for n in whole.final_raw:
        np.testing.assert_array_equal(resumed.final_raw[n], whole.final_raw[n])
        np.testing.assert_array_equal(resumed.best_raw[n], whole.best_raw[n])
    # The losses moved, so a resume that replayed nothing would be noticed.
    assert len({r["train_loss"] for r in whole.log[1:]}) == 5
    rows = (tmp_path / "cut" / "log.csv").read_text().splitlines()
    assert rows[0].endswith(",sigma,population_loss") and len(rows) == 7


@pytest.fixture(scope="module")
def finished(base, tmp_path_factory):
    out = tmp_path_factory.mktemp("finished")
    _search(base, "csa", out, generations=2)
    return out


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"population": P + 2}, f"population: checkpoint {P}, now {P + 2}"),
        ({"sigma": 0.2}, "sigma: checkpoint 0.1, now 0.2"),
        ({"method": "random"}, "method: checkpoint 'csa', now 'random'"),
        ({"batch_size": B + 1}, f"batch_size: checkpoint {B}, now {B + 1}"),
    ],
    ids=["population", "sigma", "method", "batch"],
)
def test_resume_refuses_another_method_or_setting(base, finished, changes, expected):
    with pytest.raises(optimize.checkpoint.CheckpointError) as info:
        _search(base, changes.pop("method", "csa"), finished, generations=2, resume=True,
                **changes)
    assert expected in str(info.value), str(info.value)


def test_a_gradient_resume_of_a_search_checkpoint_is_refused(base, finished):
    with pytest.raises(optimize.checkpoint.CheckpointError,
                       match="method: checkpoint 'csa', now 'gradient'"):
        optimize.tune(base, "gains", key=7, steps=2, batch_size=B, validation_size=B,
                      validation_every=2, out=finished, resume=True)


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"method": "nelder_mead"}, "method is 'nelder_mead'; expected one of csa, random"),
        ({"population": 1}, "population is 1; expected an integer in 2 ..."),
        ({"method": "openes", "population": 5}, "population is 5; expected an even number"),
        ({"sigma": 0.0}, "sigma is 0.0; expected a step size > 0"),
        ({"generations": -1}, "generations is -1; expected an integer in 0 ..."),
    ],
)
def test_bad_search_settings_are_refused(base, changes, expected):
    with pytest.raises(ValueError) as info:
        _search(base, changes.pop("method", "csa"), **changes)
    assert expected in str(info.value), str(info.value)


# --------------------------------------------------------------------------------------------
# jaxauv tune --method


def _args(scenario_file, out, method, *extra):
    return ["tune", str(scenario_file), "--method", method, "--steps", "2", "--batch", str(B),
            "--validation-size", str(B), "--validate-every", "1", "--seed", "7",
            "--out", str(out), *extra]


@pytest.mark.slow
@pytest.mark.parametrize("method", optimize.METHODS)
def test_cli_tune_method_writes_the_tuners_outputs(scenario_file, tmp_path, capsys, method):
    _needs(method)
    out = tmp_path / "run"
    assert cli.main(_args(scenario_file, out, method, "--population", str(P))) == 0
    files = {"tuned.toml", "log.csv", "checkpoint.npz", "summary.json", "loss.png",
             "membership.png", "surfaces.png", "mc_histogram.png"}
    for name in files:
        assert (out / name).stat().st_size > 0, name
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["files"]) == files and manifest["settings"]["method"] == method
    header, *rows = (out / "log.csv").read_text().splitlines()
    assert header.split(",") == list(optimize.derivative_free.DF_LOG_FIELDS) and len(rows) == 3
    assert rows[-1].split(",")[header.split(",").index("realisation_runs")] == str(2 * P * B)
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["method"], summary["population"], summary["sigma"]) == (method, P, 0.1)
    assert summary["realisation_runs"] == 2 * P * B
    tuned = load_scenario(out / "tuned.toml")  # loadable by jaxauv simulate
    assert tuned.controller.gains.kp.shape == (3,)
    err = capsys.readouterr().err
    assert f"tune: {method} generation compiled in " in err


def test_cli_resume_of_a_search_continues_and_refuses_a_changed_sigma(scenario_file, tmp_path,
                                                                       capsys):
    out = tmp_path / "run"
    args = _args(scenario_file, out, "csa", "--population", str(P), "--no-plots")
    assert cli.main(args) == 0
    capsys.readouterr()
    more = [*args[:5], "3", *args[6:], "--resume"]
    assert cli.main([*more, "--sigma", "0.3"]) == 2
    assert "sigma: checkpoint 0.1, now 0.3" in capsys.readouterr().err
    assert cli.main(more) == 0
    assert "tune: resuming from generation 2 of " in capsys.readouterr().err
    assert len((out / "log.csv").read_text().splitlines()) == 1 + 4


@pytest.mark.parametrize(
    ("method", "extra", "expected"),
    [
        ("gradient", ["--population", "8"],
         "--population does not apply to --method gradient; it takes --lr, --segment"),
        ("gradient", ["--sigma", "0.2"], "--sigma does not apply to --method gradient"),
        ("csa", ["--lr", "0.1"],
         "--lr does not apply to --method csa; it takes --population and --sigma"),
        ("random", ["--segment", "50"], "--segment does not apply to --method random"),
        ("csa", ["--no-checkpoint"], "--no-checkpoint does not apply to --method csa"),
        ("csa", ["--population", "1"], "--population is 1; expected an integer in 2 ..."),
        ("csa", ["--sigma", "-1"], "--sigma is -1.0; expected a number > 0"),
        ("openes", ["--population", "5"], "--population is 5; expected an even number"),
    ],
)
def test_cli_refuses_the_flags_of_the_other_kind_of_method(scenario_file, tmp_path, capsys,
                                                           method, extra, expected):
    if method == "openes":
        pytest.importorskip("evosax")
    assert cli.main(_args(scenario_file, tmp_path / "run", method, *extra)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
    assert not (tmp_path / "run" / "checkpoint.npz").exists()


def test_cli_says_how_to_install_evosax_when_it_is_missing(scenario_file, tmp_path, capsys,
                                                          monkeypatch):
    monkeypatch.setitem(sys.modules, "evosax", None)  # import evosax raises ImportError
    assert cli.main(_args(scenario_file, tmp_path / "run", "cmaes")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install "jaxauv[baselines]"' in err[0], err
    with pytest.raises(ImportError, match="jaxauv\\[baselines\\]"):
        optimize.tune_derivative_free(build_scenario(_config()), "gains", method="cmaes",
                                      generations=1, population=P, batch_size=B)
