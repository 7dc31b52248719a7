"""The surface-drawing plant: geometry, ground truth, tracker model, rollouts."""

import pickle

import numpy as np
import pytest

from sklearn_nullspace.control import rollout
from sklearn_nullspace.datasets import (
    CircleDrawingPolicy,
    DrawingSurface,
    make_surface_drawing,
)

SMALL = dict(n_trajectories=6, n_steps=60, n_surfaces=2)


def _clean(surface, **kw):
    return make_surface_drawing(
        surface=surface, noise=0.0, glitch_rate=0.0, random_state=0, **SMALL, **kw
    )


@pytest.fixture(scope="module", params=["plane", "curve"])
def clean(request):
    return _clean(request.param)


def _next_in_trajectory(data):
    """Rows ``t`` whose successor ``t + 1`` is in the same trajectory."""
    return np.flatnonzero(data.trajectory[1:] == data.trajectory[:-1])


def test_shapes_and_labels(clean):
    n = 2 * 6 * 60
    assert clean.X.shape == clean.U.shape == (n, 3)
    for field in ("ts", "ns", "pi", "normal", "position"):
        assert clean[field].shape == (n, 3) and clean[field].dtype == np.float64
    assert clean.N.shape == (n, 3, 3) and clean.A.shape == (n, 1, 3)
    for field in ("b", "r", "target"):
        assert clean[field].shape == (n, 1)
    np.testing.assert_array_equal(clean.groups, np.repeat([0, 1], 360))
    np.testing.assert_array_equal(clean.trajectory, np.repeat(np.arange(12), 60))
    np.testing.assert_array_equal(clean.step, np.tile(np.arange(60), 12))
    assert clean.glitch.dtype == bool and not clean.glitch.any()
    assert clean.feature_names == ["x", "y", "z"]
    assert clean.target_names == ["dx", "dy", "dz"]
    assert clean.task_spaces == [0, 1] and clean.plant.task_spaces == (0, 1)
    assert len(clean.policies) == 12 and clean.policy is clean.policies[0]
    assert clean.frame is None and "Fingertip circles" in clean.DESCR


def test_ground_truth_invariants(clean):
    ns, pi, N, A, normal = (clean[f] for f in ("ns", "pi", "N", "A", "normal"))
    np.testing.assert_array_equal(clean.ts, 0.0)
    np.testing.assert_array_equal(clean.b, 0.0)
    np.testing.assert_array_equal(clean.target, 0.0)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, atol=1e-14)
    np.testing.assert_array_equal(A[:, 0], normal)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", N, pi), ns, atol=1e-15)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", A, ns), 0.0, atol=1e-15)
    np.testing.assert_allclose(N, np.swapaxes(N, 1, 2), atol=0)
    np.testing.assert_allclose(N @ N, N, atol=1e-15)
    np.testing.assert_allclose(np.trace(N, axis1=1, axis2=2), 2.0, atol=1e-14)
    assert np.all(np.linalg.matrix_rank(N) == 2)
    for g in (0, 1):
        rows = clean.groups == g
        plant = clean.plant
        np.testing.assert_allclose(
            normal[rows], plant.normal(clean.position[rows], g), atol=1e-15
        )
        np.testing.assert_array_equal(
            A[rows], plant.task_jacobian(clean.position[rows], g)
        )
        np.testing.assert_allclose(
            clean.r[rows], plant.task_position(clean.position[rows], g), atol=1e-15
        )
    for i, policy in enumerate(clean.policies):
        rows = clean.trajectory == i
        assert policy.surface == clean.groups[rows][0]
        assert policy.direction == clean.direction[rows][0]
        np.testing.assert_allclose(
            pi[rows], policy(clean.position[rows]), rtol=0, atol=1e-15
        )


def test_policy_pushes_along_the_normal_that_the_constraint_removes(clean):
    # pi = cycle terms (tangent to the circle's plane) - press n: its normal
    # part is large and N removes all of it
    normal_part = np.einsum("nd,nd->n", clean.pi, clean.normal)
    assert np.all(normal_part < -0.05)
    np.testing.assert_allclose(
        np.linalg.norm(clean.pi - clean.ns, axis=1), -normal_part, atol=1e-15
    )


def test_plane_noise_free_observations_are_the_commanded_velocities():
    data = _clean("plane")
    np.testing.assert_array_equal(data.X, data.position)
    np.testing.assert_allclose(np.einsum("nkd,nd->nk", data.A, data.U), 0, atol=1e-12)
    np.testing.assert_allclose(data.U, data.ns, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.U, data.ts + data.ns, rtol=0, atol=1e-12)
    rows = _next_in_trajectory(data)
    dt = data.params["dt"]
    np.testing.assert_allclose(
        data.X[rows + 1], data.X[rows] + dt * data.U[rows], atol=1e-15
    )
    np.testing.assert_allclose(data.r, 0.0, atol=1e-15)
    # constant normal per plane: its axis
    for g in (0, 1):
        np.testing.assert_array_equal(
            data.normal[data.groups == g], np.tile(data.plant.axes[g], (360, 1))
        )


def test_curve_positions_on_the_sphere_and_projection_correction():
    data = _clean("curve")
    plant, R, dt = data.plant, data.params["curvature_radius"], data.params["dt"]
    for g in (0, 1):
        rows = data.groups == g
        distance = np.linalg.norm(data.position[rows] - plant.centers[g], axis=1)
        np.testing.assert_allclose(distance, R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.r, 0.0, atol=1e-12)
    # U = ns + a correction along the normal at the next position, of size
    # about |u|^2 dt / (2 R)
    rows = _next_in_trajectory(data)
    correction = data.U[rows] - data.ns[rows]
    along = np.einsum("nd,nd->n", correction, data.normal[rows + 1])
    np.testing.assert_allclose(
        correction, along[:, None] * data.normal[rows + 1], atol=1e-12
    )
    expected = np.sum(data.ns[rows] ** 2, axis=1) * dt / (2 * R)
    np.testing.assert_allclose(-along, expected, rtol=0.05)


@pytest.mark.parametrize("surface", ["plane", "curve"])
def test_normal_is_the_gradient_of_the_signed_distance(surface):
    plant = DrawingSurface(
        [[0.3, -0.2, 1.0], [0.0, 1.0, 1.0]],
        [[0.1, 0.0, -0.05], [0.0, 0.2, 0.1]],
        surface=surface,
        curvature_radius=0.2,
    )
    rng = np.random.default_rng(0)
    for g in (0, 1):
        # points on and up to 2 cm off the surface
        x = plant.project(plant.points[g] + rng.uniform(-0.08, 0.08, (50, 3)), g)
        x = x + rng.uniform(-0.02, 0.02, (50, 1)) * plant.normal(x, g)
        h = 1e-6
        gradient = np.stack(
            [
                (
                    plant.signed_distance(x + h * e, g)
                    - plant.signed_distance(x - h * e, g)
                )
                / (2 * h)
                for e in np.eye(3)
            ],
            axis=-1,
        )
        normal = plant.normal(x, g)
        np.testing.assert_allclose(normal, gradient, atol=1e-8)
        np.testing.assert_allclose(np.linalg.norm(normal, axis=-1), 1.0)
        projected = plant.project(x, g)
        np.testing.assert_allclose(plant.signed_distance(projected, g), 0, atol=1e-15)
        np.testing.assert_allclose(
            plant.forward_kinematics(x)[:, g], plant.signed_distance(x, g)
        )
        np.testing.assert_allclose(plant.jacobian(x)[:, g], normal)
    # the drawing point is on its surface, with the axis as its normal
    np.testing.assert_allclose(plant.signed_distance(plant.points, 0)[0], 0)
    np.testing.assert_allclose(plant.normal(plant.points[1], 1), plant.axes[1])


def test_sphere_normal_by_hand():
    ball = DrawingSurface(
        [[0, 0, 2]], [[1.0, 0, 0]], surface="curve", curvature_radius=0.5
    )
    np.testing.assert_allclose(ball.centers, [[1.0, 0, -0.5]])
    np.testing.assert_allclose(ball.normal([1.0, 0.3, -0.5]), [0, 1, 0])
    np.testing.assert_allclose(ball.signed_distance([1.0, 0, 1.0]), 1.0)
    np.testing.assert_allclose(ball.project([1.0, 0, 1.0]), [1.0, 0, 0])


def test_directions_and_limit_cycle(clean):
    assert set(clean.direction.tolist()) == {-1, 1}
    for i, policy in enumerate(clean.policies):
        rows = clean.trajectory == i
        offset = clean.position[rows] - policy.center
        w = offset - (offset @ policy.axis)[:, None] * policy.axis
        # turning sense about the circle's axis matches the label
        spin = np.cross(w, clean.ns[rows]) @ policy.axis
        assert np.all(np.sign(spin) == policy.direction)
        # after about half a revolution the trajectory is on the cycle
        # (the Euler cycle's radius is ~3 % above the nominal one)
        s = np.linalg.norm(w[40:], axis=1) / policy.radius
        assert np.all((s > 1.0) & (s < 1.06))


def test_both_directions_occur_at_the_defaults():
    data = make_surface_drawing(random_state=1)
    assert data.X.shape == (2000, 3)
    per_trajectory = data.direction.reshape(20, 100)
    assert np.all(per_trajectory == per_trajectory[:, :1])
    assert set(per_trajectory[:, 0].tolist()) == {-1, 1}


def test_surfaces_have_random_tilted_orientations():
    data = make_surface_drawing(4, 5, n_surfaces=6, max_tilt_deg=20, random_state=0)
    axes = data.plant.axes
    tilt = np.rad2deg(np.arccos(axes[:, 2]))
    assert np.all(tilt <= 20) and np.ptp(tilt) > 3
    assert len({tuple(np.round(a, 6)) for a in axes}) == 6
    assert np.all(np.abs(data.plant.points) <= 0.1)
    np.testing.assert_array_equal(data.params["axes"], axes)
    flat = make_surface_drawing(2, 3, max_tilt_deg=0, random_state=0)
    np.testing.assert_allclose(flat.normal, np.tile([0, 0, 1.0], (6, 1)))


@pytest.mark.parametrize("surface", ["plane", "curve"])
def test_noise_on_positions_before_differencing(surface):
    clean = make_surface_drawing(
        surface=surface, glitch_rate=0, noise=0, random_state=3
    )
    noisy = make_surface_drawing(
        surface=surface, glitch_rate=0, noise=0.02, random_state=3
    )
    for field in ("ts", "ns", "pi", "N", "A", "b", "r", "normal", "position"):
        np.testing.assert_array_equal(clean[field], noisy[field])
    radius, dt = 0.05, 0.02
    residual = noisy.X - clean.X
    np.testing.assert_allclose(residual.std(axis=0), 0.02 * radius, rtol=0.08)
    assert np.abs(residual.mean(axis=0)).max() < 0.1 * 0.02 * radius
    velocity = noisy.U - clean.U
    np.testing.assert_allclose(
        velocity.std(axis=0), np.sqrt(2) * 0.02 * radius / dt, rtol=0.08
    )
    # U is exactly the finite difference of the observed positions
    rows = _next_in_trajectory(noisy)
    np.testing.assert_allclose(
        noisy.U[rows], (noisy.X[rows + 1] - noisy.X[rows]) / dt, atol=1e-12
    )


def test_glitch_flags_mark_the_outliers():
    kw = dict(n_trajectories=10, n_steps=50, noise=0.0, random_state=2)
    clean = make_surface_drawing(glitch_rate=0.0, **kw)
    data = make_surface_drawing(glitch_rate=0.05, glitch_size=4.0, **kw)
    moved = np.linalg.norm(data.X - clean.X, axis=1)
    bad_u = np.linalg.norm(data.U - clean.U, axis=1) > 1e-9
    outlier = moved > 1e-12
    # a glitched position sits glitch_size radii away, and corrupts its own
    # sample and the previous sample's velocity
    np.testing.assert_allclose(moved[outlier], 4.0 * 0.05)
    np.testing.assert_array_equal(data.glitch, outlier | bad_u)
    assert 0.03 < outlier.mean() < 0.08 and data.glitch.sum() > outlier.sum()
    following = np.flatnonzero(outlier[1:] & (data.step[1:] > 0))
    assert np.all(data.glitch[following])
    # the noise does not depend on glitch_rate, only the glitches are added
    noisy = make_surface_drawing(2, 30, glitch_rate=0.0, random_state=4)
    glitched = make_surface_drawing(2, 30, glitch_rate=0.1, random_state=4)
    np.testing.assert_array_equal(
        noisy.X[~glitched.glitch], glitched.X[~glitched.glitch]
    )


def test_reproducible_from_random_state():
    a = make_surface_drawing(3, 20, surface="curve", random_state=7)
    b = make_surface_drawing(
        3, 20, surface="curve", random_state=np.random.RandomState(7)
    )
    c = make_surface_drawing(3, 20, surface="curve", random_state=8)
    for field in ("X", "U", "ns", "A", "glitch", "direction"):
        np.testing.assert_array_equal(a[field], b[field])
    assert not np.array_equal(a.X, c.X)


def test_plane_constraint_learnable_at_default_noise():
    """The smallest-eigenvalue eigenvector of sum u u^T is near the normal."""
    data = make_surface_drawing(random_state=0)
    clean = ~data.glitch
    _, vectors = np.linalg.eigh(data.U[clean].T @ data.U[clean])
    angle = np.rad2deg(np.arccos(abs(vectors[:, 0] @ data.normal[0])))
    assert angle < 2.0


def test_return_X_y_and_as_frame():
    pd = pytest.importorskip("pandas")
    X, U, groups = make_surface_drawing(2, 5, n_surfaces=2, return_X_y=True)
    assert X.shape == U.shape == (20, 3) and groups.tolist() == [0] * 10 + [1] * 10
    data = make_surface_drawing(2, 5, random_state=0, as_frame=True)
    assert isinstance(data.X, pd.DataFrame) and list(data.X.columns) == ["x", "y", "z"]
    assert list(data.U.columns) == ["dx", "dy", "dz"]
    assert list(data.frame.columns) == [
        "x",
        "y",
        "z",
        "dx",
        "dy",
        "dz",
        "group",
        "trajectory",
        "step",
    ]
    assert isinstance(data.ns, np.ndarray) and isinstance(data.glitch, np.ndarray)
    X, U, groups = make_surface_drawing(2, 5, return_X_y=True, as_frame=True)
    assert isinstance(X, pd.DataFrame) and groups.name == "group"


def test_bunch_is_picklable():
    data = _clean("curve")
    again = pickle.loads(pickle.dumps(data))
    rows = data.trajectory == 5
    np.testing.assert_array_equal(again.policies[5](data.position[rows]), data.pi[rows])


def test_rollout_with_the_true_policy_stays_on_the_plane():
    data = _clean("plane")
    for i in (0, 7):
        rows = data.trajectory == i
        g = int(data.groups[rows][0])
        run = rollout(data.policies[i], data.plant, g, 0.0, data.position[rows][0], 60)
        np.testing.assert_allclose(data.plant.signed_distance(run.X, g), 0, atol=1e-14)
        np.testing.assert_allclose(run.ts, 0.0, atol=1e-15)
        # the rollout reproduces the data set's trajectory
        np.testing.assert_allclose(run.X[:-1], data.position[rows], atol=1e-14)
        np.testing.assert_allclose(run.U, data.U[rows], atol=1e-12)
    # a batch of starts, with a policy that ignores the surface
    starts = data.position[data.step == 0][:6]
    run = rollout(lambda x: np.ones_like(x), data.plant, 0, [0.0], starts, 30)
    assert run.X.shape == (6, 31, 3)
    np.testing.assert_allclose(data.plant.signed_distance(run.X, 0), 0, atol=1e-14)


def test_rollout_on_the_sphere_is_held_by_the_task_command():
    data = _clean("curve")
    rows = data.trajectory == 2
    x0 = data.position[rows][0]
    run = rollout(data.policies[2], data.plant, 0, 0.0, x0, 100, gain=1 / data.plant.dt)
    assert np.abs(data.plant.signed_distance(run.X, 0)).max() < 1e-4


def test_circle_policy_by_hand():
    table = DrawingSurface([[0, 0, 1]], [[0, 0, 0]])
    policy = CircleDrawingPolicy(table, direction=-1, radius=0.1, period=1.0, press=0)
    # on the circle: clockwise at 2 pi radius / period
    np.testing.assert_allclose(
        policy([[0.1, 0, 0]]), [[0, -0.2 * np.pi, 0]], atol=1e-15
    )
    # inside the circle: pushed outwards; out of the plane: no axial motion
    assert policy([[0.05, 0, 0.3]])[0, 0] > 0
    assert policy([[0.05, 0, 0.3]])[0, 2] == 0
    assert "direction=-1" in repr(policy)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_trajectories=0), "n_trajectories must be a positive int"),
        (dict(n_steps=2.5), "n_steps must be a positive int"),
        (dict(surface="sphere"), "valid surfaces are 'plane', 'curve'"),
        (dict(n_surfaces=0), "n_surfaces must be a positive int"),
        (dict(radius=0), "radius must be > 0"),
        (dict(period=-1), "period must be > 0"),
        (dict(radial_gain=-0.1), "radial_gain must be >= 0"),
        (dict(press=np.nan), "press must be finite"),
        (dict(max_tilt_deg=120), "max_tilt_deg must be <= 90"),
        (dict(center_range=(0.1, -0.1)), "low <= high"),
        (dict(center_spread=-1), "center_spread must be >= 0"),
        (dict(start_spread=1.0), "start_spread must be < 1"),
        (
            dict(surface="curve", curvature_radius=0.05),
            "curvature_radius must exceed",
        ),
        (dict(dt=0), "dt must be > 0"),
        (dict(noise=-0.01), "noise must be >= 0"),
        (dict(glitch_rate=1.5), "glitch_rate must be <= 1"),
        (dict(glitch_size="big"), "glitch_size must be a real number"),
        (dict(as_frame=1), "as_frame must be a bool"),
    ],
)
def test_invalid_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_surface_drawing(**kwargs)


def test_invalid_plant_and_policy_arguments():
    with pytest.raises(ValueError, match=r"axes must be of shape \(n_surfaces, 3\)"):
        DrawingSurface([[0, 1]], [[0, 0]])
    with pytest.raises(ValueError, match="non-zero rows"):
        DrawingSurface([[0, 0, 0]], [[0, 0, 0]])
    with pytest.raises(ValueError, match="one row per surface"):
        DrawingSurface([[0, 0, 1], [0, 1, 0]], [[0, 0, 0]])
    with pytest.raises(ValueError, match="valid surfaces"):
        DrawingSurface([[0, 0, 1]], [[0, 0, 0]], surface="cylinder")
    plant = DrawingSurface([[0, 0, 1]], [[0, 0, 0]])
    with pytest.raises(ValueError, match=r"surface must be an int in \[0, 0\]"):
        plant.normal([0, 0, 0], 1)
    with pytest.raises(ValueError, match=r"q must be of shape \(\.\.\., 3\)"):
        plant.signed_distance([0, 0])
    with pytest.raises(ValueError, match="Unknown task space 2"):
        plant.task_jacobian([0, 0, 0], 2)
    with pytest.raises(ValueError, match="direction must be 1 or -1"):
        CircleDrawingPolicy(plant, direction=0)
