"""The tuners' time budget and best-so-far history: a budget stops a run at the first step past
it (validated there), the history is monotone in time and in the best loss, and a resumed
budgeted run continues its clock from the checkpoint.

The budget is one microsecond, which any step (a batch simulated, seconds of model time)
exceeds, so where a run stops never depends on the machine's speed. Runs are a few steps on
the scenario, targets and sizes of ``test_optimize`` and ``test_derivative_free`` (2
realisations of 10 s), so that their compiled programs serve these tests too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_optimize import ALL_TARGETS, B, _config

import jaxauv_cli as cli
import optimize
from jaxauv.scenario import build_scenario
from jaxauv.scenario_file import dump_config

TINY = 1e-6  # seconds: less than any step takes


@pytest.fixture(scope="module")
def base():
    return build_scenario(_config())


def _run(base, method, steps=5, **kwargs):
    common = dict(key=7, batch_size=B, validation_size=B, validation_every=2) | kwargs
    if method == "gradient":
        return optimize.tune(base, ALL_TARGETS, steps=steps, **common)
    return optimize.tune_derivative_free(base, "gains", method=method, generations=steps,
                                         population=4, **common)


def _validated_steps(result):
    return [r["step"] for r in result.log if r.get("val_loss") is not None]


def _check_stopped_at_step_1(result):
    # Step 1 ends past the budget: no step 2, and step 1 (not due by validation_every) is
    # validated, so the best is current.
    assert [r["step"] for r in result.log] == [0, 1]
    assert _validated_steps(result) == [0, 1]
    assert [e["step"] for e in result.history] == [0, 1]
    assert result.history[0]["elapsed_s"] == 0.0
    assert result.history[1]["elapsed_s"] == pytest.approx(result.log[1]["step_s"], rel=1e-12)
    assert result.history[1]["elapsed_s"] >= TINY
    last = result.history[-1]
    assert (last["best_step"], last["best_validation"]) == (result.best_step,
                                                            result.best_validation)
    for n in result.best_raw:
        np.testing.assert_array_equal(last["best_raw"][n], result.best_raw[n])


@pytest.mark.parametrize("method", ["gradient", "random"])
def test_a_budget_stops_the_run_at_the_first_step_past_it_and_validates_there(base, method):
    _check_stopped_at_step_1(_run(base, method, steps=50, time_budget=TINY))


def test_the_history_is_monotone_in_time_and_in_the_best_loss(base):
    result = _run(base, "random", steps=6)
    history = result.history
    assert [e["step"] for e in history] == _validated_steps(result) == [0, 2, 4, 6]
    times = [e["elapsed_s"] for e in history]
    assert all(b > a for a, b in zip(times, times[1:], strict=False)), times
    # The clock is the generations' time: the sum of the log's step times up to each entry.
    steps_s = {r["step"]: r.get("step_s") or 0.0 for r in result.log}
    for e in history:
        assert e["elapsed_s"] == pytest.approx(sum(steps_s[s] for s in range(e["step"] + 1)),
                                               rel=1e-9)
    best = [e["best_validation"] for e in history]
    assert best == [min(e["val_loss"] for e in history[:i + 1]) for i in range(len(history))]
    # Random search moves its point every generation, so the losses are not all equal: a best
    # that never changed would not test the running minimum.
    assert len({e["val_loss"] for e in history}) > 1
    for e in history:  # each entry's parameters are those of its best step's validation
        assert e["best_validation"] == {h["step"]: h["val_loss"] for h in history}[e["best_step"]]


@pytest.mark.parametrize("method", ["csa", "cmaes"])
def test_a_resumed_budgeted_run_continues_its_clock(base, method, tmp_path):
    # The gradient's resume shares the clock's code (TuningClock); test_optimize resumes it.
    if method == "cmaes":
        pytest.importorskip("evosax")
    out = tmp_path / "run"
    first = _run(base, method, out=out, time_budget=TINY)
    _check_stopped_at_step_1(first)
    # The same budget, resumed: the clock is already past it, so nothing more runs.
    again = _run(base, method, out=out, resume=True, time_budget=TINY)
    assert [r["step"] for r in again.log] == [0, 1]
    assert [e["elapsed_s"] for e in again.history] == [e["elapsed_s"] for e in first.history]
    # No budget: the run continues to its steps, its clock from where the checkpoint left it.
    rest = _run(base, method, out=out, resume=True)
    assert rest.log[-1]["step"] == 5
    assert [e["step"] for e in rest.history] == [0, 1, 2, 4, 5]
    strip = lambda h: [{k: v for k, v in e.items() if k != "best_raw"} for e in h]  # noqa: E731
    assert strip(rest.history[:2]) == strip(first.history)  # restored from the checkpoint
    for n in first.best_raw:
        np.testing.assert_array_equal(rest.history[1]["best_raw"][n],
                                      first.history[1]["best_raw"][n])
    times = [e["elapsed_s"] for e in rest.history]
    assert all(b > a for a, b in zip(times, times[1:], strict=False)), times
    # The extra validation at the budget's stop changed nothing of the training: the steps'
    # losses are those of an uninterrupted run, to the bit.
    whole = _run(base, method)
    assert [r.get("train_loss") for r in rest.log] == [r.get("train_loss") for r in whole.log]


@pytest.mark.parametrize("budget", [0, -1.0, math.nan, math.inf, True, "10"])
def test_a_bad_budget_is_refused(base, budget):
    with pytest.raises(ValueError, match=r"time_budget is .*; expected seconds of tuning > 0"):
        _run(base, "csa", time_budget=budget)
    with pytest.raises(ValueError, match=r"time_budget is "):  # before anything compiles
        _run(base, "gradient", time_budget=budget)


class Called(Exception):
    """Raised by a stand-in tuner: the command line got as far as calling it."""


def test_cli_time_budget_reaches_the_tuner_and_a_bad_one_is_refused(tmp_path, capsys,
                                                                     monkeypatch):
    scenario_file = tmp_path / "scenario.toml"
    scenario_file.write_text(dump_config(_config()))
    args = ["tune", str(scenario_file), "--method", "csa", "--steps", "5", "--seed", "7"]
    assert cli.main([*args, "--out", str(tmp_path / "bad"), "--time-budget", "-1"]) == 2
    assert "--time-budget is -1.0; expected a number > 0" in capsys.readouterr().err
    seen = {}

    def tuner(*args, **kwargs):
        seen.update(kwargs)
        raise Called

    monkeypatch.setattr(optimize, "tune_derivative_free", tuner)
    with pytest.raises(Called):
        cli.main([*args, "--out", str(tmp_path / "run"), "--time-budget", "2.5"])
    assert seen["time_budget"] == 2.5
