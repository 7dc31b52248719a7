"""Smoke test of benchmarks/bench_step1_robustness.py: tiny run, files appear."""

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_step1_robustness.py"


def _load():
    spec = importlib.util.spec_from_file_location("bench_step1_robustness", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_step1_robustness_smoke(tmp_path):
    bench = _load()
    df, summary, text = bench.main(
        n_problems=1, configs=["toolbox", "auto"], out_dir=tmp_path, n_jobs=1
    )
    csv, md = tmp_path / "step1_robustness.csv", tmp_path / "step1_robustness.md"
    assert csv.is_file() and md.is_file()

    rows = pd.read_csv(csv)
    # 1 problem per kind: 2 + 2 + 3 groups, for each of the 2 configurations
    assert len(rows) == 2 * (2 + 2 + 3)
    assert set(rows.kind) == set(bench.KINDS)
    assert set(rows.config) == {bench.ALIASES["toolbox"], bench.ALIASES["auto"]}
    for col in ["e_ns", "e1", "n_iter", "time_per_group", "cpu_time_per_group"]:
        assert np.isfinite(rows[col]).all(), col
    assert (rows.time_per_group > 0).all()

    report = md.read_text()
    assert report == text
    for kind in bench.KINDS:
        assert f"## {kind}" in report
    assert "| configuration | groups at E_ns<1e-3 |" in report
    assert " nan " not in report.lower()
    assert np.isfinite(summary[["median_e_ns", "max_e_ns", "mean_e1", "mean_time"]]).all().all()
