"""Smoke runs of the benchmark scripts: tiny runs, the files appear, each
stamped with the commit of the checkout (``benchmarks/_common.py``)."""

import importlib.util
import json
import os
import re
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose
from sklearn.base import clone
from sklearn.model_selection import GroupKFold

from sklearn_nullspace import NullspaceComponentRegressor
from sklearn_nullspace.metrics import unconstrained_policy_error

pytestmark = pytest.mark.bench

REPO = Path(__file__).resolve().parents[1]
BENCHMARKS = REPO / "benchmarks"
SCRIPT = BENCHMARKS / "bench_step1_robustness.py"
COMPARE = BENCHMARKS / "compare_toolbox.py"
FIT_TIME = BENCHMARKS / "bench_fit_time.py"


def _load_script(path):
    """Import a benchmark script as a module.

    The scripts import their shared helper as ``_common``, as they do when run
    as ``python benchmarks/<script>.py`` (which puts ``benchmarks/`` on
    ``sys.path``), so ``benchmarks/`` goes on ``sys.path`` here too.
    """
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _load():
    return _load_script(SCRIPT)


def _assert_stamped(before, module, md_text, csv_paths=()):
    """The md's line after the title and the CSVs' ``commit`` column carry the
    checkout's stamp (taken before the run, or after it if HEAD moved)."""
    stamps = {before, module.source_stamp()}
    if (REPO / ".git").exists():
        assert "unknown" not in stamps
    lines = md_text.splitlines()
    assert lines[0].startswith("# ") and lines[1] == "", lines[:2]
    stamp = next((s for s in stamps if lines[2] == f"Commit: `{s}`."), None)
    assert stamp is not None, (lines[2], stamps)
    assert md_text.count("Commit: `") == 1
    for path in csv_paths:
        commits = pd.read_csv(path, dtype={"commit": str})["commit"]
        assert (commits == stamp).all(), (path, set(commits), stamp)
    return stamp


def test_bench_step1_robustness_smoke(tmp_path):
    bench = _load()
    before = bench.source_stamp()
    df, summary, text = bench.main(
        n_problems=1, configs=["toolbox", "auto"], out_dir=tmp_path, n_jobs=1
    )
    csv, md = tmp_path / "step1_robustness.csv", tmp_path / "step1_robustness.md"
    assert csv.is_file() and md.is_file()

    rows = pd.read_csv(csv)
    # 1 problem per kind: 2 + 2 + 3 + 3 groups, for each of the 2 configurations
    assert len(rows) == 2 * (2 + 2 + 3 + 3)
    assert set(rows.kind) == set(bench.KINDS)
    assert set(rows.config) == {bench.ALIASES["toolbox"], bench.ALIASES["auto"]}
    for col in [
        "e_ns",
        "e1",
        "e1_optimum",
        "n_iter",
        "time_per_group",
        "cpu_time_per_group",
    ]:
        assert np.isfinite(rows[col]).all(), col
    # the truth-started optimum of each objective is a real minimum: no
    # solver configuration gets far below it
    assert (rows.e1 >= 0.5 * rows.e1_optimum - 1e-12).all()
    assert (rows.time_per_group > 0).all()

    report = md.read_text()
    assert report == text
    for kind in bench.KINDS:
        assert f"## {kind}" in report
    assert "| configuration | groups at E_ns<1e-3 |" in report
    assert "groups at the optimum" in report and "## Overview" in report
    assert " nan " not in report.lower()
    _assert_stamped(before, bench, report, [csv])
    assert "sklearn_nullspace source:" not in report  # one stamp, not two
    assert (
        np.isfinite(summary[["median_e_ns", "max_e_ns", "mean_e1", "mean_time"]])
        .all()
        .all()
    )


STEP1_SCRIPT = SCRIPT.parent / "bench_step1.py"


def test_bench_step1_smoke(tmp_path):
    bench = _load_script(STEP1_SCRIPT)
    before = bench.source_stamp()
    df, defaults, memory, text = bench.main(
        [
            "--sizes",
            "200",
            "400",
            "--centers",
            "4",
            "--max-iter",
            "50",
            "--budget",
            "5",
            "--default-sizes",
            "300",
            "--memory-n",
            "500",
            "--memory-centers",
            "4",
            "--memory-iter",
            "2",
            "--out-dir",
            str(tmp_path),
        ]
    )
    for name in [
        "step1_scale.csv",
        "step1_scale_default_fit.csv",
        "step1_scale_memory.csv",
        "step1_scale.md",
        "step1_scale.png",
    ]:
        assert (tmp_path / name).is_file(), name
    assert set(df.method) == {"ours", "floor", "fd_lm", "loop"}
    assert len(df) == 2 * 4
    ours = df[df.method == "ours"]
    assert (ours.time_s > 0).all() and np.isfinite(ours.e1).all()
    # the loop baseline is the same LM: same iterations and E1 up to round-off
    loop = df[df.method == "loop"]
    np.testing.assert_allclose(loop.e1.values, ours.e1.values, rtol=1e-6)
    assert memory["peak_rss_mb"] > 0
    assert (tmp_path / "step1_scale.md").read_text() == text
    assert "## Targets" in text and "peak resident memory" in text
    csvs = [
        tmp_path / name
        for name in [
            "step1_scale.csv",
            "step1_scale_default_fit.csv",
            "step1_scale_memory.csv",
        ]
    ]
    stamp = _assert_stamped(before, bench, text, csvs)
    from PIL import Image

    with Image.open(tmp_path / "step1_scale.png") as png:
        assert stamp in png.text["Source"]


def test_bench_fit_time_smoke(tmp_path):
    bench = _load_script(FIT_TIME)
    before = bench.source_stamp()
    out = tmp_path / "fit_time.md"
    bench.main(["--repeats", "1", "--out", str(out)])
    text = out.read_text()
    assert "| RBFs | n_jobs |" in text and " nan " not in text.lower()
    _assert_stamped(before, bench, text)


def _reference_dir():
    env = os.environ.get("SKLEARN_NULLSPACE_TOOLBOX_REF")
    return Path(env) if env else REPO.parent / "shared" / "reference" / "toolbox-toy"


def _load_compare():
    return _load_script(COMPARE)


@pytest.mark.skipif(
    not (_reference_dir() / "data_linear.csv").is_file(),
    reason="shared toolbox reference data not available",
)
def test_compare_toolbox_smoke(tmp_path):
    compare = _load_compare()
    before = compare.source_stamp()
    paths = compare.compare(
        str(_reference_dir()), str(tmp_path), repeats=1, variants=False
    )
    md, csv = Path(paths["md"]), Path(paths["csv"])
    assert md.is_file() and csv.is_file()
    df = pd.read_csv(csv)
    assert list(df.policy) == ["linear", "sinusoid"]
    cols = ["step1_s", "step2_s", "E_ns", "nUPE", "nCPE", "E_ns_ratio"]
    assert np.isfinite(df[cols].to_numpy()).all()
    # Step 1 on the linear toy is the method's easy case: far below the toolbox.
    lin = df[df.policy == "linear"].iloc[0]
    assert lin.E_ns < 1e-3 * lin.toolbox_E_ns
    text = md.read_text()
    assert "toolbox (Octave)" in text and "ddof" in text
    _assert_stamped(before, compare, text, [csv])


def test_bench_threads_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_threads.py")
    before = bench.source_stamp()
    determinism, costs = bench.main(
        ["--quick", "--repeats", "1", "--out", str(tmp_path)]
    )
    # Every backend x n_jobs x BLAS setting gives the reference's bits.
    assert len(determinism) >= 18
    assert all(diff == 0.0 for *_, diff in determinism)
    assert len(costs) == 3 and all(p > 0 and f > 0 for _, p, f in costs)
    text = (tmp_path / "threads.md").read_text()
    _assert_stamped(before, bench, text)
    assert "## Cost of one thread" in text


def test_bench_constraint_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_constraint.py")
    before = bench.source_stamp()
    bench.main(
        ["--n-configs", "1", "--n-trajectories", "30", "--n-jobs", "1"]
        + ["--out-dir", str(tmp_path)]
    )
    csv = tmp_path / "constraint_alternatives.csv"
    frame = pd.read_csv(csv)
    assert set(frame.alternative) == set(bench.ALTERNATIVES)
    assert len(frame) == len(bench.ALTERNATIVES) * len(bench.TASK_SPACES)
    assert np.isfinite(frame.subspace_error).all()
    auto = frame[frame.alternative == "joint, auto"]
    assert np.isfinite(auto[["nCPE_constraint", "nCPE_plain"]]).all().all()
    text = (tmp_path / "constraint_alternatives.md").read_text()
    _assert_stamped(before, bench, text, [csv])
    assert "## The two-step learner's policy" in text


def test_bench_kinematics_smoke(tmp_path):
    pytest.importorskip("pinocchio")
    pytest.importorskip("pybullet_data")
    bench = _load_script(BENCHMARKS / "bench_kinematics.py")
    before = bench.source_stamp()
    out = tmp_path / "kinematics.md"
    timings, text = bench.main(
        ["--n-states", "200", "--repeats", "1", "--out", str(out)]
    )
    assert out.read_text() == text
    assert len(timings) == 4 and all(seconds > 0 for _, seconds in timings)
    assert "Target: FrameJacobian on 1e5 states in under 2 s" in text
    _assert_stamped(before, bench, text)


def test_bench_generalisation_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_generalisation.py")
    before = bench.source_stamp()
    frame, text = bench.main(
        ["--families", "toy", "planar2", "--n-instances", "1", "--noise", "0"]
        + ["--n-trajectories", "10", "--n-steps", "10", "--out-dir", str(tmp_path)]
    )
    csv = tmp_path / "generalisation.csv"
    rows = pd.read_csv(csv)
    # one row per family x instance x noise x method
    assert len(rows) == 2 * 1 * 1 * len(bench.METHODS)
    assert set(rows.method) == set(bench.METHODS)
    metrics = ["nUPE_heldout", "nCPE_heldout", "nUPE_fresh", "nCPE_fresh"]
    assert np.isfinite(rows[metrics + ["fit_seconds"]]).all().all()
    is_two_step = rows.method.isin(bench.TWO_STEP)
    assert np.isfinite(rows[is_two_step].E_ns_heldout).all()
    assert rows[~is_two_step].E_ns_heldout.isna().all()
    # each instance's drawn parameters are recorded
    plants = rows.drop_duplicates(["family", "instance"]).plant.map(json.loads)
    assert {"constraints", "policy"} <= set(plants.iloc[0])
    assert {"link_lengths", "attractor_deg", "task_spaces"} <= set(plants.iloc[1])
    # step 2 on the true components, with the held-out truth choosing its
    # ridge, bounds what the default learner reaches
    nupe = rows.pivot_table(
        index=["family", "instance"], columns="method", values="nUPE_heldout"
    )
    assert np.log(nupe.oracle).mean() <= np.log(nupe.default).mean()
    assert (tmp_path / "generalisation.md").read_text() == text
    for family in ("toy", "planar2"):
        assert f"## {family}" in text
    assert "| noise | method | nUPE held-out |" in text and "beats direct" in text
    assert "## By the number of task spaces" in text and "## Targets" in text
    assert " nan " not in text.lower()
    # the default CSV of bench_model_selection.py is read into the targets
    assert "## Targets of the score" in text and "| toy | task spaces, log |" in text
    stamp = _assert_stamped(before, bench, text, [csv])
    from PIL import Image

    with Image.open(tmp_path / "generalisation.png") as png:
        assert stamp in png.text["Source"]


def test_bench_mixed_groups_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_mixed_groups.py")
    before = bench.source_stamp()
    frame = bench.main(
        ["--n-instances", "1", "--plants", "toy", "--noise", "0", "--n-jobs", "1"]
        + ["--out-dir", str(tmp_path)]
    )
    assert set(frame.kind) == {"one task space", "two task spaces", "random per sample"}
    one = frame[frame.kind == "one task space"]
    assert len(one) == 3 and not one.warned.any()
    # A new random constraint at every sample is not one constraint family.
    assert frame[frame.kind == "random per sample"].warned.all()
    csv = tmp_path / "mixed_groups.csv"
    _assert_stamped(before, bench, (tmp_path / "mixed_groups.md").read_text(), [csv])


def test_bench_component_weights_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_component_weights.py")
    before = bench.source_stamp()
    bench.main(
        ["--families", "toy", "planar3", "--n-instances", "1", "--noise", "0"]
        + ["--out-dir", str(tmp_path)]
    )
    csv = tmp_path / "component_weights.csv"
    frame = pd.read_csv(csv).set_index("family")
    # The toy's constraints pin step 1's components (E1 sees the held-out
    # moves): the default stays uniform; the arm's do not: it weights.
    assert frame.visible_share["toy"] > 0.3 > frame.visible_share["planar3"]
    toy, arm = frame.loc["toy"], frame.loc["planar3"]
    assert toy.default_heldout == toy.uniform_heldout
    assert arm.default_heldout == arm.always_heldout < arm.uniform_heldout
    text = (tmp_path / "component_weights.md").read_text()
    assert "| planar3 | 0 | 1 |" in text
    _assert_stamped(before, bench, text, [csv])


def test_bench_default_cases_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_default_cases.py")
    before = bench.source_stamp()
    frame, text = bench.main(
        ["--arms", "1", "--n-trajectories", "6", "--out-dir", str(tmp_path)]
    )
    # one arm, one held-out-trajectory split, every method
    assert list(frame.method) == list(bench.METHODS)
    metrics = ["nUPE", "nCPE", "nUPE_fresh", "nCPE_fresh"]
    assert np.isfinite(frame[metrics]).all().all()
    # step 2 on the true components is better than the direct regression
    nupe = frame.set_index("method").nUPE
    assert nupe["true ns"] < nupe["direct"]
    assert "| 2-link" in text and "fresh" in text
    csv = tmp_path / "default_cases.csv"
    _assert_stamped(before, bench, (tmp_path / "default_cases.md").read_text(), [csv])


def test_bench_ridge_rules_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_ridge_rules.py")
    before = bench.source_stamp()
    frame = bench.main(
        ["--families", "toy", "planar3", "--n-instances", "1", "--noise", "0"]
        + ["--n-trajectories", "6", "--n-steps", "15", "--out-dir", str(tmp_path)]
    )
    rules = [bench.BEFORE] + [bench._geometric(m) for m in bench.MARGINS]
    extra = {bench._level(m) for m in bench.LEVEL_MARGINS}
    extra |= {bench.SE, bench.PAIRED_SE, "step1_best"}
    assert set(frame.rule) == set(rules) | extra
    # the best ridge of the grid, judged on the truth, is never beaten
    for _, part in frame.groupby("family"):
        best = part.set_index("rule").nUPE_heldout
        assert (best >= best["step1_best"]).all() and np.isfinite(best).all()
    # a wider margin never picks a weaker ridge
    for _, part in frame.groupby("family"):
        alpha = part.set_index("rule").rel_alpha
        margins = [alpha[bench._geometric(m)] for m in bench.MARGINS]
        assert margins == sorted(margins)
        assert alpha[bench.SE] >= margins[0] and alpha[bench.PAIRED_SE] >= margins[0]
    # the standard-error rules by hand: three folds, errors over four ridges
    errors = np.array(
        [[1e-6, 1e-6, 2e-6, 1e-3], [1e-2, 1e-2, 1.1e-2, 1e-1], [1e-4, 9e-5, 3e-4, 1e-2]]
    )
    scores = {f"split{i}_test_score": 1 - e for i, e in enumerate(errors)}
    saved, bench.ALPHAS = bench.ALPHAS, np.array([1e-6, 1e-4, 1e-2, 1.0])
    try:
        chosen = bench._standard_error_choices(SimpleNamespace(cv_results_=scores))
    finally:
        bench.ALPHAS = saved
    logs = np.log(errors)  # best: ridge 1e-4 (mean log error smallest)
    assert np.argmin(logs.mean(axis=0)) == 1
    spread = logs[:, 1].std(ddof=1) / np.sqrt(3)  # about 2.7: wide
    paired = (logs - logs[:, [1]]).std(axis=0, ddof=1) / np.sqrt(3)
    assert logs[:, 2].mean() - logs[:, 1].mean() <= spread
    assert logs[:, 2].mean() - logs[:, 1].mean() > paired[2]
    assert chosen == {bench.SE: 1e-2, bench.PAIRED_SE: 1e-4}
    # the level rules: margin 0 below the threshold, 0.5 or 0.25 above it
    saved, bench.ALPHAS = bench.ALPHAS, np.array([1e-6, 1e-4, 1e-2, 1.0])
    try:
        low = np.array([1e-3, 1.1e-3, 1.4e-3, 1e-1])
        high = np.array([0.2, 0.21, 0.28, 10.0])
        picks = [bench._level_margin_choices(combined) for combined in (low, high)]
    finally:
        bench.ALPHAS = saved
    half, quarter = bench._level(0.5), bench._level(0.25)
    assert picks == [{half: 1e-6, quarter: 1e-6}, {half: 1e-2, quarter: 1e-4}]
    csv = tmp_path / "ridge_rules_0.csv"
    path_csv = tmp_path / "ridge_rules_0_path.csv"
    text = (tmp_path / "ridge_rules_0.md").read_text()
    _assert_stamped(before, bench, text, [csv, path_csv])
    # the path file holds every candidate; the margin rules follow from it
    paths = pd.read_csv(path_csv)
    for (family, _), part in paths.groupby(["family", "noise"]):
        assert len(part) == len(bench.ALPHAS)
        alpha = frame[frame.family == family].set_index("rule").rel_alpha
        assert part.nUPE_heldout.min() == pytest.approx(
            frame[frame.family == family].best_nUPE.iloc[0]
        )
        combined = part.combined_error.to_numpy()
        if np.isnan(combined).all():  # chosen by GCV
            continue
        for margin in bench.MARGINS:
            admitted = part.rel_alpha[combined <= (1 + margin) * combined.min()]
            assert admitted.max() == alpha[bench._geometric(margin)]
    # replayed on the path file, the level rules choose as the bench did
    replay = _load_script(BENCHMARKS / "replay_ridge_rules.py")
    replayed = replay.main([str(path_csv), "--out-dir", str(tmp_path)])
    assert (tmp_path / "ridge_rules_replay.md").is_file()
    for (family, noise), part in replayed.groupby(["family", "noise"]):
        chosen = part.set_index("rule").rel_alpha
        bench_rows = frame[(frame.family == family) & (frame.noise == noise)]
        by_bench = bench_rows.set_index("rule").rel_alpha
        for high in bench.LEVEL_MARGINS:
            assert chosen[f"level {high:g}"] == by_bench[bench._level(high)]
        assert (part.regret >= 0).all()
    # the summary's comparison and regrets, by hand from the run's rows
    summary = _load_script(BENCHMARKS / "summarise_ridge_rules.py")
    rule, against = bench._level(0.25), bench._geometric(0.5)
    summary.main([str(csv), "--against", against, "--out-dir", str(tmp_path)])
    text = (tmp_path / "ridge_rules_summary.md").read_text()
    rows = frame.set_index(["family", "rule"]).nUPE_heldout
    for family, name in summary.FAMILY_NAMES.items():
        if family not in set(frame.family):
            continue
        log = np.log10(rows[family, rule] / rows[family, against])
        assert f"| {name} | 0 | {log:+.3f} | {log:+.3f} |" in text
    regret = np.log10(frame.nUPE_heldout / frame.best_nUPE)
    pooled = regret[frame.rule == rule].mean()
    assert re.search(rf"\| {re.escape(rule)} \|.* \| {pooled:.3f} \|", text)
    with pytest.raises(ValueError, match="no rule"):
        summary.main([str(csv), "--rule", "nonsense", "--out-dir", str(tmp_path)])


def test_bench_model_selection_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_model_selection.py")
    bench.STEP1_RBFS, bench.WIDTHS = (16,), ("mean_distance", 1.0)  # two settings
    before = bench.source_stamp()
    frame, _ = bench.main(
        ["--families", "planar2", "--n-instances", "1", "--n-trajectories", "6"]
        + ["--n-steps", "15", "--out-dir", str(tmp_path)]
    )
    suffixes = ("", bench.LOG, bench.TRUTH)
    designs = [d + suffix for d in bench.DESIGNS for suffix in suffixes]
    assert set(frame.design) == set(designs)
    # the log and truth designs rank the same fits: each setting's true
    # error is shared
    for design in bench.DESIGNS:
        plain = frame[frame.design == design].reset_index(drop=True)
        logged = frame[frame.design == design + bench.LOG].reset_index(drop=True)
        truth = frame[frame.design == design + bench.TRUTH].reset_index(drop=True)
        assert_allclose(plain.nUPE_fresh, logged.nUPE_fresh)
        assert_allclose(plain.nUPE_fresh, truth.nUPE_fresh)
        # the geometric mean error is at most the arithmetic one
        assert (np.exp(-logged.score) <= 1 - plain.score + 1e-12).all()
    # the truth on the trajectory folds, by hand: the policy fitted without
    # each fold against the plant's policy at its rows, geometric mean
    sizes = bench.gen.instance_sizes(6, 15)
    data, _, model_seed = bench.draw_instance("planar2", 0, 0, sizes)
    folds = GroupKFold(bench.N_TRAJECTORY_FOLDS).split(data.X, groups=data.trajectory)
    errors = []
    for train, test in folds:
        est = clone(bench._learner(model_seed)).set_params(
            nullspace__basis__n_centers=16, policy__basis__width="mean_distance"
        )
        # on one BLAS thread, as the bench fits
        bench.gen.quietly(est.fit, data.X[train], data.U[train], data.groups[train])
        predicted = est.predict(data.X[test])
        errors.append(unconstrained_policy_error(data.pi[test], predicted))
    rows = frame[(frame.design == "trajectories" + bench.TRUTH)]
    first = rows[rows.policy_width == "mean_distance"].score.iloc[0]
    assert_allclose(first, -np.mean(np.log(errors)), rtol=1e-9)
    md = (tmp_path / "model_selection.md").read_text()
    assert "task spaces, log" in md
    _assert_stamped(before, bench, md, [tmp_path / "model_selection.csv"])


def test_bench_step1_seeds_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_step1_seeds.py")
    before = bench.source_stamp()
    frame = bench.main(
        ["--families", "planar2", "--n-instances", "1", "--trajectories", "4"]
        + ["--out-dir", str(tmp_path)]
    )
    # every task space fitted with the own seed and the three others
    per_space = frame.groupby("task_space").seed.nunique()
    assert (per_space == 1 + len(bench.OTHER_SEEDS)).all()
    assert frame.groupby("task_space").own_seed.sum().eq(1).all()
    summary = bench.summarise(frame)
    # the best seed is never worse than the own one
    assert (summary.best_E_ns <= summary.own_E_ns).all()
    md = (tmp_path / "step1_seeds.md").read_text()
    _assert_stamped(before, bench, md, [tmp_path / "step1_seeds.csv"])


def test_bench_smoothing_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_smoothing.py")
    before = bench.source_stamp()
    frame, text = bench.main(
        ["--families", "planar2", "--n-instances", "1", "--n-trajectories", "8"]
        + ["--smoothing", "0", "1e-3", "--cv-folds", "2", "--out-dir", str(tmp_path)]
    )
    assert list(frame.smoothing) == [0.0, 1e-3]
    metrics = ["E_ns_train", "E_ns_heldout", "nUPE_heldout", "nUPE_fresh"]
    assert np.isfinite(frame[metrics]).all().all()
    assert (frame.cv_score <= 1).all() and "held-out score" in text
    # the committed CV run is reproduced by the estimator (it was made by a
    # loop of the script's own): one planar2 instance, every weight
    committed = pd.read_csv(
        BENCHMARKS / "results" / "smoothing_cv" / "smoothing.csv",
        dtype={"commit": str},
    )
    row = committed[(committed.family == "planar2") & (committed.instance == 0)]
    drawn = bench.gen.draw_instance("planar2", 0, 0.0, 0, bench.gen.instance_sizes())
    X, U, g = (drawn.data[k][drawn.train] for k in ("X", "U", "groups"))
    est = NullspaceComponentRegressor(
        smoothing=list(row.smoothing), smoothing_cv=5, random_state=drawn.model_seed
    ).fit(X, U, groups=g)
    # compared as errors (1 - score, about 1e-6 here): another CPU's BLAS
    # kernels move them by up to 2e-4 of themselves, a changed weight by far more
    assert_allclose(1 - est.smoothing_scores_.mean(axis=1), 1 - row.cv_score, rtol=1e-3)
    # the weight reaches the fit: the two step-1 fits differ
    assert frame.E_ns_train.iloc[0] != frame.E_ns_train.iloc[1]
    assert "| planar2 | 0.001 |" in text and "log10" in text and "old weight" in text
    csv = tmp_path / "smoothing.csv"
    _assert_stamped(before, bench, (tmp_path / "smoothing.md").read_text(), [csv])


def test_generalisation_reads_the_score_targets():
    bench = _load_script(BENCHMARKS / "bench_generalisation.py")
    assert "run `python benchmarks/bench_model_selection.py`" in "\n".join(
        bench.model_selection_lines(None)
    )
    # two instances: one ranks as the truth does, one in reverse
    true = [0.1, 0.2, 0.4]
    frame = pd.DataFrame(
        dict(
            commit="abc",
            family="toy",
            instance=np.repeat([0, 1], 3),
            design="task spaces, log",
            score=[3.0, 2.0, 1.0] + [1.0, 2.0, 3.0],
            nUPE_fresh=true + true,
        )
    )
    text = "\n".join(bench.model_selection_lines(frame))
    # Spearman 1 and -1 (median 0); the second pick is 4x the best
    assert "| toy | task spaces, log | 2 | 0.00 | 1 / 2 (50 %) | NOT met |" in text
    assert "`abc`" in text
    frame.loc[frame.instance == 1, "score"] = [3.0, 2.0, 1.0]
    text = "\n".join(bench.model_selection_lines(frame))
    assert "| toy | task spaces, log | 2 | 1.00 | 2 / 2 (100 %) | met |" in text
    # the truth on the folds is shown as the design's ceiling
    truth = frame.assign(design="task spaces, truth")
    text = "\n".join(bench.model_selection_lines(pd.concat([frame, truth])))
    row = "| toy | task spaces, truth | 2 | 1.00 | 2 / 2 (100 %) | ceiling: met |"
    assert row in text


def test_compare_generalisation_pairs_instances(tmp_path):
    compare = _load_script(BENCHMARKS / "compare_generalisation.py")
    rows = dict(family="toy", noise=0.0, method="default", rel_alpha=1e-3)
    old = pd.DataFrame(
        [dict(rows, instance=i, nUPE_heldout=e) for i, e in enumerate([1.0, 1.0, 1.0])]
    )
    # instance 2 first: pairing is by instance, not by row order
    new = pd.DataFrame(
        [
            dict(rows, instance=i, nUPE_heldout=e)
            for i, e in [(2, 1.05), (0, 10.0), (1, 0.1)]
        ]
    )
    old.to_csv(tmp_path / "old.csv", index=False)
    new.to_csv(tmp_path / "new.csv", index=False)
    table, both = compare.main([str(tmp_path / "old.csv"), str(tmp_path / "new.csv")])
    (row,) = table.to_dict("records")
    assert_allclose(row["mean_log10"], np.log10(1.05) / 3)
    assert (row["better"], row["worse"]) == (1, 1)  # 5 % is not moved
    assert row["new_median"] == 1.05


def test_bench_two_task_spaces_smoke(tmp_path):
    bench = _load_script(BENCHMARKS / "bench_two_task_spaces.py")
    before = bench.source_stamp()
    text = bench.main(
        ["--families", "planar2", "--n-instances", "12", "--noise", "0"]
        + ["--n-trajectories", "8", "--n-steps", "10", "--out-dir", str(tmp_path)]
    )
    frame = pd.read_csv(tmp_path / "two_task_spaces.csv")
    assert set(frame.rule) == set(bench.RULES) and len(frame.instance.unique()) >= 1
    for _, part in frame.groupby("instance"):
        err = part.set_index("rule").nUPE_heldout
        # the truth's pick bounds every rule; the rule before is one of two
        assert (err >= err["step1_best"]).all() and np.isfinite(err).all()
        assert err["both turn"] in (err["gcv"], err["hold out both"])
    assert "| planar2 | 0 |" in text
    _assert_stamped(before, bench, text, [tmp_path / "two_task_spaces.csv"])


def test_stamp_refuses_a_package_from_another_checkout(tmp_path):
    # an editable install of another worktree runs that one's code: the
    # stamp of this checkout would then name code that did not run
    common = _load_script(BENCHMARKS / "_common.py")
    other = tmp_path / "other"
    (other / "sklearn_nullspace").mkdir(parents=True)
    (other / ".git").write_text("gitdir: elsewhere\n")
    (other / "sklearn_nullspace" / "__init__.py").write_text("")
    fake = SimpleNamespace(__file__=str(other / "sklearn_nullspace" / "__init__.py"))
    saved = sys.modules["sklearn_nullspace"]
    sys.modules["sklearn_nullspace"] = fake
    try:
        with pytest.raises(RuntimeError, match="imported from .*other"):
            common.source_stamp()
    finally:
        sys.modules["sklearn_nullspace"] = saved
    assert common.source_stamp() != "unknown"  # this checkout's own package
