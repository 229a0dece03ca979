"""The scale benchmark runs (on a small table here; ``python bench/analysis_scale.py`` times a million rows)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench" / "analysis_scale.py"


def test_scale_benchmark_runs_every_table(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("analysis_scale", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "scale.json"
    assert bench.main(["--rows", "20000", "--n-boot", "100", "--mixed-rows", "3000", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    from analysis.run import TABLES
    assert set(figures["tables"]) == {"prepare_trials", *TABLES}
    assert figures["rows"] >= 20000 and figures["mixed"][0] >= 3000
    assert "total" in capsys.readouterr().out


def test_psychometric_benchmark_compares_with_psignifit(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("psychometric_fit", BENCH.parent / "psychometric_fit.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "fit.json"
    assert bench.main(["--repeats", "1", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["fits"] == 5 and figures["ours_median_s"] > 0 and figures["psignifit_median_s"] > 0
    assert figures["threshold_max_difference"] < 0.03  # the same posterior, within the test's tolerance
    assert "psignifit/facsim" in capsys.readouterr().out
