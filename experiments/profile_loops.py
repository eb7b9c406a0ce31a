"""Where a batch run's time goes: XLA:CPU kernel time per compiled loop and per source file.

Profiles one call of the benchmark's loss (``experiments/benchmark.py``: the batch MSE of the
paper's ellipse fuzzy PID as a function of the initial gains), its forward pass or its
``value_and_grad``, with ``jax.profiler.trace``, and sums the trace's kernel times by the
``while`` loop that runs them (a gradient compiles to two: the forward loop, which also
computes and stores the residuals, and the backward loop) and by the source file most of each
kernel's instructions come from (XLA's stack-frame metadata)::

    python experiments/profile_loops.py                          # value_and_grad, exact, B = 4096
    python experiments/profile_loops.py --what forward --top 10
    python experiments/profile_loops.py --defuzz centroid --batch 64 --steps 400
    python experiments/profile_loops.py --controller pid2      # the same loop, no scheduler

Kernel times are thread time: XLA:CPU splits large kernels over both cores and runs a step's
independent kernels concurrently, so a loop's sum is not its wall time (a change that shrinks
the sum can leave the wall time as it was). Compare sums within one run, and for what a
gradient costs read the first line, the wall time of the forward pass and of reverse mode's
two parts (``jax.vjp``'s primal-and-residuals pass and the pullback), interleaved.
Source files are named by their path in the repository. The fuzzy scheduler's kernels are
attributed to ``jaxauv/fuzzy/_scheduler.py`` as a whole (its JVP rule's frames end at the
``custom_jvp`` call there); the backward loop's kernels of the plant's and the guidance's JVP
rules are counted under ``jaxauv/closed_loop.py``, whose sample step and RK4 stages call
``jaxauv.plant.dynamics`` and ``jaxauv.guidance.guidance``.
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import os
import re
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]
# Asks XLA:CPU for per-kernel trace events (jaxlib 0.10 emits them without it too); read
# when JAX starts, so set before it is imported.
os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_cpu_enable_xprof_traceme=true"

_TABLES = ("FileNames", "FunctionNames", "FileLocations", "StackFrames")


def _computations(hlo: str) -> dict[str, list[str]]:
    """Each HLO computation's instruction lines, by name."""
    out, current = {}, None
    for line in hlo.splitlines():
        head = re.match(r"^(?:ENTRY )?%([\w.\-]+) ", line)
        if head and line.rstrip().endswith("{"):
            current = head.group(1)
            out[current] = []
        elif current and line.strip() == "}":
            current = None
        elif current:
            out[current].append(line)
    return out


def _source_label(name: str) -> str:
    """A source file as the report names it: its path in the repository when it is there
    (``jaxauv/plant.py``, ``jaxauv/fuzzy/_derivatives.py``), else its file name."""
    path = Path(name)
    try:
        return path.resolve().relative_to(HERE.parent).as_posix()
    except ValueError:
        return path.name


def _frame_files(hlo: str) -> dict[int, str]:
    """Stack-frame id -> the source file of that frame, from the module's metadata tables."""
    tables = {name: {} for name in _TABLES}
    table = None
    for line in hlo.splitlines():
        if line in _TABLES:
            table = line
            continue
        row = re.match(r"(\d+) (.*)", line) if table else None
        if not row:
            table = None
            continue
        fields = dict(re.findall(r"(\w+)=(\d+)", row.group(2)))
        tables[table][int(row.group(1))] = fields or row.group(2).strip('"')
    files = {i: _source_label(name) for i, name in tables["FileNames"].items()}
    locations = {i: files.get(int(f["file_name_id"]), "?")
                 for i, f in tables["FileLocations"].items()}
    return {i: locations.get(int(f["file_location_id"]), "?")
            for i, f in tables["StackFrames"].items()}


def _kernel_owners(hlo: str):
    """For each instruction in a ``while`` body: (loop label, source file of its kernel)."""
    comps = _computations(hlo)
    frames = _frame_files(hlo)
    owners = {}
    for k, body in enumerate(re.findall(r"body=%([\w.\-]+)", hlo)):
        for line in comps.get(body, []):
            name = re.match(r"\s*%([\w.\-]+) = ", line)
            if not name:
                continue
            called = re.search(r"calls=%([\w.\-]+)", line)
            inside = comps.get(called.group(1), []) if called else []
            votes = collections.Counter(
                frames.get(int(f), "?")
                for inner in inside
                for f in re.findall(r"stack_frame_id=(\d+)", inner)
            )
            own = re.search(r"stack_frame_id=(\d+)", line)
            if not votes and own:
                votes[frames.get(int(own.group(1)), "?")] += 1
            owners[name.group(1)] = (f"loop {k}", votes.most_common(1)[0][0] if votes else "?")
    return owners


def _print_wall_split(benchmark, loss, forward, gains, passes: int = 3) -> None:
    """Wall time of the forward pass ``forward`` (``loss`` jitted), of reverse mode's forward
    part (the primal and its residuals, ``jax.vjp`` of ``loss``, not jitted, as
    ``value_and_grad`` differentiates it) and of its backward part (the pullback), best of
    ``passes`` interleaved."""
    import jax
    import jax.numpy as jnp

    primal_and_residuals = jax.jit(lambda x: jax.vjp(loss, x))
    _, pullback = primal_and_residuals(gains)
    backward = jax.jit(lambda f: f(jnp.ones(())))
    times = benchmark.best_times_interleaved(
        {"forward": (forward, (gains,)), "vjp forward": (primal_and_residuals, (gains,)),
         "vjp backward": (backward, (pullback,))},
        passes,
    )
    base = times["forward"][0]
    print("wall: " + ", ".join(f"{k} {t:.3f} s ({t / base:.1f}x)" for k, (t, _) in times.items()))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--what", default="vag", choices=["vag", "forward"])
    p.add_argument("--defuzz", default="exact", choices=["exact", "centroid", "centre_of_sets"])
    p.add_argument("--controller", default="fuzzy", choices=["fuzzy", "pid1", "pid2"],
                   help="the paper's controller (a PID has no scheduler; --defuzz unused)")
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--top", type=int, default=0, help="largest kernels to list per loop")
    args = p.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import benchmark

    loss, gains = benchmark.gain_loss(
        benchmark.ellipse_batch(args.defuzz, args.batch, args.steps, controller=args.controller)
    )
    forward, vag = jax.jit(loss), jax.jit(jax.value_and_grad(loss))
    if args.what == "vag":
        _print_wall_split(benchmark, loss, forward, gains)
    compiled = (vag if args.what == "vag" else forward).lower(gains).compile()
    owners = _kernel_owners(compiled.as_text())
    jax.block_until_ready(compiled(gains))  # warm-up, untraced

    with tempfile.TemporaryDirectory() as trace_dir:
        with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
            jax.block_until_ready(compiled(gains))
        (trace,) = Path(trace_dir).rglob("*perfetto_trace.json.gz")
        events = json.load(gzip.open(trace))
    events = events["traceEvents"] if isinstance(events, dict) else events

    by_file = collections.defaultdict(collections.Counter)
    by_kernel = collections.defaultdict(collections.Counter)
    runs = collections.Counter()
    for e in events:
        if e.get("ph") != "X" or e["name"] not in owners:
            continue
        loop, source = owners[e["name"]]
        by_file[loop][source] += e.get("dur", 0) / 1e3
        by_kernel[loop][e["name"]] += e.get("dur", 0) / 1e3
        runs[loop] += 1
    case = args.defuzz if args.controller == "fuzzy" else args.controller
    print(f"{args.what}, {case}, B = {args.batch}, {args.steps} steps: kernel time in ms")
    for loop in sorted(by_file):
        total = sum(by_file[loop].values())
        print(f"{loop}: {total:,.0f} ms over {runs[loop] / args.steps:.0f} kernel runs per step; "
              + ", ".join(f"{f} {t:,.0f}" for f, t in by_file[loop].most_common()))
        for name, t in by_kernel[loop].most_common(args.top):
            print(f"    {t:8.1f}  {name}  ({owners[name][1]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
