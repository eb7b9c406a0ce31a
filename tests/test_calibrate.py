"""Calibration (optimize.calibrate): the loss gradient for tied parameters against central
differences, bit-exact resume, refused calibration files, ``jaxauv calibrate --quick``."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxauv import summarize as jaxauv_summary
from jaxauv.scenario import paper_config
from jaxauv.scenario_file import load_scenario, save_scenario
from jaxauv_cli import main
from optimize import calibrate as cal
from optimize.calibration_file import check_calibration, load_calibration, read_calibration

DURATION = 5.0  # s: 100 samples, enough for the gains to matter


def _scenarios(tmp_path, runs=(("tanh", "pid1"), ("tanh", "pid2"))):
    for example, controller in runs:
        config = paper_config(example, controller) | {"duration": DURATION}
        save_scenario(config, tmp_path / f"{example}_{controller}.toml")


def _write(tmp_path, text: str, name: str = "cal.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


BASE = """
[[run]]
scenario = "tanh_pid1.toml"
mse = 30.0
mae = 5.0

[[run]]
scenario = "tanh_pid2.toml"
mse = 28.0
converges = true

[parameters.kp0]
bounds = [0.1, 5.0]

[parameters.kd0]
bounds = [0.05, 5.0]

[montecarlo]
size = 3
seed = 5

[global]
candidates = 4
batch = 3
keep = 1

[gradient]
steps = 3
learning_rate = 0.1
checkpoint_every = 1

[quick]
duration = 3.0
size = 2
candidates = 2
keep = 1
steps = 1
"""


@pytest.fixture()
def problem(tmp_path):
    _scenarios(tmp_path)
    return cal.make_problem(load_calibration(_write(tmp_path, BASE)))


@pytest.mark.slow
def test_loss_gradient_matches_central_differences(problem):
    """kp0 and kd0 are tied across two scenarios (PID 1 and PID 2): the gradient of the total
    loss (fit, failure and CVaR terms, nominal and Monte Carlo members) with respect to the
    logit coordinates equals central differences of the loss to 1e-5 relative."""
    rng = np.random.default_rng(0)
    z = cal._logit(problem.layout.unit({}) + rng.uniform(-0.05, 0.05, problem.layout.size))
    terms, grad, dropped = cal.loss_and_grad(problem, z, 0)
    assert dropped == 0 and terms["failure"] == 0.0

    def total(zz):
        unit = np.asarray(jax.nn.sigmoid(jnp.asarray(zz)))[None]
        return cal.candidate_losses(problem, cal.evaluate(problem, unit, 0), 1)[0]["total"]

    assert total(z) == pytest.approx(terms["total"], rel=1e-12)
    h = 1e-5
    numeric = np.array([(total(z + h * e) - total(z - h * e)) / (2 * h)
                        for e in np.eye(len(z))])
    # Central differences of a float64 loop: truncation O(h²) and rounding ~1e-16/h.
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-7 * np.abs(numeric).max())
    assert np.all(grad != 0)  # every tied entry reaches the loss


def test_tied_parameter_reaches_every_run(problem):
    values = problem.layout.values(jnp.asarray(problem.layout.unit({"kp0": [0.7, 1.1, 2.0]})))
    for r in range(2):
        leaves = problem.run_leaves(values, r)
        np.testing.assert_allclose(leaves["kp0"], [0.7, 1.1, 2.0], rtol=1e-12)


def _strip(log):
    return [{k: v for k, v in row.items() if k != "elapsed_s"} for row in log]


@pytest.mark.slow
def test_resume_equals_uninterrupted_run(tmp_path):
    _scenarios(tmp_path)
    spec = load_calibration(_write(tmp_path, BASE))
    whole = cal.calibrate(spec, out=tmp_path / "whole")
    # Killed after 3 checkpoints: two global-screening batches and the global stage's end.
    cal.calibrate(spec, out=tmp_path / "part", stop_after=3)
    rows = (tmp_path / "part" / "log.csv").read_text().splitlines()
    assert len(rows) == 4 and "gradient" not in rows[-1]  # header + 3 rows, no gradient step
    resumed = cal.calibrate(spec, out=tmp_path / "part", resume=True)
    np.testing.assert_array_equal(resumed.best_unit, whole.best_unit)  # bit for bit
    assert _strip(resumed.log) == _strip(whole.log)
    assert resumed.best == whole.best
    assert [r["stage"] for r in whole.log].count("gradient") == 3


def test_resume_refuses_another_calibration(tmp_path):
    _scenarios(tmp_path)
    spec = load_calibration(_write(tmp_path, BASE))
    cal.calibrate(spec, out=tmp_path / "run", stop_after=1)
    other = load_calibration(_write(tmp_path, BASE.replace("size = 3", "size = 4"), "b.toml"))
    with pytest.raises(ValueError, match="written by a different calibration"):
        cal.calibrate(other, out=tmp_path / "run", resume=True)


BAD = [
    ('scenario = "tanh_pid1.toml"', 'scenario = "tanh_pid9.toml"',
     ["run[0].scenario 'tanh_pid9.toml'", "no such scenario file"]),
    ("[parameters.kd0]", "[parameters.kq0]",
     ["parameters.kq0.leaf 'kq0' is not a calibratable leaf", "did you mean"]),
    ("bounds = [0.1, 5.0]", 'bounds = [0.1, 5.0]\nruns = ["tanh_pid1", "tanh_pid7"]',
     ["parameters.kp0.runs names 'tanh_pid7', not a run of this file"]),
    ("mse = 30.0", "msee = 30.0", ["run[0].msee is not a known key", "did you mean 'mse'"]),
    ("mse = 28.0\nconverges = true", "", ["run[1] (tanh_pid2) has no target"]),
    ("mse = 30.0", "mse = -1.0", ["run[0].mse is -1.0; expected a number > 0"]),
    ("[parameters.kd0]", "[parameters.c_theta]\n[parameters.kd0]",
     ["parameters.c_theta: no run has a controller with c_theta"]),
    ("bounds = [0.1, 5.0]", "bounds = [2.0, 5.0]", ["parameters.kp0.start", "outside its bounds"]),
    ("[global]", "[global]\ncandiates = 3", ["global.candiates is not a known key"]),
    ("keep = 1\n\n[gradient]", "keep = 0\n\n[gradient]", ["global.keep is 0"]),
]


@pytest.mark.parametrize(("old", "new", "expected"), BAD)
def test_bad_calibration_file_refused(tmp_path, old, new, expected):
    _scenarios(tmp_path)
    assert old in BASE
    path = _write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ValueError) as err:
        load_calibration(path)
    message = str(err.value)
    assert message.startswith(str(path))
    for part in expected:
        assert part in message


def test_controller_without_the_leaf_refused(tmp_path):
    _scenarios(tmp_path, (("tanh", "pid1"), ("tanh", "bs2")))
    raw = read_calibration(_write(tmp_path, BASE.replace("tanh_pid2", "tanh_bs2")))
    raw["parameters"]["kp0"]["runs"] = ["tanh_pid1", "tanh_bs2"]
    with pytest.raises(ValueError, match=r"parameters.kp0.runs names 'tanh_bs2', whose "
                                         r"controller \(backstepping\) has no kp0"):
        check_calibration(raw, tmp_path / "cal.toml")


@pytest.mark.slow
def test_calibrate_quick_end_to_end(tmp_path, capsys):
    _scenarios(tmp_path, (("tanh", "pid1"), ("tanh", "pid2"), ("tanh", "bs2")))
    text = BASE.replace('scenario = "tanh_pid2.toml"', 'scenario = "tanh_bs2.toml"')
    text += "\n[parameters.k]\nbounds = [200.0, 20000.0]\n\n[[seed]]\nk = [1854.0, 1994.0, " \
            "1359.0, 7804.0, 1666.0]\n"
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["calibrate", str(path), "--out", str(out), "--quick"]) == 0
    summary = json.loads((out / "calibrated.json").read_text())
    assert summary["quick"] and set(summary["parameters"]) == {"kp0", "kd0", "k"}
    assert summary["best"]["terms"]["total"] <= summary["start"]["terms"]["total"]
    for name in ("tanh_pid1", "tanh_bs2"):
        scenario = load_scenario(out / "scenarios" / f"{name}.toml")
        assert scenario.n_samples == round(DURATION / 0.05)  # the file's horizon, not --quick's
    bs = load_scenario(out / "scenarios" / "tanh_bs2.toml")
    np.testing.assert_allclose(bs.controller.k, summary["parameters"]["k"], rtol=1e-15)
    for figure in ("fit.png", "loss.png", "log.csv", "checkpoint.npz"):
        assert (out / figure).stat().st_size > 0
    # A second run into the same directory needs --resume.
    assert main(["calibrate", str(path), "--out", str(out), "--quick"]) == 2
    assert "--resume" in capsys.readouterr().err


@pytest.mark.slow
def test_fuzzy_leaves_guidance_and_period_choices(tmp_path):
    """Membership gap ratios keep the centres ascending with their end points, scales and
    guidance gains reach the run, each listed control period builds its own horizon, and the
    calibrated values write a valid scenario file."""
    config = paper_config("tanh", "fuzzy") | {"duration": 1.0}
    save_scenario(config, tmp_path / "tanh_fuzzy.toml")
    path = _write(tmp_path, """
[[run]]
scenario = "tanh_fuzzy.toml"
mse = 50.0

[parameters.output_scale]
bounds = [0.01, 5.0]

[parameters.input_centres]

[parameters.delta_y]
bounds = [2.0, 40.0]

[parameters.kx]

[choices]
control_period = [0.05, 0.1]

[montecarlo]
size = 0
""")
    spec = load_calibration(path)
    assert [p.scale for p in spec.parameters] == ["log", "log", "log", "linear"]
    problem = cal.make_problem(spec)
    assert [problem.nominal[t, 0].n_samples for t in range(2)] == [20, 10]
    rng = np.random.default_rng(1)
    unit = rng.uniform(0.05, 0.95, problem.layout.size)
    values = problem.layout.values(jnp.asarray(unit))
    leaves = problem.run_leaves(values, 0)
    scenario = cal.apply_values(problem.nominal[0, 0], leaves)
    centres = np.asarray(scenario.controller.system.input_centres)
    original = np.asarray(problem.nominal[0, 0].controller.system.input_centres)
    np.testing.assert_allclose(centres[:, [0, -1]], original[:, [0, -1]], rtol=1e-15)
    assert np.all(np.diff(centres, axis=-1) > 0) and not np.allclose(centres, original)
    np.testing.assert_allclose(scenario.guidance.delta_y, leaves["delta_y"], rtol=1e-15)
    for t in range(2):
        (mse, _, bad), = cal.evaluate(problem, unit[None], t)
        assert mse.shape == (1, 1) and not bad[0, 0] and np.isfinite(mse[0, 0])
    written = cal.calibrated_config(spec.runs[0], {k: np.asarray(v) for k, v in leaves.items()},
                                    0.1)
    save_scenario(written, tmp_path / "calibrated.toml")
    calibrated = load_scenario(tmp_path / "calibrated.toml")
    assert calibrated.n_samples == 10
    np.testing.assert_allclose(calibrated.controller.system.input_centres, centres, rtol=1e-15)


def test_a_run_none_of_whose_leaves_is_fitted_is_scored_as_it_is(tmp_path):
    """A backstepping run beside a PID run whose kp0 alone is fitted: every candidate gets the
    backstepping run's own nominal metrics (no leaf of it to batch over)."""
    _scenarios(tmp_path, (("tanh", "pid1"), ("tanh", "bs2")))
    text = BASE.replace('scenario = "tanh_pid2.toml"', 'scenario = "tanh_bs2.toml"')
    text = text.replace("[parameters.kd0]\nbounds = [0.05, 5.0]\n", "")
    problem = cal.make_problem(load_calibration(_write(tmp_path, text)))
    units = np.array([[0.2, 0.4, 0.6], [0.7, 0.5, 0.3]])
    (mse_pid, _, _), (mse_bs, mae_bs, bad_bs) = cal.evaluate(problem, units, 0, robust=False)
    assert mse_pid[0, 0] != mse_pid[1, 0]  # the PID run sees its kp0
    alone = jaxauv_summary(load_scenario(tmp_path / "tanh_bs2.toml"))
    np.testing.assert_allclose(mse_bs[:, 0], alone.mse, rtol=1e-12)  # equal rows, unchanged
    np.testing.assert_allclose(mae_bs[:, 0], alone.mae, rtol=1e-12)
    assert not bad_bs.any()
