"""The research notebooks (experiments/notebooks/) run end to end with short settings.

Each notebook reads its settings from environment variables (``JAXAUV_NB_*``), which the
kernel inherits; here horizons are 2 s, batches 4, tuning and calibration 2 steps, and the
gradient and tuning notebooks run a PID scenario, whose gradient compiles faster than the
fuzzy PID's (the calibration notebook's runs are PID ones). Each takes ten seconds or more, so
all are marked ``slow``: the oldest-versions pass of the CI leaves them out
(``-m "not slow"``). ``test_notebook.py`` runs the Monte Carlo notebook.
"""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="the notebook tests need nbformat (test extra)")
nbclient = pytest.importorskip("nbclient", reason="the notebook tests need nbclient (test extra)")
pytest.importorskip("ipykernel", reason="the notebook tests need ipykernel to start a kernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "experiments" / "notebooks"
SHORT = {
    "JAXAUV_NB_DURATION": "2",  # s
    "JAXAUV_NB_BATCH": "4",
    "JAXAUV_NB_STEPS": "2",
    "JAXAUV_NB_SCENARIO": "ellipse_pid1",
}


def _run(name: str, monkeypatch) -> tuple[str, int]:
    """Execute ``name`` with the short settings; ``(stream text, number of PNG outputs)``."""
    for key, value in SHORT.items():
        monkeypatch.setenv(key, value)
    path = NOTEBOOKS / name
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()  # raises CellExecutionError with the failing cell's traceback
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    images = sum("image/png" in o.get("data", {}) for o in outputs)
    return text, images


@pytest.mark.slow
def test_quickstart(monkeypatch):
    text, images = _run("quickstart.ipynb", monkeypatch)
    assert "ellipse_fuzzy: 40 samples of 0.05 s" in text
    assert "kp0 doubled: MSE" in text and "8 runs, 0 diverged" in text
    assert images == 3  # path, errors, errors of the two gain settings


@pytest.mark.slow
def test_custom_path(monkeypatch):
    text, images = _run("custom_path.ipynb", monkeypatch)
    assert "figure eight: MSE" in text and "m11 x 1.50: MSE" in text
    assert "fuzzy PID, 5 Gaussians, product, exact centroid" in text
    assert "refused: ellipse_fuzzy with fuzzy.sets given: fuzzy.sets is 6" in text
    assert images == 2


@pytest.mark.slow
def test_gradients(monkeypatch):
    text, images = _run("gradients.ipynb", monkeypatch)
    assert "4 realisations of 40 samples" in text and "d(mean MSE)/dkp0" in text
    assert "diverged members: [0]; plain mean MSE nan" in text
    assert "mean MSE over the 3 of 4 members that stayed valid" in text
    assert "plain-mean gradient == masked gradient x kept / B: True" in text


@pytest.mark.slow
def test_tuning(monkeypatch):
    text, images = _run("tuning.ipynb", monkeypatch)
    assert "best validation step" in text and "of 2:" in text
    assert 'name = "ellipse_pid1_tuned"' in text
    assert images == 1  # the loss curves


@pytest.mark.slow
def test_calibration(monkeypatch):
    text, images = _run("calibration.ipynb", monkeypatch)
    assert "tanh_pid1: 40 samples" in text and "tanh_pid2: 40 samples" in text
    assert "kp0: tied across tanh_pid1, tanh_pid2" in text
    assert "refused: parameters.kp9.leaf 'kp9' is not a calibratable leaf" in text
    assert "calibrate gradient: step 2/2" in text
    start, best = (float(text.split(f"{w}: total ")[1].split()[0]) for w in ("start", "best"))
    assert best <= start  # the result is never worse than the start point
    assert images == 1  # the loss of both stages
