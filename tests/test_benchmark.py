"""The benchmark's driver (``experiments/benchmark.py``): a run on an accelerator's short lease
must keep what it measured when one part fails, and run where scikit-fuzzy is missing."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "experiments"))
import benchmark  # noqa: E402


def test_a_failing_part_leaves_the_others_and_fails_the_run(tmp_path, monkeypatch):
    def planted(*args):
        raise RuntimeError("planted failure")

    monkeypatch.setattr(benchmark, "part_compile", planted)
    monkeypatch.setitem(sys.modules, "skfuzzy", None)  # `import skfuzzy` raises ImportError
    out = tmp_path / "b.json"
    assert benchmark.main(["--quick", "--parts", "fuzzy,compile", "--out", str(out)]) == 1
    results = json.loads(out.read_text())
    assert results["parts"] == ["fuzzy", "compile"]
    assert "compile" not in results and "planted failure" in results["errors"]["compile"]
    assert "compile failed: RuntimeError: planted failure" in results["table"]
    rows = results["fuzzy"]
    assert [r["defuzz"] for r in rows] == list(benchmark.MODES)
    assert all(r["points_per_s"] > 0 and r["ratio"] is None for r in rows)
    assert "(no scikit-fuzzy)" in results["table"]
    assert results["machine"]["device_kind"] == "cpu"


def test_unknown_parts_and_a_partial_run_without_its_own_file_are_refused(capsys, tmp_path):
    with pytest.raises(SystemExit):
        benchmark.main(["--quick", "--parts", "fuzzy,bogus", "--out", str(tmp_path / "b.json")])
    assert "unknown part(s) bogus" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        benchmark.main(["--parts", "fuzzy"])  # would write over the committed benchmark.json
    assert "name its file with --out" in capsys.readouterr().err

