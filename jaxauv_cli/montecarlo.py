"""``jaxauv montecarlo SCENARIO --n 4096 --out DIR``: a Monte Carlo study of a scenario file.

Runs ``jaxauv.montecarlo`` on the scenario (each ``[[montecarlo.compare]]`` controller on the
same realisations) with the file's ``[montecarlo]`` table or the documented defaults, a
progress bar on stderr, and writes ``metrics.npz``, ``summary.json`` and three figures. With
``--distributed`` (or ``--coordinator``, ``--num-processes``, ``--process-id``) each process
it is started in joins first (``jax.distributed.initialize``), and process 0 alone writes.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time
import warnings
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxauv import monte_carlo as mc
from jaxauv import plots
from jaxauv import uncertainty as unc
from jaxauv.precision import Float32Warning
from jaxauv_cli.common import (
    PROG,
    SCENARIO_HELP,
    CommandError,
    one_line,
    output_failure,
    start_outputs,
    write_json,
)
from jaxauv_cli.interrupts import exit_on_signal
from jaxauv_cli.progress import ProgressBar

MAX_MEMORY_BUDGET_MIB = float(1 << 30)  # --memory-budget: 1 PiB, beyond any device

COMMAND = "montecarlo"
_HELP_DEFAULTS = f"""\
Without a [montecarlo] table in the scenario file the study uses these defaults
(uncertainty.DEFAULT_TABLE): n = {unc.DEFAULT_N}, seed = {unc.DEFAULT_SEED},
settle_threshold = {unc.DEFAULT_SETTLE_THRESHOLD} m; paper disturbance (if the scenario has
one): amplitude a in [0, 0.3], phase in [0, 2 pi], coefficient scale in [0.5, 1.5];
model error: each controller-model parameter x U[0.9, 1.1]; initial state: uniform
+-(1, 1, 0.5) m position, +-0.05 rad heading, +-0.1 m/s surge. A table that names none of
the models (disturbance, current, model_error, initial) gets these models too.
Command-line options override the table's n, seed and chunk_size.

[[montecarlo.compare]] entries (a label and controller keys) run the same realisations with
each controller; MSE histograms and envelopes then show one per controller.

Writes into DIR: metrics.npz (per-realisation metrics, status, draws; keys prefixed
"<label>/" when several controllers), summary.json (mean, std, p5/p50/p95 over the
successful realisations; failure count and rate), envelope.png, mse_histogram.png,
failure_rate.png. Settling time: last time ||e|| > settle_threshold, plus one period.
"""


def register(subparsers) -> None:
    """Add the ``montecarlo`` command to ``jaxauv``'s subparsers."""
    p = subparsers.add_parser(
        COMMAND,
        help="robustness statistics over many uncertain realisations of a scenario",
        description="Run a Monte Carlo study of a scenario file: chunked, sharded over all "
        "JAX devices, with a progress bar on stderr.",
        epilog=_HELP_DEFAULTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(p)
    p.set_defaults(func=run_command)


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario",
        metavar="SCENARIO",
        help=SCENARIO_HELP,
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--n", type=int, default=None, help="realisations (default: the table's n)")
    p.add_argument("--seed", type=int, default=None, help="PRNG seed (default: the table's)")
    p.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        metavar="C",
        help="realisations per compiled call (default: from the memory budget)",
    )
    p.add_argument(
        "--memory-budget",
        type=float,
        default=mc.DEFAULT_MEMORY_BUDGET / 2**20,
        metavar="MIB",
        help="device memory per chunk [MiB] (default %(default)g)",
    )
    p.add_argument(
        "--duration", type=float, default=None, help="replace the scenario's duration [s]"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--float32",
        action="store_true",
        help="single precision (default float64): about twice the realisations per second on "
        "a CPU; the same seed then draws other realisations (JAX's random draws depend on the "
        "dtype), so compare statistics, not members",
    )
    group = p.add_argument_group(
        "several processes (hosts)",
        # Line breaks by hand: the parser's formatter keeps descriptions as written.
        "Start the same command in every process: each joins with\n"
        "jax.distributed.initialize() before anything else, each chunk is sharded over all\n"
        "processes' devices, and process 0 alone writes DIR and the progress bar. Under SLURM,\n"
        "Open MPI, Kubernetes or Cloud TPU, --distributed alone finds the coordinator, the\n"
        "process count and this process's id; elsewhere give all three.",
    )
    group.add_argument("--distributed", action="store_true", help="join a multi-process run")
    group.add_argument(
        "--coordinator", metavar="HOST:PORT", default=None, help="process 0's address"
    )
    group.add_argument(
        "--num-processes", type=int, default=None, metavar="N", help="how many processes"
    )
    group.add_argument(
        "--process-id", type=int, default=None, metavar="I", help="this one's, 0 ... N-1"
    )


def write_outputs(out, results: Mapping[str, mc.MonteCarloResult], meta: dict) -> None:
    """``metrics.npz``, ``summary.json`` and the three PNG figures into ``out``: a
    ``jaxauv.outputs.RunOutputs`` (committed by the caller) or a directory; every file is
    written atomically."""
    from jaxauv import outputs

    if not isinstance(out, outputs.RunOutputs):
        with outputs.RunOutputs(out, COMMAND, {"scenario": meta.get("scenario")}) as run:
            write_outputs(run, results, meta)
            run.commit()
        return
    several = len(results) > 1
    arrays: dict[str, np.ndarray] = {"labels": np.array(list(results))}
    for label, r in results.items():
        prefix = f"{label}/" if several else ""
        for name in (*mc.METRICS, "settled"):
            arrays[prefix + name] = np.asarray(getattr(r, name))
        arrays[prefix + "diverged"] = np.asarray(r.status.diverged)
        arrays[prefix + "first_bad"] = np.asarray(r.status.first_bad)
        if r.error_norm is not None:
            ok = r.error_norm[r.ok]
            arrays[prefix + "envelope_t"] = r.t
            if ok.shape[0]:
                arrays[prefix + "envelope_p5_p50_p95"] = np.percentile(ok, mc.PERCENTILES, axis=0)
    first = next(iter(results.values()))
    for name, values in first.draws.items():  # the same realisations for every controller
        arrays[f"draws/{name}"] = np.asarray(values)
    out.savez("metrics.npz", **arrays)

    summary = dict(meta)
    summary["controllers"] = {label: r.statistics() for label, r in results.items()}
    summary["definitions"] = {
        "statistics": "over the successful (non-diverged) realisations only; std with ddof 1",
        "settling_time": "(k*+1) T, k* the last sample with ||e|| > settle_threshold; the "
        "duration (and not settled) if still outside at the end; 0 if never outside",
        "control_effort": "mean over samples of ||tau||^2",
    }
    write_json(out, "summary.json", summary)

    plots.save_into(out, plots.envelope_figure(results), "envelope.png")
    plots.save_into(out, plots.mse_histogram_figure(results), "mse_histogram.png")
    plots.save_into(out, plots.failure_rate_figure(results), "failure_rate.png")


def run_command(args: argparse.Namespace) -> int:
    """``jaxauv montecarlo``: 0 on success, 2 (one line on stderr) on a user's mistake.

    Sets ``jax_enable_x64`` for the run (off with ``--float32``) and puts it back after."""
    x64 = jax.config.jax_enable_x64
    try:
        jax.config.update("jax_enable_x64", not args.float32)  # float64 by default
        with warnings.catch_warnings():
            if args.float32:  # asked for: no Float32Warning
                warnings.simplefilter("ignore", Float32Warning)
            return _run(args)
    except CommandError as err:
        print(f"{PROG} {COMMAND}: error: {one_line(str(err))}", file=sys.stderr)
        return err.exit_status
    finally:
        jax.config.update("jax_enable_x64", x64)


def _join_processes(args: argparse.Namespace) -> None:
    """``jax.distributed.initialize`` from the command's options, if it is asked for; it must
    come before any JAX array exists (reading the scenario file makes some)."""
    given = {
        "coordinator_address": args.coordinator,
        "num_processes": args.num_processes,
        "process_id": args.process_id,
    }
    if not args.distributed and all(v is None for v in given.values()):
        return
    for name, value, minimum in (
        ("--num-processes", args.num_processes, 1),
        ("--process-id", args.process_id, 0),
    ):
        if value is not None and value < minimum:
            raise CommandError(f"{name} is {value}; expected an integer >= {minimum}")
    try:
        jax.distributed.initialize(**{k: v for k, v in given.items() if v is not None})
    except (RuntimeError, ValueError) as err:
        raise CommandError(f"cannot join the distributed run: {err}") from None


def _run(args: argparse.Namespace) -> int:
    _join_processes(args)
    leader = jax.process_index() == 0  # the one process that writes
    try:
        runs, table = mc.load_study(args.scenario, args.duration)
    except (ValueError, OSError) as err:
        raise CommandError(str(err)) from None
    table = table or {}
    n = args.n if args.n is not None else table.get("n", unc.DEFAULT_N)
    seed = args.seed if args.seed is not None else table.get("seed", unc.DEFAULT_SEED)
    chunk = args.chunk_size if args.chunk_size is not None else table.get("chunk_size")
    threshold = table.get("settle_threshold", unc.DEFAULT_SETTLE_THRESHOLD)
    _check_flags(n, seed, chunk, args.memory_budget)
    out = pathlib.Path(args.out)
    settings = {
        "scenario": str(args.scenario),
        "n": n,
        "seed": seed,
        "chunk_size": chunk,
        "memory_budget_mib": args.memory_budget,
        "duration": args.duration,
        "float32": bool(args.float32),
        "montecarlo_table": bool(table),
    }
    run = start_outputs(out, COMMAND, settings) if leader else None
    try:
        with exit_on_signal(
            f"jaxauv {COMMAND}", lambda: f"nothing written; {out} keeps its earlier run"
        ):
            return _study(args, runs, table, n, seed, chunk, threshold, out, run, leader)
    finally:
        if run is not None:
            run.abort()  # a no-op after the commit


def _check_flags(n, seed, chunk, memory_budget) -> None:
    """The counts and sizes of a study (from flags or the table), before anything runs."""
    if not 1 <= n <= unc.MAX_N:
        raise CommandError(f"--n is {n}; expected an integer in 1 ... {unc.MAX_N} (realisations)")
    if not 0 <= seed <= unc.MAX_SEED:
        raise CommandError(
            f"--seed is {seed}; expected an integer in 0 ... {unc.MAX_SEED} (32 bits)"
        )
    if chunk is not None and chunk < 1:
        raise CommandError(
            f"--chunk-size is {chunk}; expected an integer >= 1 (at most --n is used)"
        )
    if not (math.isfinite(memory_budget) and 0 < memory_budget <= MAX_MEMORY_BUDGET_MIB):
        raise CommandError(
            f"--memory-budget is {memory_budget!r}; expected a finite number of MiB in "
            f"(0, {MAX_MEMORY_BUDGET_MIB}]"
        )


def _study(args, runs, table, n, seed, chunk, threshold, out, run, leader) -> int:
    """Run a checked study and, on the leader, commit its outputs."""
    try:
        specs = [unc.spec_from_table(table or None, s) for _, s in runs]
        for (_, s), spec in zip(runs, specs, strict=True):
            unc.check_applicable(s, spec)
    except ValueError as err:
        raise CommandError(f"{args.scenario}: {err}") from None

    started = time.perf_counter()
    results: dict[str, mc.MonteCarloResult] = {}
    for (label, scenario), spec in zip(runs, specs, strict=True):
        show = leader and not args.quiet
        bar = ProgressBar(f"{label}: " if len(runs) > 1 else "") if show else None
        try:
            results[label] = mc.montecarlo(
                scenario,
                n,
                seed,
                uncertainty=spec,
                chunk_size=chunk,
                memory_budget_bytes=int(args.memory_budget * 2**20),
                trajectories=True,
                downsample=table.get("downsample"),
                settle_threshold=threshold,
                progress=bar,
            )
        except ValueError as err:  # a size the budget cannot hold, say
            raise CommandError(f"{args.scenario}: {err}") from None
    wall = time.perf_counter() - started
    first = next(iter(results.values()))
    meta = {
        "scenario": str(args.scenario),
        "n": n,
        "seed": seed,
        "wall_time_s": wall,
        "compile_time_s": {k: r.compile_time for k, r in results.items()},
        "run_time_s": {k: r.run_time for k, r in results.items()},
        "chunk_size": first.chunk_size,
        "n_chunks": first.n_chunks,
        "devices": first.n_devices,
        "processes": jax.process_count(),
        "dtype": str(np.dtype(jnp.result_type(float))),
        "duration_s": first.duration,
        "settle_threshold_m": threshold,
        "montecarlo_table": "given" if table else "defaults (uncertainty.DEFAULT_TABLE)",
    }
    if not leader:
        return 0
    try:
        write_outputs(run, results, meta)
        run.commit()
    except OSError as err:
        run.abort()
        raise output_failure(err, out) from None
    for label, r in results.items():
        s = r.statistics()
        mse = s["metrics"]["mse"]
        print(
            f"{label}: {s['successful']}/{r.n} ok, {r.failures} diverged "
            f"({100 * r.failure_rate:.1f} %); MSE median {mse['p50']:.4g} m^2 "
            f"[p5 {mse['p5']:.4g}, p95 {mse['p95']:.4g}]",
            file=sys.stderr,
        )
    print(f"wrote {out}/metrics.npz, summary.json and 3 figures in {wall:.1f} s", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m jaxauv_cli.montecarlo SCENARIO.toml ...`` (the same as ``jaxauv montecarlo``)."""
    parser = argparse.ArgumentParser(
        prog=f"jaxauv {COMMAND}",
        epilog=_HELP_DEFAULTS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(parser)
    return run_command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
