"""Speed of the URDF kinematics: FrameJacobian and the frame's pose.

Times :class:`~sklearn_nullspace.kinematics.FrameJacobian` on the KUKA iiwa
of ``pybullet_data`` (7 revolute joints, frame ``lbr_iiwa_link_7``) for
``--n-states`` random joint states (default 1e5): the Jacobian with
world-aligned and with local rows, and the frame's pose (forward
kinematics), each the median wall time of ``--repeats`` runs. Beside them,
for scale, the package's own vectorised NumPy Jacobian of the LWR-III
(``KukaLWR().jacobian``, a DH table). Each state is one C++ call of
pinocchio's ``computeFrameJacobian`` (or ``forwardKinematics``) from a
Python loop. Target: the Jacobian of 1e5 states in under 2 s.

Prints a markdown report stamped with the commit (``_common.py``) and the
machine; ``--out FILE`` also writes it there. Needs the ``robots`` extra
(``pip install ".[robots]"``).

Run: ``python benchmarks/bench_kinematics.py``.
"""

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
from _common import commit_line, source_stamp

from sklearn_nullspace.datasets import LWR_DEFAULT_POSTURE, KukaLWR
from sklearn_nullspace.kinematics import FrameJacobian

TARGET_S = 2.0  # for the Jacobian of 1e5 states
FRAME = "lbr_iiwa_link_7"


def iiwa_urdf():
    import pybullet_data

    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")


def median_time(function, q, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function(q)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-states", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)

    import pinocchio

    urdf = iiwa_urdf()
    rng = np.random.RandomState(0)
    q = LWR_DEFAULT_POSTURE + rng.uniform(-0.5, 0.5, (args.n_states, 7))
    world = FrameJacobian(urdf, FRAME)
    local = FrameJacobian(urdf, FRAME, reference="local")
    rows = [
        ("FrameJacobian, reference='world'", world),
        ("FrameJacobian, reference='local'", local),
        ("FrameJacobian.frame_pose", world.frame_pose),
        ("KukaLWR().jacobian (NumPy, DH table)", KukaLWR().jacobian),
    ]
    timings = [(name, median_time(f, q, args.repeats)) for name, f in rows]
    scale = 1e5 / args.n_states
    jacobian_1e5 = timings[0][1] * scale
    lines = [
        "# URDF kinematics: speed",
        "",
        commit_line(source_stamp()),
        "",
        f"Produced by `python benchmarks/bench_kinematics.py --n-states "
        f"{args.n_states} --repeats {args.repeats}`: KUKA iiwa URDF "
        f"(`pybullet_data`), frame `{FRAME}`, {args.n_states} random states, "
        f"median of {args.repeats} runs. Machine: {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, NumPy "
        f"{np.__version__}, pinocchio {pinocchio.__version__}.",
        "",
        "| call | time (s) | per state (us) | time for 1e5 states (s) |",
        "|---|---|---|---|",
    ]
    for name, seconds in timings:
        lines.append(
            f"| {name} | {seconds:.3f} | {1e6 * seconds / args.n_states:.2f} | "
            f"{seconds * scale:.3f} |"
        )
    verdict = "met" if jacobian_1e5 < TARGET_S else "MISSED"
    lines += [
        "",
        f"Target: FrameJacobian on 1e5 states in under {TARGET_S:g} s: "
        f"{jacobian_1e5:.3f} s, {verdict}.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return timings, text


if __name__ == "__main__":
    main()
