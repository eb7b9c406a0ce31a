"""Benchmark of the closed loop (docs/performance.md): prints a table and writes
``experiments/results/benchmark.json``.

    python experiments/benchmark.py            # the full run (about 10 minutes on 2 cores)
    python experiments/benchmark.py --quick    # a smoke run with tiny sizes (benchmark-quick.json)
    python experiments/benchmark.py --accelerator   # on a GPU: B up to 65,536 (benchmark-gpu.json)

Measured on this machine, with compile time excluded (a warm-up call first; each timed call
ended by ``block_until_ready``). The throughput and gradient timings are the best of 5 passes
interleaved over the configurations they compare (a slow spell of the shared machine then
costs each one pass, not all of one); the others are the best of 2 calls:

- throughput of the paper's ellipse fuzzy PID (``jaxauv.simulate_batch`` with
  ``record=False``: statistics only) in realisation-steps/s, float64 here and float32 in a
  subprocess with x64 off, per batch size and defuzzifier ("centroid" = 101-point, "exact");
  and float64 at the larger batches with the batch split over the cores as host devices
  (``shard_map``, a subprocess);
- the NumPy baseline (``experiments/baselines/numpy_closed_loop.py``) at the same batch sizes
  (fewer steps: its cost is linear in them) and the ratio;
- the fuzzy scheduler alone (``jaxauv.fuzzy.infer`` on a batch) against scikit-fuzzy's control
  API, points/s;
- compile time at two horizons, ``value_and_grad`` over forward time, and the peak memory of
  a gradient with and without checkpointing (a fresh subprocess each).

Every timing is stored with ``os.getloadavg()`` before and after it: the 2 cores are shared.

``--accelerator`` runs the same parts on JAX's default device (a GPU) at the sizes an
accelerator wants (B up to 65,536; on the 2-core CPU these sizes take 13 minutes), with the NumPy
baseline on the host at the target batch for the ratio, without the host-devices split (a
CPU's), and with the gradient memory read from the device's allocator; ``--parts`` runs
some parts only, into the file ``--out`` names (never over a whole run's). The device's name
is in the file's ``machine``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import resource
import subprocess
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "benchmark.json"
QUICK_RESULTS = HERE / "results" / "benchmark-quick.json"  # untracked: a smoke run's output
ACCELERATOR_RESULTS = HERE / "results" / "benchmark-gpu.json"
PARTS = ("throughput", "sharded", "montecarlo", "numpy", "fuzzy", "compile", "gradient_compile",
         "gradient", "memory")
# On a GPU, JAX would otherwise take 75 % of the device's memory when it starts: the float32
# and memory subprocesses need theirs while this process lives, and the memory part reads the
# allocator's peak, which preallocation would make the pool's size. Read when JAX starts.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
MODES = ("exact", "centroid")
# The gradient is also timed through the smooth centre-of-sets scheduler, the one meant for it.
GRADIENT_MODES = (*MODES, "centre_of_sets")
MEMORY_EXECUTE_LIMIT = 3 * 2**30  # bytes of XLA temporaries above which a gradient is not run


def _x64(enabled: bool) -> None:
    import jax

    jax.config.update("jax_enable_x64", enabled)


def machine_info() -> dict:
    import jax

    model = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
        "device_kind": jax.devices()[0].device_kind,  # the card's name on a GPU
    }


def ellipse_batch(defuzz: str, batch: int, steps: int, seed: int = 0, controller: str = "fuzzy"):
    """B paper ellipse fuzzy-PID scenarios (every leaf with axis B), initial states spread
    around the paper's (as a Monte Carlo over initial conditions would). The other leaves are
    equal across the batch, so ``simulate_batch`` keeps them once. ``controller``: another of
    the paper's controllers (``defuzz`` is then unused), for comparisons without the fuzzy
    scheduler."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxauv.scenario import paper_scenario

    fuzzy = {"fuzzy": {"defuzz": defuzz}} if controller == "fuzzy" else {}
    base = paper_scenario("ellipse", controller, duration=steps * 0.05, **fuzzy)
    stacked = jax.tree_util.tree_map(
        lambda x: jnp.broadcast_to(jnp.asarray(x), (batch, *jnp.shape(x))), base
    )
    rng = np.random.default_rng(seed)
    # Small enough that every run follows the path: this controller's first pitch transient,
    # 1.39 rad unperturbed, passes the 1.5 rad divergence limit for starts about 0.5 m higher
    # (less with x offsets towards the path), which the former spread (0.5, 0.5, 0.2, 0, 0.02,
    # 0.05) reached in 3 % of the runs. With this one none of the benchmark's batches diverges
    # (B ≤ 16384, 400 steps, each defuzzifier; B = 256 over 4000 steps); the throughput rows
    # count the diverged runs and the gradient part refuses a non-finite loss.
    spread = np.array([0.25, 0.25, 0.05, 0.0, 0.01, 0.05, 0.0, 0.0, 0.0, 0.0])
    x0 = np.asarray(base.initial_state) + rng.normal(size=(batch, 10)) * spread
    x0 = jnp.asarray(x0, dtype=base.initial_state.dtype)
    return dataclasses.replace(stacked, initial_state=x0)


def best_time(fn, *args, repeats: int = 3) -> tuple[float, dict]:
    """(best wall time of ``repeats`` calls after one warm-up, load averages)."""
    import jax

    jax.block_until_ready(fn(*args))
    before = os.getloadavg()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best, {"load_before": before, "load_after": os.getloadavg()}


def best_times_interleaved(calls: dict, passes: int) -> dict:
    """{name: (best wall time, load averages around that call)} of ``calls`` ({name: (fn,
    args)}, each already compiled and warmed up), timed once per pass with the passes
    interleaved over all of them: a slow spell of this shared machine then costs each entry
    one pass, where timing the entries one after the other would hand it all to some."""
    import jax

    best = {name: (float("inf"), {}) for name in calls}
    for _ in range(passes):
        for name, (fn, args) in calls.items():
            before = os.getloadavg()
            start = time.perf_counter()
            jax.block_until_ready(fn(*args))
            elapsed = time.perf_counter() - start
            if elapsed < best[name][0]:
                best[name] = (elapsed, {"load_before": before, "load_after": os.getloadavg()})
    return best


# -- parts ------------------------------------------------------------------------------


def _throughput_rows(batches, steps, passes, prepare, label: str, **extra) -> list[dict]:
    """Throughput rows of the ellipse batch per defuzzifier and batch size: ``prepare(scenarios)``
    gives the compiled-to-be ``(fn, args)`` returning a ``RunSummary``; the first call compiles
    and counts the diverged runs, then all are timed by ``best_times_interleaved``."""
    import jax

    calls, diverged = {}, {}
    for mode in MODES:
        for b in batches:
            fn, args = prepare(ellipse_batch(mode, b, steps))
            summary = jax.block_until_ready(fn(*args))  # compiles
            diverged[mode, b] = int(summary.status.diverged.sum())
            calls[mode, b] = (fn, args)
    dtype = "float64" if jax.config.jax_enable_x64 else "float32"
    rows = []
    for (mode, b), (t, load) in best_times_interleaved(calls, passes).items():
        rows.append(
            {"dtype": dtype, "defuzz": mode, "batch": b, "steps": steps, **extra, "seconds": t,
             "passes": passes, "realisation_steps_per_s": b * steps / t,
             "diverged": diverged[mode, b], **load}
        )
        print(f"  {label} {dtype} {mode:8s} B={b:6d}: {b * steps / t:12,.0f} rs/s", flush=True)
    return rows


def part_throughput(batches, steps, passes) -> list[dict]:
    import jaxauv

    summaries = functools.partial(jaxauv.simulate_batch, record=False)
    return _throughput_rows(batches, steps, passes, lambda s: (summaries, (s,)), "jax")


def part_sharded(batches, steps, passes) -> list[dict]:
    """The throughput batch with its batch axis split over every JAX device (``shard_map``
    over a one-axis mesh, as ``jaxauv.montecarlo`` shards): run in a subprocess whose
    ``XLA_FLAGS`` make each core a host device, so each core runs its own loop over half the
    lanes, where one device splits every kernel of the loop across the cores."""
    import jax
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    from jaxauv import simulate_batch
    from jaxauv.closed_loop import shared_leaves

    mesh = Mesh(jax.devices(), ("batch",))

    def prepare(scenarios):
        shared = shared_leaves(scenarios)  # on the host, before sharding
        run = jax.jit(jax.shard_map(
            lambda s: simulate_batch(s, False, record=False, shared=shared), mesh=mesh,
            in_specs=P("batch"), out_specs=P("batch"), check_vma=False,
        ))
        return run, (jax.device_put(scenarios, NamedSharding(mesh, P("batch"))),)

    n = len(jax.devices())
    return _throughput_rows(
        batches, steps, passes, prepare, f"sharded over {n} devices", devices=n
    )


def part_montecarlo(n, steps) -> list[dict]:
    """``jaxauv.montecarlo`` end to end (draw, run, statistics, copy to the host), one chunk of
    n realisations of the paper ellipse under the default uncertainty; compile excluded (a
    first call with another seed compiles)."""
    import jaxauv
    from jaxauv.scenario import paper_scenario

    rows = []
    for mode in MODES:
        base = paper_scenario("ellipse", "fuzzy", duration=steps * 0.05, fuzzy={"defuzz": mode})
        jaxauv.montecarlo(base, n, 0, chunk_size=n)
        before = os.getloadavg()
        result = jaxauv.montecarlo(base, n, 1, chunk_size=n)
        rows.append(
            {"defuzz": mode, "n": n, "steps": steps, "run_seconds": result.run_time,
             "realisation_steps_per_s": n * steps / result.run_time,
             "failures": result.failures, "load_before": before, "load_after": os.getloadavg()}
        )
        print(f"  montecarlo {mode:8s} n={n}: {rows[-1]['realisation_steps_per_s']:12,.0f} rs/s",
              flush=True)
    return rows


def part_numpy(batches, steps, repeats) -> list[dict]:
    import numpy as np

    sys.path.insert(0, str(HERE / "baselines"))
    from numpy_closed_loop import EllipseFuzzyPID

    from jaxauv.scenario import DEFAULTS

    gains = {k: DEFAULTS["controller"][k] for k in ("kp0", "ki0", "kd0")}  # jaxauv's run
    rows = []
    for mode in MODES:
        sim = EllipseFuzzyPID(defuzz=mode, **gains)
        for b in batches:
            x0 = np.asarray(ellipse_batch(mode, b, 1).initial_state)
            before = os.getloadavg()
            best = float("inf")
            for _ in range(repeats):
                start = time.perf_counter()
                sim.run(x0, steps)
                best = min(best, time.perf_counter() - start)
            rows.append(
                {"defuzz": mode, "batch": b, "steps": steps, "seconds": best,
                 "realisation_steps_per_s": b * steps / best, "load_before": before,
                 "load_after": os.getloadavg()}
            )
            print(f"  numpy   {mode:8s} B={b:6d}: {b * steps / best:12,.0f} rs/s", flush=True)
    return rows


def skfuzzy_controller():
    """The paper's scheduler (its §3.3) in scikit-fuzzy's control API: 7 triangles per
    variable, 49 rules with three consequents, min/max Mamdani, centroid on 101 points."""
    import numpy as np
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    from jaxauv.fuzzy import LABELS_7, paper_rule_indices

    def variable(kind, name, lo, hi, points):
        var = kind(np.linspace(lo, hi, points), name)
        c = np.linspace(lo, hi, 7)
        for j, label in enumerate(LABELS_7):
            var[label] = fuzz.trimf(var.universe, [c[max(j - 1, 0)], c[j], c[min(j + 1, 6)]])
        return var

    # Input grids put every centre on a grid point, so skfuzzy's interpolation is exact.
    e = variable(ctrl.Antecedent, "e", -0.3, 0.3, 61)
    ec = variable(ctrl.Antecedent, "ec", -1.5, 1.5, 61)
    outs = [
        variable(ctrl.Consequent, name, lo, hi, 101)
        for name, lo, hi in (("dkp", 0.0, 3.0), ("dki", -0.005, 0.005), ("dkd", -1.0, 4.0))
    ]
    table = paper_rule_indices(7)
    rules = [
        ctrl.Rule(
            e[LABELS_7[a]] & ec[LABELS_7[b]],
            [out[LABELS_7[table[o, a, b]]] for o, out in enumerate(outs)],
        )
        for a in range(7)
        for b in range(7)
    ]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))


def _skfuzzy_outputs(e, ec, n: int):
    """scikit-fuzzy's increments for the first n of (e, ec), its points/s and the load around
    them; ``(None, None, None)`` where scikit-fuzzy is not installed (an accelerator's image)."""
    try:
        sim = skfuzzy_controller()
    except ImportError:
        print("  scikit-fuzzy is not installed: its side of the comparison is left out")
        return None, None, None
    before = os.getloadavg()
    start = time.perf_counter()
    outputs = []
    for k in range(n):
        sim.input["e"], sim.input["ec"] = e[k], ec[k]
        sim.compute()
        outputs.append([sim.output["dkp"], sim.output["dki"], sim.output["dkd"]])
    rate = n / (time.perf_counter() - start)
    return outputs, rate, {"load_before": before, "load_after": os.getloadavg()}


def part_fuzzy(n_jax, n_skfuzzy, repeats) -> list[dict]:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxauv import fuzzy

    rng = np.random.default_rng(1)
    e = rng.uniform(-0.3, 0.3, n_jax)
    ec = rng.uniform(-1.5, 1.5, n_jax)
    sk, sk_rate, sk_load = _skfuzzy_outputs(e, ec, n_skfuzzy)
    rows = []
    for mode in MODES:
        system = fuzzy.paper_system(defuzz=mode)
        infer = jax.jit(fuzzy.infer)
        t, load = best_time(infer, system, jnp.asarray(e), jnp.asarray(ec), repeats=repeats)
        row = {"defuzz": mode, "points": n_jax, "points_per_s": n_jax / t, **load,
               "skfuzzy_points": n_skfuzzy, "skfuzzy_points_per_s": sk_rate,
               "skfuzzy_load": sk_load, "ratio": None, "max_abs_difference_to_skfuzzy": None}
        if sk is not None:
            ours = np.asarray(
                infer(system, jnp.asarray(e[:n_skfuzzy]), jnp.asarray(ec[:n_skfuzzy]))
            )
            # skfuzzy's centroid integrates the sampled set piecewise linearly: close to ours.
            row.update(ratio=n_jax / t / sk_rate,
                       max_abs_difference_to_skfuzzy=float(np.max(np.abs(ours - np.array(sk)))))
        rows.append(row)
        sk_text = f", skfuzzy {sk_rate:8,.0f}" if sk is not None else ""
        print(f"  fuzzy {mode:8s}: jax {n_jax / t:12,.0f} points/s{sk_text}", flush=True)
    return rows


def part_compile(horizons, batch) -> list[dict]:
    import jax

    from jaxauv import simulate_batch
    from jaxauv.closed_loop import shared_leaves

    rows = []
    for mode in MODES:
        for steps in horizons:
            scenarios = ellipse_batch(mode, batch, steps)
            start = time.perf_counter()
            program = jax.jit(simulate_batch, static_argnames=("checkpoint", "record", "shared"))
            shared = shared_leaves(scenarios)
            program.lower(scenarios, False, record=False, shared=shared).compile()  # no cache
            rows.append({"defuzz": mode, "steps": steps, "batch": batch,
                         "compile_seconds": time.perf_counter() - start, "load": os.getloadavg()})
            seconds = rows[-1]["compile_seconds"]
            print(f"  compile {mode:8s} {steps:6d} steps: {seconds:.2f} s", flush=True)
    return rows


def part_gradient_compile(batch, steps) -> list[dict]:
    """Lower and compile time of a first gradient through the public ``simulate_batch``:
    ``value_and_grad`` of the batch-mean MSE with respect to the initial gains and to the
    whole fuzzy system (memberships, universes, rules), per defuzzifier, with and without
    ``checkpoint`` (what ``optimize.tune`` uses)."""
    import jax
    import jax.numpy as jnp

    from jaxauv import simulate_batch

    rows = []
    for target in ("gains", "system"):
        for mode in GRADIENT_MODES:
            for checkpoint in (False, True):
                scenarios = ellipse_batch(mode, batch, steps)

                def loss(system, scenarios=scenarios, checkpoint=checkpoint):
                    # One system shared by the batch, as tuning it would be.
                    system = jax.tree_util.tree_map(
                        lambda a: jnp.broadcast_to(a, (batch, *a.shape)), system
                    )
                    c = dataclasses.replace(scenarios.controller, system=system)
                    s = dataclasses.replace(scenarios, controller=c)
                    return jnp.mean(simulate_batch(s, checkpoint=checkpoint, record=False).mse)

                if target == "gains":
                    loss, x = gain_loss(scenarios, checkpoint)
                else:
                    x = jax.tree_util.tree_map(lambda a: a[0], scenarios.controller.system)
                start = time.perf_counter()
                jax.jit(jax.value_and_grad(loss)).lower(x).compile()
                seconds = time.perf_counter() - start
                rows.append({"target": target, "defuzz": mode, "checkpoint": checkpoint,
                             "batch": batch, "steps": steps, "compile_seconds": seconds,
                             "load": os.getloadavg()})
                print(f"  gradient compile {target:6s} {mode:14s} checkpoint={checkpoint!s:5s}: "
                      f"{seconds:.1f} s", flush=True)
    return rows


def gain_mse(scenarios, checkpoint=False):
    """Each realisation's MSE (B,) as a function of the initial gains {kp, ki, kd} (B, 3),
    through the public ``simulate_batch``, as a user would write it (the traced gains run
    batched, the leaves equal across the batch are kept once)."""
    import jaxauv

    def mse(gains):
        c = scenarios.controller
        controller = dataclasses.replace(c, gains=dataclasses.replace(c.gains, **gains))
        s = dataclasses.replace(scenarios, controller=controller)
        return jaxauv.simulate_batch(s, checkpoint=checkpoint, record=False).mse

    return mse


def gain_loss(scenarios, checkpoint=False):
    """``(loss, gains)``: ``gain_mse`` averaged over the batch, and the scenarios' own gains
    to evaluate it at."""
    import jax.numpy as jnp

    mse = gain_mse(scenarios, checkpoint)

    def loss(gains):
        return jnp.mean(mse(gains))

    g = scenarios.controller.gains
    return loss, {"kp": g.kp, "ki": g.ki, "kd": g.kd}


def _gain_loss(scenarios, checkpoint=False):
    """``gain_loss``'s loss and its ``value_and_grad``, each jitted, and the gains."""
    import jax

    loss, gains = gain_loss(scenarios, checkpoint)
    return jax.jit(loss), jax.jit(jax.value_and_grad(loss)), gains


def _require_finite(mode, batch, steps, loss, grad) -> None:
    """A diverged run makes the batch MSE NaN (``summarize`` never averages one in), and the
    gradient of a NaN loss is no gradient to time: refuse it."""
    import jax
    import numpy as np

    values = [np.asarray(loss), *map(np.asarray, jax.tree_util.tree_leaves(grad))]
    if not all(np.isfinite(v).all() for v in values):
        raise RuntimeError(
            f"gradient case {mode} B={batch} steps={steps}: loss {float(loss)} or its gradient "
            "is not finite (a run of the batch diverged); narrow ellipse_batch's spread"
        )


def part_gradient(cases, passes) -> list[dict]:
    """``value_and_grad`` of the batch MSE over the gains against the forward loss, per
    (defuzzifier, batch, steps) case, the two timed in alternation (best of ``passes``)."""
    import gc

    import jax

    rows = []
    for mode, batch, steps in cases:
        forward, vag, gains = _gain_loss(ellipse_batch(mode, batch, steps))
        loss, grad = jax.block_until_ready(vag(gains))  # compiles
        jax.block_until_ready(forward(gains))
        _require_finite(mode, batch, steps, loss, grad)
        timed = best_times_interleaved(
            {"forward": (forward, (gains,)), "vag": (vag, (gains,))}, passes
        )
        (tf, lf), (tg, lg) = timed["forward"], timed["vag"]
        rows.append({"defuzz": mode, "batch": batch, "steps": steps, "loss": float(loss),
                     "forward_seconds": tf,
                     "value_and_grad_seconds": tg, "ratio": tg / tf, "passes": passes,
                     "load_forward": lf, "load_value_and_grad": lg})
        print(f"  value_and_grad/forward {mode:14s} B={batch:5d}: {tg / tf:.2f}", flush=True)
        del forward, vag, gains, timed
        gc.collect()
        jax.clear_caches()
    return rows


def peak_rss_mib() -> float:
    """This process's peak resident set size [MiB]: VmHWM, which exec resets (``ru_maxrss``
    does not: a child started by ``subprocess`` inherits its parent's peak)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def device_peak_mib() -> float | None:
    """The peak of JAX's allocator on the default device [MiB] (a GPU's: the gradient lives
    there, not in this process's RSS); None on a CPU, which keeps no such count."""
    import jax

    stats = jax.devices()[0].memory_stats()
    return stats["peak_bytes_in_use"] / 2**20 if stats and "peak_bytes_in_use" in stats else None


def part_memory(batch, steps, checkpoint: bool, mode: str) -> dict:
    """One gradient in this (fresh) process: peak RSS, the device allocator's peak where it
    has one, and XLA's own memory estimate."""
    import jax

    start_rss = peak_rss_mib()
    _, vag, gains = _gain_loss(ellipse_batch(mode, batch, steps), checkpoint=checkpoint)
    compiled = vag.lower(gains).compile()
    compiled_rss = peak_rss_mib()
    analysis = compiled.memory_analysis()
    temp = getattr(analysis, "temp_size_in_bytes", 0)
    # The machine is shared: run the gradient only where XLA's own estimate leaves room.
    execute = temp < MEMORY_EXECUTE_LIMIT
    seconds = loss = None
    if execute:
        start = time.perf_counter()
        loss, grad = jax.block_until_ready(compiled(gains))
        seconds = time.perf_counter() - start
        _require_finite(mode, batch, steps, loss, grad)
        loss = float(loss)
    return {
        "defuzz": mode, "batch": batch, "steps": steps, "checkpoint": checkpoint,
        "executed": execute,
        "peak_rss_mib": peak_rss_mib(), "rss_before_mib": start_rss,
        "device_peak_mib": device_peak_mib(),
        "rss_after_compile_mib": compiled_rss,
        "xla_temp_mib": getattr(analysis, "temp_size_in_bytes", 0) / 2**20,
        "xla_argument_mib": getattr(analysis, "argument_size_in_bytes", 0) / 2**20,
        "loss": loss, "seconds": seconds, "load": os.getloadavg(),
    }


# -- driver -------------------------------------------------------------------------------


def _subprocess(args: list[str], host_devices: int | None = None) -> object:
    env = dict(os.environ)
    if host_devices is not None:
        flag = f"--xla_force_host_platform_device_count={host_devices}"
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {flag}".strip()
    out = subprocess.run(
        [sys.executable, __file__, *args], capture_output=True, text=True, env=env
    )
    if out.returncode:  # the child's own error, where its part's record can show it
        raise RuntimeError(
            f"{' '.join(args)} exited {out.returncode}:\n{out.stderr[-4000:]}"
        )
    for line in out.stdout.splitlines():
        if not line.startswith("RESULT "):
            print(line, flush=True)
    result = next(line for line in out.stdout.splitlines() if line.startswith("RESULT "))
    return json.loads(result[7:])


def _sizes(quick: bool, accelerator: bool = False) -> dict:
    if quick:
        return {"batches": [1, 64], "steps": 20, "numpy_batches": [1, 64], "numpy_steps": 3,
                "repeats": 1, "passes": 2, "fuzzy_points": 4096, "skfuzzy_points": 20,
                "horizons": [50, 100], "grad_cases": [(m, 8, 20) for m in GRADIENT_MODES],
                "sharded_batches": [64], "mem_batch": 8, "mem_steps": 40, "mc_n": 64,
                "compile_gradient_steps": 100}
    if accelerator:
        # B = 1 says nothing of a GPU; the NumPy baseline (on the host) at the target batch.
        return {"batches": [64, 1024, 4096, 16384, 65536], "steps": 200,
                "numpy_batches": [4096], "numpy_steps": 20, "repeats": 2, "passes": 3,
                "fuzzy_points": 2**20, "skfuzzy_points": 100, "horizons": [1000, 10000],
                # The targets' batch, and a larger one (XLA's temporaries for a gradient come to
                # about 1.7 kB per realisation and sample: 2.8 GB here).
                "grad_cases": [(m, 4096, 100) for m in GRADIENT_MODES] + [("exact", 16384, 100)],
                "sharded_batches": [], "mem_batch": 256, "mem_steps": 4000, "mc_n": 65536,
                "compile_gradient_steps": 9000}
    return {"batches": [1, 64, 1024, 4096, 16384], "steps": 200,
            "numpy_batches": [1, 64, 1024, 4096, 16384], "numpy_steps": 20,
            "repeats": 2, "passes": 5, "fuzzy_points": 65536, "skfuzzy_points": 100,
            "horizons": [1000, 10000], "sharded_batches": [4096, 16384],
            # The targets' batch (4096) too, at a horizon whose residuals fit in memory.
            "grad_cases": [(m, 64, 400) for m in GRADIENT_MODES]
            + [(m, 4096, 100) for m in GRADIENT_MODES],
            "mem_batch": 256, "mem_steps": 4000, "mc_n": 4096,
            "compile_gradient_steps": 9000}  # the paper's 450 s ellipse horizon


def table(results: dict) -> str:
    device = results.get("machine", {}).get("device_kind", "")
    lines = [f"closed loop, realisation-steps/s (ellipse fuzzy PID), device {device}",
             f"{'dtype':8s} {'defuzz':9s} {'B':>6s} {'jax':>12s} {'numpy':>10s} {'ratio':>7s}"]
    numpy_rate = {(r["defuzz"], r["batch"]): r["realisation_steps_per_s"]
                  for r in results.get("numpy", [])}
    for r in results.get("throughput", []):
        np_rate = numpy_rate.get((r["defuzz"], r["batch"])) if r["dtype"] == "float64" else None
        ratio = f"{r['realisation_steps_per_s'] / np_rate:7.0f}" if np_rate else ""
        np_col = f"{np_rate:10,.0f}" if np_rate else ""
        lines.append(f"{r['dtype']:8s} {r['defuzz']:9s} {r['batch']:6d} "
                     f"{r['realisation_steps_per_s']:12,.0f} {np_col:>10s} {ratio}")
    timed = {(r["defuzz"], r["batch"]) for r in results.get("throughput", [])}
    for r in results.get("numpy", []):  # those without a JAX row beside them (--parts)
        if (r["defuzz"], r["batch"]) not in timed:
            lines.append(f"numpy    {r['defuzz']:9s} {r['batch']:6d} {'':>12s} "
                         f"{r['realisation_steps_per_s']:10,.0f}")
    for r in results.get("sharded", []):
        lines.append(f"{r['dtype']:8s} {r['defuzz']:9s} {r['batch']:6d} "
                     f"{r['realisation_steps_per_s']:12,.0f}   sharded over {r['devices']} "
                     "host devices (one per core)")
    for r in results.get("montecarlo", []):
        lines.append(f"jaxauv.montecarlo {r['defuzz']:9s} n={r['n']}: "
                     f"{r['realisation_steps_per_s']:12,.0f} rs/s ({r['failures']} failed)")
    lines += ["fuzzy scheduler alone, points/s"] if "fuzzy" in results else []
    for r in results.get("fuzzy", []):
        sk = (f"  skfuzzy {r['skfuzzy_points_per_s']:8,.0f}  ratio {r['ratio']:,.0f}"
              if r["ratio"] is not None else "  (no scikit-fuzzy)")
        lines.append(f"  {r['defuzz']:9s} jax {r['points_per_s']:12,.0f}{sk}")
    lines += ["compile time [s]"] if "compile" in results else []
    for r in results.get("compile", []):
        lines.append(f"  {r['defuzz']:9s} {r['steps']:6d} steps: {r['compile_seconds']:.2f}")
    lines += ["first gradient, lower + compile [s]"] if "gradient_compile" in results else []
    for r in results.get("gradient_compile", []):
        lines.append(f"  {r['target']:6s} {r['defuzz']:14s} checkpoint={r['checkpoint']!s:5s} "
                     f"B={r['batch']} {r['steps']} steps: {r['compile_seconds']:.1f}")
    lines += ["value_and_grad / forward"] if "gradient" in results else []
    for r in results.get("gradient", []):
        lines.append(f"  {r['defuzz']:14s} B={r['batch']} {r['steps']} steps: {r['ratio']:.2f}")
    lines += ["gradient peak memory"] if "memory" in results else []
    for r in results.get("memory", []):
        rss = f"RSS {r['peak_rss_mib']:.0f} MiB" if r["executed"] else "not run (estimate too big)"
        if r["executed"] and r.get("device_peak_mib") is not None:
            rss += f", device peak {r['device_peak_mib']:.0f} MiB"
        lines.append(f"  checkpoint={r['checkpoint']!s:5s} B={r['batch']} {r['steps']} steps: "
                     f"{rss}, XLA temp {r['xla_temp_mib']:.0f} MiB")
    lines += [f"{part} failed: {error.splitlines()[-1]}"
              for part, error in results.get("errors", {}).items()]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run")
    p.add_argument("--accelerator", action="store_true",
                   help="on JAX's default device (a GPU) at its sizes, B up to 65,536")
    p.add_argument("--parts", default=None,
                   help=f"comma-separated, of {', '.join(PARTS)}; default all (on an "
                   "accelerator all but sharded, the split over host devices)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"default {RESULTS.name}; {QUICK_RESULTS.name} with --quick; "
                   f"{ACCELERATOR_RESULTS.name} with --accelerator")
    p.add_argument("--part", help=argparse.SUPPRESS)  # internal: run one part in this process
    p.add_argument("--x64", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--checkpoint", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    _x64(bool(args.x64))
    z = _sizes(args.quick, args.accelerator)
    default_parts = [q for q in PARTS if not (args.accelerator and q == "sharded")]
    parts = args.parts.split(",") if args.parts else default_parts
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        p.error(f"unknown part(s) {', '.join(unknown)}; the parts are {', '.join(PARTS)}")
    if args.parts and args.out is None and args.part is None:
        p.error("--parts makes a partial run: name its file with --out")

    # The parts that also run as a subprocess of the full run (``--part``, internal).
    in_process = {
        "throughput": lambda: part_throughput(z["batches"], z["steps"], z["passes"]),
        "sharded": lambda: part_sharded(z["sharded_batches"], z["steps"], z["passes"]),
        "memory": lambda: part_memory(
            z["mem_batch"], z["mem_steps"], bool(args.checkpoint), "exact"
        ),
    }
    if args.part in in_process:
        print("RESULT " + json.dumps(in_process[args.part]()))
        return 0

    sizes = [*(["--quick"] if args.quick else []), *(["--accelerator"] if args.accelerator else [])]
    runs = {
        "throughput": ("float64 throughput, then float32 (a subprocess, x64 off)", lambda: (
            in_process["throughput"]()
            + _subprocess(["--part", "throughput", "--x64", "0", *sizes])
        )),
        "sharded": ("float64 throughput sharded over the cores as host devices (subprocess)",
                    lambda: _subprocess(["--part", "sharded", *sizes],
                                        host_devices=os.cpu_count())),
        "montecarlo": ("jaxauv.montecarlo", lambda: part_montecarlo(z["mc_n"], z["steps"])),
        "numpy": ("NumPy baseline", lambda: part_numpy(
            z["numpy_batches"], z["numpy_steps"], max(1, z["repeats"] - 1)
        )),
        "fuzzy": ("fuzzy scheduler", lambda: part_fuzzy(
            z["fuzzy_points"], z["skfuzzy_points"], z["repeats"]
        )),
        "compile": ("compile time", lambda: part_compile(z["horizons"], 64)),
        "gradient_compile": ("first gradient's compile time",
                             lambda: part_gradient_compile(64, z["compile_gradient_steps"])),
        "gradient": ("value_and_grad", lambda: part_gradient(z["grad_cases"], z["passes"])),
        "memory": ("gradient memory (subprocesses)", lambda: [
            _subprocess(["--part", "memory", "--checkpoint", str(c), *sizes]) for c in (0, 1)
        ]),
    }
    results = {"machine": machine_info(), "load_start": os.getloadavg(), "sizes": z,
               "parts": parts, "errors": {}}
    for part in parts:
        title, run = runs[part]
        print(title, flush=True)
        try:
            results[part] = run()
        except Exception:  # recorded, and the run exits 1 at the end
            # One part's failure (say, memory on a small device) leaves the others' figures.
            results["errors"][part] = traceback.format_exc()
            print(results["errors"][part], file=sys.stderr, flush=True)
    results["load_end"] = os.getloadavg()
    text = table(results)
    print(text)
    results["table"] = text
    if args.out is None:  # a smoke run never overwrites the committed full run
        args.out = (QUICK_RESULTS if args.quick
                    else ACCELERATOR_RESULTS if args.accelerator else RESULTS)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 1 if results["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
