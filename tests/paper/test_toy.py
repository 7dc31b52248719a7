"""Smoke tests of the toy reproduction, its command line and the toolbox comparison."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from paper import EXPERIMENTS, toy
from paper import __main__ as cli

pytestmark = pytest.mark.paper

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("toy")
    paths = toy.run(
        2,
        n_jobs=2,
        out=str(out),
        fig_trials=1,
        noise_levels=(0.0, 0.1),
        trajectory_counts=(5, 10),
        progress=False,
    )
    return out, paths


def test_toy_files_appear(toy_run):
    out, paths = toy_run
    for name in ("toy_trials.csv", "toy_tables.md", "toy_fig4.csv", "toy_fig4.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert paths["wall_seconds"] > 0
    assert (out / "toy_fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_toy_trials_are_finite_and_novel_beats_direct(toy_run):
    out, _ = toy_run
    df = pd.read_csv(out / "toy_trials.csv")
    # 3 policies x 2 trials x (direct, novel, novel_cv)
    assert len(df) == 3 * 2 * 3
    assert set(df.method) == {"direct", "novel", "novel_cv"}
    metrics = ["E_ns_g0", "E_ns_g1", "E1_g0", "E1_g1", "nUPE", "nCPE"]
    metrics += ["nUPE_traj", "nCPE_traj"]
    assert np.isfinite(df[metrics].to_numpy()).all()
    assert (df[metrics].to_numpy() >= 0).all()
    for _, sel in df.groupby("policy"):
        direct = sel[sel.method == "direct"]
        novel = sel[sel.method == "novel"]
        for col in ("E_ns_g0", "E_ns_g1", "nCPE", "nCPE_traj"):
            assert novel[col].mean() < direct[col].mean()
    # Same seeds for every policy (paired data sets), two distinct trials.
    assert df.groupby("policy").seed.nunique().eq(2).all()


def test_toy_tables_show_paper_values(toy_run):
    out, _ = toy_run
    text = (out / "toy_tables.md").read_text()
    assert "Table I" in text and "Table II" in text
    assert "Table II on held-out trajectories" in text
    # Paper's Table I, linear novel E_ns, and Table II, limit cycle novel nUPE.
    assert "4.20e-04 ± 1.88e-03" in text
    assert "1.41e-01 ± 2.36e-01" in text
    for name in ("Direct", "Novel (ours)", "Linear", "Sinusoidal", "Limit cycle"):
        assert name in text


def test_toy_fig4_csv(toy_run):
    out, _ = toy_run
    df = pd.read_csv(out / "toy_fig4.csv")
    assert set(df.sweep) == {"noise", "trajectories"}
    assert sorted(df[df.sweep == "noise"].value.unique()) == [0.0, 0.1]
    assert sorted(df[df.sweep == "trajectories"].value.unique()) == [5, 10]
    assert np.isfinite(df[["nUPE", "nCPE", "E_ns"]].to_numpy()).all()
    assert (df[df.sweep == "noise"].n_trajectories == 40).all()


def test_trial_seeds_are_reproducible_and_distinct():
    from paper._common import trial_seeds

    a = trial_seeds(0, 50)
    assert a == trial_seeds(0, 50) and len(set(a)) == 50
    assert a[:5] == trial_seeds(0, 5)
    assert trial_seeds(0, 5, stream=1) != a[:5]


def test_cli_reproduce_dispatches(monkeypatch, capsys, tmp_path):
    calls = {}

    def fake_run(**kwargs):
        calls.update(kwargs)
        return {"tables_md": str(tmp_path / "x.md"), "wall_seconds": 1.0}

    monkeypatch.setitem(EXPERIMENTS, "toy", fake_run)
    status = cli.main(
        ["reproduce", "toy", "--trials", "3", "--n-jobs", "1", "--out", str(tmp_path)]
    )
    assert status == 0
    assert calls == {"n_trials": 3, "n_jobs": 1, "out": str(tmp_path), "master_seed": 0}
    assert "x.md" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "no-such-experiment"])


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_cli_refuses_nullspace_fits_for_other_experiments(tmp_path, capsys):
    args = ["reproduce", "toy", "--trials", "1", "--nullspace-fits", "2"]
    assert cli.main([*args, "--out", str(tmp_path / "out")]) == 2
    assert "kuka experiment only" in _error_line(capsys)
    assert not (tmp_path / "out").exists()  # nothing written


def test_cli_refuses_bad_counts_before_writing(tmp_path, capsys):
    for trials in ("0", "-1", "x"):
        with pytest.raises(SystemExit):
            cli.main(
                ["reproduce", "toy", "--trials", trials, "--out", str(tmp_path / "o")]
            )
        assert "--trials" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_cli_keeps_an_earlier_run_without_force(monkeypatch, capsys, tmp_path):
    (tmp_path / "toy_tables.md").write_text("an earlier run")
    calls = []
    monkeypatch.setitem(EXPERIMENTS, "toy", lambda **kw: calls.append(kw) or {})
    assert cli.main(["reproduce", "toy", "--out", str(tmp_path)]) == 2
    assert "--force" in _error_line(capsys) and not calls
    assert cli.main(["reproduce", "toy", "--out", str(tmp_path), "--force"]) == 0
    assert len(calls) == 1
    # The development runs check the files they would write the same way.
    (tmp_path / "kuka_anchor_sweep.md").write_text("an earlier run")
    assert cli.main(["kuka", "sweep", "--out", str(tmp_path)]) == 2
    assert "kuka_anchor_sweep.md" in _error_line(capsys)


def test_result_files_are_written_atomically_with_their_commit(tmp_path):
    from paper._common import commit_stamp, write_csv, write_markdown

    md = write_markdown(str(tmp_path / "t.md"), ["# Title", "", "body"])
    assert open(md).read().splitlines()[:3] == [
        "# Title",
        "",
        f"Commit: `{commit_stamp()}`.",
    ]
    csv = write_csv(str(tmp_path / "t.csv"), [{"a": 1.5}])
    # As text: a hash such as 9365547e5254 would parse as a float (inf).
    rows = pd.read_csv(csv, dtype={"commit": str}).to_dict("records")
    assert rows == [{"a": 1.5, "commit": commit_stamp()}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.md"]


def test_cli_runs_as_a_module_from_the_repository():
    import subprocess
    import sys

    result = subprocess.run(
        [
            sys.executable,
            "-W",
            "error::RuntimeWarning",
            "-m",
            "paper",
            "kuka",
            "--help",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout and "protocol" in result.stdout
