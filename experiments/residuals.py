"""What reverse mode stores per realisation and control sample, by the source line that makes it.

A gradient through the closed loop keeps, for every sample of the ``lax.scan``, the residuals
of one sample step (the values its backward step reads) in stacked buffers; their count per
realisation-step sets the gradient's memory traffic. This prints them for one step of the
paper's ellipse fuzzy PID, laid out as the batch runs (lanes last), differentiated with
respect to the initial gains as ``experiments/benchmark.py``'s gradient rows are::

    python experiments/residuals.py                 # exact centroid
    python experiments/residuals.py --defuzz centroid --top 20

Counts are JAX's (``jax.ad_checkpoint.print_saved_residuals``), before XLA fuses and
deduplicates them; the benchmark's memory row gives XLA's own total.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import io
import math
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]


def saved_residuals(defuzz: str) -> collections.Counter:
    """Residual values per realisation and sample, by the source line that makes them."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import benchmark
    from jax.ad_checkpoint import print_saved_residuals

    from jaxauv import closed_loop as cl

    lanes = 8
    scenarios = benchmark.ellipse_batch(defuzz, lanes, 5)
    shared = cl.shared_leaves(scenarios)
    paths = jax.tree_util.tree_leaves_with_path(scenarios)
    traced = {i for i, (path, _) in enumerate(paths) if ".gains." in jax.tree_util.keystr(path)}
    shared = tuple(False if i in traced else s for i, s in enumerate(shared))

    def one_step(gains, X):
        c = scenarios.controller
        controller = dataclasses.replace(c, gains=dataclasses.replace(c.gains, **gains))
        s = dataclasses.replace(scenarios, controller=controller)
        axes = cl.batch_axes(s, shared)
        s = cl.unbatch_shared(s, axes)
        held = jax.tree_util.tree_map(lambda h: h[1], cl.held_lanes(s, axes))
        s = cl.to_lanes(s, axes)
        carry = cl.init(s, lanes)._replace(X=X)
        new, _ = cl.step(s, carry, (jnp.int32(1), held))
        return jnp.sum(new.sums) + jnp.sum(new.X)

    g = scenarios.controller.gains
    X = jnp.moveaxis(jnp.asarray(scenarios.initial_state), 0, -1)
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        print_saved_residuals(one_step, {"kp": g.kp, "ki": g.ki, "kd": g.kd}, X)

    by_line = collections.Counter()
    for line in text.getvalue().splitlines():
        m = re.match(r"\s*\w+\[([\d,\s]*)\]\s+(.*)", line)
        if not m:
            continue
        shape = [int(x) for x in m.group(1).split(",") if x.strip()]
        if not shape or shape[-1] != lanes:  # per-lane values only (not the shared leaves)
            continue
        source = re.sub(r"\s+", " ", m.group(2)).replace(str(HERE.parent) + "/", "")
        by_line[source] += math.prod(shape) / lanes
    return by_line


def by_file(by_line: collections.Counter) -> collections.Counter:
    """``saved_residuals``' counts summed by source file."""
    files = collections.Counter()
    for source, count in by_line.items():
        found = re.search(r"from (\S+\.py)", source)
        files[found.group(1) if found else "?"] += count
    return files


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--defuzz", default="exact", choices=["exact", "centroid", "centre_of_sets"])
    p.add_argument("--top", type=int, default=15, help="source lines to list")
    args = p.parse_args(argv)

    by_line = saved_residuals(args.defuzz)
    total = sum(by_line.values())
    print(f"{args.defuzz}: {total:,.0f} residual values per realisation and sample; by file: "
          + ", ".join(f"{name} {count:,.0f}" for name, count in by_file(by_line).most_common()))
    for source, count in by_line.most_common(args.top):
        print(f"{count:8.0f}  {source}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
