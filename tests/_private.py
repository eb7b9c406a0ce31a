"""The private jaxauv names the tests use, in one place.

The tests use the public API everywhere else. Each name here tests something the public API
does not expose on its own; when one is renamed or made public, this is the one file to change.
"""

from jaxauv import precision

# The plant's state rate under a held control, as the RK4 stages evaluate it: compared with
# SciPy's solve_ivp in test_plant.
from jaxauv.closed_loop import _state_rate as _state_rate

# The Monte Carlo engine's pieces, to compile one chunk's program alone and compare XLA's
# memory analysis with the per-realisation estimate (test_montecarlo), and the chunk-size
# check on its own (test_faults).
from jaxauv.monte_carlo import _checked_chunk as _checked_chunk
from jaxauv.monte_carlo import _mesh as _mesh
from jaxauv.monte_carlo import _program as _program
from jaxauv.monte_carlo import _sampled_chunk_args as _sampled_chunk_args
from jaxauv.monte_carlo import _trajectory_fields as _trajectory_fields


def rearm_float32_warning() -> None:
    """Let ``jaxauv.Float32Warning`` fire again in this process (it warns once per process)."""
    precision._warned = False
