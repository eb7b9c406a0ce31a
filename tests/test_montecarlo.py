"""Monte Carlo (issue 4): uncertainty models, the chunked and sharded runner, the CLI.

Horizons are a few seconds and n is small: each distinct chunk shape is one compile (~3 s on
two cores), which is what these tests pay for.
"""

import dataclasses
import io
import json
import math
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _private import _mesh, _program, _sampled_chunk_args, _trajectory_fields
from conftest import tree_allclose

from jaxauv import monte_carlo as mc
from jaxauv import uncertainty as unc
from jaxauv.closed_loop import simulate
from jaxauv.disturbance import GaussMarkovCurrent
from jaxauv.scenario import build_scenario, paper_config, paper_scenario, stack
from jaxauv_cli import montecarlo as mc_cli
from jaxauv_cli.progress import ProgressBar

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "jaxauv" / "scenarios"
STUDIES = ROOT / "experiments" / "studies"
FIELDS = ("mse", "mae", "max_error", "settling_time", "control_effort")


def _every_model_spec() -> unc.UncertaintySpec:
    """All four uncertainty models on, so every random path goes through the runner."""
    return unc.UncertaintySpec(
        disturbance=unc.PaperDisturbanceUncertainty(
            amplitude=jnp.array([0.0, 0.5]),
            omega=jnp.array([0.1, 0.4]),
            phase=jnp.array([0.0, 2 * math.pi]),
            onset=jnp.array([0.5, 1.0]),
            duration=jnp.array([0.5, 1.0]),
            scale=jnp.array([0.5, 1.5]),
        ),
        current=unc.CurrentUncertainty(jnp.full(5, 2.0), jnp.array([50.0, 50, 50, 20, 20])),
        model_error=unc.ModelErrorUncertainty(jnp.array([0.9, 1.1])),
        initial_state=unc.InitialStateUncertainty(
            jnp.array([1, 1, 0.5, 0, 0.05, 0.1, 0, 0, 0, 0.0])
        ),
    )


@pytest.fixture(scope="module")
def base():
    # PID 1 on the ellipse: the cheapest controller to compile; 2 s = 40 samples.
    return paper_scenario("ellipse", "pid1", duration=2.0)


@pytest.fixture(scope="module")
def by_chunk(base):
    """The same 20 realisations with chunk 7 (3 chunks, last one padded), 64 (one padded
    chunk) and 20 (all at once)."""
    spec = _every_model_spec()
    return {
        c: mc.montecarlo(base, 20, 1234, uncertainty=spec, chunk_size=c, trajectories=True)
        for c in (7, 64, 20)
    }


def _assert_same(a: mc.MonteCarloResult, b: mc.MonteCarloResult, rtol: float = 1e-12):
    for f in (*FIELDS, "error_norm"):
        x, y = getattr(a, f), getattr(b, f)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=f)
        np.testing.assert_allclose(x, y, rtol=rtol, atol=0, equal_nan=True, err_msg=f)
    np.testing.assert_array_equal(a.status.diverged, b.status.diverged)
    np.testing.assert_array_equal(a.status.first_bad, b.status.first_bad)
    for k in a.draws:
        np.testing.assert_array_equal(a.draws[k], b.draws[k], err_msg=k)


@pytest.mark.slow
def test_chunk_size_does_not_change_results(by_chunk):
    """Realisation i depends on (key, i) only and padding is dropped: chunk 7, 64 and all at
    once agree (1e-12 relative allows for a batch-size dependent vectorisation; in practice
    they are bit-identical)."""
    assert [by_chunk[c].n_chunks for c in (7, 64, 20)] == [3, 1, 1]
    assert all(r.n == 20 for r in by_chunk.values())
    _assert_same(by_chunk[7], by_chunk[64])
    _assert_same(by_chunk[7], by_chunk[20])
    # The realisations really differ from each other.
    assert np.unique(by_chunk[7].mse).size == 20


def test_seed_reproducibility_and_prefix(base, by_chunk):
    spec = _every_model_spec()
    again = mc.montecarlo(base, 20, 1234, uncertainty=spec, chunk_size=7, trajectories=True)
    _assert_same(by_chunk[7], again, rtol=0)
    # The first 10 of 20 are the 10 of a run with n = 10 (same chunk shape, no recompile).
    ten = mc.montecarlo(base, 10, 1234, uncertainty=spec, chunk_size=7, trajectories=True)
    assert ten.compile_time == 0.0
    np.testing.assert_array_equal(ten.mse, by_chunk[7].mse[:10])
    other = mc.montecarlo(base, 20, 99, uncertainty=spec, chunk_size=7, trajectories=True)
    assert not np.any(other.mse == by_chunk[7].mse)


def test_sample_scenarios_is_the_runners_batch(base, by_chunk):
    """sample_scenarios gives the realisations the runner draws inside its program; members
    share one structure and differ only in traced values."""
    spec = _every_model_spec()
    batch, draws = unc.sample_scenarios(base, spec, 1234, 20)
    for k, v in draws.items():
        np.testing.assert_array_equal(np.asarray(v), by_chunk[7].draws[k], err_msg=k)
    one, _ = unc.realise(base, spec, unc.realisation_key(unc.as_key(1234), 0))
    member0 = jax.tree_util.tree_map(lambda x: x[0], batch)
    assert jax.tree_util.tree_structure(member0) == jax.tree_util.tree_structure(one)
    assert all(np.shape(x)[0] == 20 for x in jax.tree_util.tree_leaves(batch))
    # Draws lie in their ranges; the model error multiplies the controller's own model.
    d = by_chunk[7].draws
    assert np.all((d["amplitude"] >= 0) & (d["amplitude"] <= 0.5))
    assert np.all((d["model_factors"] >= 0.9) & (d["model_factors"] <= 1.1))
    np.testing.assert_allclose(
        np.asarray(batch.controller.model.m66), 4061.0 * d["model_factors"][:, 6], rtol=1e-15
    )
    np.testing.assert_allclose(
        np.asarray(batch.initial_state) - np.asarray(base.initial_state),
        d["initial_offset"],
        atol=1e-12,
    )
    assert np.all(np.abs(d["initial_offset"][:, 3]) == 0)  # zero spread in theta


def _settling_time(error: np.ndarray, T: float, threshold: float = 1.0) -> float:
    outside = np.flatnonzero(np.linalg.norm(error, axis=-1) > threshold)
    return 0.0 if outside.size == 0 else (outside[-1] + 1) * T


@pytest.fixture(scope="module")
def with_absurd_member():
    """Three PID 1 runs, the middle one with absurd gains."""
    config = paper_config("ellipse", "pid1") | {"duration": 3.0}
    good = [
        build_scenario(config | {"initial": config["initial"] | {"position": p}})
        for p in ([64.0, 3.0, 0.0], [62.0, 2.0, 1.0])
    ]
    absurd = build_scenario(config | {"controller": config["controller"] | {"kp0": [1e4] * 3}})
    batch = stack([good[0], absurd, good[1]])
    return good, mc.montecarlo(batch, chunk_size=2, trajectories=True, downsample=1)


def test_diverging_member_is_flagged_and_others_match_alone(with_absurd_member):
    good, r = with_absurd_member
    assert r.status.diverged.tolist() == [False, True, False]
    assert r.status.first_bad[1] > 0 and r.status.first_bad[[0, 2]].tolist() == [-1, -1]
    for f in FIELDS:
        assert np.isnan(getattr(r, f)[1]), f
    assert np.all(np.isnan(r.error_norm[1, r.status.first_bad[1] :]))
    # The others equal a run on their own, recorded in full (jaxauv.simulate): the in-loop
    # sums differ from NumPy's reductions of the trajectory only by summation order.
    for i, scenario in zip((0, 2), good, strict=True):
        tr = simulate(scenario)
        err = np.asarray(tr.error)
        norm = np.linalg.norm(err, axis=-1)
        np.testing.assert_allclose(r.mse[i], np.mean(norm**2), rtol=1e-12)
        np.testing.assert_allclose(r.mae[i], np.mean(norm), rtol=1e-12)
        np.testing.assert_allclose(r.max_error[i], norm.max(), rtol=1e-14)
        np.testing.assert_allclose(
            r.control_effort[i], np.mean(np.sum(np.asarray(tr.tau) ** 2, -1)), rtol=1e-12
        )
        np.testing.assert_allclose(r.error_norm[i], norm, rtol=1e-14)
        assert r.settling_time[i] == pytest.approx(_settling_time(err, 0.05), abs=1e-12)


def test_statistics_exclude_and_count_diverged(with_absurd_member):
    _, r = with_absurd_member
    s = r.statistics()
    assert s["failures"] == {"count": 1, "rate": pytest.approx(1 / 3)}
    assert s["successful"] == 2
    ok = r.mse[[0, 2]]
    assert s["metrics"]["mse"]["mean"] == pytest.approx(ok.mean(), rel=1e-14)
    assert s["metrics"]["mse"]["std"] == pytest.approx(ok.std(ddof=1), rel=1e-12)
    assert s["metrics"]["mse"]["p50"] == pytest.approx(np.median(ok), rel=1e-14)
    assert all(math.isfinite(m["mean"]) for m in s["metrics"].values())


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"n": 0}, "montecarlo.n"),
        ({"n": 2.5}, "montecarlo.n"),
        ({"seed": -1}, "montecarlo.seed"),
        ({"samples": 10}, "montecarlo.samples"),
        ({"settle_threshold": float("nan")}, "montecarlo.settle_threshold"),
        ({"disturbance": {"amplitude": [0.3, 0.1]}}, "montecarlo.disturbance.amplitude"),
        ({"disturbance": {"phase": [0.0, float("inf")]}}, "montecarlo.disturbance.phase"),
        ({"disturbance": {"omega": [0.1]}}, "montecarlo.disturbance.omega"),
        ({"disturbance": {"onset": [-5.0, 1.0]}}, "montecarlo.disturbance.onset"),
        ({"disturbance": {"amplitud": [0.0, 0.1]}}, "montecarlo.disturbance.amplitud"),
        ({"disturbance": 3}, "montecarlo.disturbance"),
        (
            {"current": {"time_constant": -1.0, "intensity": 1.0}},
            "montecarlo.current.time_constant",
        ),
        ({"current": {"time_constant": 0.0, "intensity": 1.0}}, "montecarlo.current.time_constant"),
        (
            {"current": {"time_constant": 1.0, "intensity": [1, 2, 3]}},
            "montecarlo.current.intensity",
        ),
        ({"current": {"time_constant": 1.0, "intensity": -2.0}}, "montecarlo.current.intensity"),
        ({"current": {"time_constant": 1.0}}, "montecarlo.current.intensity"),
        ({"model_error": {"range": [1.2, 0.8]}}, "montecarlo.model_error.range"),
        ({"model_error": {"per_parameter": "yes"}}, "montecarlo.model_error.per_parameter"),
        ({"initial": {"spread": [1.0] * 9}}, "montecarlo.initial.spread"),
        ({"initial": {"spread": [-1.0] * 10}}, "montecarlo.initial.spread"),
        ({"initial": {"distribution": "cauchy"}}, "montecarlo.initial.distribution"),
        ({"compare": [{"kind": "pid"}]}, "montecarlo.compare[0].label"),
        ({"compare": [{"label": "a", "gains": 1}]}, "montecarlo.compare[0].gains"),
    ],
)
def test_malformed_montecarlo_tables_are_refused(table, key):
    with pytest.raises(ValueError) as err:
        unc.validate_montecarlo(table, source="study.toml")
    message = str(err.value)
    assert message.startswith("study.toml: ") and key in message, message


def test_montecarlo_table_through_the_scenario_file(tmp_path):
    text = (SCENARIOS / "ellipse_fuzzy.toml").read_text()
    good = tmp_path / "good.toml"
    good.write_text(text + "\n[montecarlo]\nn = 8\n[montecarlo.model_error]\nrange = [0.9, 1.1]\n")
    from jaxauv.scenario_file import load_config

    config = load_config(good)
    assert config["montecarlo"] == {
        "n": 8,
        "model_error": {"range": [0.9, 1.1], "per_parameter": True},
    }
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n[montecarlo]\nn = 8\n[montecarlo.model_error]\nrange = [1.1, 0.9]\n")
    with pytest.raises(ValueError, match=r"montecarlo\.model_error\.range is \[1\.1, 0\.9\]"):
        load_config(bad)


def test_gauss_markov_variance_and_autocorrelation():
    """Stationary variance σ² and lag-1 autocorrelation φ = e^{−T/τ} of the sampled process.

    M = 64 independent paths of N = 2000 samples per axis. For an AR(1) with coefficient φ,
    the pooled sample variance has standard deviation σ²·√(2(1+φ²)/((1−φ²)MN)) and the lag-1
    sample autocorrelation √((1−φ²)/(MN)) (Bartlett). The tolerance is 5 of those standard
    deviations per axis: a correct process fails with probability < 1e-5 over the 10 checks.
    The innovations are also checked to be the stated recurrence's, to rounding.
    """
    T, N, M = 0.05, 2000, 64
    tau = np.array([0.1, 0.25, 0.5, 0.05, 1.0])
    sigma = np.array([1.0, 30.0, 0.2, 5.0, 100.0])
    keys = jax.random.split(jax.random.key(7), M)

    def path(key):
        return GaussMarkovCurrent(
            jnp.asarray(tau), jnp.asarray(sigma), jax.random.key_data(key)
        ).sequence(N, T)

    x = np.asarray(jax.jit(jax.vmap(path))(keys))  # (M, N, 5)
    phi = np.exp(-T / tau)
    var = np.mean(x**2, axis=(0, 1))  # the mean is 0 by construction
    lag1 = np.mean(x[:, 1:] * x[:, :-1], axis=(0, 1)) / var
    var_sd = sigma**2 * np.sqrt(2 * (1 + phi**2) / ((1 - phi**2) * M * N))
    lag_sd = np.sqrt((1 - phi**2) / (M * N))
    assert np.all(np.abs(var - sigma**2) < 5 * var_sd), (var / sigma**2, var_sd / sigma**2)
    assert np.all(np.abs(lag1 - phi) < 5 * lag_sd), (lag1, phi, lag_sd)
    # Stationary from the first sample: the variance at k = 0 is σ² too (M·5 = 320 values,
    # normalised; the sample variance of 320 standard normals has sd 0.079).
    assert abs(np.mean((x[:, 0] / sigma) ** 2) - 1.0) < 5 * np.sqrt(2 / (M * 5))
    # Innovations of the stated recurrence: standard normal, uncorrelated with the state
    # (sd of their variance sqrt(2/(M(N-1))), of the correlation 1/sqrt(M(N-1))).
    xi = (x[:, 1:] - phi * x[:, :-1]) / (sigma * np.sqrt(1 - phi**2))
    count = M * (N - 1)
    assert np.all(np.abs(np.mean(xi**2, axis=(0, 1)) - 1.0) < 5 * np.sqrt(2 / count))
    corr = np.mean(xi * x[:, :-1] / sigma, axis=(0, 1))
    assert np.all(np.abs(corr) < 5 / np.sqrt(count)), corr


SHARDING_SCRIPT = textwrap.dedent(
    """
    import json, jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    from jaxauv import monte_carlo as mc, uncertainty as unc
    from jaxauv.scenario import paper_scenario
    base = paper_scenario("ellipse", "pid1", duration=2.0)
    spec = unc.default_uncertainty(base)
    kw = dict(uncertainty=spec, chunk_size=5, trajectories=True)
    sharded = mc.montecarlo(base, 13, 5, **kw)
    single = mc.montecarlo(base, 13, 5, devices=jax.devices()[:1], **kw)
    same = all(
        np.array_equal(getattr(sharded, f), getattr(single, f), equal_nan=True)
        for f in ("mse", "mae", "max_error", "settling_time", "control_effort", "error_norm")
    )
    print(json.dumps({
        "device_count": jax.device_count(),
        "sharded": [sharded.n_devices, sharded.chunk_size, [list(s) for s in sharded.shard_shapes]],
        "single": [single.n_devices, single.chunk_size, [list(s) for s in single.shard_shapes]],
        "same": same,
        "failures": [sharded.failures, single.failures],
    }))
    """
)


@pytest.mark.slow
def test_sharded_over_two_devices_equals_unsharded():
    """In a subprocess (XLA_FLAGS must be set before JAX is imported): two host devices, the
    chunk rounded up to a multiple of 2 and split in halves, results equal to one device."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    done = subprocess.run(
        [sys.executable, "-c", SHARDING_SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["device_count"] == 2
    assert out["sharded"] == [2, 6, [[3], [3]]]  # chunk 5 rounded up to 6, 3 per device
    assert out["single"] == [1, 5, [[5]]]
    assert out["same"] is True
    assert out["failures"][0] == out["failures"][1]


def _study_file(tmp_path) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(
        (SCENARIOS / "ellipse_pid1.toml").read_text()
        + "\n[montecarlo]\nseed = 4\n[montecarlo.disturbance]\namplitude = [0.0, 0.3]\n"
        "onset = [0.5, 1.0]\nscale = [0.5, 1.5]\n"
    )
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_writes_outputs_and_refuses_bad_files(tmp_path, capsys):
    scenario = _study_file(tmp_path)
    out = tmp_path / "out"
    rc = mc_cli.main([str(scenario), "--n", "6", "--out", str(out), "--duration", "2", "--quiet"])
    assert rc == 0
    assert {p.name for p in out.iterdir()} >= {
        "metrics.npz",
        "summary.json",
        "envelope.png",
        "mse_histogram.png",
        "failure_rate.png",
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n"] == 6 and summary["seed"] == 4
    stats = summary["controllers"]["ellipse_pid1"]
    assert stats["failures"]["count"] + stats["successful"] == 6
    assert set(stats["metrics"]) == set(FIELDS)
    assert set(stats["metrics"]["mse"]) >= {"mean", "std", "p5", "p50", "p95"}
    data = np.load(out / "metrics.npz")
    assert data["mse"].shape == (6,) and data["draws/amplitude"].shape == (6,)

    bad = tmp_path / "bad.toml"
    bad.write_text("[montecarlo]\nn = -3\n")
    capsys.readouterr()
    assert mc_cli.main([str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "montecarlo.n is -3" in err, err
    assert mc_cli.main([str(tmp_path / "missing.toml"), "--out", str(tmp_path / "x")]) == 2


STUDY_RUNS = {
    "PID 1": "pid1",
    "PID 2": "pid2",
    "Backstepping 1": "bs1",
    "Backstepping 2": "bs2",
    "Fuzzy PID": "fuzzy",
}


@pytest.mark.parametrize("example", ["tanh", "ellipse"])
def test_robustness_studies_are_the_paper_runs_under_the_default_study(example):
    """``experiments/studies/*_robustness.toml``: each compared controller is the paper's run of
    it (``paper_scenario``, to the bit), and the written-out table is the default study."""
    runs, table = mc.load_study(STUDIES / f"{example}_robustness.toml")
    assert [label for label, _ in runs] == list(STUDY_RUNS)
    assert (table["n"], table["seed"]) == (1024, 0)
    for label, scenario in runs:
        paper = paper_scenario(example, STUDY_RUNS[label])
        same = dataclasses.replace(scenario, name=paper.name)
        assert tree_allclose(same, paper, rtol=0.0), label  # to the bit
        spec = unc.spec_from_table(table, scenario)
        assert tree_allclose(spec, unc.default_uncertainty(paper), rtol=0.0), label


@pytest.mark.slow
def test_cli_over_two_processes_equals_one(tmp_path):
    """Two processes joined by ``jax.distributed`` on this machine, one CPU device each, as two
    hosts would be: each chunk is split across them (chunk 3 rounded up to 4, 7 realisations in
    two chunks, the last padded), process 0 alone writes DIR and the progress bar, and its
    metrics equal one process's with chunk 3 to the bit."""
    study, out, port = _study_file(tmp_path), tmp_path / "two", _free_port()
    args = [str(study), "--n", "7", "--chunk-size", "3", "--duration", "2"]
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # one device a process
    # The coordinator binds the loopback address only (JAX's default, [::], needs IPv6).
    env["JAX_COORDINATOR_BIND_ADDRESS"] = f"127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "jaxauv_cli.montecarlo", *args, "--out", str(out),
             "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(i)],
            env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for i in (0, 1)
    ]
    try:
        streams = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            p.kill()
    for p, (_, err) in zip(procs, streams, strict=True):
        assert p.returncode == 0, err[-3000:]
    assert "7/7 realisations" in streams[0][1]
    assert "realisations" not in streams[1][1] and "wrote" not in streams[1][1]
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["processes"], summary["devices"], summary["chunk_size"]) == (2, 2, 4)

    one = tmp_path / "one"
    assert mc_cli.main([*args, "--out", str(one), "--quiet"]) == 0
    assert json.loads((one / "summary.json").read_text())["processes"] == 1
    two_processes, one_process = np.load(out / "metrics.npz"), np.load(one / "metrics.npz")
    assert sorted(two_processes.files) == sorted(one_process.files)
    for name in one_process.files:
        np.testing.assert_array_equal(two_processes[name], one_process[name], err_msg=name)


@pytest.mark.parametrize("option", [("--num-processes", "0"), ("--process-id", "-1")])
def test_cli_refuses_bad_process_options(tmp_path, capsys, option):
    rc = mc_cli.main([str(_study_file(tmp_path)), "--out", str(tmp_path / "x"), *option])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{option[0]} is {option[1]}" in err, err


def test_chunk_size_from_memory_budget(base):
    mib = 1 << 20
    # 100 MiB at 1 MiB a realisation: 100, a multiple of the 2 devices; capped by n and the
    # default maximum; at least one realisation per device.
    assert mc.choose_chunk_size(1000, mib, n_devices=2, memory_budget_bytes=100 * mib) == 100
    assert mc.choose_chunk_size(1000, mib, n_devices=3, memory_budget_bytes=100 * mib) == 99
    assert mc.choose_chunk_size(13, mib, n_devices=2, memory_budget_bytes=100 * mib) == 14
    assert mc.choose_chunk_size(10**6, 1, memory_budget_bytes=mib) == mc.DEFAULT_MAX_CHUNK
    assert mc.choose_chunk_size(10, 10 * mib, n_devices=4, memory_budget_bytes=mib) == 4
    # Progress: n = 256 runs in MIN_CHUNKS = 8 chunks of 32, not one; small n in one.
    assert mc.choose_chunk_size(256, 1, memory_budget_bytes=mib) == 256 // mc.MIN_CHUNKS == 32
    assert mc.choose_chunk_size(256, 1, n_devices=2, memory_budget_bytes=mib) == 64
    assert mc.choose_chunk_size(20, 1, memory_budget_bytes=mib) == 20
    # A Gauss-Markov current carries an n x 5 sequence through the scan: the estimate grows
    # with the horizon by SEQUENCE_BYTES_FACTOR x 8 bytes x 5 per sample.
    spec = unc.UncertaintySpec(current=unc.CurrentUncertainty(jnp.ones(5), jnp.ones(5)))
    longer = paper_scenario("ellipse", "pid1", duration=4.0)
    growth = mc.bytes_per_realisation(longer, spec) - mc.bytes_per_realisation(base, spec)
    assert growth == mc.SEQUENCE_BYTES_FACTOR * 8 * 5 * (longer.n_samples - base.n_samples)
    assert mc.bytes_per_realisation(longer) == mc.bytes_per_realisation(base)


@pytest.mark.slow
@pytest.mark.parametrize(
    "controller, current, trajectories",
    [("fuzzy", False, False), ("pid1", True, False), ("pid1", False, "state")],
)
def test_memory_estimate_covers_the_compiled_chunk(controller, current, trajectories):
    """The chunk size is only as honest as ``bytes_per_realisation``: per realisation it must
    cover what XLA's memory analysis of the compiled chunk program reports (arguments,
    outputs, temporaries) for the paper's 4,000-sample ellipse, with the fuzzy scheduler's
    working set, a Gauss-Markov current's sequence, or stored states. Measured: 7.8x, 1.40x
    and 1.8x that."""
    base = paper_scenario("ellipse", controller)
    spec = unc.default_uncertainty(base)
    if current:
        spec = dataclasses.replace(
            spec, current=unc.CurrentUncertainty(jnp.ones(5), jnp.ones(5))
        )
    fields = _trajectory_fields(trajectories)
    downsample = -(-base.n_samples // mc.DEFAULT_TRAJECTORY_POINTS) if fields else 1
    estimate = mc.bytes_per_realisation(base, spec, downsample=downsample, fields=fields)

    size, mesh = 256, _mesh(jax.devices()[:1])
    chunk_args = _sampled_chunk_args(base, spec, 0, 1.0, size, mesh)
    program = _program("sampled", mesh, downsample, fields)
    memory = program.lower(*chunk_args(0)).compile().memory_analysis()
    used = memory.argument_size_in_bytes + memory.output_size_in_bytes
    used += memory.temp_size_in_bytes
    assert estimate * size >= used, (estimate, used / size)


def test_progress_of_a_default_study_moves_several_times():
    """n = 256 with the default chunking: the bar says it compiles, how long that took, and
    then moves MIN_CHUNKS times (one chunk would jump from compiling to done)."""
    stream = io.StringIO()
    base = paper_scenario("ellipse", "pid1", duration=0.5)
    bar = ProgressBar(stream=stream)
    result = mc.montecarlo(base, 256, 3, progress=bar)
    lines = stream.getvalue().splitlines()
    assert result.n_chunks == mc.MIN_CHUNKS and result.chunk_size == 32
    assert lines[0] == "compiling ..." and lines[1].startswith("compiled in ")
    assert len(lines) == 2 + mc.MIN_CHUNKS
    assert [line.split("]")[1].split()[0] for line in lines[2:]] == [
        f"{32 * (i + 1)}/256" for i in range(mc.MIN_CHUNKS)
    ]
