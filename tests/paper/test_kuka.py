"""Smoke tests of the KUKA LWR reproduction and its command line."""

import warnings

import numpy as np
import pandas as pd
import pytest
from sklearn.exceptions import ConvergenceWarning

from paper import EXPERIMENTS, kuka
from paper import __main__ as cli
from sklearn_nullspace import RBFFeatures
from sklearn_nullspace.datasets import make_kuka_lwr
from sklearn_nullspace.metrics import (
    constrained_policy_error,
    unconstrained_policy_error,
)

pytestmark = pytest.mark.paper


@pytest.fixture(scope="module")
def kuka_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("kuka")
    # End to end but small: 2 trials, 25 trajectories per task space, 2 policies.
    paths = kuka.run(
        2,
        n_jobs=2,
        out=str(out),
        policies=(2.0, 1.5),
        n_trajectories=25,
        progress=False,
    )
    return out, paths


def test_kuka_files_appear(kuka_run):
    out, paths = kuka_run
    for name in ("kuka_trials.csv", "kuka_tables.md"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert paths["wall_seconds"] > 0


def test_kuka_trials_are_finite(kuka_run):
    out, _ = kuka_run
    df = pd.read_csv(out / "kuka_trials.csv")
    assert len(df) == 2 * 2 * 4  # policies x trials x methods
    assert set(df.method) == {"direct", "novel", "learnt", "true_projections"}
    metrics = [f"E_ns_{s}" for s in kuka.TASK_SPACES] + ["nUPE", "nCPE"]
    values = df[metrics].to_numpy(dtype=float)
    assert np.isfinite(values).all() and (values >= 0).all()
    assert set(df.p) == {2.0, 1.5} and df.seed.nunique() == 2


def test_kuka_tables_show_paper_values(kuka_run):
    out, _ = kuka_run
    text = (out / "kuka_tables.md").read_text()
    assert "Table VI" in text and "Table VII" in text
    assert "0.175 ± 0.021" in text  # paper, p=2, x-y-z, Novel E_ns
    assert "0.870 ± 0.043" in text  # paper, p=1.5, Novel nUPE
    assert "Direct" in text and "Novel (ours)" in text


def test_split_holds_out_whole_trajectories_of_every_task_space():
    data = make_kuka_lwr(20, 5, random_state=0)
    train, test = kuka.split_trajectories(data, seed=0)
    assert len(np.intersect1d(train, test)) == 0 and len(train) + len(test) == len(
        data.X
    )
    key = np.char.add(data.groups.astype(str), data.trajectory.astype(str))
    assert not set(key[train]) & set(key[test])
    for space in kuka.TASK_SPACES:
        held = np.unique(data.trajectory[test][data.groups[test] == space])
        assert len(held) == 2  # 10 % of 20


def test_cli_reproduce_kuka_dispatches(monkeypatch, capsys, tmp_path):
    calls = {}

    def fake_run(**kwargs):
        calls.update(kwargs)
        return {"tables_md": str(tmp_path / "k.md"), "wall_seconds": 1.0}

    monkeypatch.setitem(EXPERIMENTS, "kuka", fake_run)
    assert cli.main(["reproduce", "kuka", "--n-jobs", "1", "--out", str(tmp_path)]) == 0
    # No --trials: the experiment's own default (the paper's 20).
    assert calls == {"n_jobs": 1, "out": str(tmp_path), "master_seed": 0}
    assert "k.md" in capsys.readouterr().out


def test_anchor_selection_writes_score_and_ground_truth(tmp_path):
    # Tiny data, two candidates: the table has one row per anchor and marks
    # the chosen one, which is the candidate with the highest score.
    best, path = kuka.run_anchor_selection(
        (0.1, 0.01), n_trajectories=8, out=str(tmp_path), n_jobs=1
    )
    text = open(path).read()
    rows = [
        line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| 0.")
    ]
    scores = {float(r[0].split()[0]): float(r[1]) for r in rows}
    assert sorted(scores) == [0.01, 0.1] and best == max(scores, key=scores.get)
    assert f"| {best:g} (chosen) |" in text and text.count("(chosen)") == 1
    values = np.array([[float(v) for v in r[2:]] for r in rows])  # E_ns x 4, nUPE, nCPE
    assert values.shape == (2, 6) and np.isfinite(values).all() and (values >= 0).all()


def test_model_selection_reports_the_learners_it_compares(tmp_path):
    # Tiny data, two parametric candidates: the chosen one has the highest
    # score, and the ground-truth columns are those of that learner refitted.
    candidates = {f"{n} RBFs": {"nullspace__basis": RBFFeatures(n)} for n in (6, 10)}
    best, path = kuka.run_model_selection(
        2.0, candidates=candidates, n_trajectories=8, out=str(tmp_path), n_jobs=1
    )
    text = open(path).read()
    rows = {
        r[0].strip(): r[1:]
        for r in (line.split("|")[1:-1] for line in text.splitlines())
        if r and r[0].strip().split(" (")[0] in candidates
    }
    assert len(rows) == 2 and f"| {best} (chosen) |" in text
    scores = {label.split(" (")[0]: float(r[0]) for label, r in rows.items()}
    assert best == max(scores, key=scores.get)
    data = make_kuka_lwr(8, p=2.0, alpha=kuka.ALPHA, random_state=kuka.DEV_SEED)
    train, test = kuka.split_trajectories(data, kuka.DEV_SEED)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        learner = (
            kuka.make_learner(kuka.DEV_SEED, kuka.ANCHORS[2.0])
            .set_params(**candidates[best])
            .fit(data.X[train], data.U[train], data.groups[train])
        )
    nupe = unconstrained_policy_error(data.pi[test], learner.predict(data.X[test]))
    chosen = rows[f"{best} (chosen)"]
    assert float(chosen[5]) == pytest.approx(nupe, abs=5e-4)  # printed to 3 decimals
    assert chosen[-1].strip().endswith(" s")


def test_protocol_check_reports_direct_and_oracle_step2(tmp_path):
    # Tiny data: one row per (posture, gain, policy) with finite, non-negative
    # errors; the zero posture makes pi's mean vanish against its variance.
    postures = {"ours": tuple(kuka.LWR_DEFAULT_POSTURE), "zero": (0.0,) * 7}
    path = kuka.run_protocol_check(
        postures,
        gains=(0.015,),
        policies=(2.0,),
        oracle_policies=(2.0,),
        n_trajectories=8,
        out=str(tmp_path),
        n_jobs=1,
    )
    rows = [
        line.split("|")[1:-1]
        for line in open(path).read().splitlines()
        if line.startswith(("| ours", "| zero"))
    ]
    values = {r[0].strip(): [float(v) for v in r[3:]] for r in rows}
    assert sorted(values) == ["ours", "zero"]
    assert all(
        len(v) == 4 and np.isfinite(v).all() and min(v) >= 0 for v in values.values()
    )
    assert 4 * values["zero"][3] < values["ours"][3]  # mean^2 / var of pi
    # Step 2's three inputs, p = 2: {name: (task share, norm, nUPE, nCPE)}.
    inputs = {
        r[2].strip(): [float(v) for v in r[3:7]]
        for r in (
            line.split("|")[1:-1]
            for line in open(path).read().splitlines()
            if line.startswith("| 2 |")
        )
    }
    assert sorted(inputs) == ["N v", "step 1's v", "true ns"]
    assert all(np.isfinite(v).all() and min(v) >= 0 for v in inputs.values())
    # N v and ns have no task-space part; ns is its own reference norm.
    assert inputs["N v"][0] < 1e-9 and inputs["true ns"][0] < 1e-9
    assert inputs["true ns"][1] == 1.0
    # Removing the task-space part can only shorten v.
    assert inputs["N v"][1] <= inputs["step 1's v"][1]
    # The true ns of a linear policy (p = 2): local linear models represent it
    # exactly.
    assert inputs["true ns"][2] < 1e-3 and inputs["true ns"][3] < 1e-3


def test_ensemble_check_reports_each_fit_and_the_stacks(tmp_path):
    path = kuka.run_ensemble_check(
        (2.0,), n_fits=3, n_trajectories=8, out=str(tmp_path), n_jobs=1
    )
    table = [
        line.split("|")[1:-1]
        for line in open(path).read().splitlines()
        if line.startswith("| 2 |")
    ]
    rows = [r for r in table if "alone" in r[1] or "stacked" in r[1]]
    assert [r[1].split(" (")[0].strip() for r in rows] == [
        "fit 1 alone",
        "fit 2 alone",
        "fit 3 alone",
        "fits 1-2 stacked",
        "fits 1-3 stacked",
    ]
    values = np.array([[float(v) for v in r[2:4]] for r in rows])
    assert np.isfinite(values).all() and values.min() >= 0
    # "fits 1-2 stacked" is what the learner with n_nullspace_fits=2 gives.
    data = make_kuka_lwr(8, p=2.0, alpha=kuka.ALPHA, random_state=kuka.DEV_SEED)
    train, test = kuka.split_trajectories(data, kuka.DEV_SEED)
    learner = kuka.make_learner(kuka.DEV_SEED, kuka.ANCHORS[2.0], n_nullspace_fits=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        learner.fit(data.X[train], data.U[train], data.groups[train])
    pi = learner.predict(data.X[test])
    expected = [
        f"{unconstrained_policy_error(data.pi[test], pi):.3f}",
        f"{constrained_policy_error(data.pi[test], pi, data.N[test]):.3f}",
    ]
    assert [v.strip() for v in rows[3][2:4]] == expected
    # The sharing diagnostic: the mean of the fits' task-space parts has at
    # most the energy of the largest (convexity); cosines lie in [-1, 1].
    shared = table[len(rows) :]
    assert len(shared) == 1
    low, high, of_mean, cos_low, cos_mean, cos_high = (float(v) for v in shared[0][1:])
    assert 0 <= low <= high and 0 <= of_mean <= high
    assert -1 <= cos_low <= cos_mean <= cos_high <= 1


def test_compare_runs_uses_the_shared_seeds(tmp_path):
    # A 2-trial run against a 1-trial run of the same master seed: one shared
    # seed, the same data, so the two-step rows agree exactly.
    kw = dict(policies=(2.0,), n_trajectories=8, progress=False, n_jobs=1)
    a = kuka.run(n_trials=2, out=str(tmp_path / "a"), **kw)["trials_csv"]
    b = kuka.run(n_trials=1, out=str(tmp_path / "b"), **kw)["trials_csv"]
    path = kuka.compare_runs(a, b, out=str(tmp_path))
    row = next(
        line.split("|")[1:-1]
        for line in open(path).read().splitlines()
        if line.startswith("| 2 |")
    )
    assert int(row[1]) == 1
    assert row[2] == row[3] and row[4] == row[5]
