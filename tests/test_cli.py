"""The command line: fit on a CSV, predict from the saved model."""

import subprocess
import sys

import numpy as np
import pandas as pd

from sklearn_nullspace import __main__ as cli
from sklearn_nullspace.__main__ import main
from sklearn_nullspace.datasets import make_toy


def test_fit_then_predict_round_trip(tmp_path, capsys):
    data = make_toy(n_trajectories=10, n_steps=20, random_state=0, as_frame=True)
    csv = tmp_path / "demos.csv"
    data.frame.to_csv(csv, index=False)
    state, action = list(data.X.columns), list(data.U.columns)
    model = tmp_path / "model.joblib"
    assert (
        main(
            [
                "fit",
                str(csv),
                "--state",
                ",".join(state),
                "--action",
                ",".join(action),
                "--group",
                "group",
                "--rbf",
                "9",
                "--policy-rbf",
                "9",
                "-o",
                str(model),
            ]
        )
        == 0
    )
    assert "consistency score" in capsys.readouterr().out
    out = tmp_path / "out.csv"
    assert (
        main(["predict", str(model), str(csv), "--group", "group", "-o", str(out)]) == 0
    )
    pred = pd.read_csv(out)
    assert list(pred.columns) == [f"pi_{a}" for a in action] + [
        f"ns_{a}" for a in action
    ]
    assert np.isfinite(pred.to_numpy()).all() and len(pred) == len(data.frame)
    # The learnt policy beats predicting zero on this noise-free toy.
    pi = pred[[f"pi_{a}" for a in action]].to_numpy()
    assert ((pi - data.pi) ** 2).sum() < 0.5 * (data.pi**2).sum()


def test_fit_names_missing_columns(tmp_path):
    csv = tmp_path / "demos.csv"
    pd.DataFrame({"x1": [0.0], "u1": [1.0]}).to_csv(csv, index=False)
    try:
        main(
            [
                "fit",
                str(csv),
                "--state",
                "x1,x2",
                "--action",
                "u1",
                "--group",
                "g",
                "-o",
                str(tmp_path / "m.joblib"),
            ]
        )
    except SystemExit as exc:
        assert "x2" in str(exc) and "'g'" in str(exc)
    else:
        raise AssertionError("missing columns were not reported")


def test_package_imports_neither_matplotlib_nor_tqdm():
    # Both are optional extras (plots, the paper's progress bars).
    code = (
        "import sys, sklearn_nullspace, sklearn_nullspace.__main__; "
        "print('matplotlib' in sys.modules, 'tqdm' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False False"


def test_demo_runs_on_the_toy_plant():
    _, data, b1, b2 = cli._demo_problems(0)[0]  # the toy plant only, for speed
    rows = cli.evaluate_methods(data, b1, b2, seed=0)
    assert {r["method"] for r in rows} == {"two-step (ours)", "direct (eq. 4)"}
    two_step, direct = rows
    assert two_step["nCPE"] < 1e-3 * direct["nCPE"]
