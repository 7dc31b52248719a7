"""Feature maps."""

import numpy as np
import pytest

from sklearn_nullspace import LinearFeatures, RBFFeatures


def test_grid_centres_span_the_data_extent():
    X = np.array([[-2.0, 0.0], [2.0, 1.0], [0.0, 0.5]])
    rbf = RBFFeatures(9, centers="grid").fit(X)
    assert rbf.centers_.shape == (9, 2)
    np.testing.assert_allclose(rbf.centers_.min(0), [-2.0, 0.0])
    np.testing.assert_allclose(rbf.centers_.max(0), [2.0, 1.0])


def test_width_is_mean_distance_between_centres():
    rbf = RBFFeatures(4, centers="grid").fit(np.array([[0.0, 0.0], [1.0, 1.0]]))
    # unit square corners: 4 sides of 1 and 2 diagonals of sqrt(2)
    assert rbf.width_ == pytest.approx((4 + 2 * np.sqrt(2)) / 6)


def test_normalised_features_match_formula_and_sum_to_one():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3))
    rbf = RBFFeatures(5, width=0.7, random_state=0).fit(X)
    phi = rbf.transform(X)
    k = np.exp(-((X[:, None] - rbf.centers_) ** 2).sum(-1) / (2 * 0.7**2))
    np.testing.assert_allclose(phi, k / k.sum(1, keepdims=True))
    raw = RBFFeatures(5, width=0.7, normalize=False, random_state=0).fit(X).transform(X)
    np.testing.assert_allclose(raw, k)


def test_far_points_stay_finite():
    rbf = RBFFeatures(4, centers="grid", width=0.01).fit(
        np.array([[0.0, 0.0], [1.0, 1.0]])
    )
    phi = rbf.transform(np.array([[100.0, -100.0]]))
    assert np.isfinite(phi).all() and phi.sum() == pytest.approx(1.0)


def test_grid_needs_a_perfect_power():
    with pytest.raises(ValueError, match="k \\*\\* n_features"):
        RBFFeatures(10, centers="grid").fit(np.zeros((20, 2)))


def test_linear_features():
    np.testing.assert_array_equal(
        LinearFeatures().fit_transform([[1.0, 2.0]]), [[1.0, 2.0, 1.0]]
    )


def test_feature_names_out():
    import pandas as pd

    X = pd.DataFrame(
        np.random.default_rng(0).uniform(size=(20, 2)), columns=["q1", "q2"]
    )
    rbf = RBFFeatures(4, random_state=0).fit(X)
    assert list(rbf.get_feature_names_out()) == ["rbf0", "rbf1", "rbf2", "rbf3"]
    assert list(LinearFeatures().fit(X).get_feature_names_out()) == ["q1", "q2", "1"]
    assert list(LinearFeatures().fit(X.to_numpy()).get_feature_names_out()) == [
        "x0",
        "x1",
        "1",
    ]
