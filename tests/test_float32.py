"""float32, the option beside the float64 default: the closed loop in single precision against
float64 on the paper's runs, and ``jaxauv montecarlo --float32``.

``jax_enable_x64`` is process-wide, so the float32 side runs in a subprocess with it off (as a
user's script without the flag would), and this process computes the float64 side.
"""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import jaxauv
from jaxauv import metrics
from jaxauv.scenario import build_scenario
from jaxauv.scenario_file import load_config, validate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "jaxauv" / "scenarios"

# One of each defuzzifier the fuzzy PID can use, and a model-based controller.
CASES = (("ellipse_fuzzy", "exact"), ("tanh_fuzzy", "centroid"), ("tanh_bs2", None))


def case_scenario(name: str, defuzz: str | None):
    config = load_config(SCENARIOS / f"{name}.toml")
    if defuzz is not None:
        config["fuzzy"]["defuzz"] = defuzz
        config = validate(config, source=f"{name} with defuzz {defuzz}")
    return build_scenario(config)


SCRIPT = textwrap.dedent(
    """
    import json, sys, tempfile
    import jax, numpy as np
    sys.path.insert(0, "tests")
    from test_float32 import CASES, case_scenario
    import jaxauv
    from jaxauv import metrics
    from jaxauv_cli import montecarlo as mc

    assert not jax.config.jax_enable_x64
    out = {"runs": []}
    for name, defuzz in CASES:
        tr = jaxauv.simulate(case_scenario(name, defuzz))
        dtypes = sorted({str(x.dtype) for x in (tr.state, tr.tau, tr.gains, tr.error)})
        out["runs"].append(
            [float(metrics.mse(tr)), float(metrics.mae(tr)), bool(tr.status.diverged), dtypes]
        )
    study = "jaxauv/scenarios/ellipse_pid1.toml"
    for flag in (["--float32"], []):
        with tempfile.TemporaryDirectory() as d:
            rc = mc.main([study, "--n", "4", "--duration", "2", "--out", d, "--quiet", *flag])
            summary = json.load(open(f"{d}/summary.json"))
            mse = np.load(f"{d}/metrics.npz")["mse"]
        out[flag[0] if flag else "default"] = [
            rc, summary["dtype"], str(mse.dtype), jax.config.jax_enable_x64
        ]
    print(json.dumps(out))
    """
)


@pytest.mark.slow
def test_float32_matches_float64_on_the_paper_runs_and_the_cli_option():
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for (name, defuzz), (mse32, mae32, diverged32, dtypes) in zip(CASES, out["runs"], strict=True):
        tr = jaxauv.simulate(case_scenario(name, defuzz))
        assert tr.state.dtype == np.float64
        assert not diverged32 and not bool(tr.status.diverged), (name, defuzz)
        assert dtypes == ["float32"], (name, defuzz, dtypes)
        # Measured: 1e-7 … 4e-5 relative, over 4,000 (ellipse) and 9,000 (tanh) steps.
        np.testing.assert_allclose(mse32, float(metrics.mse(tr)), rtol=2e-4, err_msg=name)
        np.testing.assert_allclose(mae32, float(metrics.mae(tr)), rtol=2e-4, err_msg=name)
    # --float32 runs in single precision; without it the command is float64, and either way
    # the caller's jax_enable_x64 (off in that process) is as it was.
    assert out["--float32"] == [0, "float32", "float32", False]
    assert out["default"] == [0, "float64", "float64", False]
