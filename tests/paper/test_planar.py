"""Smoke tests of the planar-arm reproduction and its command line."""

import numpy as np
import pandas as pd
import pytest

from paper import EXPERIMENTS, planar
from paper import __main__ as cli

pytestmark = pytest.mark.paper


@pytest.fixture(scope="module")
def planar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("planar")
    # Small but end to end: 36 RBFs everywhere, only the 36-RBF two-step row,
    # short Fig. 5 rollouts.
    paths = planar.run(
        2,
        n_jobs=2,
        out=str(out),
        n_rbf=36,
        variants=("novel_36",),
        fig_steps=40,
        progress=False,
    )
    return out, paths


def test_planar_files_appear(planar_run):
    out, paths = planar_run
    for name in (
        "planar_trials.csv",
        "planar_tables.md",
        "planar_fig5.csv",
        "planar_fig5.png",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert paths["wall_seconds"] > 0
    assert (out / "planar_fig5.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_planar_trials_are_finite_and_novel_beats_direct(planar_run):
    out, _ = planar_run
    df = pd.read_csv(out / "planar_trials.csv")
    assert len(df) == 2 * 3  # 2 trials x (direct, novel_36, novel_36_cv)
    assert set(df.method) == {"direct", "novel_36", "novel_36_cv"}
    metrics = (
        [f"E_ns_{s}" for s in planar.SEEN_TASK_SPACES]
        + [f"E1_{s}" for s in planar.SEEN_TASK_SPACES]
        + ["nUPE", "nCPE", "nUPE_traj", "nCPE_traj"]
        + [f"nCPE_{s}" for s in planar.UNSEEN_TASK_SPACES]
    )
    values = df[metrics].to_numpy(dtype=float)
    assert np.isfinite(values).all() and (values >= 0).all()
    direct, novel = df[df.method == "direct"], df[df.method == "novel_36"]
    seen = ["nCPE", "nUPE", "nCPE_traj", "nUPE_traj"]
    for col in seen + [f"nCPE_{s}" for s in planar.UNSEEN_TASK_SPACES]:
        assert novel[col].mean() < direct[col].mean(), col
    assert df.seed.nunique() == 2


def test_planar_tables_show_paper_values(planar_run):
    out, _ = planar_run
    text = (out / "planar_tables.md").read_text()
    for table in (
        "Table III",
        "Table IV",
        "held-out trajectories",
        "Table V",
        "Fig. 5",
    ):
        assert table in text
    # Paper's Table III (xy, Novel, E_ns), IV (Novel nUPE), V (theta, Direct).
    assert "3.70e-04 ± 1.36e-03" in text
    assert "3.62e-01 ± 8.47e-01" in text
    assert "1.02e+01 ± 3.47e+00" in text
    assert "Direct" in text and "Novel (36 RBFs per task space)" in text


def test_planar_fig5_csv(planar_run):
    out, _ = planar_run
    df = pd.read_csv(out / "planar_fig5.csv")
    assert set(df.task_space) == {"xy", "theta"}
    assert set(df.method) == {"true", "novel_36", "novel_36_cv", "direct"}
    cols = [
        "final_q1_deg",
        "final_q2_deg",
        "final_q3_deg",
        "final_task_error",
        "rms_joint_diff_to_true_deg",
    ]
    assert np.isfinite(df[cols].to_numpy()).all()
    assert (df[df.method == "true"].rms_joint_diff_to_true_deg == 0).all()
    # The learnt policy tracks the true joint trajectories better than Direct.
    for _, sel in df.groupby("task_space"):
        rms = sel.set_index("method").rms_joint_diff_to_true_deg
        assert rms["novel_36"] < rms["direct"]
        assert rms["novel_36_cv"] < rms["direct"]


def test_cli_reproduce_planar_dispatches(monkeypatch, capsys, tmp_path):
    calls = {}

    def fake_run(**kwargs):
        calls.update(kwargs)
        return {"tables_md": str(tmp_path / "p.md"), "wall_seconds": 1.0}

    monkeypatch.setitem(EXPERIMENTS, "planar", fake_run)
    status = cli.main(
        [
            "reproduce",
            "planar",
            "--trials",
            "3",
            "--n-jobs",
            "1",
            "--out",
            str(tmp_path),
        ]
    )
    assert status == 0
    assert calls == {"n_trials": 3, "n_jobs": 1, "out": str(tmp_path), "master_seed": 0}
    assert "p.md" in capsys.readouterr().out
