"""Whether ``jax.jit`` tells apart two PyTree types of the same shape.

``jit`` finds the program compiled for a call by its arguments' tree structure. In jax 0.10 the
structures of two ``jax.tree_util.register_dataclass`` types with as many fields compare equal,
though their hashes differ, so in a few calls in a thousand, where the two hashes meet in the
cache's table, a call with the second type runs the program traced for the first. This script
makes ``--trials`` fresh jitted functions and calls each with one type, then the other (with
the trial's number as a static argument, so that each trial's hashes differ):

- ``register_dataclass``: ``Double(x)`` and ``Triple(y)``, one field each, whose ``__call__``
  return 2x and 3y;
- ``jaxauv``: the ``TanhPath`` and ``HelixPath`` of the paper's defaults, four fields each,
  called at s = 10 (``jaxauv.pytree_dataclass`` registers them as custom nodes, whose
  structures compare their types).

It prints whether the two types' structures compare equal and in how many trials the second
call returned the first type's result::

    python experiments/jit_cache_types.py                # --trials 1000
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent)]


def _dataclass_pair():
    """Two fresh ``register_dataclass`` types of one field."""
    import jax

    @dataclasses.dataclass(frozen=True)
    class Double:
        x: float

        def __call__(self):
            return 2.0 * self.x

    @dataclasses.dataclass(frozen=True)
    class Triple:
        y: float

        def __call__(self):
            return 3.0 * self.y

    for cls, field in ((Double, "x"), (Triple, "y")):
        jax.tree_util.register_dataclass(cls, data_fields=[field], meta_fields=[])
    return Double(1.0), Triple(1.0)


def _count(first, second, call, trials: int) -> tuple[bool, int]:
    """(structures equal, trials in which the second call returned the first's result)."""
    import jax
    import numpy as np

    expected = np.asarray(call(second))
    wrong = 0
    for trial in range(trials):
        # A fresh function has an empty cache; the trial's number, a static argument, moves
        # both calls' hashes, so each trial is another draw of where they fall in the table.
        f = jax.jit(lambda p, tag: call(p), static_argnums=1)
        f(first, trial)
        wrong += not np.array_equal(np.asarray(f(second, trial)), expected)
    same = jax.tree_util.tree_structure(first) == jax.tree_util.tree_structure(second)
    return same, wrong


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=1000)
    args = p.parse_args(argv)
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import jaxauv

    print(f"jax {jax.__version__}, {args.trials} trials each")
    first, second = _dataclass_pair()
    cases = {
        "register_dataclass Double / Triple": (first, second, lambda p: p()),
        "jaxauv TanhPath / HelixPath": (
            jaxauv.TanhPath(), jaxauv.HelixPath(), lambda p: p(jnp.asarray(10.0))
        ),
    }
    for name, (a, b, call) in cases.items():
        start = time.perf_counter()
        same, wrong = _count(a, b, call, args.trials)
        print(f"{name}: structures equal {same}; the second type got the first's program in "
              f"{wrong} of {args.trials} ({time.perf_counter() - start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
