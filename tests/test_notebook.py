"""The Monte Carlo notebook (experiments/notebooks/montecarlo.ipynb) runs end to end.

The notebook reads its horizon from JAXAUV_NB_DURATION; here it is 10 s instead of the
paper's 200 s, so the same 512 realisations of both controllers run in well under a minute on
two cores (two compiles dominate).
"""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="the notebook test needs nbformat (test extra)")
nbclient = pytest.importorskip("nbclient", reason="the notebook test needs nbclient (test extra)")
pytest.importorskip("ipykernel", reason="the notebook test needs ipykernel to start a kernel")

NOTEBOOK = Path(__file__).resolve().parents[1] / "experiments" / "notebooks" / "montecarlo.ipynb"
SHORT_DURATION = "10"  # s


@pytest.mark.slow
def test_montecarlo_notebook_runs(monkeypatch):
    monkeypatch.setenv("JAXAUV_NB_DURATION", SHORT_DURATION)  # the kernel inherits it
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    client.execute()  # raises CellExecutionError with the failing cell's traceback

    text = "".join(
        out.get("text", "")
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "stream"
    )
    assert f"horizon {float(SHORT_DURATION):g} s, 512 realisations" in text
    assert "completed by both" in text
    images = sum(
        "image/png" in out.get("data", {})
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
    )
    assert images == 4  # envelopes, MSE histograms, failure counts, failure rate
