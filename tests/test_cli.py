"""The command line: fit on a CSV, predict from the saved model."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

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


def _fit_args(csv, model, *extra, state="x1,x2", action="u1", group="g"):
    return [
        "fit",
        str(csv),
        "--state",
        state,
        "--action",
        action,
        "--group",
        group,
        "--rbf",
        "4",
        "--policy-rbf",
        "4",
        "-o",
        str(model),
        *extra,
    ]


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert "Traceback" not in err[0]
    return err[0]


def test_fit_names_missing_columns(tmp_path, capsys):
    csv = tmp_path / "demos.csv"
    pd.DataFrame({"x1": [0.0], "u1": [1.0]}).to_csv(csv, index=False)
    model = tmp_path / "m.joblib"
    assert main(_fit_args(csv, model)) == 2
    line = _one_error_line(capsys)
    assert "x2" in line and "'g'" in line
    assert not model.exists()  # nothing written


@pytest.mark.parametrize(
    "content",
    [b"", b"not a model", b"\x78\x9c\x01\x02", cli.MODEL_HEADER + b"\x80\x04junk"],
    ids=["empty", "text", "zlib-like", "damaged-pickle"],
)
def test_predict_refuses_files_that_are_not_models(tmp_path, capsys, content):
    model, csv = tmp_path / "m.joblib", tmp_path / "s.csv"
    model.write_bytes(content)
    pd.DataFrame({"x1": [0.0]}).to_csv(csv, index=False)
    out = tmp_path / "out.csv"
    assert main(["predict", str(model), str(csv), "-o", str(out)]) == 2
    assert "model file" in _one_error_line(capsys)
    assert not out.exists()


def test_bad_paths_and_options_give_one_error_line(tmp_path, capsys):
    csv = tmp_path / "demos.csv"
    pd.DataFrame({"x1": [0.0], "u1": [1.0], "g": [0]}).to_csv(csv, index=False)
    assert main(_fit_args(tmp_path / "missing.csv", tmp_path / "m")) == 2
    assert "no such file" in _one_error_line(capsys)
    assert main(_fit_args(csv, tmp_path / "m", state=" , ")) == 2
    assert "--state" in _one_error_line(capsys)
    assert main(_fit_args(csv, tmp_path / "no" / "folder" / "m")) == 2
    assert "does not exist" in _one_error_line(capsys)
    # Data the estimator rejects (one sample per group) is reported too.
    assert main(_fit_args(csv, tmp_path / "m", state="x1")) == 2
    assert "sample" in _one_error_line(capsys)
    with pytest.raises(SystemExit):  # argparse refuses non-positive counts
        main(_fit_args(csv, tmp_path / "m", "--rbf", "0"))


def test_existing_outputs_are_kept_without_force(tmp_path, capsys):
    data = make_toy(n_trajectories=4, n_steps=10, random_state=0, as_frame=True)
    csv = tmp_path / "demos.csv"
    data.frame.to_csv(csv, index=False)
    state, action = ",".join(data.X.columns), ",".join(data.U.columns)
    model = tmp_path / "model.joblib"
    model.write_text("keep me")
    args = _fit_args(csv, model, state=state, action=action, group="group")
    assert main(args) == 2
    assert "--force" in _one_error_line(capsys)
    assert model.read_text() == "keep me"
    assert main([*args, "--force"]) == 0
    assert model.read_bytes().startswith(cli.MODEL_HEADER)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".tmp")] == []


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(cli.CommandError, match="no such file"):
        main(["--debug", *_fit_args(tmp_path / "missing.csv", tmp_path / "m")])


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
    _, make_data, rows = cli._demo_problems(0)[0]  # the toy plant only, for speed
    rows = cli.evaluate_methods(make_data, rows, seed=0)
    assert [r["method"] for r in rows] == ["two-step (ours)", "direct (eq. 4)"]
    two_step, direct = rows
    for key in ("nCPE", "nCPE_fresh", "nUPE", "nUPE_fresh"):
        assert two_step[key] < 0.1 * direct[key]


def test_demo_prints_a_table_of_every_method(monkeypatch):
    import io

    toy_only = cli._demo_problems(0)[:1]  # the planar arm takes longer
    monkeypatch.setattr(cli, "_demo_problems", lambda seed: toy_only)
    out = io.StringIO()
    cli.demo(seed=0, out=out)
    text = out.getvalue()
    assert "held-out trajectories" in text
    rows = [line for line in text.splitlines() if line.startswith("| toy")]
    assert len(rows) == 2 and "two-step (ours)" in rows[0] and "direct" in rows[1]
    assert all(len(row.split("|")) == 10 for row in rows)


def test_kinematics_needs_the_robots_joint_columns(tmp_path, capsys):
    csv = tmp_path / "demos.csv"
    pd.DataFrame({"x1": [0.0, 1.0], "x2": [1.0, 0.0], "u1": [1.0, 0.0], "g": 0}).to_csv(
        csv, index=False
    )
    model = tmp_path / "m.joblib"
    assert main(_fit_args(csv, model, "--kinematics", "kuka_lwr")) == 2
    line = _one_error_line(capsys)
    assert "kuka_lwr" in line and "7 state and action columns" in line
    assert not model.exists()


def test_kinematics_learns_the_constraints_of_the_planar_arm(tmp_path, capsys):
    from sklearn_nullspace.datasets import make_planar_arm

    data = make_planar_arm(n_trajectories=12, n_steps=25, random_state=0, as_frame=True)
    csv = tmp_path / "demos.csv"
    data.frame.to_csv(csv, index=False)
    model = tmp_path / "m.joblib"
    args = _fit_args(
        csv,
        model,
        "--kinematics",
        "planar_arm",
        state=",".join(data.X.columns),
        action=",".join(data.U.columns),
        group="group",
    )
    assert main(args) == 0
    out = capsys.readouterr().out
    # The planar arm's task spaces have two rows each, all used in step 2.
    assert out.count("learnt 2 constraint row(s), used in step 2") == 3, out
    fitted = cli.load_model(model)["model"]
    assert fitted.constraint_ is not None
