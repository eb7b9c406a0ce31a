"""float64 unless asked otherwise: a run traced with ``jax_enable_x64`` off warns once with
``jaxauv.Float32Warning``, and not when float32 is asked for (``JAX_ENABLE_X64=0``) or x64 is on.

x64 is process-wide and on in this process (conftest), so the x64-off side runs in a subprocess,
as a user's script without the flag would.
"""

import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import pytest
from _private import rearm_float32_warning

import jaxauv
from jaxauv import precision

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import json, os, sys, warnings
    import jax
    import jaxauv
    sys.path.insert(0, "tests")
    from _private import rearm_float32_warning

    def runs(*durations):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for d in durations:
                tr = jaxauv.simulate(jaxauv.paper_scenario("ellipse", "pid1", duration=d))
        return [str(w.message) for w in caught if w.category is jaxauv.Float32Warning], str(
            tr.state.dtype)

    out = {"x64": jax.config.jax_enable_x64, "default": runs(0.5, 1.0)}
    rearm_float32_warning()
    os.environ["JAX_ENABLE_X64"] = "0"  # float32 asked for
    out["asked"] = runs(1.5)
    print(json.dumps(out))
    """
)


@pytest.mark.slow
def test_float32_warns_once_unless_asked_for():
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert out["x64"] is False
    messages, dtype = out["default"]
    assert dtype == "float32"
    assert messages == [precision.MESSAGE]  # two runs, two compilations, one warning
    assert "jax_enable_x64" in messages[0] and "float32" in messages[0]
    assert out["asked"] == [[], "float32"]


def test_no_warning_in_float64():
    rearm_float32_warning()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tr = jaxauv.simulate(jaxauv.paper_scenario("ellipse", "pid1", duration=0.75))
    assert str(tr.state.dtype) == "float64"
    assert not [w for w in caught if w.category is jaxauv.Float32Warning]
